"""Canopy drag-area history from its stage rows (``RHSParams.canopy_f``): pure kernels.

Stage row k started at t_k inflates from CdS_from to CdS_to:
``CdS = CdS_from + (CdS_to - CdS_from) f(tau)``, ``tau = (t - t_k) / t_fill`` in [0, 1],
``f = tau^n`` (exponent law) or a normalised table (linear, last value held);
Knacke, *Parachute Recovery Systems Design Manual*, NWC TP 6575 (1991), Sec. 5.
Row 0 of a canopy is the drag area before line stretch.  The executive
(``executive/canopy.py``) writes the start times; these kernels only read them.

Models that follow the inflated size (a canopy's added mass) use
:func:`canopy_fill_fraction` and its rate, never a copy of the stage logic.
"""

from __future__ import annotations

import numpy as np

from posttraj.core._jit import jit, jit_inline
from posttraj.core.params import (
    BF_CDS,
    BI_CAN_LEN,
    BI_CAN_START,
    CF_FROM,
    CF_LAW,
    CF_N,
    CF_T0,
    CF_TAB_LEN,
    CF_TAB_START,
    CF_TFILL,
    CF_TO,
    LAW_EXPONENT,
    LAW_INSTANT,
)


@jit_inline
def canopy_stage(t, P, i):
    """Row in ``P.canopy_f`` of the stage of body i's canopy at t (-1: no canopy).

    Stages start in order, so the started rows (start time <= t) are a prefix.
    """
    n = P.body_i[i, BI_CAN_LEN]
    if n == 0:
        return -1
    s = P.body_i[i, BI_CAN_START]
    k = s
    for j in range(s + 1, s + n):
        if P.canopy_f[j, CF_T0] <= t:
            k = j
        else:
            break
    return k


@jit
def _shape(row, tau, tab):
    """f(tau) and df/dtau of a stage row (tau in [0, 1])."""
    if int(row[CF_LAW]) == LAW_EXPONENT:
        n = row[CF_N]
        return tau**n, (n * tau ** (n - 1.0) if tau > 0.0 or n >= 1.0 else 0.0)
    s = int(row[CF_TAB_START])
    m = int(row[CF_TAB_LEN])
    if tau <= tab[s, 0]:
        return tab[s, 1], 0.0
    for j in range(s + 1, s + m):
        if tau <= tab[j, 0]:
            slope = (tab[j, 1] - tab[j - 1, 1]) / (tab[j, 0] - tab[j - 1, 0])
            return tab[j - 1, 1] + (tau - tab[j - 1, 0]) * slope, slope
    return tab[s + m - 1, 1], 0.0


@jit_inline
def canopy_cds_rate(t, P, i):
    """Drag area CD*S [m^2] of body i's canopy at t (nominal CD; no canopy: CD*Sref) and
    its rate [m^2/s] (the left limit at the end of a fill, where a step ends)."""
    k = canopy_stage(t, P, i)
    if k < 0:
        return P.body_f[i, BF_CDS], 0.0
    row = P.canopy_f[k]
    t_fill = row[CF_TFILL]
    if int(row[CF_LAW]) == LAW_INSTANT or t_fill <= 0.0 or t > row[CF_T0] + t_fill:
        return row[CF_TO], 0.0
    if t == row[CF_T0] + t_fill:  # the end of the fill is a step end: exactly the stage's value
        f, dfdtau = _shape(row, 1.0, P.canopy_table)
        return row[CF_TO], (row[CF_TO] - row[CF_FROM]) * dfdtau / t_fill
    tau = min(1.0, max(0.0, (t - row[CF_T0]) / t_fill))
    f, dfdtau = _shape(row, tau, P.canopy_table)
    span = row[CF_TO] - row[CF_FROM]
    return row[CF_FROM] + span * f, span * dfdtau / t_fill


@jit_inline
def canopy_cds(t, P, i):
    """Drag area CD*S [m^2] of body i at t (see :func:`canopy_cds_rate`)."""
    return canopy_cds_rate(t, P, i)[0]


@jit_inline
def canopy_fill_fraction(t, P, i):
    """CdS(t) / CdS of the full open canopy of body i [-] (1 without a canopy) and its
    rate [1/s]: the hook for what follows the inflated size (a canopy's added mass ~
    the inflated volume ~ fraction^1.5)."""
    n = P.body_i[i, BI_CAN_LEN]
    if n == 0:
        return 1.0, 0.0
    full = P.canopy_f[P.body_i[i, BI_CAN_START] + n - 1, CF_TO]
    if not full > 0.0:
        return 1.0, 0.0
    cds, rate = canopy_cds_rate(t, P, i)
    return cds / full, rate / full


@jit
def canopy_rows(t, P, i):
    """Drag area at nominal CD [m^2], fill fraction [-] and stage number (0 before line
    stretch, -1 without a canopy) of body i at times t (n,)."""
    n = t.shape[0]
    cds = np.empty(n)
    frac = np.empty(n)
    stage = np.empty(n, dtype=np.int64)
    s = P.body_i[i, BI_CAN_START]
    for r in range(n):
        cds[r] = canopy_cds(t[r], P, i)
        frac[r] = canopy_fill_fraction(t[r], P, i)[0]
        k = canopy_stage(t[r], P, i)
        stage[r] = k - s if k >= 0 else -1
    return cds, frac, stage
