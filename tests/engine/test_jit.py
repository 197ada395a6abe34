"""The compiled kernels also run as plain Python (``NUMBA_DISABLE_JIT=1``, a kernel's
``py_func``): ``core._jit.borrowed`` is then the identity, and the Python body of a
kernel gives what the compiled one gives."""

from __future__ import annotations

import copy
import os
import subprocess
import sys

import numpy as np
import pytest

from posttraj.cases import paper_run
from posttraj.core import integrate as ci
from posttraj.core._jit import borrowed
from posttraj.core.rhs import rhs, rhs_into, rhs_work_size
from posttraj.executive.run import simulate


@pytest.fixture(scope="module")
def phase_args():
    """The arguments of the first ``run_phase`` call of paper case 2 (equilibrium point,
    0.02 s: two steps), captured before the call."""
    calls = []
    original = ci.run_phase

    def capture(*args):
        calls.append(copy.deepcopy(args))
        return original(*args)

    ci.run_phase = capture
    try:
        simulate(paper_run(2, "equilibrium", t_end=0.02))
    finally:
        ci.run_phase = original
    return calls[0]


def test_borrowed_is_the_identity_in_python():
    a = np.arange(3.0)
    pair = (a, 2.0)
    assert borrowed(a) is a
    assert borrowed(pair) is pair


def test_rhs_python_body_matches_compiled(phase_args):
    P, y0, t0, _tph, mem0 = phase_args[:5]
    compiled = rhs(t0, y0, P, mem0)
    python = rhs_into.py_func(t0, y0, P, mem0, np.empty(rhs_work_size(P)))
    assert compiled.status == python.status
    assert np.any(compiled.tensions > 0.0)  # the lines carry load: the solve did something
    for name in ("y_dot", "tensions", "lengths", "conf_r_N"):
        np.testing.assert_allclose(
            getattr(python, name), getattr(compiled, name), rtol=1e-12, atol=1e-12, err_msg=name
        )


def test_run_phase_python_body_matches_compiled(phase_args):
    """The phase loop's own Python body (its kernels compiled) writes the same rows as
    the compiled loop: the loop's buffers and their borrowed views are plain arrays."""
    compiled_args = copy.deepcopy(phase_args)
    python_args = copy.deepcopy(phase_args)
    res_c = ci.run_phase(*compiled_args)
    res_p = ci.run_phase.py_func(*python_args)
    assert res_c.code == res_p.code == ci.LOOP_STOP_TIME
    assert res_c.n_rows == res_p.n_rows >= 3
    rows_c = compiled_args[9].rows[: res_c.n_rows]
    rows_p = python_args[9].rows[: res_p.n_rows]
    np.testing.assert_array_equal(rows_p, rows_c)
    np.testing.assert_array_equal(res_p.y, res_c.y)


@pytest.mark.slow
def test_a_run_without_jit():
    """``NUMBA_DISABLE_JIT=1`` (coverage, debugging) runs a phase as plain Python and
    gives the compiled run's result (slow: a fresh interpreter; the py_func tests above
    are the default suite's counterpart)."""
    code = (
        "from posttraj.cases import paper_run\n"
        "from posttraj.executive.run import simulate\n"
        "tr = simulate(paper_run(2, 'equilibrium', t_end=0.03))\n"
        "print(tr.status.value, tr.stats['steps'], tr.stats['rhs_evals'],"
        " repr(float(tr['lander.altitude'][-1])))\n"
    )
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300
    )
    assert proc.returncode == 0, proc.stderr
    tr = simulate(paper_run(2, "equilibrium", t_end=0.03))
    want = f"{tr.status.value} {tr.stats['steps']} {tr.stats['rhs_evals']}"
    got = proc.stdout.split()
    assert " ".join(got[:3]) == want
    assert float(got[3]) == pytest.approx(float(tr["lander.altitude"][-1]), rel=1e-12, abs=1e-9)
