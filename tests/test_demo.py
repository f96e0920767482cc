"""The README's first command, ``make demo`` (``clearmon demo``), end to end.

These are the most important tests of the project: a new user's first command must work.
"""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
import time
import urllib.request
from datetime import datetime
from pathlib import Path

import pytest
from _util import clearmon, free_port

from service.storage.reader import iter_records

REPO = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.slow


def leftover(data_dir: Path) -> list[str]:
    """Processes still running whose command line names the demo's data dir or port."""
    out = subprocess.run(["ps", "-eo", "pid,args"], capture_output=True, text=True).stdout
    return [line for line in out.splitlines() if str(data_dir) in line and "ps -eo" not in line]


def test_readme_starts_with_the_two_commands():
    text = (REPO / "README.md").read_text()
    block = re.search(r"```bash\n(.*?)```", text, re.S).group(1).splitlines()
    assert block[0].startswith("make demo")
    assert block[1].startswith("make test")
    mk = (REPO / "Makefile").read_text()
    assert re.search(r"^demo: venv\n\t\$\(BIN\)/clearmon demo", mk, re.M)
    assert re.search(r"^test: venv\n\t\$\(BIN\)/python -m pytest", mk, re.M)
    ci = (REPO / ".ci" / "run").read_text()
    assert "make test" in ci


def test_make_demo_until_done(tmp_path):
    """``make demo`` with the venv CI built: the whole pipeline plays a run to its end.

    A short version of the default run (20 records instead of 240, the same synthesis and
    the same rule for the baseline: its first 10 %, at least 5 windows), seed 0: short for
    the suite's time. (Before the publisher waited for the monitors' counts, longer runs at
    --rate max could lose their last frames in flight: tests/test_publisher_drain.py.)
    """
    N = 20
    port = free_port()
    data = tmp_path / "data"
    venv = Path(sys.executable).parent.parent
    args = f"--until-done --records {N} --port {port} --data-dir {data}"
    p = subprocess.run(
        ["make", "-C", str(REPO), "demo", f"VENV={venv}", f"ARGS={args}"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    out = p.stdout
    assert f"dashboard at http://127.0.0.1:{port}/" in out
    assert f"all {N} windows computed" in out
    assert "baseline 5 windows" in out
    # the status line: one line per change, none repeated
    status = [line for line in out.splitlines() if line.startswith("[")]
    assert status and len({s.split("]", 1)[1] for s in status}) == len(status)
    assert "Table 11: monotonicity" in out and "paper: Eq. (30)" in out
    rows = [line.split() for line in out.splitlines() if re.match(r"^B\d\s+(msb_se|rms)", line)]
    assert len(rows) == 12  # 6 bearings x (msb_se, rms)
    assert all(r[-1] == str(N) for r in rows)  # n points behind every value
    assert "note: B3 = B4: the same shaft (sh2)" in out
    assert "note: rms, kurtosis: broadband values of sensor acc1" in out
    final = dict(re.findall(r"^(B\d): (LEARNING|OK|WATCH|ALARM) ", out, re.M))
    assert set(final) == {f"B{i}" for i in range(1, 7)}, out[-3000:]
    assert "LEARNING" not in final.values()  # the baseline is learned within the run
    # the demo's notifier keeps the journal the dashboard lists, and sends nothing
    assert "notifier demo-notify keeps the alarm journal and sends nothing" in out
    raised = re.search(r"^Alarms of huddersfield-2stage raised by the notifier \(demo-notify\): "
                       r"(\d+) ", out, re.M)  # fmt: skip
    assert raised, out[-3000:]
    assert int(raised.group(1)) == 0  # confirm = 5: no index stays above watch so long here
    assert "Webhook" not in out
    assert final["B6"] == "OK"  # the control bearing (constant clearance)
    recs = list(iter_records(data / "mcap"))
    assert len({(r.bearing, r.window_start_ns) for r in recs}) == N * 6
    assert not leftover(data)
    # the historian the dashboard read: every logged record, once
    from service.historian.url import open_historian

    assert "historian " + str(data / "historian.db") in out
    with open_historian(f"sqlite:///{data / 'historian.db'}") as h:
        stored = {(r[1], r[3]) for r in h.table_rows("records")}
        assert len(h.table_rows("records")) == N * 6
        assert stored == {(r.bearing, r.window_start_ns) for r in recs}
    # The streamed trend equals `clearmon analyze` on the same synthesized dataset, exactly,
    # with the demo's machine file (the preset with the demo's baseline).
    from schemas.machine import load_machine
    from service.offline.batch import analyze_paths

    dataset = next((data / "datasets").iterdir())
    machine = load_machine(str(data / "run" / "huddersfield-2stage.toml"))
    assert machine.health.baseline_windows == 5
    rows = list(analyze_paths([str(dataset)], machine))
    logged = {(r.bearing, r.window_start_ns): r for r in recs}
    assert len(rows) == N
    for row in rows:
        t = datetime.fromisoformat(row["time"].replace("Z", "+00:00"))
        t_ns = round(t.timestamp() * 1e9)
        for bearing, values in row["bearings"].items():
            rec = logged[(bearing, t_ns)]
            health = values.pop("health")
            assert rec.indicators.model_dump() == values
            # the same health code path: the same state (the ages differ only in origin)
            assert rec.health is not None and rec.health.state == health["state"]


def test_ctrl_c_stops_everything_cleanly(tmp_path):
    port = free_port()
    data = tmp_path / "data"
    p = clearmon(
        "demo",
        "--records",
        "40",
        "--rate",
        "4",
        "--port",
        str(port),
        "--data-dir",
        str(data),
    )
    try:
        t_end = time.monotonic() + 180
        url = f"http://127.0.0.1:{port}/api/machines/huddersfield-2stage/bearings/B3/trend"
        points = 0
        while time.monotonic() < t_end and points < 2:
            time.sleep(1.0)
            assert p.poll() is None, p.stdout.read()
            try:
                with urllib.request.urlopen(url, timeout=3) as r:
                    points = len(json.loads(r.read())["points"])
            except OSError:
                pass
        assert points >= 2, "no trend points reached the API"
        p.send_signal(signal.SIGINT)
        out, _ = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 0, out[-3000:]
    assert "stopping" in out
    assert not leftover(data)
    # the monitor closed its MCAP files: they open with the indexed (seeking) reader
    from mcap.reader import make_reader

    files = sorted((data / "mcap").rglob("*.mcap"))
    assert files
    for f in files:
        with f.open("rb") as fh:
            summary = make_reader(fh).get_summary()
        assert summary is not None and summary.statistics.message_count > 0
