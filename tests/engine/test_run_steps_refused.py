"""A run whose times no run can use is refused by ``simulate`` (ValueError, a Monte Carlo
row 'exception' with the reason), not integrated: a dispersed ``run.t_max`` of -2.1 s was
integrated backwards and the run said LANDED at t = -2.1 s (status ok in samples.parquet)."""

from __future__ import annotations

import pytest

from posttraj.cases import paper_run
from posttraj.executive.run import simulate
from posttraj.model.paths import set_values


@pytest.mark.parametrize(
    "path, value, message",
    [
        ("run.t_max", -2.1, "t_max = -2.1 s is not after the start t = 0.0 s"),
        ("run.t_max", 0.0, "is not after the start"),
        ("run.dt", -0.01, "run.dt = -0.01 s: a step must be > 0"),
        ("run.output_dt", 0.0, "run.output_dt = 0.0 s"),
        ("phase.descent.dt", -1e-3, "phase.descent.dt = -0.001 s"),
    ],
)
def test_simulate_refuses_times_no_run_can_use(path, value, message):
    run = set_values(paper_run(case=3, t_end=0.05), [(path, value)])
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(".", r"\.")):
        simulate(run)


def test_a_run_with_usable_times_still_runs():
    traj = simulate(set_values(paper_run(case=3, t_end=0.05), [("run.t_max", 0.04)]))
    assert traj.status.name == "MAX_TIME" and abs(traj.time[-1] - 0.04) < 1e-12
