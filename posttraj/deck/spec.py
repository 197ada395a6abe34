"""What the deck loader returns: the run, its dispersions and provenance (frozen)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from posttraj.deck.errors import Loc, Problem
from posttraj.model.spec import RunSpec

DISTRIBUTIONS = ("normal", "truncated_normal", "uniform", "lognormal", "choice")
SAMPLINGS = ("random", "lhs")


@dataclass(frozen=True)
class DispersionSpec:
    """One dispersed deck value; every parameter absolute and SI (relative forms resolved).

    Attributes
    ----------
    target : str
        Value path (see ``posttraj.model.paths``), e.g. ``'parachute.cd'``.
    distribution : str
        ``normal``: ``mean + sigma * z``.
        ``truncated_normal``: normal restricted to ``[low, high]``.
        ``uniform``: on ``[low, high]``.
        ``lognormal``: ``median * exp(sigma_log * z)``.
        ``choice``: one of ``choices`` (``weights`` optional, normalised).
    nominal : float or str
        The deck's value of the target before dispersion.
    lhs : bool
        Draw this quantity by Latin hypercube (``$montecarlo sampling = 'lhs'`` sets it
        for every dispersion that does not say otherwise).
    """

    target: str
    distribution: str
    nominal: float | str
    mean: float | None = None
    sigma: float | None = None
    low: float | None = None
    high: float | None = None
    median: float | None = None
    sigma_log: float | None = None
    choices: tuple[float | str, ...] = ()
    weights: tuple[float, ...] = ()
    lhs: bool = False
    loc: Loc | None = None

    def at_z(self, z: float) -> float:
        """The value at the standard normal deviate ``z``: ``median * exp(sigma_log * z)``
        for a lognormal, else ``mean + sigma * z`` (a normal; a truncated normal before
        its truncation)."""
        if self.distribution == "lognormal":
            return float(float(self.median) * math.exp(float(self.sigma_log) * z))  # type: ignore[arg-type]
        return float(float(self.mean) + float(self.sigma) * z)  # type: ignore[arg-type]


# The most runs one campaign may have: its bookkeeping lists every run id in memory (1e15
# runs filled the memory before the first run), and 1e7 runs of paper case 3 already write
# ~1.4 TB of coarse trajectories.
MAX_RUNS = 10_000_000


@dataclass(frozen=True)
class MonteCarloSpec:
    """``$montecarlo``: number of samples, root seed and sampling scheme."""

    n: int = 100
    seed: int | None = None
    sampling: str = "random"
    loc: Loc | None = None


@dataclass(frozen=True)
class DeckSpec:
    """A validated deck.

    ``warnings`` are the located problems of values that are possible but far outside
    anything flown (:func:`posttraj.deck.checks.run_warnings`).
    ``provenance`` maps a value path (``'parachute.mass'``), a group path
    (``'parachute'``, ``'initial.lander'``, ``'phase.descent'``) or a group name
    (``'planet'``) to where it was written.
    """

    run: RunSpec
    dispersions: tuple[DispersionSpec, ...] = ()
    source: str = ""
    text: str = ""
    sha256: str = ""
    seed: int | None = None
    montecarlo: MonteCarloSpec | None = None
    provenance: dict[str, Loc] = field(default_factory=dict, compare=False, hash=False)
    # table files the deck read: (name as written in the deck, resolved path)
    tables: tuple[tuple[str, str], ...] = field(default=(), compare=False)
    # where the value of a one-value key is written (``provenance`` has the key's place)
    value_locs: dict[str, Loc] = field(default_factory=dict, compare=False, hash=False)
    # possible but implausible values (``posttraj check`` prints them), each at its value
    warnings: tuple[Problem, ...] = field(default=(), compare=False)

    def where(self, path: str) -> Loc | None:
        """Deck location of a value path, or of the nearest enclosing group."""
        return locate(self.provenance, path)

    def where_value(self, path: str) -> Loc | None:
        """Where the value at ``path`` is written: the value itself for a one-value key,
        else as :meth:`where`."""
        return self.value_locs.get(path) or self.where(path)


def locate(provenance: dict[str, Loc], path: str) -> Loc | None:
    p = path
    while p:
        if p in provenance:
            return provenance[p]
        if "[" in p:
            p = p[: p.rindex("[")]
        elif "." in p:
            p = p[: p.rindex(".")]
        else:
            break
    return None
