"""Flat, numba-friendly parameters of one phase of a run (built by ``model.system``).

Scalars are plain fields.  Arrays are grouped by kind into a few 2-D blocks,
because numba pays a reference-count update per array every time the tuple is
passed to a function (~11 ns each: 40 arrays made each RHS call ~0.4 us
slower); the column indices are the constants below, and read-only Python
properties give each column a name (``P.line_l0``, ``P.body_mass`` ...).

Index conventions:

* bodies ``0..n_bodies-1``; a 6DOF body's state block is
  ``r_BN_N (3), v_BN_N (3), q_NB (4), omega_BN_B (3)`` (13 values), a 3DOF body's
  ``r_BN_N (3), v_BN_N (3)``, starting at ``body_i[i, BI_OFFSET]``;
* line endpoints are *points*: ``pt_i[p, PI_KIND]`` 0 = body attach point
  (``PI_INDEX`` the body, ``pt_r_B[p]`` its offset in B [m]), 1 = confluence;
* confluences: ``conf_i[c, CI_MODEL]`` 0 = equilibrium point (massless, solved),
  1 = point mass (state ``r_CN_N (3), v_CN_N (3)`` at ``CI_OFFSET``);
  ``CI_EP`` is the confluence's slot among the equilibrium points or -1.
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
ATM_US1976 = 3  # US Standard Atmosphere 1976, formula (core.environment.us1976)
ATM_MARS_GRC = 4  # NASA Glenn Mars model, formula (core.environment.mars_grc)

# offsets inside a state block (the StateLayout docstring): a body is r_BN_N (3), v_BN_N (3)
# and, if 6DOF, q_NB (4), omega_BN_B (3); a point-mass confluence r_CN_N (3), v_CN_N (3)
S_R, S_V, S_Q, S_OMEGA = 0, 3, 6, 10
BODY6_SIZE, BODY3_SIZE, CONF_PM_SIZE = 13, 6, 6
# body_i columns: dof, state offset, first row and rows of its CD(Mach) table in cd_table,
# first row and rows of its canopy stages in canopy_f (0 rows: no canopy model)
BI_DOF, BI_OFFSET, BI_CDT_START, BI_CDT_LEN, BI_CAN_START, BI_CAN_LEN = 0, 1, 2, 3, 4, 5
BI_CANOPY = 6  # 1: a canopy (shape 'canopy' or a canopy model): its line load counts in the total
BI_WIDTH = 7
# body_f columns: mass [kg], CD*S [m^2], cp (3) [m, B], fill start [s], fill time [s],
# fill fraction, Sref [m^2]
BF_MASS, BF_CDS, BF_CP, BF_FILL_T0, BF_FILL_TIME, BF_FILL_FRAC0, BF_SREF = 0, 1, 2, 5, 6, 7, 8
BF_WIDTH = 9
# aero_i columns: coefficient table?, grid start, n_alpha, n_mach, first table row
AI_TABLE, AI_GRID, AI_NA, AI_NM, AI_TAB = 0, 1, 2, 3, 4
AI_WIDTH = 5
# aero_f columns: Lref [m], Cmq, Clp, aero axis sign, given added mass axial/lateral [kg],
# inflated diameter [m], coefficients k_ax, k_lat, added-mass model (0 none, 1 given, 2 geometry),
# given lateral apparent inertia [kg m^2] and its geometry coefficient (I_a = k rho D^5)
(AF_LREF, AF_CMQ, AF_CLP, AF_AXIS, AF_MA_AX, AF_MA_LAT, AF_DIAM, AF_K_AX, AF_K_LAT, AF_MODEL) = (
    0,
    1,
    2,
    3,
    4,
    5,
    6,
    7,
    8,
    9,
)
AF_IA, AF_K_IA = 10, 11
AF_WIDTH = 12
ADDED_NONE, ADDED_GIVEN, ADDED_GEOMETRY = 0, 1, 2

# canopy_f columns, one row per canopy stage (row 0 of a canopy: before line stretch):
# start time [s] (inf: not started), fill time [s], exponent n, drag area at the start
# and at the end of the stage's inflation [m^2], law, first row and rows of its
# normalised curve in canopy_table (tau, fraction)
CF_T0, CF_TFILL, CF_N, CF_FROM, CF_TO, CF_LAW, CF_TAB_START, CF_TAB_LEN = 0, 1, 2, 3, 4, 5, 6, 7
CF_WIDTH = 8
LAW_EXPONENT, LAW_TABLE, LAW_INSTANT = 0, 1, 2
# pt_i columns
PI_KIND, PI_INDEX = 0, 1
# line_topo columns: point a, point b, EP slot of a, EP slot of b (-1 if known), active,
# load roles (LOAD_* bits, ``model.system.canopy_line_roles``)
LT_A, LT_B, LT_EPA, LT_EPB, LT_ACTIVE, LT_LOAD = 0, 1, 2, 3, 4, 5
# a line's tension counts in the line load of the body at its end a / end b, and in the
# canopies' total load
LOAD_A, LOAD_B, LOAD_TOTAL = 1, 2, 4
# A line counts as taut once stretched by more than this [m].  Without it a line
# resting exactly at its free length (the three risers of the paper's case at the
# apex) would flip state on 1e-16 m rounding noise; the kink of the tension law
# then lies within 1 nm (~1e-8 s at the case-2 snatch speed) of the event.
TAUT_STRETCH = 1e-9
# A taut line's slack event fires at or below this stretch [m], not at TAUT_STRETCH: the
# events' hysteresis.  At an equilibrium point's first contact the first nanometres
# of the chain's stretch move between the lines in series (the share of a riser swings
# by 20-40 % over ~25 ns while its load rises): with one threshold for both ways the
# riser logged taut, slack 3.4 ns later and taut again (docs/PHYSICS.md).  It lies 1000x
# above the stretch a solve leaves on a line through a slack fall (~1e-13 m at 1e-8 N).
SLACK_STRETCH = 1e-10
# line_f columns: free length L0 [m], stiffness K [N/m] (EA / L0 for an EA material),
# damping C [N s/m]; the material (core.confluence.elastic_tension): model (0 linear K x,
# 1 load-strain table), loss factor [-] (0: none), numbers of loading and unloading nodes,
# then the nodes: loading strains [-], loading loads [N], unloading strains, unloading loads.
# The width is that of the line with the most nodes (counts are stored as floats).
LF_L0, LF_K, LF_C = 0, 1, 2
LF_MODEL, LF_LOSS, LF_NLOAD, LF_NUNLOAD, LF_NODES = 3, 4, 5, 6, 7
MAT_LINEAR = 0
MAT_TABLE = 1
# conf_i columns
CI_MODEL, CI_OFFSET, CI_EP = 0, 1, 2

# Memory of the last accepted points, one row per confluence (``mem_p``, see core.rhs):
# point A (time ``mem_t``): position relative to body 0's CG, N axes [m] (MP_REL_A), its rate
# [m/s] (MP_RATE, the warm start's extrapolation), body 0's CG in N [m] (MP_R0_A); point B
# before it: relative position (MP_REL_B), r0_B - r0_A [m] (MP_DR0_B), t_A - t_B [s] (MP_DT_B,
# <= 0: no usable B); MP_KINK = 1 if the latest accepted time is a kink (an event, a phase
# start): the next point B is then dropped (BDF2 restarts with one backward-Euler step).
MP_REL_A, MP_RATE, MP_REL_B, MP_R0_A, MP_DR0_B, MP_DT_B, MP_KINK = 0, 3, 6, 9, 12, 15, 16
MP_WIDTH = 17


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
    atm_table: np.ndarray  # (n_atm, 3): altitude [m] increasing, log(density [kg/m^3]), a [m/s]
    atm_sound: float  # m/s, speed of sound of constant/exponential models (nan: unknown)
    # wind (relative to the rotating planet, local east-north-up)
    wind_table: np.ndarray  # (n_wind, 4): altitude [m], east, north, up [m/s]
    wind_scale: float
    wind_on: int  # 1 if the wind table or the gust is not identically zero
    gust_t0: float  # s
    gust_duration: float  # s (0: no gust)
    gust_e: float  # m/s peak, local east
    gust_n: float
    gust_u: float
    # bodies
    body_i: np.ndarray  # (nb, BI_WIDTH) int, see BI_*
    cd_table: np.ndarray  # (n_rows, 2): Mach, CD of every body's table, stacked
    canopy_f: np.ndarray  # (n_stage_rows, CF_WIDTH), see CF_*
    canopy_table: np.ndarray  # (n_rows, 2): tau [-], normalised drag area [-], stacked
    body_f: np.ndarray  # (nb, BF_WIDTH), see BF_*
    body_inertia: np.ndarray  # (nb, 2, 3, 3): inertia about the CG in B [kg m^2], its inverse
    # coefficient tables, damping derivatives, added mass (core/aero.py)
    aero_i: np.ndarray  # (nb, AI_WIDTH) int, see AI_*
    aero_f: np.ndarray  # (nb, AF_WIDTH), see AF_*
    aero_grid: np.ndarray  # (n,): each table's alpha_t grid [rad] then its Mach grid
    aero_tab: np.ndarray  # (n_rows, 3): CA, CN, Cm, row = alpha index * n_mach + Mach index
    # points
    pt_i: np.ndarray  # (np, 2) int: kind, index
    pt_r_B: np.ndarray  # (np, 3) m
    # lines
    line_topo: np.ndarray  # (nl, 6) int, see LT_*
    line_f: np.ndarray  # (nl, LF_NODES + nodes): l0 [m], k [N/m], c [N s/m], material, see LF_*
    # confluences
    conf_i: np.ndarray  # (nc, 3) int, see CI_*
    conf_mass: np.ndarray  # (nc,) kg (point masses)
    n_ep: int
    # equilibrium-point solver
    ep_f_tol: float  # N, absolute floor of the force tolerance
    ep_f_rel: float  # tolerance relative to the sum of line tensions
    ep_x_tol: float  # m
    ep_max_iter: int
    damping_onset: float  # m, stretch over which damping ramps in
    damping_rate: int  # DAMP_* of core.confluence: line rate at equilibrium points
    n_state: int

    # ---- named columns, for Python-side readers (not used by the kernels) ----
    @property
    def body_dof(self):
        return self.body_i[:, BI_DOF]

    @property
    def body_offset(self):
        return self.body_i[:, BI_OFFSET]

    @property
    def body_mass(self):
        return self.body_f[:, BF_MASS]

    @property
    def body_cds(self):
        return self.body_f[:, BF_CDS]

    @property
    def body_cp_B(self):
        return self.body_f[:, BF_CP : BF_CP + 3]

    @property
    def pt_kind(self):
        return self.pt_i[:, PI_KIND]

    @property
    def pt_index(self):
        return self.pt_i[:, PI_INDEX]

    @property
    def line_a(self):
        return self.line_topo[:, LT_A]

    @property
    def line_b(self):
        return self.line_topo[:, LT_B]

    @property
    def line_active(self):
        return self.line_topo[:, LT_ACTIVE]

    @property
    def line_l0(self):
        return self.line_f[:, LF_L0]

    @property
    def line_k(self):
        return self.line_f[:, LF_K]

    @property
    def line_c(self):
        return self.line_f[:, LF_C]

    @property
    def conf_model(self):
        return self.conf_i[:, CI_MODEL]

    @property
    def conf_offset(self):
        return self.conf_i[:, CI_OFFSET]

    @property
    def conf_ep_index(self):
        return self.conf_i[:, CI_EP]
