"""Machine configuration: the gear train, bearings, sensors and indicator settings.

This module holds the whole machine (:class:`MachineConfig`: the rules across parts, the
predicted lines), presets, loading and writing TOML; the parts are
:mod:`schemas.machine_parts`, the settings sections :mod:`schemas.machine_settings` (both
importable from here as well).

A machine is written in TOML (see the README's "Machine configuration" section), validated by
pydantic, and then trusted everywhere else. Lengths are given in mm and speeds in rpm in the
file, as maintenance engineers write them; :class:`MachineConfig` exposes SI values (m, Hz)
through its methods. Errors are :class:`schemas.errors.ConfigError` naming the file, the field
and the rule.
"""

from __future__ import annotations

import tomllib
from collections import deque
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from pydantic import (
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from schemas.errors import ConfigError
from schemas.kinematics import BearingFrequencies, mesh_frequency
from schemas.machine_parts import (
    BearingConfig,
    Ident,
    PartId,
    SensorConfig,
    StageConfig,
    StrictModel,
)
from schemas.machine_settings import (
    HealthConfig,
    IndicatorConfig,
    PhysicsConfig,
    RetentionConfig,
    SupportConfig,
)

__all__ = [
    "PRESETS",
    "BearingConfig",
    "HealthConfig",
    "IndicatorConfig",
    "MachineConfig",
    "MachineFrequencies",
    "PhysicsConfig",
    "RetentionConfig",
    "SensorConfig",
    "StageConfig",
    "SupportConfig",
    "load_machine",
    "machine_from_dict",
    "machine_to_toml",
]

#: Names of the presets shipped in ``schemas/presets``.
PRESETS: tuple[str, ...] = (
    "paper-spur",
    "huddersfield-2stage",
    "cwru-de",
    "femto",
    "ims",
    "ims-test1",
)


@dataclass(frozen=True)
class MachineFrequencies:
    """Every predicted line of a machine at one reference speed (Hz)."""

    reference_speed_rpm: float
    shafts_hz: dict[str, float]
    meshes_hz: dict[str, float]
    bearings: dict[str, BearingFrequencies]


class MachineConfig(StrictModel):
    """A validated machine: gear train, bearings, sensors and indicator settings."""

    machine: Ident
    description: str = ""
    reference_speed_rpm: float = Field(gt=0, le=1.0e5)
    reference_shaft: PartId
    #: Number of columns in this machine's recordings, when every recording has the same
    #: layout (checked by ``clearmon analyze``); None: recordings vary.
    channels: int | None = Field(default=None, gt=0)
    stages: list[StageConfig] = Field(default_factory=list)
    bearings: list[BearingConfig] = Field(min_length=1)
    sensors: list[SensorConfig] = Field(min_length=1)
    indicator: IndicatorConfig = Field(default_factory=IndicatorConfig)
    health: HealthConfig = Field(default_factory=HealthConfig)
    retention: RetentionConfig = Field(default_factory=RetentionConfig)
    physics: PhysicsConfig = Field(default_factory=PhysicsConfig)

    @field_validator("stages", "bearings", "sensors")
    @classmethod
    def _unique_ids(cls, items: list[Any]) -> list[Any]:
        seen: set[str] = set()
        for item in items:
            if item.id in seen:
                raise ValueError(f"duplicate id {item.id!r}")
            seen.add(item.id)
        return items

    @model_validator(mode="after")
    def _check_references_and_limits(self) -> MachineConfig:
        ratios = _speed_ratios(self.reference_shaft, self.stages)
        stage_ids = {s.id for s in self.stages}
        bearing_ids = {b.id for b in self.bearings}
        for b in self.bearings:
            if b.shaft not in ratios:
                raise ValueError(
                    f"bearing {b.id}: unknown shaft {b.shaft!r} (known: {sorted(ratios)})"
                )
            for st in b.carrier_stages or []:
                if st not in stage_ids:
                    raise ValueError(f"bearing {b.id}: unknown carrier stage {st!r}")
            if not self.carrier_frequencies_hz(b.id) and b.carrier_band_hz is None:
                raise ValueError(
                    f"bearing {b.id}: no carrier: give carrier_stages (or a stage on its "
                    "shaft) or carrier_band_hz"
                )
        for bid in self.physics.supports:
            if bid not in bearing_ids:
                raise ValueError(
                    f"physics.supports: unknown bearing {bid!r} (known: {sorted(bearing_ids)})"
                )
        for s in self.sensors:
            for bid in s.bearings or []:
                if bid not in bearing_ids:
                    raise ValueError(f"sensor {s.id}: unknown bearing {bid!r}")
            if self.channels is not None and s.channel >= self.channels:
                raise ValueError(
                    f"sensor {s.id}: channel {s.channel} must be less than channels "
                    f"({self.channels}, the number of columns in the recordings)"
                )
        ind = self.indicator
        if ind.hop_s > ind.window_s:
            raise ValueError(
                f"indicator.hop_s ({ind.hop_s}) must not exceed window_s ({ind.window_s}): "
                "samples would be skipped"
            )
        if ind.min_segment_s > ind.max_segment_s:
            raise ValueError("indicator.min_segment_s must not exceed max_segment_s")
        for seg, where in [(ind.segment_s, "indicator.segment_s")] + [
            (b.segment_s, f"bearing {b.id}: segment_s") for b in self.bearings
        ]:
            if seg is not None and seg > ind.window_s:
                raise ValueError(
                    f"{where} ({seg}) must not exceed indicator.window_s ({ind.window_s}): "
                    "windows shorter than segments"
                )
        freqs = self.frequencies()
        for s in self.sensors:
            nyq = s.sample_rate_hz / 2.0
            for bid in self.sensor_bearings(s.id):
                b = self.bearing(bid)
                top = self._highest_line_hz(b, freqs)
                if top >= nyq:
                    raise ValueError(
                        f"sensor {s.id}: bearing {bid}: predicted frequency {top:.1f} Hz "
                        f"is above the Nyquist frequency {nyq:.1f} Hz"
                    )
        return self

    # ---- derived quantities -------------------------------------------------------------
    def bearing(self, bearing_id: str) -> BearingConfig:
        """The bearing with id ``bearing_id`` (KeyError if unknown)."""
        for b in self.bearings:
            if b.id == bearing_id:
                return b
        raise KeyError(bearing_id)

    def sensor(self, sensor_id: str) -> SensorConfig:
        """The sensor with id ``sensor_id`` (KeyError if unknown)."""
        for s in self.sensors:
            if s.id == sensor_id:
                return s
        raise KeyError(sensor_id)

    def sensor_bearings(self, sensor_id: str) -> list[str]:
        """Ids of the bearings a sensor watches (default: all)."""
        s = self.sensor(sensor_id)
        return list(s.bearings) if s.bearings is not None else [b.id for b in self.bearings]

    def shaft_ratios(self) -> dict[str, float]:
        """Speed of every shaft relative to the reference shaft (dimensionless)."""
        return _speed_ratios(self.reference_shaft, self.stages)

    def carrier_stage_ids(self, bearing_id: str) -> list[str]:
        """Stages whose mesh harmonics carry the bearing's sidebands.

        Default: the stages with the bearing's shaft as driver or driven shaft.
        """
        b = self.bearing(bearing_id)
        if b.carrier_band_hz is not None:
            return []
        if b.carrier_stages is not None:
            return list(b.carrier_stages)
        return [s.id for s in self.stages if b.shaft in (s.driver_shaft, s.driven_shaft)]

    def carrier_frequencies_hz(
        self, bearing_id: str, speed_rpm: float | None = None
    ) -> list[float]:
        """Fundamental mesh frequencies of the bearing's carrier stages (Hz), deduplicated."""
        meshes = self.frequencies(speed_rpm).meshes_hz
        out: list[float] = []
        for sid in self.carrier_stage_ids(bearing_id):
            f = meshes[sid]
            if all(abs(f - g) > 1e-6 * f for g in out):
                out.append(f)
        return out

    def frequencies(self, speed_rpm: float | None = None) -> MachineFrequencies:
        """Every shaft, mesh and bearing frequency at reference speed ``speed_rpm`` (rpm).

        Parameters
        ----------
        speed_rpm : float, optional
            Speed of the reference shaft (default: ``reference_speed_rpm``).
        """
        rpm = self.reference_speed_rpm if speed_rpm is None else float(speed_rpm)
        f_ref = rpm / 60.0
        shafts = {name: f_ref * r for name, r in self.shaft_ratios().items()}
        meshes = {s.id: mesh_frequency(shafts[s.driver_shaft], s.driver_teeth) for s in self.stages}
        bearings = {b.id: b.orders().at(shafts[b.shaft]) for b in self.bearings}
        return MachineFrequencies(rpm, shafts, meshes, bearings)

    def _highest_line_hz(self, b: BearingConfig, freqs: MachineFrequencies) -> float:
        ind = self.indicator
        fx = ind.fault_harmonics * freqs.bearings[b.id].bpfo_hz
        if b.carrier_band_hz is not None:
            return b.carrier_band_hz[1] + fx
        carriers = self.carrier_frequencies_hz(b.id)
        return ind.carrier_harmonics * max(carriers) + fx


def _speed_ratios(reference: str, stages: list[StageConfig]) -> dict[str, float]:
    """Walk the gear train from the reference shaft; reject cycles and conflicting paths."""
    adj: dict[str, list[tuple[str, float, str]]] = {reference: []}
    for s in stages:
        r = s.driver_teeth / s.driven_teeth
        adj.setdefault(s.driver_shaft, []).append((s.driven_shaft, r, s.id))
        adj.setdefault(s.driven_shaft, []).append((s.driver_shaft, 1.0 / r, s.id))
    ratios = {reference: 1.0}
    via: dict[str, str | None] = {reference: None}
    queue = deque([reference])
    used: set[str] = set()
    while queue:
        shaft = queue.popleft()
        for other, r, sid in adj[shaft]:
            if sid in used:
                continue
            used.add(sid)
            value = ratios[shaft] * r
            if other in ratios:
                if abs(ratios[other] - value) > 1e-9 * value:
                    raise ValueError(
                        f"stage {sid}: conflicting speed paths to shaft {other!r} "
                        f"({ratios[other]:.6g} vs {value:.6g} x reference)"
                    )
                raise ValueError(f"stage {sid}: the gear train has a cycle through {other!r}")
            ratios[other] = value
            via[other] = sid
            queue.append(other)
    unreachable = sorted(set(adj) - set(ratios))
    if unreachable:
        raise ValueError(f"shafts {unreachable} are not connected to reference_shaft {reference!r}")
    return ratios


# ---- loading --------------------------------------------------------------------------------
def _format_loc(loc: tuple[Any, ...], data: dict[str, Any]) -> str:
    parts: list[str] = []
    node: Any = data
    for item in loc:
        if isinstance(item, int) and isinstance(node, list) and item < len(node):
            node = node[item]
            ident = node.get("id") if isinstance(node, dict) else None
            parts[-1] = f"{parts[-1]}[{item}]" + (f"({ident})" if ident else "")
        else:
            parts.append(str(item))
            node = node.get(item) if isinstance(node, dict) else None
    return ".".join(parts) or "(top level)"


def machine_from_dict(data: dict[str, Any], source: str = "<dict>") -> MachineConfig:
    """Validate a machine description already parsed from TOML.

    Raises
    ------
    ConfigError
        Naming ``source``, each offending field and the rule it breaks.
    """
    try:
        return MachineConfig.model_validate(data)
    except ValidationError as exc:
        problems = []
        for err in exc.errors():
            loc = _format_loc(tuple(err["loc"]), data)
            msg = err["msg"].removeprefix("Value error, ")
            problems.append((loc, msg))
        raise ConfigError(source, problems) from None


def load_machine(name_or_path: str | Path) -> MachineConfig:
    """Load a machine by preset name (``paper-spur``...) or from a TOML file.

    Raises
    ------
    ConfigError
        If the file is missing, is not TOML, or breaks a rule.
    """
    text: str
    source = str(name_or_path)
    if str(name_or_path) in PRESETS:
        text = resources.files("schemas.presets").joinpath(f"{name_or_path}.toml").read_text()
        source = f"preset {name_or_path}"
    else:
        path = Path(name_or_path)
        if not path.is_file():
            raise ConfigError(
                source,
                [("(file)", f"no such file, and not a preset (presets: {', '.join(PRESETS)})")],
            )
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise ConfigError(source, [("(file)", f"cannot read: {exc}")]) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(source, [("(file)", f"not valid TOML: {exc}")]) from None
    return machine_from_dict(data, source)


def machine_to_toml(cfg: MachineConfig) -> str:
    """Serialise a machine back to TOML (for MCAP metadata and audit)."""
    data = cfg.model_dump(mode="json", exclude_none=True)
    lines: list[str] = []

    def scalar(v: Any) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, int | float):
            return repr(v)
        if isinstance(v, list | tuple):
            return "[" + ", ".join(scalar(x) for x in v) + "]"
        if isinstance(v, dict):  # an inline table, keys quoted (part ids may hold dots)
            return "{" + ", ".join(f"{scalar(str(k))} = {scalar(x)}" for k, x in v.items()) + "}"
        return '"' + str(v).replace("\\", "\\\\").replace('"', '\\"') + '"'

    sections = ("indicator", "health", "retention", "physics")
    tables = {k: v for k, v in data.items() if isinstance(v, dict | list) and k not in sections}
    for k, v in data.items():
        if k not in tables and k not in sections:
            lines.append(f"{k} = {scalar(v)}")
    for key in ("stages", "bearings", "sensors"):
        for item in data.get(key, []):
            lines.append(f"\n[[{key}]]")
            lines.extend(f"{k} = {scalar(v)}" for k, v in item.items())
    for sec in sections:
        lines.append(f"\n[{sec}]")
        lines.extend(f"{k} = {scalar(v)}" for k, v in data[sec].items())
    return "\n".join(lines) + "\n"
