"""Results of a run: ``Trajectory`` (immutable), ``EventRecord``, ``RunStatus``."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np


class RunStatus(IntEnum):
    COMPLETED = 0  # the last phase's end event happened
    MAX_TIME = 1  # t_max reached first
    GROUND_IMPACT = 2  # a body reached altitude 0 before the final event
    EP_FAILED = 3  # equilibrium-point solve failed
    NONFINITE = 4  # NaN/inf in the state
    MAX_STEPS = 5
    STEP_TOO_SMALL = 6  # adaptive step collapsed
    ERROR = 7  # anything else (bad input found late)

    @property
    def ok(self) -> bool:
        return self is RunStatus.COMPLETED


@dataclass(frozen=True)
class EventRecord:
    time: float  # s
    event: str  # e.g. 'single_riser.taut', 'phase_end', 'ground'
    phase: str
    target: str = ""
    value: float = float("nan")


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
