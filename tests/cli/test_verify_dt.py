"""Step-size verification (issue 10, item 4): ``posttraj run --verify-dt`` (or the deck's
``$run verify_dt = .true.``) reruns at dt/2 and reports each peak's change and its Richardson
error estimate (p = 2: err(P(dt)) ~ (P(dt) - P(dt/2)) 4/3).

The estimate is checked against the true error of a snatch peak (the step-converged value
at dt = 2e-5 s, see tests/engine/test_snatch.py): Richardson extrapolation is exact in the
asymptotic range of a second-order scheme, so it must be close, not just the right size.
"""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from posttraj.cases import paper_run, snatch_run
from posttraj.executive.run import simulate
from posttraj.verify import halve_steps, verify_dt

ROOT = Path(__file__).resolve().parents[2]
CASE2 = (ROOT / "decks" / "case2_equilibrium.deck").read_text()


def _short(text: str, t_end: float) -> str:
    return text.replace("t_max = 60.0", f"t_max = {t_end}").replace(
        "value = 60.0", f"value = {t_end}"
    )


def test_halve_steps_halves_every_fixed_step():
    run = snatch_run(0.02)
    half = halve_steps(run)
    assert half.dt == 0.01 and half.output_dt == run.output_dt
    assert all(p.dt is None for p in half.phases)


def test_richardson_estimate_matches_the_true_error_of_a_snatch_peak():
    ref = simulate(snatch_run(2e-5, output_per_step=1, t_end=0.03))
    p_ref = ref["single_riser.tension"].max()
    run = snatch_run(0.02, t_end=0.03)
    traj = simulate(run)
    v = verify_dt(run, traj)
    rec = v["peaks"]["single_riser.tension"]
    true_err = abs(rec["peak"] - p_ref)
    assert true_err > 1.0  # dt = 0.02 s is far enough from converged to test the estimate
    assert rec["error_estimate"] == pytest.approx(true_err, rel=0.3), (rec, p_ref)
    assert rec["peak_half_dt"] == pytest.approx(
        simulate(halve_steps(run)).peaks.tension["single_riser"].value, rel=1e-12
    )
    assert v["worst"]["error_estimate_rel"] >= rec["error_estimate_rel"]


def test_verify_dt_compares_the_true_peaks_the_summary_reports():
    """With output rows coarser than the step, a row maximum misses the snatch peak: the
    change must be that of the reported (true) peak, not of a row 1 % below it."""
    run = dataclasses.replace(snatch_run(0.01, t_end=0.05), output_dt=0.015)
    traj = simulate(run)
    true = traj.peaks.tension["single_riser"]
    assert traj["single_riser.tension"].max() < true.value * (1 - 1e-3)  # rows miss it
    rec = verify_dt(run, traj)["peaks"]["single_riser.tension"]
    assert rec["peak"] == true.value and rec["peak_time"] == true.time
    fine = simulate(halve_steps(run)).peaks.tension["single_riser"]
    assert rec["peak_half_dt"] == fine.value
    dyn = verify_dt(run, traj)["peaks"]["lander.dynamic_pressure"]
    assert dyn["peak"] == traj.peaks.dynamic_pressure["lander"].value


@pytest.mark.parametrize("how", ["flag", "deck"])
def test_run_verify_dt_reports_in_table_and_summary(tmp_path, how):
    text = _short(CASE2, 2.0)
    args = []
    if how == "flag":
        args = ["--verify-dt"]
    else:
        text = text.replace("integrator = 'rk4'", "integrator = 'rk4', verify_dt = .true.")
    deck = tmp_path / "short.deck"
    deck.write_text(text)
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "posttraj.cli",
            "run",
            str(deck),
            "-o",
            str(tmp_path / "o"),
            "--no-plots",
            *args,
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    assert "dt/2 change" in proc.stdout and "error est." in proc.stdout
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    v = s["verify_dt"]
    assert v["status_half_dt"] == "COMPLETED" and v["order_assumed"] == 2
    rec = v["peaks"]["single_riser.tension"]
    assert rec["peak"] == pytest.approx(s["lines"]["single_riser"]["peak_tension"], rel=1e-12)
    assert np.isfinite(rec["error_estimate"]) and rec["error_estimate"] >= 0
    # the reported peak is the largest at the accepted steps: at dt 0.01 s the first
    # oscillation's crest falls between two steps (34.46 N against 35.15 N converged), so
    # the change is ~2 %; the estimate must cover the reported peak's true error
    ref = simulate(paper_run(2, dt=0.00125, t_end=2.0, output_dt=0.01))
    true_err = abs(rec["peak"] - ref.peaks.tension["single_riser"].value)
    assert rec["error_estimate"] >= true_err > 0
    assert rec["peak_half_dt"] == pytest.approx(ref.peaks.tension["single_riser"].value, rel=1e-3)
    assert "lander.dynamic_pressure" in v["peaks"]


