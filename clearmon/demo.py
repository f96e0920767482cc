"""``clearmon demo``: the whole pipeline on one machine, peer to peer on loopback.

It synthesizes (or reuses from its cache) a run-to-failure dataset of the paper's two-stage
rig, then starts three processes: the monitor (MCAP logs into ``<data-dir>/mcap``, every
record also into the SQLite historian ``<data-dir>/historian.db``), the API and dashboard on
127.0.0.1 (trends read from that historian: any range, rolled up beyond the point budget),
and the simulator replaying the dataset at a speed-up. It prints
the dashboard URL and a one-line status while the run plays, and on Ctrl-C stops the
simulator, the API and then the monitor (so the MCAP files are closed), leaving no process
behind. With ``until_done`` it plays the run to its end, prints the Table 11 comparison and
returns 0.

With ``dataset`` it replays that recording instead (anything ``clearmon analyze`` reads, e.g. a
FEMTO run to failure: an expanded learning folder or its ``.npz``) as a ``machine`` of that
kind, so the health and remaining useful life evolve on real data; its MCAP logs go to a new
folder ``<data-dir>/mcap/<run>-<time>`` with its own historian (the health starts from a
fresh baseline, not from an earlier demo's logs or records), the run is done once the
simulator has published it and the monitor's window count has settled, and ``until_done``
prints each bearing's final health.

It also starts a notifier (``clearmon notify``) with a configuration it writes into the run
folder (``<data-dir>/run/notify.toml``, its journal ``notify.sqlite`` beside it, fresh each
run), so the dashboard's alarm list, acknowledgement and shelving work: with ``notify_url``
every health change of the machine (to watch, to alarm, back to ok) goes to that URL as a
signed JSON webhook (HMAC-SHA256 keyed by ``notify_secret``, passed to the notifier in its
environment, never written to the file); without it the notifier has no channel and sends
nothing. ``until_done`` ends with the alarms raised and the webhook deliveries.

With ``secure`` the same pipeline runs as a secured plant in miniature (``docs/deploy.md``):
credentials, identities and Zenoh configs in a temporary folder (removed at the end), TLS with
mutual TLS and passwords on the Zenoh link, the monitor's deny-by-default access control for
the simulator and the API, and the API over HTTPS with a certificate of the demo's CA.

This module holds the options, the dataset, the secured plant's and the notifier's setup and
:func:`run_demo`; the processes and the status watch are in :mod:`clearmon.demo_watch`, the
end-of-run summaries in :mod:`clearmon.demo_summary`.
"""

from __future__ import annotations

import json
import logging
import shutil
import signal
import ssl
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from clearmon.demo_summary import alarm_summary, health_summary, table11
from clearmon.demo_watch import (
    DemoProcess,
    answering_notifiers,
    monitor_counts,
    wait_http,
    watch,
)
from clearmon.progress import progress
from service.zenoh_io import free_local_port

log = logging.getLogger(__name__)


#: Hourly records of the default demo run: ten days of the rig. The synthesis spreads the
#: whole life's wear (20 um of clearance, ``SynthParams.wear_um``) over the run whatever its
#: length, so the length sets only how finely the story is told: 240 windows give the
#: baseline, the departure, the confirmation (5 windows) and the remaining life room, and
#: stay quick to synthesize (about 0.11 s a record on 2 cores) and to replay (a 20 s record
#: a second at 20x: 4 minutes).
DEMO_RECORDS = 240
#: Share of the run the baseline is learned on. The demo's bearings are new at the start and
#: the synthesis's clearance grows along a gamma process whose mean is proportional to time
#: (``simulator.synth.wear_paths``): over the first 10 % of the run the mean growth is 2 um,
#: well inside the 15 um spread of C3 starting clearances of these bearings (13-28 um,
#: paper Table 8), i.e. a bearing still as new as any fitted one. A baseline much longer
#: would learn wear as normal; one much shorter would be too few windows for a robust scale.
BASELINE_FRACTION = 0.1


def demo_baseline_windows(records: int) -> int:
    """Windows of the demo's baseline: the first :data:`BASELINE_FRACTION` of the run.

    At least 5 (the machine schema's least baseline).

    Examples
    --------
    >>> demo_baseline_windows(240), demo_baseline_windows(12)
    (24, 5)
    """
    return max(5, round(BASELINE_FRACTION * records))


def demo_synthesis() -> Any:
    """The demo's synthesis settings: ``simulator.synth.HONEST``.

    The monitor watches bearing clearance, so the demo's signal changes only with it: gears
    that do not wear, noise of fixed level, one cage per bearing, real slip and speed wander,
    B6 a control bearing of constant clearance and B5 replaced half-way (every value's reason
    in ``docs/synth.md``). In the default synthesis the gear wear raises every bearing's
    lines, a control bearing's too.
    """
    from simulator.synth import HONEST, SynthParams

    settings: dict[str, Any] = dict(HONEST)
    return SynthParams(**settings)


