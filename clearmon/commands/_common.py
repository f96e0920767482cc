"""Flag groups shared by several subcommands: the Zenoh transport, the machine and the
recordings read offline (``analyze``, ``diagnose``).

Every process that joins the Zenoh network takes the same transport flags (``--mode``,
``--listen``, ``--connect``, ``--zenoh-config``); the default is a loopback-only peer (see
:mod:`service.zenoh_io`). These helpers only declare flags; turning them into options is
:func:`service.zenoh_io.transport_from_args` (imported lazily, so commands that never touch
the network do not load Zenoh).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from schemas.machine import MachineConfig

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"


def add_transport_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the shared Zenoh transport flags to ``parser``.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The subcommand's parser; the flags land in ``args.mode``, ``args.listen``,
        ``args.connect`` and ``args.zenoh_config``.
    """
    g = parser.add_argument_group(
        "transport",
        "Zenoh network. Default: loopback-only peer; serving processes (monitor) listen on "
        f"{DEFAULT_ENDPOINT}, the others connect to it. Multicast and gossip scouting are off.",
    )
    g.add_argument(
        "--mode",
        choices=["peer", "client", "router"],
        default=None,
        help="Zenoh session mode (default: the --zenoh-config file's mode, else peer)",
    )
    g.add_argument(
        "--listen",
        action="append",
        default=[],
        metavar="EP",
        help="endpoint to listen on, e.g. tcp/127.0.0.1:7447 (repeatable)",
    )
    g.add_argument(
        "--connect",
        action="append",
        default=[],
        metavar="EP",
        help="endpoint to connect to, e.g. tcp/10.0.0.5:7447 (repeatable)",
    )
    g.add_argument(
        "--zenoh-config",
        default=None,
        metavar="FILE",
        help="Zenoh JSON5 config file (flags above override its values)",
    )


def add_machine_argument(parser: argparse.ArgumentParser, *, required: bool = True) -> None:
    """Add ``--machine NAME|FILE`` (a preset name or a TOML file) to ``parser``."""
    parser.add_argument(
        "--machine",
        required=required,
        metavar="NAME|FILE",
        help="machine preset (paper-spur, huddersfield-2stage, cwru-de, femto, ims) or TOML file",
    )


def add_recording_arguments(p: argparse.ArgumentParser, *, json_help: str) -> None:
    """Add the flags of a command that reads recordings offline: ``PATH...``, ``--machine``,
    ``--sensor``, ``--channel``, ``--fs``, ``--rpm`` and ``--json`` (helped by ``json_help``)."""
    p.add_argument("paths", nargs="+", metavar="PATH", help="files or directories of records")
    p.add_argument("--machine", required=True, help="preset name or machine TOML file")
    p.add_argument("--sensor", help="sensor id (default: every sensor found in the file)")
    p.add_argument("--channel", type=int, help="column of the file to read (0-based)")
    p.add_argument("--fs", type=float, help="sample rate in Hz (overrides file and config)")
    p.add_argument("--rpm", type=float, help="reference shaft speed in rpm")
    p.add_argument("--json", action="store_true", help=json_help)


def recording_problem(args: Any, *, max_samples: bool = False) -> str | None:
    """The first invalid flag of :func:`add_recording_arguments` as a message, else ``None``.

    Checks ``--fs`` and ``--rpm`` (positive), then with ``max_samples`` applies
    ``--max-samples-gib`` (:func:`apply_max_samples`), then checks ``--channel`` (>= 0).
    """
    for name, v in (("--fs", args.fs), ("--rpm", args.rpm)):
        if v is not None and not v > 0:
            return f"{name} must be positive, got {v}"
    if max_samples:
        problem = apply_max_samples(args)
        if problem is not None:
            return problem
    if args.channel is not None and args.channel < 0:
        return f"--channel must be >= 0, got {args.channel}"
    return None


def run_recording_command(
    args: Any,
    command: str,
    emit: Callable[[MachineConfig, dict[str, Any]], None],
    *,
    max_samples: bool = False,
    errors: tuple[type[Exception], ...] = (),
) -> int:
    """The frame of a command that reads recordings offline (``analyze``, ``diagnose``).

    Checks the flags of :func:`add_recording_arguments` (:func:`recording_problem`), loads
    ``--machine`` and calls ``emit(machine, selection)``, ``selection`` the keywords
    ``sensor``, ``channel``, ``fs_hz`` and ``rpm`` of the readers. A bad flag, a bad machine,
    a ``ReaderError``, an ``AnalysisError``, one of ``errors`` or an unknown sensor
    (``KeyError``) prints one line ``clearmon <command>: <problem>`` to stderr.

    Returns
    -------
    int
        The exit status: 0, or 2 after such a line.
    """
    from schemas.errors import ConfigError
    from schemas.machine import load_machine
    from service.analysis import AnalysisError
    from service.readers import ReaderError

    def fail(problem: object) -> int:
        print(f"clearmon {command}: {problem}", file=sys.stderr)
        return 2

    problem = recording_problem(args, max_samples=max_samples)
    if problem is not None:
        return fail(problem)
    try:
        machine = load_machine(args.machine)
    except ConfigError as exc:
        return fail(exc)
    selection = {"sensor": args.sensor, "channel": args.channel, "fs_hz": args.fs, "rpm": args.rpm}
    caught: tuple[type[Exception], ...] = (ReaderError, AnalysisError, *errors)
    try:
        emit(machine, selection)
    except caught as exc:
        return fail(exc)
    except KeyError as exc:
        return fail(f"unknown sensor {exc.args[0]!r}")
    return 0


def add_max_samples_argument(parser: argparse.ArgumentParser) -> None:
    """Add ``--max-samples-gib GIB``: the largest float64 sample array read from one file."""
    parser.add_argument(
        "--max-samples-gib",
        type=float,
        default=None,
        metavar="GIB",
        help="largest array of samples (as float64) built from one recording file, checked "
        "from the file's header before loading (default 4 GiB)",
    )


def apply_max_samples(args: Any) -> str | None:
    """Apply ``--max-samples-gib`` (or, when absent, the default) to the readers; an error
    message if the value is invalid."""
    from service.readers import MAX_ARRAY_BYTES, set_max_array_bytes

    gib = getattr(args, "max_samples_gib", None)
    try:
        set_max_array_bytes(MAX_ARRAY_BYTES if gib is None else gib * 1024**3)
    except ValueError:
        return f"--max-samples-gib must be positive, got {gib}"
    return None


def transport_options(args: Any, *, serve: bool) -> Any:
    """Shortcut to :func:`service.zenoh_io.transport_from_args` (lazy import)."""
    from service.zenoh_io import transport_from_args

    return transport_from_args(args, serve=serve)
