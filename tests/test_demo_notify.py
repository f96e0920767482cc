"""``clearmon demo --notify URL``: the demo's notifier sends its health changes to a webhook.

A short run (20 records, the demo's synthesis, baseline 5 windows) of the demo's machine with
a quick rule (``confirm = 1``, ``clear = 1``: a state follows the index window by window),
so that B3 and B4, whose index is the highest of the run, change state several times within
it. A real receiver checks every request's HMAC signature with the secret given to the demo;
the changes it receives are the level changes of the health states the monitor logged (MCAP),
in order; ``GET /api/alarms``, polled while the demo runs, lists one alarm per raising change;
the ``--until-done`` summary names them and the deliveries.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import threading
import time
import urllib.request
from pathlib import Path
from typing import Any

import pytest
from _notify_rig import WebhookReceiver
from _util import free_port
from test_demo import leftover

from schemas.machine import load_machine, machine_to_toml
from service.storage.reader import iter_records

pytestmark = pytest.mark.slow
SECRET = "demo-webhook-secret-0123456789"
LEVEL = {"learning": 0, "ok": 0, "watch": 1, "alarm": 2}


def quick_machine(tmp: Path) -> Path:
    """The demo's machine with a rule that follows the index window by window."""
    m = load_machine("huddersfield-2stage")
    health = m.health.model_copy(update={"confirm": 1, "clear": 1})
    path = tmp / "quick.toml"
    path.write_text(machine_to_toml(m.model_copy(update={"health": health})), encoding="utf-8")
    return path


def logged_changes(mcap: Path) -> list[tuple[str, str, str]]:
    """(bearing, previous, state) of every change of level in the monitor's logs, by window."""
    states: dict[str, dict[int, str]] = {}
    for r in iter_records(mcap):
        assert r.health is not None
        states.setdefault(r.bearing, {})[r.window_start_ns] = r.health.state
    out: list[tuple[int, str, str, str]] = []
    for b, by_window in states.items():
        prev = "learning"
        for t, s in sorted(by_window.items()):
            if LEVEL[s] != LEVEL[prev]:
                out.append((t, b, prev, s))
            prev = s
    return [(b, p, s) for _, b, p, s in sorted(out)]


def test_demo_notify_sends_signed_changes_and_lists_alarms(tmp_path: Path) -> None:
    port = free_port()
    data = tmp_path / "data"
    seen: dict[str, Any] = {}
    done = threading.Event()

    def poll() -> None:  # the API lives as long as the demo: keep its latest list
        url = f"http://127.0.0.1:{port}/api/alarms?state=all&limit=1000"
        while not done.is_set():
            try:
                with urllib.request.urlopen(url, timeout=3) as r:
                    seen["body"] = json.loads(r.read())
            except OSError:
                pass
            time.sleep(0.1)

    with WebhookReceiver(secret=SECRET.encode()) as rx:
        watcher = threading.Thread(target=poll, daemon=True)
        watcher.start()
        try:
            p = subprocess.run(
                [
                    sys.executable, "-m", "clearmon.cli", "demo", "--until-done",
                    "--records", "20", "--port", str(port), "--data-dir", str(data),
                    "--machine", str(quick_machine(tmp_path)), "--notify", rx.url,
                ],
                capture_output=True, text=True, timeout=300,
                env={**os.environ, "PYTHONUNBUFFERED": "1", "CLEARMON_NOTIFY_SECRET": SECRET},
            )  # fmt: skip
        finally:
            done.set()
            watcher.join(5)
    out = p.stdout
    assert p.returncode == 0, out[-3000:] + p.stderr[-3000:]
    assert not leftover(data)
    assert SECRET not in out  # given, so not printed
    assert f"sends every health change to {rx.url}" in out
    assert SECRET not in (data / "run" / "notify.toml").read_text()  # from the environment

    # the webhook heard every change of level the monitor logged, in order, signed
    want = logged_changes(data / "mcap")
    assert len(want) >= 4, want  # the quick rule moves B3 and B4 within 20 windows
    assert {b for b, _, _ in want} <= {"B3", "B4"}  # the others stay ok (index < 2)

    # ok and learning are one level: the notifier's previous is the state it last stored
    def level(b: str, prev: str, s: str) -> tuple[str, str, str]:
        return b, "ok" if prev == "learning" else prev, s

    got = [level(r.body["subject"], r.body["previous"], r.body["state"]) for r in rx.received]
    norm = [level(*w) for w in want]
    assert sorted(got) == sorted(norm) and rx.bad == 0
    for b in ("B3", "B4"):  # per bearing, in the order of its windows
        assert [g for g in got if g[0] == b] == [w for w in norm if w[0] == b]
    assert len(set(rx.ids())) == len(rx.received)  # each change once
    assert all(r.body["machine"] == "huddersfield-2stage" for r in rx.received)

    # GET /api/alarms listed one alarm per change away from ok, with that change's id
    body = seen["body"]
    assert body["notifiers"] == ["demo-notify"]
    raising = {r.body["id"] for r in rx.received if r.body["previous"] in ("ok", "learning")}
    listed = {a["id"]: a for a in body["alarms"]}
    assert set(listed) == raising
    for r in rx.received:
        a = listed[r.body["alarm_id"]]
        assert (a["machine"], a["bearing"]) == (r.body["machine"], r.body["subject"])
    last = {b: s for b, _, s in norm}
    for a in listed.values():
        cleared = a["state"] == "cleared"
        assert cleared == (last[a["bearing"]] == "ok" or a["id"] != _latest(listed, a))

    # the summary names them and the deliveries
    head = re.search(r"Alarms of huddersfield-2stage raised by the notifier \(demo-notify\): "
                     r"(\d+) \((\d+) active, 0 acknowledged, (\d+) cleared\)", out)  # fmt: skip
    assert head, out[-2000:]
    n_active = sum(a["state"] == "active" for a in listed.values())
    assert [int(g) for g in head.groups()] == [len(listed), n_active, len(listed) - n_active]
    assert len(
        re.findall(
            r"^  B[34]: raised at the window of .*, severity (warning|critical), "
            r"(active|cleared) \(now (ok|watch|alarm)\)$",
            out,
            re.M,
        )
    ) == len(listed)
    assert f"Webhook {rx.url}: {len(rx.received)} changes delivered, 0 pending, 0 given up" in out


def _latest(listed: dict[str, Any], a: dict[str, Any]) -> str:
    """The id of the latest alarm raised on ``a``'s bearing."""
    same = [x for x in listed.values() if x["bearing"] == a["bearing"]]
    return max(same, key=lambda x: x["time"])["id"]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--notify", "ftp://127.0.0.1/hook"], "--notify must be an http(s):// URL"),
        (["--notify", "http://127.0.0.1:9/h", "--notify-secret", "short"], "at least 16"),
        (["--notify-secret", "s" * 20], "--notify-secret needs --notify URL"),
        (["--notify", "http://127.0.0.1:9/h", "--secure"], "not available with --secure"),
    ],
)
def test_bad_notify_flags_exit_2(
    args: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    from clearmon.cli import main

    assert main(["demo", *args]) == 2
    assert message in capsys.readouterr().err
