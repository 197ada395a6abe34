"""Statistics of Monte Carlo metrics: summary, bootstrap intervals of percentiles, rank
correlations.  Pure numpy on 1-D float arrays (no I/O); ``posttraj.montecarlo.analysis``
reads the campaign folder and calls these.

Percentiles are numpy's default (``method='linear'``): ``p = np.percentile(v, q)``.
``PERCENTILES`` holds the ±3σ equivalents 0.135 and 99.865 (the normal tail beyond 3σ is
0.135 %) with 1, 50, 99.

Bootstrap interval of a percentile
    Percentile bootstrap (Efron & Tibshirani 1993, ch. 13) with ``n_boot`` resamples.  A
    resample's percentile needs only two order statistics of the resampled indices, so
    each resample costs O(1): the (k+1)-th smallest of n uniforms is Beta(k+1, n-k), the
    next one is that plus (1 - it) * Beta(1, n-k-1), and ``floor(n u)`` is the
    resampled index (exactly the same distribution as drawing n indices with
    replacement and sorting them).

    Coverage of the true p99 of a normal (2000 synthetic campaigns each, B = 2000,
    measured by ``tests/montecarlo/test_stats.py`` and ``benchmarks/report_stats.py``):
    91.8 % at N = 1000, 93.6 % at 2000, 94.6 % at 4000.  The interval is too narrow when
    few runs lie beyond the percentile: ``tail_runs(n, q) = n * min(q, 1 - q)`` below
    ``MIN_TAIL_RUNS`` is flagged in the report and a stopping rule never stops there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

PERCENTILES = (0.135, 1.0, 50.0, 99.0, 99.865)
CI_PERCENTILES = (99.0, 99.865)
CONFIDENCE = 0.95
N_BOOT = 2000
RESIDUAL_RTOL = 1e-9  # a rank residual below this share of the ranks' spread is zero
MIN_TAIL_RUNS = 10.0  # runs expected beyond a percentile before its interval is trusted
# spawn key of the bootstrap's random stream: three words, never a run's (i,) or the LHS's
BOOT_SPAWN_KEY = (0x424F4F54, 0)


def pct_label(q: float) -> str:
    """``99.865 -> 'p99.865'``, ``50.0 -> 'p50'``."""
    return "p" + (f"{q:g}")


def summary(values) -> dict:
    """n, min, mean, sigma (ddof=1), the ``PERCENTILES`` and max of the finite values.

    Returns a dict with ``n``, ``min``, ``mean``, ``std``, ``p0.135`` ... ``p99.865``,
    ``max``, and ``argmin``/``argmax`` (indices into ``values``, first occurrence).
    Empty input gives NaN statistics and ``None`` indices.
    """
    v = np.asarray(values, dtype=float)
    finite = np.isfinite(v)
    x = v[finite]
    out: dict = {"n": int(x.size)}
    if x.size == 0:
        out.update(min=math.nan, mean=math.nan, std=math.nan, max=math.nan)
        out.update({pct_label(q): math.nan for q in PERCENTILES})
        out.update(argmin=None, argmax=None)
        return out
    p = np.percentile(x, PERCENTILES)
    idx = np.flatnonzero(finite)
    out.update(
        min=float(x.min()),
        mean=float(x.mean()),
        std=float(x.std(ddof=1)) if x.size > 1 else math.nan,
    )
    out.update({pct_label(q): float(val) for q, val in zip(PERCENTILES, p, strict=True)})
    out.update(
        max=float(x.max()),
        argmin=int(idx[int(np.argmin(x))]),
        argmax=int(idx[int(np.argmax(x))]),
    )
    return out


def tail_runs(n: int, q: float) -> float:
    """Expected number of runs beyond percentile ``q`` [%] in ``n`` runs."""
    return n * min(q, 100.0 - q) / 100.0


def boot_rng(seed: int, n: int) -> np.random.Generator:
    """The bootstrap's stream for a campaign of root ``seed`` at ``n`` runs (reproducible)."""
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(*BOOT_SPAWN_KEY, n)))


