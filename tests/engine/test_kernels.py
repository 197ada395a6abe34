"""Small compiled kernels that replace numpy/numba generics in the hot loop give what the
generic code gives, bit for bit: ``core._jit.shaped`` (a view without numba's reshape) and
``core.confluence._solve3_inplace`` (the 3 x 3 Newton solve unrolled)."""

from __future__ import annotations

import gc
import platform
import sys

import numba
import numpy as np
import pytest

from posttraj.allocator import keep_freed_memory
from posttraj.core._jit import shaped
from posttraj.core.confluence import _solve3_inplace, _solve_dense_inplace


@numba.njit(cache=False)
def _views(flat):
    return shaped(flat, 3, (2, 3)), shaped(flat, 10, (2, 3, 4)), shaped(flat, 5, (0, 3))


def test_shaped_is_the_reshaped_slice_compiled_and_in_python():
    flat = np.arange(40.0)
    for a, b in zip(_views(flat), _views.py_func(flat), strict=True):
        assert a.shape == b.shape and a.strides == b.strides and a.flags.c_contiguous
        np.testing.assert_array_equal(a, b)
    two, three, _ = _views(flat)
    np.testing.assert_array_equal(three, flat[10:34].reshape(2, 3, 4))
    two[1, 2] = -1.0  # a view: it writes into flat
    assert flat[8] == -1.0


def test_shaped_view_keeps_its_buffer_alive():
    """The view holds the buffer as a slice would (reference counted)."""
    two, _, _ = _views(np.arange(40.0))
    gc.collect()
    junk = [np.full(40, 7.0) for _ in range(100)]  # reuse freed memory if it was freed
    assert two.tolist() == [[3.0, 4.0, 5.0], [6.0, 7.0, 8.0]]
    del junk


def _both(a, b):
    x3, xd = np.full(3, np.nan), np.full(3, np.nan)
    ok3 = _solve3_inplace(a.copy(), b.copy(), x3)
    okd = _solve_dense_inplace(a.copy(), b.copy(), xd)
    return ok3, okd, x3, xd


def test_solve3_matches_the_general_elimination_bit_for_bit():
    rng = np.random.default_rng(7)
    perms = [(0, 1, 2), (1, 0, 2), (2, 1, 0), (0, 2, 1), (1, 2, 0), (2, 0, 1)]
    n_pivoted = 0
    for k in range(600):
        m = rng.normal(size=(3, 3)) * 10.0 ** rng.uniform(-6, 9)
        if k % 3 == 0:  # the Newton matrices: symmetric positive semi-definite + Levenberg
            m = m @ m.T + 1e-12 * np.abs(m).max() * np.eye(3)
        if k % 5 == 0:  # zeros force the f == 0 branches
            m[rng.integers(3), rng.integers(3)] = 0.0
        m = m[list(perms[k % 6])]  # every pivot order
        n_pivoted += abs(m[1, 0]) > abs(m[0, 0]) or abs(m[2, 0]) > abs(m[0, 0])
        b = rng.normal(size=3) * 10.0 ** rng.uniform(-3, 6)
        ok3, okd, x3, xd = _both(m, b)
        assert ok3 == okd
        if okd:
            np.testing.assert_array_equal(x3, xd)
            np.testing.assert_allclose(m @ x3, b, rtol=1e-6, atol=1e-6 * np.abs(b).max())
    assert n_pivoted > 100


@pytest.mark.parametrize(
    "m",
    [
        np.zeros((3, 3)),
        np.ones((3, 3)),  # rank 1
        np.diag([1.0, 1.0, 0.0]),  # singular last pivot
        np.diag([1.0, np.inf, 1.0]),
        np.array([[1.0, 2.0, 3.0], [2.0, 4.0, 6.0 + 1e-17], [0.0, 1.0, 1.0]]),
    ],
)
def test_solve3_refuses_what_the_general_elimination_refuses(m):
    ok3, okd, _, _ = _both(m, np.ones(3))
    assert ok3 == okd is False


def test_keep_freed_memory_is_idempotent():
    first = keep_freed_memory()
    assert keep_freed_memory() is first
    assert isinstance(first, bool)
    if sys.platform.startswith("linux") and platform.libc_ver()[0] == "glibc":
        assert first  # glibc takes both settings