@dataclass(frozen=True)
class DemoOptions:
    """What ``clearmon demo`` runs (see ``clearmon demo --help``)."""

    port: int = 8000
    data_dir: Path = Path("clearmon-data")
    machine: str = "huddersfield-2stage"
    records: int | None = DEMO_RECORDS
    seed: int = 0
    rate: str = "20"
    until_done: bool = False
    zenoh_port: int | None = None
    status_every_s: float = 2.0
    extra_env: dict[str, str] = field(default_factory=dict)
    secure: bool = False
    dataset: Path | None = None
    settle_s: float = 3.0
    notify_url: str | None = None
    notify_secret: str | None = None


@dataclass(frozen=True)
class SecureDemo:
    """Flags of the three processes of a secured demo, and the CA that signed them."""

    monitor: list[str]
    api: list[str]
    simulator: list[str]
    ca: Path


def secure_demo(directory: Path, machine: str, port: int, monitor_id: str) -> SecureDemo:
    """Credentials and Zenoh configs of the demo as a secured plant, in ``directory``.

    The monitor listens on ``tls/127.0.0.1:port`` and admits the simulator (a sensor of
    ``machine``) and the API, with the access control of their roles; the API's certificate
    also serves its HTTPS.

    Parameters
    ----------
    directory : Path
        An empty, private folder (credentials and configs are written there).
    machine : str
        The machine's id.
    port : int
        The monitor's TLS port on 127.0.0.1.
    monitor_id : str
        The monitor's id (its identity).

    Returns
    -------
    SecureDemo
    """
    from service.security.certs import write_credentials
    from service.security.identities import make_identity
    from service.security.zenoh_config import ProcessSpec, write_zenoh_config

    names = {"monitor": monitor_id, "simulator": "demo-simulator", "api": "demo-api"}
    files = write_credentials(directory, list(names.values()))
    admitted = (
        make_identity(names["simulator"], "sensor", machine),
        make_identity(names["api"], "api"),
    )
    ep = f"tls/127.0.0.1:{port}"
    specs = {
        "monitor": ProcessSpec(
            "monitor", monitor_id, directory, machine=machine, listen=(ep,), identities=admitted
        ),
        "simulator": ProcessSpec(
            "sensor", names["simulator"], directory, machine=machine, connect=(ep,)
        ),
        "api": ProcessSpec("api", names["api"], directory, connect=(ep,)),
    }
    cfg = {}
    for role, spec in specs.items():
        cfg[role] = directory / f"{role}.json5"
        write_zenoh_config(spec, cfg[role])
    api = files[names["api"]]
    return SecureDemo(
        monitor=["--zenoh-config", str(cfg["monitor"])],
        api=[
            "--zenoh-config",
            str(cfg["api"]),
            "--tls-cert",
            str(api.certificate),
            "--tls-key",
            str(api.key),
        ],
        simulator=["--zenoh-config", str(cfg["simulator"])],
        ca=api.ca,
    )


#: The demo notifier's id, and the environment variable that hands it the webhook secret.
NOTIFIER_ID = "demo-notify"
SECRET_ENV = "CLEARMON_DEMO_HOOK_SECRET"


def notify_config(directory: Path, machine: str, url: str | None) -> Path:
    """The demo notifier's configuration, ``directory/notify.toml``.

    Its journal is ``notify.sqlite`` in the same folder; no reminders (``renotify_s = 0``).
    With ``url``: one webhook channel ``demo`` (secret from :data:`SECRET_ENV`) and one rule
    sending it every health change of ``machine`` (watch and alarm are warning and critical;
    a return to ok has the severity of the state it leaves). Without: no channel, no rule.
    """
    lines = [
        "# written by clearmon demo for its notifier (docs/notify.md); rewritten at each start",
        f'notifier = "{NOTIFIER_ID}"',
        'database = "notify.sqlite"',
        "renotify_s = 0",
        "stale_s = 30",
    ]
    if url is not None:
        lines += [
            "",
            "[webhooks.demo]",
            f"url = {json.dumps(url)}",
            f'secret_env = "{SECRET_ENV}"',
            "timeout_s = 5.0",
            "max_attempts = 8",
            "backoff_s = 1.0",
            "backoff_max_s = 30.0",
            "",
            "[[rules]]",
            f'machine = "{machine}"',
            'kinds = ["health"]',
            'min_severity = "warning"',
            'channels = ["demo"]',
        ]
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / "notify.toml"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    for suffix in ("", "-wal", "-shm"):  # a fresh journal: the run replays the same windows
        (directory / f"notify.sqlite{suffix}").unlink(missing_ok=True)
    return path