def bootstrap_percentiles(sorted_values, q: float, n_boot: int, rng) -> np.ndarray:
    """``n_boot`` bootstrap replicates of ``np.percentile(sample, q)``.

    Parameters
    ----------
    sorted_values : ndarray, shape (n,)
        The sample, sorted ascending, finite.
    q : float
        Percentile [%], 0..100.
    """
    s = np.asarray(sorted_values, dtype=float)
    n = s.size
    if n == 1:
        return np.full(n_boot, s[0])
    h = (n - 1) * q / 100.0
    k = min(int(math.floor(h)), n - 1)
    g = h - k
    u1 = rng.beta(k + 1, n - k, size=n_boot)  # (k+1)-th smallest of n uniforms
    i1 = np.minimum((u1 * n).astype(np.int64), n - 1)
    if k + 1 < n:
        u2 = u1 + (1.0 - u1) * rng.beta(1, n - k - 1, size=n_boot)  # the next one
        i2 = np.minimum((u2 * n).astype(np.int64), n - 1)
    else:
        i2 = i1
    lo, hi = s[i1], s[i2]
    return lo + (hi - lo) * g  # numpy's linear interpolation, as np.percentile does


def percentile_ci(
    values, q: float, rng, n_boot: int = N_BOOT, confidence: float = CONFIDENCE
) -> tuple[float, float]:
    """Percentile-bootstrap ``confidence`` interval (lo, hi) of the ``q`` percentile of
    the finite ``values`` (NaN, NaN if there are none)."""
    v = np.asarray(values, dtype=float)
    s = np.sort(v[np.isfinite(v)])
    if s.size == 0:
        return math.nan, math.nan
    reps = bootstrap_percentiles(s, q, n_boot, rng)
    a = (1.0 - confidence) / 2.0
    lo, hi = np.quantile(reps, [a, 1.0 - a])
    return float(lo), float(hi)


# ----------------------------------------------------------------------------- correlations
def ranks(x) -> np.ndarray:
    """Ranks 1..n with ties given their average rank (scipy.stats.rankdata 'average')."""
    x = np.asarray(x, dtype=float)
    order = np.argsort(x, kind="mergesort")
    xs = x[order]
    n = x.size
    r = np.empty(n)
    # boundaries of runs of equal values
    change = np.flatnonzero(np.diff(xs) != 0) + 1
    starts = np.concatenate(([0], change))
    ends = np.concatenate((change, [n]))
    avg = (starts + ends + 1) / 2.0  # mean of ranks starts+1 .. ends
    r[order] = np.repeat(avg, ends - starts)
    return r


def _pearson(a: np.ndarray, b: np.ndarray) -> float:
    a = a - a.mean()
    b = b - b.mean()
    den = math.sqrt(float(a @ a) * float(b @ b))
    return float(a @ b) / den if den > 0 else math.nan


def spearman(x, y) -> float:
    """Spearman rank correlation of two equal-length arrays (NaN if either is constant)."""
    return _pearson(ranks(x), ranks(y))


def _vanishes(residual: np.ndarray, r: np.ndarray) -> bool:
    """A least-squares residual of ranks ``r`` that is rounding noise only (ranks are whole
    or half numbers: an exact fit leaves ~1e-13 of their spread)."""
    spread = float(np.linalg.norm(r - r.mean()))
    return not float(np.linalg.norm(residual)) > RESIDUAL_RTOL * spread


def partial_rank_correlations(inputs, y) -> np.ndarray:
    """Partial rank correlation (PRCC) of ``y`` with each column of ``inputs``.

    Parameters
    ----------
    inputs : ndarray, shape (n, m)
        Dispersed inputs of n runs (no constant column).
    y : ndarray, shape (n,)

    Returns
    -------
    ndarray, shape (m,)
        For input j: the Pearson correlation of the residuals of rank(x_j) and rank(y)
        after a least-squares fit on the ranks of the other inputs (Marino et al.,
        J. Theor. Biol. 254 (2008) 178, Eq. 6).  NaN where undefined: n <= m + 1, or
        a residual that vanishes (rank(y) or rank(x_j) is an exact linear function of the
        other inputs' ranks, e.g. a metric set by one input alone: the other inputs'
        partial correlations are 0/0, and the rounding noise left by the fit is no value).
    """
    X = np.asarray(inputs, dtype=float)
    n, m = X.shape
    out = np.full(m, math.nan)
    if n <= m + 1:
        return out
    R = np.column_stack([ranks(X[:, j]) for j in range(m)])
    ry = ranks(y)
    ones = np.ones((n, 1))
    for j in range(m):
        others = np.hstack([ones, np.delete(R, j, axis=1)])
        coef_x, *_ = np.linalg.lstsq(others, R[:, j], rcond=None)
        coef_y, *_ = np.linalg.lstsq(others, ry, rcond=None)
        ex, ey = R[:, j] - others @ coef_x, ry - others @ coef_y
        if _vanishes(ex, R[:, j]) or _vanishes(ey, ry):
            continue
        out[j] = _pearson(ex, ey)
    return out


