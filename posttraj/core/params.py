"""Flat, numba-friendly parameters of one phase of a run (built by ``model.system``).

Every array is float64 or int64.  Index conventions:

* bodies ``0..n_bodies-1``; a 6DOF body's state block is
  ``r_BN_N (3), v_BN_N (3), q_NB (4), omega_BN_B (3)`` (13 values), a 3DOF body's
  ``r_BN_N (3), v_BN_N (3)``, starting at ``body_offset[i]``;
* line endpoints are *points* ``0..n_points-1``: ``pt_kind`` 0 = body attach point
  (``pt_index`` body, ``pt_r_B`` offset in B [m]), 1 = confluence (``pt_index``);
* confluences: ``conf_model`` 0 = equilibrium point (massless, solved),
  1 = point mass (state ``r_CN_N (3), v_CN_N (3)`` at ``conf_offset``);
  ``conf_ep_index`` is the confluence's slot among the equilibrium points or -1.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

POINT_BODY = 0
POINT_CONFLUENCE = 1
CONF_EQUILIBRIUM = 0
CONF_POINT_MASS = 1

ATM_CONSTANT = 0
ATM_EXPONENTIAL = 1
ATM_TABLE = 2


class RHSParams(NamedTuple):
    # planet
    mu: float  # m^3/s^2
    r_eq: float  # m
    r_pol: float  # m
    omega_planet: float  # rad/s
    j2: float
    j3: float
    j4: float
    # atmosphere
    atm_kind: int
    atm_rho0: float  # kg/m^3 (constant, or exponential reference)
    atm_scale_height: float  # m
    atm_ref_alt: float  # m
    atm_scale: float  # density multiplier
    atm_alt: np.ndarray  # (n_atm,) m, increasing
    atm_log_rho: np.ndarray  # (n_atm,) log(kg/m^3)
    # wind (relative to the rotating planet, local east-north-up)
    wind_alt: np.ndarray  # (n_wind,) m
    wind_enu: np.ndarray  # (n_wind, 3) m/s
    wind_scale: float
    gust_t0: float  # s
    gust_duration: float  # s (0: no gust)
    gust_enu: np.ndarray  # (3,) m/s peak
    # bodies
    body_dof: np.ndarray  # (nb,) int 3 or 6
    body_offset: np.ndarray  # (nb,) int
    body_mass: np.ndarray  # (nb,) kg
    body_inertia: np.ndarray  # (nb, 3, 3) kg m^2, B
    body_inertia_inv: np.ndarray  # (nb, 3, 3)
    body_cds: np.ndarray  # (nb,) CD*Sref m^2 (full)
    body_cp_B: np.ndarray  # (nb, 3) m
    body_fill_t0: np.ndarray  # (nb,) s
    body_fill_time: np.ndarray  # (nb,) s, 0 = no fill
    body_fill_frac0: np.ndarray  # (nb,)
    # points
    pt_kind: np.ndarray  # (np,) int
    pt_index: np.ndarray  # (np,) int
    pt_r_B: np.ndarray  # (np, 3) m
    # lines
    line_a: np.ndarray  # (nl,) point index
    line_b: np.ndarray  # (nl,) point index
    line_l0: np.ndarray  # (nl,) m
    line_k: np.ndarray  # (nl,) N/m
    line_c: np.ndarray  # (nl,) N s/m
    line_active: np.ndarray  # (nl,) int 0/1
    # confluences
    conf_model: np.ndarray  # (nc,) int
    conf_mass: np.ndarray  # (nc,) kg
    conf_offset: np.ndarray  # (nc,) int, -1 for equilibrium points
    conf_ep_index: np.ndarray  # (nc,) int, -1 for point masses
    n_ep: int
    # equilibrium-point solver
    ep_f_tol: float  # N
    ep_x_tol: float  # m
    ep_max_iter: int
    ep_eta: float  # slack compliance ratio (see confluence.py)
    damping_onset: float  # m, stretch over which damping ramps in
    n_state: int


def empty_f(n, *shape):
    return np.zeros((n, *shape), dtype=np.float64)
