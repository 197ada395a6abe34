"""What a golden file holds and how closely a new run must match it.

Golden files are regenerated only with ``python -m tests.regression.regen`` and
their diff is reviewed.  They keep the output rows on a 0.1 s grid of the
columns below, so that they stay small in git.
"""

from __future__ import annotations

import numpy as np

GOLDEN_DT = 0.1  # s


def golden_columns(columns: list[str]) -> list[str]:
    keep = ["time"]
    for name in columns:
        if name.endswith(
            (
                ".tension",
                ".length",
                ".altitude",
                ".speed",
                ".latitude",
                ".longitude",
                ".cds",
                ".drag",
            )
        ):
            keep.append(name)
        elif ".r_CN_N[" in name or ".omega_BN_B[" in name or ".q_NB[" in name:
            keep.append(name)
    return keep


def tolerance(name: str, reference: np.ndarray) -> float:
    """Absolute tolerance for column ``name`` (stated here, once)."""
    scale = float(np.nanmax(np.abs(reference))) if reference.size else 0.0
    if name.endswith((".tension", ".drag")):
        return 1e-6 * scale + 1e-3  # N
    if name.endswith(".cds"):
        return 1e-9 * scale  # m^2
    if name.endswith((".length", ".altitude")) or ".r_CN_N[" in name:
        return 1e-6  # m
    if name.endswith(".speed"):
        return 1e-7  # m/s
    if name.endswith((".latitude", ".longitude")):
        return 1e-10  # deg
    return 1e-8  # quaternions, rad/s


def grid_rows(time: np.ndarray) -> np.ndarray:
    """Indices of the rows on the GOLDEN_DT grid (event rows dropped; at a phase boundary
    on the grid, which has a row on each side, the first: the ending phase's)."""
    k = np.round(time / GOLDEN_DT)
    on = np.flatnonzero(np.abs(time - k * GOLDEN_DT) <= 1e-9)
    _, first = np.unique(k[on], return_index=True)
    return on[np.sort(first)]
