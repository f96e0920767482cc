"""``clearmon demo``: synthesize (or reuse) a run, or take a recording (``--dataset``), and
start simulator, monitor and API."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

NAME = "demo"
#: Where ``--notify-secret`` is read from when the flag is not given.
SECRET_ENV = "CLEARMON_NOTIFY_SECRET"
MIN_SECRET = 16
HELP = "the whole pipeline on this machine: dataset replay -> monitor -> API and dashboard"


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Flags of ``clearmon demo``."""
    p.add_argument("--port", type=int, default=8000, help="API and dashboard port (127.0.0.1)")
    p.add_argument(
        "--data-dir",
        type=Path,
        default=Path("clearmon-data"),
        help="where the dataset cache, MCAP logs and process logs go",
    )
    p.add_argument(
        "--machine",
        default=None,
        help="machine preset or TOML (default huddersfield-2stage, whose run is synthesized); "
        "with --dataset, the machine the recording comes from (e.g. femto)",
    )
    p.add_argument(
        "--dataset",
        type=Path,
        default=None,
        metavar="PATH",
        help="replay this recording instead of a synthesized run: anything 'clearmon analyze' "
        "reads (e.g. a FEMTO run to failure: an expanded learning folder or BearingX_Y.npz)",
    )
    p.add_argument(
        "--records",
        type=int,
        default=None,
        help="hourly records in the synthesized run (default 240: ten days; its baseline is "
        "the first 10 %%); with --dataset, publish at most this many records (default all)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the synthesized run")
    p.add_argument(
        "--rate",
        default=None,
        help="replay speed-up factor over the record time (default 20; with --dataset 1: "
        "sample time, the gaps between records compressed)",
    )
    p.add_argument(
        "--until-done",
        action="store_true",
        help="play the run to its end as fast as possible, print Table 11 (synthesized run) "
        "and each bearing's final health and RUL, exit",
    )
    p.add_argument(
        "--notify",
        default=None,
        metavar="URL",
        help="send every health change of the demo (to watch, to alarm, back to ok) to this URL "
        "as a signed JSON webhook (docs/notify.md); without it the demo's notifier keeps the "
        "alarm journal for the dashboard and sends nothing",
    )
    p.add_argument(
        "--notify-secret",
        default=None,
        metavar="SECRET",
        help=f"the webhook's HMAC-SHA256 secret, at least 16 characters (default: "
        f"${SECRET_ENV} if set, else a random one, printed once)",
    )
    p.add_argument(
        "--secure",
        action="store_true",
        help="a secured plant in miniature: TLS, passwords and access control on Zenoh, the "
        "dashboard over HTTPS (credentials in a temporary folder)",
    )


def run(args: argparse.Namespace) -> int:
    """Validate the flags and run the demo."""
    from clearmon.demo import DEMO_RECORDS, DemoOptions, run_demo
    from schemas.errors import SchemaError
    from schemas.machine import load_machine

    if not 0 < args.port < 65536:
        print(f"clearmon demo: --port must be 1..65535, got {args.port}", file=sys.stderr)
        return 2
    replay = args.dataset is not None
    records = args.records if args.records is not None or replay else DEMO_RECORDS
    if records is not None and records < (1 if replay else 2):
        least = 1 if replay else 2
        print(f"clearmon demo: --records must be >= {least}, got {records}", file=sys.stderr)
        return 2
    machine = args.machine or "huddersfield-2stage"
    try:
        config = load_machine(machine)
    except (SchemaError, ValueError, OSError) as exc:
        print(f"clearmon demo: {exc}", file=sys.stderr)
        return 2
    if replay and not args.dataset.exists():
        print(f"clearmon demo: --dataset {args.dataset} does not exist", file=sys.stderr)
        return 2
    if not replay and not config.stages:
        print(
            f"clearmon demo: machine {config.machine} has no gear stages to synthesize a run "
            "from: give a recording of it with --dataset PATH",
            file=sys.stderr,
        )
        return 2
    secret = _notify_secret(args)
    if isinstance(secret, int):
        return secret
    rate = args.rate or ("1" if replay else "20")
    try:
        if float(rate) <= 0:
            raise ValueError
    except ValueError:
        print(f"clearmon demo: --rate must be a positive number, got {rate}", file=sys.stderr)
        return 2
    return run_demo(
        DemoOptions(
            port=args.port,
            data_dir=args.data_dir,
            machine=machine,
            records=records,
            seed=args.seed,
            rate=rate,
            until_done=args.until_done,
            secure=args.secure,
            dataset=args.dataset,
            notify_url=args.notify,
            notify_secret=secret,
        )
    )


def _notify_secret(args: argparse.Namespace) -> str | int | None:
    """The webhook secret of ``--notify`` (None without it), or an exit code after an error."""
    import os
    import secrets

    if args.notify is None:
        if args.notify_secret is not None:
            print("clearmon demo: --notify-secret needs --notify URL", file=sys.stderr)
            return 2
        return None
    if not args.notify.startswith(("http://", "https://")) or len(args.notify) < 8:
        print(f"clearmon demo: --notify must be an http(s):// URL, got {args.notify!r}",
              file=sys.stderr)  # fmt: skip
        return 2
    if args.secure:
        print(
            "clearmon demo: --notify is not available with --secure (the secured demo runs no "
            "notifier: its role needs a router, docs/deploy.md)",
            file=sys.stderr,
        )
        return 2
    secret = args.notify_secret or os.environ.get(SECRET_ENV)
    if secret is None:
        secret = secrets.token_urlsafe(24)
        print(
            f"clearmon demo: webhook secret (HMAC-SHA256 of X-Clearmon-Signature; shown once, "
            f"give --notify-secret or ${SECRET_ENV} to choose it): {secret}",
            flush=True,
        )
    elif len(secret) < MIN_SECRET:
        print(f"clearmon demo: the webhook secret must have at least {MIN_SECRET} characters",
              file=sys.stderr)  # fmt: skip
        return 2
    return secret