def test_verify_dt_reports_every_bodys_peak_acceleration():
    """Issue 10's peaks are line tensions, body accelerations (g-loads) and dynamic
    pressures; the step check compared only the first and the last."""
    run = snatch_run(0.02, t_end=0.03)
    traj = simulate(run)
    peaks = verify_dt(run, traj)["peaks"]
    fine = simulate(halve_steps(run)).peaks.acceleration
    for body in ("parachute", "lander"):
        rec = peaks[f"{body}.acceleration"]
        assert rec["peak"] == traj.peaks.acceleration[body].value > 0
        assert rec["peak_time"] == traj.peaks.acceleration[body].time
        assert rec["peak_half_dt"] == fine[body].value


SNATCH = """
$run  t_max = 0.1, dt = 0.01, output_dt = 0.01  $end
$planet  mu = 1.0d-20, r_equator = 1.0, r_polar = 1.0  $end
$atmosphere  model = 'constant', density = 0.0  $end
$body  name = 'a', dof = 3, mass = 10.0, attach = 'p', 0, 0, 0  $end
$body  name = 'b', dof = 3, mass = 30.0, attach = 'p', 0, 0, 0  $end
$line  name = 'line', from = 'a.p', to = 'b.p', l0 = 1.0, k = 2.0d5  $end
$initial  body = 'a', altitude = 5.0, velocity_enu = 0, 0, -15.0  $end
$initial  body = 'b', relative_to = 'a', offset_enu = 0, 0, 0.5, velocity_enu = 0, 0, 5.0  $end
$phase  name = 'snatch', end = 'time', value = 0.1  $end
"""


def test_a_peak_the_step_does_not_resolve_is_a_warning(tmp_path):
    """Two bodies on one undamped line, separating at 20 m/s: the snatch lasts
    pi sqrt(mu / K) = 19.2 ms, 1.5 steps of 0.013 s (inside RK4's stability region,
    omega dt = 2.12), and its peak v sqrt(K mu) = 24495 N is not resolved: 18467 N at dt,
    24191 N at dt/2 (-23.7 % of it).  The run said OK with that table; now WARN, the peak
    named in the summary's warnings (a change within 10 % is no warning).  (At dt 0.01 s
    the reported peak was 17778 N, the larger accepted point, before peaks were located
    between the steps; it is now 23211 N, within 5 % of dt/2's: no warning.)"""
    from posttraj.batch import run_deck

    deck = tmp_path / "snatch.deck"
    deck.write_text(SNATCH.replace("dt = 0.01,", "dt = 0.013,"))
    res = run_deck(deck, tmp_path / "o", plots=False, verify_dt=True)
    assert res.trajectory.status.ok
    rec = res.summary["verify_dt"]["peaks"]["line.tension"]
    assert rec["change_rel"] > 0.2
    assert any("moved +23.7 %" in w and "reduce dt" in w for w in res.summary["warnings"])
    fine = deck.with_name("fine.deck")
    fine.write_text(SNATCH.replace("dt = 0.01,", "dt = 1.0d-4,"))
    res = run_deck(fine, tmp_path / "f", plots=False, verify_dt=True)
    assert res.summary["verify_dt"]["worst"]["change_rel"] < 1e-3
    assert not res.summary["warnings"]
