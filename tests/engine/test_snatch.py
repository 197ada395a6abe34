"""Snatch loads independent of the step (issue 10, item 1): paper case 2 with the lander
starting at 20 m/s down and the parachute at rest, so that the single riser snatches at once.

Reference: the same model at dt = 2e-5 s (the step-converged value; at 1e-4 s it is already
within 0.003 N of it).  The peak is the integration's: output rows every dt/20 (cubic-Hermite
states with the line rates evaluated as inside the step), refined by a parabola through the
three rows around the maximum.  ``python benchmarks/snatch.py --json`` prints the full study.
"""

from __future__ import annotations

import numpy as np
import pytest

from posttraj.cases import snatch_run
from posttraj.executive.run import simulate

pytestmark = pytest.mark.validation

DTS = (0.02, 0.01, 0.005, 0.0025, 0.00125)


def _refined_peak(t, x):
    i = int(np.argmax(x))
    tt = t[i - 1 : i + 2] - t[i]
    c = np.polyfit(tt, x[i - 1 : i + 2], 2)
    return float(np.polyval(c, -c[1] / (2 * c[0])))


def _peak(dt, scheme, per_step=20):
    traj = simulate(snatch_run(dt, scheme, output_per_step=per_step, t_end=0.03))
    assert traj.status.ok, traj.reason
    return _refined_peak(traj.time, traj["single_riser.tension"])


@pytest.fixture(scope="module")
def reference():
    return _peak(2e-5, "bdf2", per_step=1)


def test_snatch_peak_is_second_order_and_within_1_percent_at_the_default_step(reference):
    assert 12000.0 < reference < 12300.0  # issue 10: 12165 N at 1e-5 (paper's scheme)
    peaks = np.array([_peak(dt, "bdf2") for dt in DTS])
    err = np.abs(peaks - reference)
    assert err[1] < 0.01 * reference, (peaks[1], reference)  # dt = 0.01 s, the default
    slope = np.polyfit(np.log(DTS), np.log(err), 1)[0]
    assert slope >= 2.0, (slope, peaks, reference)


def test_paper_backward_difference_is_first_order(reference):
    """The paper's scheme, kept by name: +12 % at dt 0.01 s (issue 10), first order."""
    peaks = np.array([_peak(dt, "backward_difference", per_step=1) for dt in (0.01, 0.005)])
    assert peaks[0] > 1.08 * reference
    ratio = (peaks[0] - reference) / (peaks[1] - reference)
    assert 1.5 < ratio < 2.7  # halving dt halves the error (2 for first order)


def _late_snatch(dt):
    """The snatch with 10 cm more slack: it comes taut later, and at dt = 0.01 s its peak
    (14.9 ms) falls mid-step, between the accepted points at 10 and 20 ms."""
    import dataclasses

    run = snatch_run(dt, output_per_step=1, t_end=0.03)
    lander, chute = run.initial.bodies
    east, north, up = chute.offset_enu
    chute = dataclasses.replace(chute, offset_enu=(east, north, up + 0.1))
    traj = simulate(
        dataclasses.replace(run, initial=dataclasses.replace(run.initial, bodies=(lander, chute)))
    )
    assert traj.status.ok, traj.reason
    return traj.peaks.tension["single_riser"]


def test_the_summary_peak_is_the_maximum_between_the_steps():
    """The reported peak (summary.json, the table) is the integration's maximum, not its
    largest accepted point: at dt 0.01 s the points alone gave 13279 N against the
    step-converged 13616 N (-2.5 %, about (omega dt)^2 / 8 of the swing); the maxima
    between the points are located on the steps' Hermite states."""
    ref = _late_snatch(1e-4)
    coarse = _late_snatch(0.01)
    assert coarse.value == pytest.approx(ref.value, rel=5e-3)
    assert coarse.time == pytest.approx(ref.time, abs=1e-3)  # not the 10 or 20 ms points
