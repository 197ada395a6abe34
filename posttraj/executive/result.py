"""Results of a run: ``Trajectory`` (immutable), ``EventRecord``, ``RunStatus``."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np


class RunStatus(IntEnum):
    COMPLETED = 0  # the last phase's end event happened
    MAX_TIME = 1  # t_max reached first
    GROUND_IMPACT = 2  # a body reached the ground where the deck says touchdown = 'failure'
    EP_FAILED = 3  # equilibrium-point solve failed
    NONFINITE = 4  # NaN/inf in the state
    MAX_STEPS = 5
    STEP_TOO_SMALL = 6  # adaptive step collapsed
    ERROR = 7  # anything else (bad input found late)
    LANDED = 8  # a body reached the ground, touchdown expected: an ordinary ending
    TABLE_RANGE = 9  # a table's range was left in a strict run (RunSpec.strict)
    NUMERICAL_INSTABILITY = 10  # a quantity grew geometrically at the step (core.guard)

    @property
    def ok(self) -> bool:
        return self in (RunStatus.COMPLETED, RunStatus.LANDED)


@dataclass(frozen=True)
class EventRecord:
    time: float  # s
    event: str  # e.g. 'single_riser.taut', 'phase_end', 'ground'
    phase: str
    target: str = ""
    value: float = float("nan")


G0 = 9.80665  # m/s^2, standard gravity (ISO 80000-3): the g-load unit


@dataclass(frozen=True)
class Peak:
    """The largest value of a quantity over a run and where it happened."""

    value: float  # SI (N, m/s^2, Pa)
    time: float  # s
    phase: str


@dataclass(frozen=True)
class Peaks:
    """True peaks of a run: the largest value at every accepted integration step and
    every located event (not only at output rows), so they do not depend on
    ``output_dt``.  Keys are line / body names.

    ``tension`` [N] per line; ``acceleration`` [m/s^2] per body, the magnitude of
    the non-gravitational specific force (aerodynamics + lines: what an
    accelerometer at the CG reads); ``dynamic_pressure`` [Pa] per body, 1/2 rho V^2
    with the air-relative speed; ``line_load`` [N] per body, the sum of the tensions
    of the lines with an end on it (a canopy's load); ``canopy_load`` [N] the sum of
    the line loads of the canopies (bodies of shape 'canopy' or with a canopy model),
    ``canopy_load_at_peak`` [N] each canopy's line load at that sum's peak; ``drag``
    [N] per body with a canopy model, its drag force (its ``drag`` column's quantity);
    ``swing`` [rad] per 6DOF body, the angle of its +x axis from the local up, and
    ``alpha_total`` [rad] per 6DOF body, its total angle of attack (at the moment
    reference point with coefficient tables): the quantities of its ``swing_angle``
    and ``alpha_total`` columns.
    ``g_load(body)`` is the acceleration in units of
    standard gravity ``G0``.
    """

    tension: dict[str, Peak] = field(default_factory=dict)
    acceleration: dict[str, Peak] = field(default_factory=dict)
    dynamic_pressure: dict[str, Peak] = field(default_factory=dict)
    line_load: dict[str, Peak] = field(default_factory=dict)
    canopy_load: Peak | None = None
    canopy_load_at_peak: dict[str, float] = field(default_factory=dict)
    drag: dict[str, Peak] = field(default_factory=dict)
    swing: dict[str, Peak] = field(default_factory=dict)
    alpha_total: dict[str, Peak] = field(default_factory=dict)
    # the least and largest value each body's tables were read at (every step), for the
    # range checks of executive.ranges: a 6DOF body's total angle of attack (the largest
    # is alpha_total) and the Mach number (``core.rhs.AO_MACH``); a *_low Peak's value is
    # the least
    table_alpha_low: dict[str, Peak] = field(default_factory=dict)
    table_mach: dict[str, Peak] = field(default_factory=dict)
    table_mach_low: dict[str, Peak] = field(default_factory=dict)
    # each body's CG altitude [m] beyond the altitude tables' ends (atmosphere, wind)
    # at a step: the largest above the tightest top, the least below the highest bottom
    altitude_high: dict[str, Peak] = field(default_factory=dict)
    altitude_low: dict[str, Peak] = field(default_factory=dict)

    def g_load(self, body: str) -> float:
        return self.acceleration[body].value / G0


@dataclass(frozen=True)
class Touchdown:
    """A body's conditions when it reached the ground (ellipsoid altitude 0 or the
    deck's ``ground_altitude``), ground-relative (the planet's rotating frame).

    ``vertical_speed`` [m/s] is the downward speed (positive descending),
    ``horizontal_speed`` [m/s] the speed over the ground, ``tilt_deg`` the angle
    of the body's +x axis from the local vertical (None for 3DOF), latitude and
    longitude [deg] geodetic, ``altitude`` [m] geodetic, and the drift [m] is the
    position change since the run's start on the start's local level (east, north,
    and its horizontal magnitude).
    """

    body: str
    time: float
    vertical_speed: float
    horizontal_speed: float
    tilt_deg: float | None
    latitude_deg: float
    longitude_deg: float
    altitude: float
    drift_east: float
    drift_north: float
    drift: float


@dataclass(frozen=True)
class Trajectory:
    """Time history of one run.

    ``columns`` maps a column name (see docs/FORMATS.md) to a 1-D array, all of the
    same length; ``units`` maps it to ``{"unit": ..., "frame": ..., "description": ...}``.
    """

    columns: dict[str, np.ndarray]
    units: dict[str, dict[str, str]]
    events: tuple[EventRecord, ...]
    status: RunStatus
    reason: str
    stats: dict = field(default_factory=dict)
    meta: dict = field(default_factory=dict)
    peaks: Peaks = field(default_factory=Peaks)
    touchdown: Touchdown | None = None
    warnings: tuple[str, ...] = ()  # e.g. a table's range left (executive.ranges)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.columns[name]

    @property
    def time(self) -> np.ndarray:
        return self.columns["time"]

    def to_pandas(self):
        import pandas as pd

        return pd.DataFrame(self.columns)

    def events_named(self, name: str) -> list[EventRecord]:
        return [e for e in self.events if e.event == name]
