"""Sampling of deck dispersions: pure functions, one independent random stream per run.

Run ``i`` of a campaign with root seed ``S`` draws from
``np.random.default_rng(np.random.SeedSequence(S, spawn_key=(i,)))``, so its inputs do
not depend on the number of workers, the batch size or the order of execution.

Every dispersion turns one uniform number ``u`` in the open interval (0, 1) into a
value by the inverse CDF of its distribution; the ``random`` dispersions of a run take
their ``u`` from the run's stream, in deck order (adding a dispersion therefore changes
the draws of the ones after it, not of the ones before).

Latin hypercube (``lhs``) dispersions take ``u`` from one joint design of ``N`` rows
(``scipy.stats.qmc.LatinHypercube``, one column per LHS dispersion) seeded from
``SeedSequence(S, spawn_key=LHS_SPAWN_KEY)``; run ``i`` uses row ``i``.  A design is a
property of the whole campaign: **LHS rows depend on N**, so a campaign with LHS cannot
be extended to more runs (``run_campaign`` refuses), while ``random`` ones can.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import cast

import numpy as np

from posttraj.deck.spec import DispersionSpec
from posttraj.model.paths import get_value, set_values
from posttraj.model.spec import RunSpec

# Spawn key of the LHS design's stream: two words, so it never equals a run's (i,).
LHS_SPAWN_KEY = (0x4C4853, 0)
_U_SCALE = 2.0**-53


def run_rng(root_seed: int, run_id: int) -> np.random.Generator:
    """The random stream of run ``run_id``."""
    return np.random.default_rng(np.random.SeedSequence(int(root_seed), spawn_key=(int(run_id),)))


def _open_uniform(rng: np.random.Generator) -> float:
    """A uniform number strictly inside (0, 1) (53 random bits, centred on the cell)."""
    return (float(rng.integers(0, 2**53)) + 0.5) * _U_SCALE


def lhs_design(n_dims: int, n: int, root_seed: int) -> np.ndarray:
    """The campaign's Latin hypercube: ``(n, n_dims)`` values in (0, 1)."""
    if n_dims == 0:
        return np.empty((n, 0))
    from scipy.stats import qmc

    rng = np.random.default_rng(np.random.SeedSequence(int(root_seed), spawn_key=LHS_SPAWN_KEY))
    u = qmc.LatinHypercube(d=n_dims, rng=rng).random(n)
    return np.clip(u, _U_SCALE, 1.0 - _U_SCALE)


def value_from_uniform(d: DispersionSpec, u: float):
    """Inverse CDF of ``d``'s distribution at ``u`` in (0, 1) (a Python float or str)."""
    dist = d.distribution
    # DispersionSpec's validation guarantees the fields each distribution needs are set;
    # the casts below only tell the type checker so.
    low, high = cast(float, d.low), cast(float, d.high)
    mean, sigma = cast(float, d.mean), cast(float, d.sigma)
    if dist == "uniform":
        return float(low + u * (high - low))
    if dist in ("normal", "lognormal"):
        from scipy.special import ndtri

        return d.at_z(float(ndtri(u)))
    if dist == "truncated_normal":
        if sigma == 0:
            return float(mean)
        from scipy.stats import truncnorm

        a, b = (low - mean) / sigma, (high - mean) / sigma
        x = float(mean + sigma * float(truncnorm.ppf(u, a, b)))
        return min(max(x, low), high)  # guard the last ulp
    if dist == "choice":
        k = len(d.choices)
        w = np.asarray(d.weights if d.weights else [1.0] * k, dtype=float)
        cum = np.cumsum(w / w.sum())
        idx = min(int(np.searchsorted(cum, u, side="right")), k - 1)
        c = d.choices[idx]
        return c if isinstance(c, str) else float(c)
    raise ValueError(f"unknown distribution {dist!r}")


def sample_inputs(
    dispersions: Sequence[DispersionSpec],
    n: int,
    root_seed: int,
    ids: Iterable[int] | None = None,
) -> list[dict[str, float | str]]:
    """Dispersed values (target path -> value) of runs ``ids`` (default ``range(n)``).

    Pure: the same arguments give the same values, and a run's values do not depend on
    which other ids are asked for.  ``n`` is the campaign size; it matters only to LHS
    dispersions (the design has ``n`` rows).
    """
    ids = list(range(n)) if ids is None else [int(i) for i in ids]
    lhs_idx = [j for j, d in enumerate(dispersions) if d.lhs]
    design = np.empty((0, 0))
    if lhs_idx:
        if any(not 0 <= i < n for i in ids):
            raise ValueError(f"LHS sampling: run ids must lie in [0, {n})")
        design = lhs_design(len(lhs_idx), n, root_seed)
    col = {j: c for c, j in enumerate(lhs_idx)}
    out = []
    for i in ids:
        rng = run_rng(root_seed, i)
        draws: dict[str, float | str] = {}
        for j, d in enumerate(dispersions):
            u = design[i, col[j]] if d.lhs else _open_uniform(rng)
            draws[d.target] = value_from_uniform(d, float(u))
        out.append(draws)
    return out


def apply(run: RunSpec, draws: dict) -> RunSpec:
    """``run`` with the drawn values set (``model.paths.set_values``: typed, never text)."""
    return set_values(run, list(draws.items()))


def applied_values(
    run: RunSpec, targets: Iterable[str], draws: dict | None = None
) -> dict[str, float | str]:
    """The values of ``targets`` read back from a built ``run`` (what the model got).

    With the run's ``draws``, a virtual polar velocity (``initial.<b>.horizontal_speed``,
    ``initial.<b>.heading``) is read back in the draws' representation of the same
    velocity: the heading on the drawn branch (a heading drawn uniform 0..360 deg was
    read back as atan2 in (-180, 180], so 270 deg showed as -90 deg and the column, its
    statistics and rank correlations no longer followed the deck's distribution), and
    a negative drawn speed as negative with the heading turned by pi (hypot read it
    back as |v|).  The velocity read is the built model's either way."""
    out = {t: get_value(run, t) for t in targets}
    if draws:
        _polar_as_drawn(run, out, draws)
    return out


def _polar_as_drawn(run: RunSpec, out: dict, draws: dict) -> None:
    """Rewrite ``out``'s polar velocity read-backs in the draws' representation (above)."""
    bases = {
        t.rsplit(".", 1)[0]
        for t in out
        if t.startswith("initial.") and t.endswith((".horizontal_speed", ".heading"))
    }
    for base in sorted(bases):
        sk, hk = f"{base}.horizontal_speed", f"{base}.heading"
        speed, heading = float(get_value(run, sk)), float(get_value(run, hk))
        if not speed > 0:
            continue  # no horizontal velocity: no direction to read back
        drawn_speed, drawn_heading = draws.get(sk), draws.get(hk)
        if isinstance(drawn_speed, float) and drawn_speed < 0:
            speed, heading = -speed, heading + math.pi
        if isinstance(drawn_heading, float) and math.isfinite(drawn_heading):
            heading += 2.0 * math.pi * round((drawn_heading - heading) / (2.0 * math.pi))
        if sk in out:
            out[sk] = speed
        if hk in out:
            out[hk] = heading