def _cache_name(machine: str) -> str:
    """A preset's name, or a machine file's id with a digest of its text (files may share a
    name or an id)."""
    path = Path(machine)
    if not path.is_file():
        return machine
    import hashlib

    from schemas.machine import load_machine

    digest = hashlib.sha256(path.read_bytes()).hexdigest()[:10]
    return f"{load_machine(machine).machine}-{digest}"


def ensure_dataset(opts: DemoOptions) -> Path:
    """The cached demo dataset, synthesized on first use (same seed: same bytes)."""
    from schemas.dataset import read_manifest
    from schemas.machine import load_machine
    from simulator.synth import synthesize

    assert opts.records is not None, "only a --dataset replay runs without a record count"
    d = (
        opts.data_dir
        / "datasets"
        / f"{_cache_name(opts.machine)}-honest-n{opts.records}-s{opts.seed}"
    )
    if (d / "manifest.json").is_file():
        try:
            if len(read_manifest(d).records) == opts.records:
                log.info("reusing the cached dataset %s", d)
                return d
        except ValueError:
            pass
    tmp = d.with_name(d.name + ".partial")
    shutil.rmtree(tmp, ignore_errors=True)
    t0 = time.monotonic()
    synthesize(
        load_machine(opts.machine),
        tmp,
        opts.records,
        opts.seed,
        params=demo_synthesis(),
        progress=progress,
    )
    shutil.rmtree(d, ignore_errors=True)
    tmp.rename(d)
    log.info("synthesized %d records in %.1f s into %s", opts.records, time.monotonic() - t0, d)
    return d


def demo_machine(opts: DemoOptions, directory: Path) -> Path:
    """The machine file of a synthesized demo: ``opts.machine`` with the demo's baseline.

    Its ``[health] baseline_windows`` is :func:`demo_baseline_windows` of the run; everything
    else (the id too) is the machine's. Written to ``directory/<machine>.toml``.
    """
    from schemas.machine import load_machine, machine_to_toml

    assert opts.records is not None
    m = load_machine(opts.machine)
    health = m.health.model_copy(update={"baseline_windows": demo_baseline_windows(opts.records)})
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / f"{m.machine}.toml"
    path.write_text(machine_to_toml(m.model_copy(update={"health": health})), encoding="utf-8")
    return path


