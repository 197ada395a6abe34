"""Campaign statistics against numpy/scipy on the same columns, and the bootstrap's coverage.

References: numpy.percentile (linear), scipy.stats.spearmanr; partial correlation from the
inverse correlation matrix (an independent formula: -P_ij / sqrt(P_ii P_jj)); the
percentile bootstrap (Efron & Tibshirani 1993, ch. 13) drawn by brute force.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats as sps

from posttraj.montecarlo import stats as st


def test_summary_equals_numpy():
    rng = np.random.default_rng(5)
    v = rng.lognormal(3.0, 0.4, 777)
    v[[3, 50, 400]] = np.nan
    s = st.summary(v)
    x = v[np.isfinite(v)]
    assert s["n"] == x.size == 774
    assert s["min"] == x.min() and s["max"] == x.max()
    assert abs(s["mean"] - np.mean(x)) <= 1e-12 * abs(np.mean(x))
    assert abs(s["std"] - np.std(x, ddof=1)) <= 1e-12 * np.std(x)
    for q in st.PERCENTILES:
        assert s[st.pct_label(q)] == np.percentile(x, q)
    assert v[s["argmin"]] == x.min() and v[s["argmax"]] == x.max()
    assert st.summary([np.nan])["argmax"] is None


@pytest.mark.parametrize("ties", [False, True])
def test_spearman_equals_scipy(ties):
    rng = np.random.default_rng(6)
    x = rng.normal(size=500)
    y = x**3 + rng.normal(size=500)
    if ties:
        x = np.round(x, 1)
        y = np.round(y, 0)
    assert np.allclose(st.ranks(x), sps.rankdata(x), rtol=0, atol=0)
    ref = sps.spearmanr(x, y).statistic
    assert abs(st.spearman(x, y) - ref) < 1e-12
    assert math.isnan(st.spearman(np.ones(10), np.arange(10.0)))


def test_partial_rank_correlation_equals_inverse_correlation_matrix():
    rng = np.random.default_rng(7)
    n, m = 400, 5
    X = rng.uniform(size=(n, m))
    y = 3 * X[:, 0] - X[:, 2] ** 2 + 0.5 * X[:, 0] * X[:, 3] + 0.1 * rng.normal(size=n)
    got = st.partial_rank_correlations(X, y)
    R = np.column_stack([sps.rankdata(X[:, j]) for j in range(m)] + [sps.rankdata(y)])
    P = np.linalg.inv(np.corrcoef(R, rowvar=False))
    ref = -P[:m, m] / np.sqrt(P[m, m] * np.diag(P)[:m])
    assert np.max(np.abs(got - ref)) < 1e-12
    assert got[0] > 0.9 and got[2] < -0.5 and abs(got[4]) < 0.15  # it finds the drivers


def test_order_statistic_bootstrap_is_the_brute_force_bootstrap():
    """The O(1)-per-resample draw has the distribution of 'resample, then percentile'."""
    rng = np.random.default_rng(8)
    s = np.sort(rng.normal(size=300))
    fast = st.bootstrap_percentiles(s, 99.0, 20000, np.random.default_rng(1))
    idx = np.random.default_rng(2).integers(0, s.size, size=(20000, s.size))
    slow = np.percentile(s[idx], 99.0, axis=1)
    # two samples of the same distribution: two-sample KS does not reject at 1e-3
    assert sps.ks_2samp(fast, slow).pvalue > 1e-3
    assert abs(np.mean(fast) - np.mean(slow)) < 3 * np.std(slow) / math.sqrt(20000) * 1.5
    assert fast.max() <= s.max() and fast.min() >= s[0]


def test_bootstrap_interval_covers_the_true_p99_95_percent_of_campaigns():
    """2000 synthetic campaigns of N = 4000 normal runs (40 runs beyond p99): the 95 %
    interval holds the true p99 = 2.3263 in 95 % of them, within 3 binomial sigma."""
    true = sps.norm.ppf(0.99)
    rng = np.random.default_rng(2026)
    reps = 2000
    hits = 0
    for _ in range(reps):
        v = rng.normal(size=4000)
        lo, hi = st.percentile_ci(v, 99.0, rng, n_boot=2000)
        hits += lo <= true <= hi
    cover = hits / reps
    sigma = math.sqrt(0.95 * 0.05 / reps)
    print(f"coverage {cover:.4f} (3 sigma = {3 * sigma:.4f})")
    assert abs(cover - 0.95) < 3 * sigma


def test_parse_until():
    r = st.parse_until("single_riser.peak_tension:p99.865:1%")
    assert (r.metric, r.q, r.tol, r.relative) == ("single_riser.peak_tension", 99.865, 0.01, True)
    assert r.half_width_limit(-2000.0) == pytest.approx(20.0)
    r = st.parse_until("riser_1.peak_tension:p99:25")
    assert (r.q, r.tol, r.relative) == (99.0, 25.0, False)
    for bad, words in (
        ("single_riser.peak_tension:99:1%", "must look like p99"),
        ("x:p100:1%", "strictly in (0, 100)"),
        ("x:p99:abc", "not a number"),
        ("x:p99:-1%", "must be > 0"),
        ("p99:1%", "expected METRIC:pQ:TOL"),
    ):
        with pytest.raises(ValueError, match=words.replace("(", r"\(").replace(")", r"\)")):
            st.parse_until(bad)


def test_check_until_is_deterministic_and_needs_tail_runs():
    rng = np.random.default_rng(9)
    v = rng.normal(1000.0, 10.0, 2000)
    rule = st.parse_until("m:p99:1%")
    a = st.check_until(rule, v, seed=3, n=2000)
    b = st.check_until(rule, v.copy(), seed=3, n=2000)
    assert a == b and a.met and a.half_width < a.limit
    assert a.estimate == np.percentile(v, 99)
    # p99.865 with 2000 runs: 2.7 runs beyond it, the rule cannot stop however narrow
    c = st.check_until(st.parse_until("m:p99.865:50%"), v, seed=3, n=2000)
    assert not c.met and "runs expected beyond" in c.why
    assert c.tail_runs == pytest.approx(2000 * 0.00135)


def test_partial_rank_correlation_is_undefined_when_one_input_sets_the_metric():
    # A metric set by one input alone (a campaign's parachute.peak_acceleration at t = 0
    # depends on CD only): its partial correlation with that input is exactly 1, and with
    # every other input 0/0 (the inverse correlation matrix is singular). The fit's
    # rounding noise was reported as a value (PRCC -0.083 of an unrelated velocity).
    rng = np.random.default_rng(8)
    X = rng.normal(size=(60, 3))
    y = np.exp(X[:, 1])  # a monotone function of input 1: the same ranks
    got = st.partial_rank_correlations(X, y)
    assert abs(got[1] - 1.0) < 1e-12
    assert np.isnan(got[0]) and np.isnan(got[2])
    R = np.column_stack([sps.rankdata(X[:, j]) for j in range(3)] + [sps.rankdata(y)])
    assert np.linalg.cond(np.corrcoef(R, rowvar=False)) > 1e12  # the reference is undefined too
    # an input that is a function of the others: its own partial correlation is undefined
    X2 = np.column_stack([X, X[:, 0]])
    y2 = X[:, 0] + X[:, 2] + 0.3 * rng.normal(size=60)
    got2 = st.partial_rank_correlations(X2, y2)
    assert np.isnan(got2[0]) and np.isnan(got2[3]) and np.isfinite(got2[1:3]).all()
