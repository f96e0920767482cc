"""The parameters and result of the gear-train model (:mod:`simulator.physics.geartrain`):
stages, bearings, the train, what a run returns, and the paper's pair as a train."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from simulator.physics.params import (
    BearingParams,
    GearboxParams,
    GearParams,
    IntegrationParams,
    SupportParams,
)

__all__ = ["TrainBearing", "TrainParams", "TrainResult", "TrainStage", "paper_train"]


@dataclass(frozen=True)
class TrainStage:
    """One gear stage: ``gears`` gives its teeth (pinion = driver), helix and bodies.

    ``mirror``: the stage's line of action is the paper's reflected in the vertical (``x``)
    direction, as for the next stage of shafts on one horizontal line, whose driver turns the
    other way (its vertical mesh load then adds to the previous stage's on the shared shaft
    instead of cancelling it).
    """

    driver: int
    driven: int
    gears: GearParams
    mirror: bool = False


@dataclass(frozen=True)
class TrainBearing:
    """One bearing on shaft ``shaft`` with its geometry and supports."""

    shaft: int
    bearing: BearingParams = field(default_factory=BearingParams)
    support: SupportParams = field(default_factory=SupportParams)


@dataclass(frozen=True)
class TrainParams:
    """A chain of stages: stage ``i`` is driven by shaft ``stages[i].driver``.

    Parameters
    ----------
    n_shafts : int
        Shafts 0 .. n-1; shaft 0 is the input.
    stages : tuple of TrainStage
        In order from the input; each stage's driver is the previous stage's driven shaft
        (or shaft 0 for the first).
    bearings : tuple of TrainBearing
        Every bearing.
    free_support : SupportParams
        Support of a shaft without bearings: ``K_s`` and ``K_h`` in series, twice (two
        supports), to ground.
    integration : IntegrationParams
        Step size, settling, mesh table points.
    clearance_form : str
        As :class:`~simulator.physics.params.GearboxParams`.
    """

    n_shafts: int
    stages: tuple[TrainStage, ...]
    bearings: tuple[TrainBearing, ...]
    free_support: SupportParams = field(default_factory=SupportParams)
    integration: IntegrationParams = field(default_factory=IntegrationParams)
    clearance_form: str = "uniform"


@dataclass(frozen=True)
class TrainResult:
    """Output of :func:`simulate_train`.

    Attributes
    ----------
    accel : ndarray, shape (n_samples, n_bearings)
        Vertical housing acceleration at each bearing (m/s^2).
    mesh_force_n : ndarray, shape (n_samples, n_stages)
        Dynamic mesh force of each stage (N).
    fs_hz : float
        Sample rate (Hz).
    shaft_hz : ndarray
        Shaft speeds (Hz).
    mesh_hz : ndarray
        Mesh frequency of each stage (Hz).
    bpfo_hz : ndarray
        BPFO of each bearing at its shaft's speed (Hz).
    wall_s : float
        Wall-clock time of the integration (s).
    """

    accel: np.ndarray
    mesh_force_n: np.ndarray
    fs_hz: float
    shaft_hz: np.ndarray
    mesh_hz: np.ndarray
    bpfo_hz: np.ndarray
    wall_s: float


def paper_train(params: GearboxParams | None = None) -> TrainParams:
    """The paper's pair as a train: two shafts, two identical bearings on each."""
    p = params or GearboxParams()
    return TrainParams(
        n_shafts=2,
        stages=(TrainStage(0, 1, p.gears),),
        bearings=tuple(TrainBearing(s, p.bearing, p.support) for s in (0, 0, 1, 1)),
        integration=p.integration,
        clearance_form=p.clearance_form,
    )