def run_demo(opts: DemoOptions) -> int:
    """Run the demo; returns the exit code (0: clean, 1: a part failed)."""
    from schemas.machine import load_machine

    data = opts.data_dir.resolve()
    machine_id = load_machine(opts.machine).machine  # --machine may be a TOML file
    for sub in ("mcap", "run"):
        (data / sub).mkdir(parents=True, exist_ok=True)
    mcap_dir = data / "mcap"
    if opts.dataset is not None:
        from service.readers import run_name

        dataset = opts.dataset.resolve()
        mcap_dir = mcap_dir / f"{run_name(dataset)}-{time.strftime('%Y%m%dT%H%M%S')}"
        mcap_dir.mkdir(parents=True)
    else:
        t_synth = time.monotonic()
        dataset = ensure_dataset(DemoOptions(**{**opts.__dict__, "data_dir": data}))
        print(
            f"clearmon demo: dataset {dataset} ({opts.records} hourly records, ready in "
            f"{time.monotonic() - t_synth:.1f} s); baseline "
            f"{demo_baseline_windows(opts.records or 0)} windows",
            flush=True,
        )
    machine_arg = (
        opts.machine if opts.dataset is not None else str(demo_machine(opts, data / "run"))
    )
    # the historian the monitor writes and the API reads (the dashboard's trends over any
    # range): beside the MCAP logs of the run, so a recorded run starts from nothing too
    historian_db = (data if opts.dataset is None else mcap_dir) / "historian.db"
    historian = ["--historian", f"sqlite:///{historian_db}"]
    limit = [] if opts.dataset is None or opts.records is None else ["--records", str(opts.records)]
    zport = opts.zenoh_port or free_local_port()
    zep = f"tcp/127.0.0.1:{zport}"
    nep = f"tcp/127.0.0.1:{free_local_port()}"  # the notifier's: the API asks its journal
    base = f"http://127.0.0.1:{opts.port}"
    env = {"PYTHONUNBUFFERED": "1", **opts.extra_env}
    run_dir = data / "run"
    procs: list[DemoProcess] = []
    code = 0
    monitor_id = "demo-monitor"
    transport = {
        "monitor": ["--listen", zep],
        "api": ["--connect", zep, "--connect", nep],
        "simulator": ["--connect", zep],
        "notify": ["--listen", nep, "--connect", zep],
    }
    # the notifier runs in the plain demo; a secured plant needs its role in the access
    # control of a router (docs/deploy.md), which the secured demo does not run
    with_notifier = not opts.secure
    notify_db = run_dir / "notify.sqlite"
    ctx: ssl.SSLContext | None = None
    secure_dir: Path | None = None
    if opts.secure:
        secure_dir = Path(tempfile.mkdtemp(prefix="clearmon-demo-secure-"))
        sec = secure_demo(secure_dir, machine_id, zport, monitor_id)
        transport = {"monitor": sec.monitor, "api": sec.api, "simulator": sec.simulator}
        ctx = ssl.create_default_context(cafile=str(sec.ca))
        base = f"https://127.0.0.1:{opts.port}"
        print(
            f"clearmon demo: secured (TLS, passwords, access control); credentials in "
            f"{secure_dir}, the dashboard's certificate is signed by {sec.ca}",
            flush=True,
        )

    def _term(signum: int, frame: object) -> None:
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, _term)
    try:
        mon = DemoProcess(
            "monitor",
            [
                "monitor",
                "--machine",
                machine_arg,
                "--log-dir",
                str(mcap_dir),
                "--monitor-id",
                monitor_id,
                "--status-interval",
                "1",
                "--allow-reset",
                *historian,
                *transport["monitor"],
            ],
            run_dir / "monitor.log",
            env,
        )
        procs.append(mon)
        api = DemoProcess(
            "api",
            [
                "api",
                "--host",
                "127.0.0.1",
                "--port",
                str(opts.port),
                *historian,
                *transport["api"],
            ],
            run_dir / "api.log",
            env,
        )
        procs.append(api)
        notifier: DemoProcess | None = None
        if with_notifier:
            cfg = notify_config(run_dir, machine_id, opts.notify_url)
            secret = {SECRET_ENV: opts.notify_secret} if opts.notify_secret else {}
            notifier = DemoProcess(
                "notifier",
                ["notify", "--config", str(cfg), *transport["notify"]],
                run_dir / "notify.log",
                {**env, **secret},
            )
            procs.insert(1, notifier)  # stopped after the API, before the monitor
        wait_http(f"{base}/healthz", procs, 60, ctx)
        t_ready = time.monotonic() + 60
        while not monitor_counts(base, machine_id, ctx):
            if time.monotonic() > t_ready or not mon.alive():
                raise RuntimeError(f"the monitor did not come up (see {mon.log_path})")
            time.sleep(0.3)
        if notifier is not None:
            while not answering_notifiers(base, ctx):
                if time.monotonic() > t_ready or not notifier.alive():
                    raise RuntimeError(f"the notifier did not come up (see {notifier.log_path})")
                time.sleep(0.3)
            where = f"every health change to {opts.notify_url}" if opts.notify_url else "nothing"
            print(
                f"clearmon demo: notifier {NOTIFIER_ID} keeps the alarm journal and sends "
                f"{where} (config {run_dir / 'notify.toml'})",
                flush=True,
            )
        sim = DemoProcess(
            "simulator",
            [
                "simulate",
                "--machine",
                machine_arg,
                "--source",
                "dataset",
                "--dataset",
                str(dataset),
                "--rate",
                "max" if opts.until_done else opts.rate,
                *limit,
                *transport["simulator"],
            ],
            run_dir / "simulator.log",
            env,
        )
        procs.append(sim)
        print(f"clearmon demo: dashboard at {base}/  (Ctrl-C to stop)", flush=True)
        print(
            f"clearmon demo: logs of the processes in {run_dir}, MCAP in {mcap_dir}, "
            f"historian {historian_db}",
            flush=True,
        )
        code = watch(opts, base, procs, sim, mon, ctx, machine_id)
        if opts.until_done and code == 0:
            if opts.dataset is None:
                print(table11(base, machine_id, ctx=ctx), flush=True)
            print(health_summary(base, machine_id, ctx=ctx), flush=True)
            if with_notifier:
                print(
                    alarm_summary(base, machine_id, notify_db, opts.notify_url, ctx=ctx),
                    flush=True,
                )
    except KeyboardInterrupt:
        print("\nclearmon demo: stopping", flush=True)
    except RuntimeError as exc:
        print(f"clearmon demo: {exc}", file=sys.stderr, flush=True)
        code = 1
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_IGN)  # let the shutdown finish
        for p in reversed(procs):  # simulator, API, notifier, then the monitor (closes MCAP)
            rc = p.stop()
            if rc not in (0, -signal.SIGTERM, 130, None) and code == 0 and p.name != "simulator":
                log.warning("%s exited with %s (see %s)", p.name, rc, p.log_path)
        signal.signal(signal.SIGTERM, previous)
        if secure_dir is not None:
            shutil.rmtree(secure_dir, ignore_errors=True)
    return code
