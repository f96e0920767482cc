"""The identities file of a plant: who connects to a listener, with which role.

A TOML file, without secrets (passwords and keys stay in the credentials directory of
:mod:`service.security.certs`), that a listener's config is generated from: the Zenoh router
of a plant, or a monitor that sensors and an API connect to directly::

    [[identity]]
    name = "sim-gearbox"              # certificate CN and Zenoh user name
    role = "sensor"                   # sensor | monitor | api | notifier | router
    machine = "huddersfield-2stage"   # sensor and monitor: the machine they belong to
    sensors = ["acc1"]                # sensor: sensors it may publish (default: every sensor)

    [[identity]]
    name = "monitor-gearbox"          # a monitor's name is its --monitor-id
    role = "monitor"
    machine = "huddersfield-2stage"

    [[identity]]
    name = "api"
    role = "api"

Validation names the file and the identity; unknown keys are refused (typos).
"""

from __future__ import annotations

import tomllib
from collections.abc import Sequence
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from schemas.ids import MACHINE_ID_PATTERN, PART_ID_RULE, is_part_id
from service.security.certs import NAME_RE

#: Roles of a plant's processes.
ROLES: tuple[str, ...] = ("router", "sensor", "monitor", "api", "notifier")
#: Largest identities file read (bytes).
MAX_FILE_BYTES = 1 << 20


class IdentitiesError(ValueError):
    """An identities file or an identity that cannot be used."""


class Identity(BaseModel):
    """One process that may connect: its name, role and what the role covers.

    Attributes
    ----------
    name : str
        Certificate common name and Zenoh user name; for a monitor, its ``--monitor-id``.
    role : {"router", "sensor", "monitor", "api", "notifier"}
    machine : str, optional
        Required for sensors and monitors; refused for the API and routers (they see all).
    sensors : tuple of str
        Sensor ids a sensor identity may publish frames of; empty: every sensor of its machine.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    name: str = Field(pattern=NAME_RE.pattern)
    role: Literal["router", "sensor", "monitor", "api", "notifier"]
    machine: str | None = Field(default=None, pattern=MACHINE_ID_PATTERN)
    sensors: tuple[str, ...] = ()

    @model_validator(mode="after")
    def _scope(self) -> Identity:
        if self.role in ("sensor", "monitor") and self.machine is None:
            raise ValueError(f"a {self.role} identity needs a machine")
        if self.role in ("api", "router", "notifier") and self.machine is not None:
            raise ValueError(f"a {self.role} identity covers every machine: remove 'machine'")
        if self.sensors and self.role != "sensor":
            raise ValueError("only a sensor identity has 'sensors'")
        for s in self.sensors:
            if not is_part_id(s):
                raise ValueError(f"sensor id {s!r} must be {PART_ID_RULE}")
        if len(set(self.sensors)) != len(self.sensors):
            raise ValueError(f"duplicate sensors in {list(self.sensors)}")
        return self


def _explain(exc: ValidationError) -> str:
    """One line per failed rule: ``field: message``."""
    parts = []
    for e in exc.errors():
        loc, msg = ".".join(map(str, e["loc"])), e["msg"].removeprefix("Value error, ")
        parts.append(f"{loc}: {msg}" if loc else msg)
    return "; ".join(parts)


def make_identity(
    name: str, role: str, machine: str | None = None, sensors: Sequence[str] = ()
) -> Identity:
    """Validated :class:`Identity` from plain values.

    Raises
    ------
    IdentitiesError
        With the rule that failed.
    """
    try:
        data = {"name": name, "role": role, "machine": machine, "sensors": tuple(sensors)}
        return Identity.model_validate(data)
    except ValidationError as exc:
        raise IdentitiesError(f"identity {name!r}: {_explain(exc)}") from None


def check_unique(identities: Sequence[Identity]) -> None:
    """Raise :class:`IdentitiesError` if two identities share a name."""
    seen: set[str] = set()
    for ident in identities:
        if ident.name in seen:
            raise IdentitiesError(f"identity {ident.name!r} is listed twice")
        seen.add(ident.name)


def load_identities(path: str | Path) -> list[Identity]:
    """Read and validate an identities file.

    Parameters
    ----------
    path : str or Path
        TOML file with ``[[identity]]`` tables (module docstring).

    Returns
    -------
    list of Identity
        In file order.

    Raises
    ------
    IdentitiesError
        Unreadable, too large, not TOML, no identity, an invalid identity (named) or a
        duplicate name.
    """
    p = Path(path)
    try:
        size = p.stat().st_size
        if size > MAX_FILE_BYTES:
            raise IdentitiesError(f"{p}: {size} bytes is more than {MAX_FILE_BYTES}")
        doc = tomllib.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise IdentitiesError(f"{p}: {exc}") from None
    extra = set(doc) - {"identity"}
    if extra:
        raise IdentitiesError(f"{p}: unknown top-level keys {sorted(extra)} (only [[identity]])")
    tables = doc.get("identity", [])
    if not isinstance(tables, list) or not tables:
        raise IdentitiesError(f"{p}: no [[identity]] table")
    out = []
    for i, t in enumerate(tables):
        if not isinstance(t, dict):
            raise IdentitiesError(f"{p}: identity #{i + 1} is not a table")
        try:
            out.append(Identity.model_validate(t))
        except ValidationError as exc:
            who = t.get("name", f"#{i + 1}")
            raise IdentitiesError(f"{p}: identity {who!r}: {_explain(exc)}") from None
    try:
        check_unique(out)
    except IdentitiesError as exc:
        raise IdentitiesError(f"{p}: {exc}") from None
    return out


def identities_to_toml(identities: Sequence[Identity]) -> str:
    """The identities as a TOML file :func:`load_identities` reads back."""

    def q(s: str) -> str:
        return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'

    blocks = []
    for ident in identities:
        lines = ["[[identity]]", f"name = {q(ident.name)}", f"role = {q(ident.role)}"]
        if ident.machine is not None:
            lines.append(f"machine = {q(ident.machine)}")
        if ident.sensors:
            lines.append("sensors = [" + ", ".join(q(s) for s in ident.sensors) + "]")
        blocks.append("\n".join(lines))
    return "\n\n".join(blocks) + "\n"