# ----------------------------------------------------------------------------- stopping rule
@dataclass(frozen=True)
class UntilRule:
    """``METRIC:pQ:TOL``: stop when the bootstrap interval of percentile ``q`` of
    ``metric`` has a half-width below ``tol`` (relative to the estimate if ``relative``,
    else in the metric's SI unit)."""

    metric: str
    q: float
    tol: float
    relative: bool
    text: str

    def half_width_limit(self, estimate: float) -> float:
        return self.tol * abs(estimate) if self.relative else self.tol


def parse_until(text: str) -> UntilRule:
    """Parse ``'single_riser.peak_tension:p99.865:1%'`` (or ``...:p99:25`` in SI units).

    Raises ``ValueError`` with the part that is wrong.
    """
    parts = text.rsplit(":", 2)
    if len(parts) != 3 or not parts[0]:
        raise ValueError(
            f"--until {text!r}: expected METRIC:pQ:TOL, e.g. single_riser.peak_tension:p99.865:1%"
        )
    metric, pq, tol = (p.strip() for p in parts)
    if not pq.lower().startswith("p"):
        raise ValueError(f"--until {text!r}: percentile {pq!r} must look like p99 or p99.865")
    try:
        q = float(pq[1:])
    except ValueError:
        raise ValueError(f"--until {text!r}: percentile {pq!r} is not a number") from None
    if not 0.0 < q < 100.0:
        raise ValueError(f"--until {text!r}: percentile {q} must lie strictly in (0, 100)")
    relative = tol.endswith("%")
    try:
        t = float(tol[:-1] if relative else tol)
    except ValueError:
        raise ValueError(f"--until {text!r}: tolerance {tol!r} is not a number (or N%)") from None
    if not t > 0 or not math.isfinite(t):
        raise ValueError(f"--until {text!r}: tolerance must be > 0")
    return UntilRule(metric, q, t / 100.0 if relative else t, relative, text)


@dataclass(frozen=True)
class UntilCheck:
    """One evaluation of an :class:`UntilRule` on the first ``n`` runs."""

    n: int  # runs in the campaign so far
    n_finite: int  # of which have a finite value of the metric
    estimate: float
    lo: float
    hi: float
    half_width: float
    limit: float
    tail_runs: float
    met: bool
    why: str


def check_until(rule: UntilRule, values, seed: int, n: int) -> UntilCheck:
    """Evaluate ``rule`` on ``values`` (the metric of runs 0..n-1 in run-id order).

    Deterministic: the bootstrap stream depends only on ``seed`` and ``n``.  Met when
    the half-width is below the limit and at least ``MIN_TAIL_RUNS`` runs are expected
    beyond the percentile.
    """
    v = np.asarray(values, dtype=float)
    x = v[np.isfinite(v)]
    if x.size < 2:
        return UntilCheck(
            n, int(x.size), math.nan, math.nan, math.nan, math.nan, math.nan, 0.0, False,
            "fewer than 2 finite values",
        )  # fmt: skip
    est = float(np.percentile(x, rule.q))
    lo, hi = percentile_ci(x, rule.q, boot_rng(seed, n))
    half = (hi - lo) / 2.0
    limit = rule.half_width_limit(est)
    tail = tail_runs(x.size, rule.q)
    if tail < MIN_TAIL_RUNS:
        met, why = False, f"only {tail:.1f} runs expected beyond p{rule.q:g} (< {MIN_TAIL_RUNS:g})"
    elif not half < limit:
        met, why = False, f"half-width {half:.6g} >= {limit:.6g}"
    else:
        met, why = True, f"half-width {half:.6g} < {limit:.6g}"
    return UntilCheck(n, int(x.size), est, lo, hi, half, limit, tail, met, why)
