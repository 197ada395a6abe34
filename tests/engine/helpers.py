"""Small model builders for the engine tests (plain ``posttraj.model.spec`` objects)."""

from __future__ import annotations

import numpy as np

from posttraj.model.spec import (
    Body,
    BodyInitial,
    ConstantAtmosphere,
    Event,
    InitialState,
    Line,
    Phase,
    Planet,
    RunSpec,
    System,
)
from posttraj.model.system import PhaseModel, build_params

# A planet with (practically) no gravity and a 1 m radius: bodies a few metres up
# have coordinates of a few metres, so float64 resolves 1e-15 m (not 5e-10 m as at
# a Mars radius), which the convergence-order tests need.  mu = 1e-20 m^3/s^2
# (the model checks want mu > 0) gives ~1e-21 m/s^2: nothing at test tolerances.
VACUUM_SMALL = Planet(mu=1e-20, r_equator=1.0, r_polar=1.0, omega=0.0, name="vacuum")
MARS_PAPER = Planet(
    mu=4.2828286853e13, r_equator=3393940.0, r_polar=3376780.0, omega=0.0, name="mars"
)
NO_AIR = ConstantAtmosphere(0.0)


def time_run(
    system, bodies_init, t_end, dt, *, output_dt=None, integrator="rk4", confluences=(), phases=None
):
    """RunSpec with one phase ending at ``t_end`` (or the given phases)."""
    if phases is None:
        phases = (Phase("only", end=Event("time", t_end)),)
    return RunSpec(
        system,
        InitialState(bodies=tuple(bodies_init), confluences=tuple(confluences)),
        phases,
        t_max=t_end + 1.0,
        dt=dt,
        integrator=integrator,
        output_dt=output_dt if output_dt is not None else dt,
    )


def two_body_spring(m1=1.0, m2=3.0, k=None, l0=1.0, stretch=0.1, c=0.0, planet=VACUUM_SMALL):
    """Two 3DOF masses on one line along local up (east = 0), at rest, line stretched.

    Returns (system, initial bodies, reduced mass, k).  With no gravity the
    relative coordinate obeys x'' = -(k/mu) x while taut.
    """
    mu_red = m1 * m2 / (m1 + m2)
    if k is None:
        k = mu_red * (2 * np.pi) ** 2  # period 1 s while taut
    a = Body("a", mass=m1, dof=3, attach=(("p", (0.0, 0.0, 0.0)),))
    b = Body("b", mass=m2, dof=3, attach=(("p", (0.0, 0.0, 0.0)),))
    line = Line("line", "a.p", "b.p", l0, k, c)
    system = System(planet, NO_AIR, (a, b), (line,))
    init = (
        BodyInitial("a", altitude=5.0),
        BodyInitial("b", relative_to="a", offset_enu=(0.0, 0.0, l0 + stretch)),
    )
    return system, init, mu_red, k


def params_of(system):
    return build_params(PhaseModel(system))


def grid_rows(traj, dt, t0=0.0):
    """Indices of rows on the output grid t = t0 + n dt (event rows dropped, one per time)."""
    t = traj.columns["time"]
    n = np.round((t - t0) / dt)
    on = np.abs(t - t0 - n * dt) <= 1e-9 * max(1.0, dt)
    idx = np.nonzero(on)[0]
    _, first = np.unique(n[idx], return_index=True)
    return idx[first]


FLOW_ANGLES = ("alpha_total", "aero_roll", "alpha", "sideslip")


def nonfinite_columns(traj) -> list[str]:
    """The float columns of ``traj`` holding a NaN or inf, except a body's flow angles at
    rows where it has no air-relative speed (no flow direction: NaN by design)."""
    bad = []
    for name, col in traj.columns.items():
        if col.dtype.kind != "f":
            continue
        ok = np.isfinite(col)
        body, _, quantity = name.rpartition(".")
        if quantity in FLOW_ANGLES and f"{body}.speed" in traj.columns:
            ok |= np.asarray(traj.columns[f"{body}.speed"]) == 0.0
        if not np.all(ok):
            bad.append(name)
    return bad
