"""Canopy inflation, reefing and deployment against closed forms.

Pflanz's opening-force method (Knacke, *Parachute Recovery Systems Design Manual*,
NWC TP 6575, 1991, Sec. 5-6; Pflanz 1942): a body of mass m decelerating
horizontally without gravity while its drag area grows as CdS(t) = CdS_full tau^n,
tau = (t - t_ls)/t_fill, obeys m dV/dt = -1/2 rho V^2 CdS(t), so

    1/V - 1/V_ls = rho CdS_full t_fill tau^(n+1) / (2 m (n+1))          (tau <= 1)

and the opening force F = 1/2 rho V^2 CdS peaks at
tau*^(n+1) = n / (A (n+2)), A = rho CdS_full t_fill V_ls / (2 m (n+1)), or at the
end of the fill (tau = 1) when that is > 1.  As m -> infinity F_max / (q_ls CdS_full)
goes to the law's opening-force coefficient: 1 for tau^n, the curve's maximum for a
tabulated curve with overshoot.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from posttraj.executive.run import simulate
from posttraj.model.spec import (
    Body,
    BodyInitial,
    Canopy,
    CanopyStage,
    ConstantAtmosphere,
    Deployment,
    Event,
    Inflation,
    InitialState,
    Line,
    Phase,
    Recontact,
    RunSpec,
    System,
    inertia_tensor,
)
from tests.engine.helpers import VACUUM_SMALL

RHO, CDS, V_LS, T_FILL = 1.2, 50.0, 100.0, 1.0


def _decel_run(stages, m, *, phases=None, t_end=2.0, cds_initial=0.0, dt=1e-3, line_stretch=None):
    body = Body("chute", mass=m, dof=3, cd=1.0, sref=CDS)
    can = Canopy("chute", tuple(stages), line_stretch=line_stretch, cds_initial=cds_initial)
    system = System(VACUUM_SMALL, ConstantAtmosphere(RHO), (body,), canopies=(can,))
    init = InitialState(bodies=(BodyInitial("chute", altitude=1000.0, velocity_enu=(V_LS, 0, 0)),))
    phases = phases or (Phase("decel", end=Event("time", t_end)),)
    return RunSpec(system, init, phases, t_max=t_end + 1, dt=dt, output_dt=dt)


def _peak(t, f):
    """Peak (time, value) of sampled f: the sample itself at a kink row, else the vertex
    of the parabola through the largest sample and its neighbours."""
    i = int(np.argmax(f))
    if i == 0 or i == len(f) - 1 or abs(t[i] - T_FILL) < 1e-12:
        return t[i], f[i]
    h = t[i + 1] - t[i]
    fm, f0, fp = f[i - 1], f[i], f[i + 1]
    d = (fm - fp) / (2.0 * (fm - 2.0 * f0 + fp))
    return t[i] + d * h, f0 - 0.25 * (fm - fp) * d


def _pflanz_peak(n, m):
    a = RHO * CDS * T_FILL * V_LS / (2.0 * m * (n + 1))
    tau = min(1.0, (n / (a * (n + 2))) ** (1.0 / (n + 1)))
    force = 0.5 * RHO * CDS * V_LS**2 * tau**n / (1.0 + a * tau ** (n + 1)) ** 2
    return tau * T_FILL, force, a


@pytest.mark.validation
@pytest.mark.parametrize("n", [1, 2, 6])
@pytest.mark.parametrize("m", [30.0, 400.0, 5000.0])
def test_pflanz_velocity_history_and_peak_opening_force(n, m):
    traj = simulate(
        _decel_run([CanopyStage("full", inflation=Inflation(n=n, fill_time=T_FILL))], m)
    )
    assert traj.status.ok, traj.reason
    t = traj.time
    fill = t <= T_FILL
    tau = t[fill] / T_FILL
    inv_v = 1.0 / V_LS + RHO * CDS * T_FILL * tau ** (n + 1) / (2.0 * m * (n + 1))
    # RK4 at dt = 1 ms: 3e-9 at the lightest mass (V falls 100 -> 0.3 m/s in 1 s)
    np.testing.assert_allclose(1.0 / traj["chute.speed"][fill], inv_v, rtol=1e-8)
    np.testing.assert_allclose(traj["chute.cds"][fill], CDS * tau**n, rtol=1e-12, atol=1e-12)
    t_peak, f_peak, a = _pflanz_peak(n, m)
    ts, fs = _peak(t, traj["chute.drag"])
    assert abs(fs / f_peak - 1.0) < 1e-4, (fs, f_peak, a)
    assert abs(ts / t_peak - 1.0) < 1e-4, (ts, t_peak, a)


@pytest.mark.validation
def test_peak_force_cases_cover_both_regimes():
    """The mass ratios above include peaks during the fill and at its end."""
    taus = [_pflanz_peak(n, m)[0] for n in (1, 2, 6) for m in (30.0, 400.0, 5000.0)]
    assert min(taus) < 0.5 and max(taus) == 1.0


@pytest.mark.validation
def test_infinite_mass_limit_gives_the_opening_force_coefficient():
    q_ls = 0.5 * RHO * V_LS**2
    law = simulate(
        _decel_run([CanopyStage("full", inflation=Inflation(n=2, fill_time=T_FILL))], 1e12)
    )
    assert abs(law["chute.drag"].max() / (q_ls * CDS) - 1.0) < 1e-8
    # a tabulated normalised curve with 40 % overshoot at tau = 0.8 (Ck = 1.4)
    curve = Inflation(
        law="table", fill_time=T_FILL, tau=(0, 0.5, 0.8, 1.0), cds_fraction=(0, 0.3, 1.4, 1.0)
    )
    tab = simulate(_decel_run([CanopyStage("full", inflation=curve)], 1e12))
    assert abs(tab["chute.drag"].max() / (q_ls * CDS) - 1.4) < 1e-8
    i = int(np.argmax(tab["chute.drag"]))
    assert abs(tab.time[i] - 0.8) < 1e-9
    np.testing.assert_allclose(
        tab["chute.fill_fraction"],
        np.interp(np.clip(tab.time, 0, 1), curve.tau, curve.cds_fraction),
        atol=1e-12,
    )


def _reefed_stages():
    return [
        CanopyStage("reef_1", cds=5.0, inflation=Inflation(n=2, fill_time=0.2)),
        CanopyStage("reef_2", cds=15.0, inflation=Inflation(n=1, fill_time=0.2), delay=0.5),
        CanopyStage(
            "full",
            inflation=Inflation(n=2, fill_distance=12.0),
            event=Event("speed", 40.0, "chute", -1),
        ),
    ]


def test_reefing_stages_and_disreef_times_are_exact():
    t_ls = 0.25
    run = _decel_run(
        _reefed_stages(), 200.0, t_end=3.0, cds_initial=0.5, line_stretch=Event("time", t_ls)
    )
    traj = simulate(run)
    assert traj.status.ok, traj.reason
    ev = {(e.event, e.target): e for e in traj.events}
    assert ev[("chute.line_stretch", "chute")].time == t_ls
    d1 = ev[("chute.disreef", "reef_2")]
    assert d1.time == t_ls + 0.5 and d1.value == 15.0
    d2 = ev[("chute.disreef", "full")]
    assert d2.value == CDS
    t = traj.time
    cds = traj["chute.cds"]
    stage = traj["chute.stage"]
    # before line stretch: the bag's drag area; each stage plateau: its drag area exactly
    assert np.all(cds[t < t_ls] == 0.5) and np.all(stage[t < t_ls] == 0)
    plateau1 = (t >= t_ls + 0.2) & (t < d1.time)
    assert plateau1.sum() > 100 and np.all(cds[plateau1] == 5.0) and np.all(stage[plateau1] == 1)
    plateau2 = (t >= d1.time + 0.2) & (t < d2.time)
    assert plateau2.sum() > 10 and np.all(cds[plateau2] == 15.0)
    # the last disreef: at the speed event (located), fill time = fill distance / V then
    i2 = int(np.searchsorted(t, d2.time))
    assert t[i2] == d2.time
    assert abs(traj["chute.speed"][i2] - 40.0) < 1e-6
    t_fill = 12.0 / traj["chute.speed"][i2]
    full = ev[("chute.inflated", "full")]
    assert abs(full.time - (d2.time + t_fill)) < 1e-12
    assert np.all(cds[t >= full.time] == CDS) and np.all(
        traj["chute.fill_fraction"][t >= full.time] == 1.0
    )
    # each inflation starts from the drag area the canopy had: continuous drag area
    assert np.max(np.abs(np.diff(cds))) < 1.0


def test_canopy_state_survives_phase_boundaries():
    """A phase boundary in the middle of an inflation changes nothing (the fill is
    the canopy's, not the phase's): same drag-area history."""
    stages = [CanopyStage("full", inflation=Inflation(n=2, fill_time=T_FILL))]
    one = simulate(_decel_run(stages, 30.0))
    two_phases = (
        Phase("a", end=Event("time", 0.4005)),
        Phase("b", end=Event("time", 2.0)),
    )
    two = simulate(_decel_run(stages, 30.0, phases=two_phases))
    assert two.status.ok
    common = np.isin(two.time, one.time)
    np.testing.assert_allclose(
        two["chute.cds"][common],
        np.interp(two.time[common], one.time, one["chute.cds"]),
        rtol=1e-12,
    )
    np.testing.assert_allclose(
        two["chute.speed"][common],
        one["chute.speed"][np.isin(one.time, two.time)],
        rtol=1e-10,
    )


def _bag_run(v_e=20.0, gap=0.5, l0=6.0, k=2e4, m_v=100.0, m_b=5.0, recontact=()):
    """Vehicle and bag in vacuum without gravity; the bag leaves at v_e along the
    vehicle's +x (local up); the line pays out slack until full stretch."""
    vehicle = Body(
        "vehicle",
        mass=m_v,
        inertia=inertia_tensor((10, 10, 10)),
        attach=(("mortar", (0.0, 0.0, 0.0)),),
    )
    bag = Body("bag", mass=m_b, dof=3, attach=(("apex", (0.0, 0.0, 0.0)),))
    line = Line("suspension", "vehicle.mortar", "bag.apex", l0=l0, k=k)
    system = System(
        VACUUM_SMALL,
        ConstantAtmosphere(0.0),
        (vehicle, bag),
        (line,),
        deployments=(Deployment("bag", "vehicle", v_e, (1.0, 0.0, 0.0)),),
        recontacts=tuple(recontact),
    )
    init = InitialState(
        bodies=(
            BodyInitial("vehicle", altitude=1000.0),
            BodyInitial("bag", relative_to="vehicle", offset_enu=(0.0, 0.0, gap)),
        )
    )
    return RunSpec(
        system, init, (Phase("deploy", end=Event("time", 1.0)),), t_max=2.0, dt=1e-4, output_dt=1e-4
    )


@pytest.mark.validation
def test_deployment_line_stretch_and_snatch_force():
    """Bag ejected at v_e: line stretch at (L0 - gap)/v_e; an undamped line then
    stops the relative motion like a spring: peak T = v_e sqrt(k mu), mu the reduced
    mass, at a quarter period pi/2 sqrt(mu/k) later; momentum is conserved."""
    v_e, gap, l0, k, m_v, m_b = 20.0, 0.5, 6.0, 2e4, 100.0, 5.0
    traj = simulate(_bag_run(v_e, gap, l0, k, m_v, m_b))
    assert traj.status.ok, traj.reason
    taut = traj.events_named("suspension.taut")[0]
    assert abs(taut.time - (l0 - gap) / v_e) < 1e-9
    mu = m_v * m_b / (m_v + m_b)
    T = traj["suspension.tension"]
    assert np.all(T[traj.time < taut.time] == 0.0)
    snatch = traj.time <= traj.events_named("suspension.slack")[0].time  # the first snatch
    assert abs(T[snatch].max() / (v_e * np.sqrt(k * mu)) - 1.0) < 1e-4
    t_peak = traj.time[int(np.argmax(T[snatch]))]
    assert abs(t_peak - taut.time - 0.5 * np.pi * np.sqrt(mu / k)) < 2e-4
    # paid-out line: grows with the separation, then stays at L0
    paid = traj["suspension.paid_out"]
    sep = traj["suspension.length"]
    before = traj.time < taut.time
    np.testing.assert_allclose(paid[before], sep[before], rtol=1e-12)
    assert np.all(paid[~before] == l0)
    p = sum(
        m * np.column_stack([traj[f"{b}.v_BN_N[{a}]"] for a in range(3)])
        for b, m in (("vehicle", m_v), ("bag", m_b))
    )
    np.testing.assert_allclose(p - p[0], 0.0, atol=1e-9 * m_b * v_e)


@pytest.mark.validation
def test_recontact_event_time():
    """After the snatch the undamped line throws the bodies back together: the
    recontact event (distance below 1 m) is logged at the time the closed form gives:
    separation s(t) = L0 - (v_e) (t - t_back) after the line goes slack again."""
    v_e, l0 = 20.0, 6.0
    traj = simulate(
        _bag_run(v_e=v_e, l0=l0, recontact=(Recontact("bag_recontact", "vehicle", "bag", 1.0),))
    )
    slack = traj.events_named("suspension.slack")[0]
    rec = traj.events_named("bag_recontact")
    assert len(rec) == 1 and rec[0].target == "vehicle-bag" and rec[0].value == 1.0
    # an elastic rebound reverses the relative velocity: closing at v_e from L0
    assert abs(rec[0].time - (slack.time + (l0 - 1.0) / v_e)) < 1e-6


@pytest.mark.parametrize(
    "inflation",
    [
        Inflation(n=2, fill_time=0.8),
        Inflation(n=1, fill_time=0.8),
        Inflation(law="table", fill_time=0.8, tau=(0, 0.5, 1.0), cds_fraction=(0, 0.3, 1.0)),
    ],
)
def test_fill_fraction_rate_is_the_derivative(inflation):
    """core.canopy.canopy_fill_fraction's rate (the added-mass hook) against a central
    difference of the fraction, inside the fill and after it (0)."""
    from posttraj.core.canopy import canopy_fill_fraction
    from posttraj.model.system import PhaseModel, build_params

    run = _decel_run([CanopyStage("full", inflation=inflation)], 10.0)
    pm = PhaseModel(run.system, canopy_state=(("chute", 1, 0.1, 0.8, 0.0),))
    P = build_params(pm)
    h = 1e-6
    for t in (0.2, 0.37, 0.55, 0.83, 1.2):
        frac, rate = canopy_fill_fraction(t, P, 0)
        fd = (canopy_fill_fraction(t + h, P, 0)[0] - canopy_fill_fraction(t - h, P, 0)[0]) / (2 * h)
        assert abs(rate - fd) < 1e-6, (t, rate, fd)
    assert canopy_fill_fraction(0.9, P, 0) == (
        1.0,
        pytest.approx(canopy_fill_fraction(0.9 - 1e-12, P, 0)[1], rel=1e-6),
    )


# --- added mass following the canopy stages (issue 13 item 1) -------------------------
MA_FULL = 80.0  # kg, given added mass of the full open canopy (3DOF: every direction)


def _reefed_added_mass_run(model="given", dt=1e-3):
    """Gravity-free horizontal deceleration of a 20 kg canopy with added mass through a
    reefed stage (n = 2 to 15 m^2 over 0.4 s), a disreef 1.0 s after the start (n = 1,
    to the full 50 m^2 over 0.5 s) and the full canopy."""
    stages = (
        CanopyStage("reef", cds=15.0, inflation=Inflation(n=2, fill_time=0.4)),
        CanopyStage("full", delay=1.0, inflation=Inflation(n=1, fill_time=0.5)),
    )
    kw = {"added_mass": MA_FULL} if model == "given" else {"inflated_diameter": 6.0}
    body = Body("chute", mass=20.0, dof=3, cd=1.0, sref=CDS, **kw)
    can = Canopy("chute", stages, cds_initial=0.5)
    system = System(VACUUM_SMALL, ConstantAtmosphere(RHO), (body,), canopies=(can,))
    init = InitialState(bodies=(BodyInitial("chute", altitude=1000.0, velocity_enu=(V_LS, 0, 0)),))
    phases = (Phase("decel", end=Event("time", 3.0)),)
    return RunSpec(system, init, phases, t_max=4.0, dt=dt, output_dt=0.01)


def _stage_cds(t):
    """The reference drag-area history CdS(t) [m^2] of the run above, written out."""
    if t <= 0.4:
        return 0.5 + (15.0 - 0.5) * (t / 0.4) ** 2
    if t <= 1.0:
        return 15.0
    if t <= 1.5:
        return 15.0 + (CDS - 15.0) * (t - 1.0) / 0.5
    return CDS


@pytest.mark.validation
def test_added_mass_follows_the_reefed_stages():
    """m_a(t) = m_a_full (CdS(t)/CdS_full)^(3/2) (inflated volume ~ projected area^1.5)
    through line stretch, reefed inflation, disreef and full open; the velocity obeys the
    momentum form d((m + m_a) V)/dt = -1/2 rho V^2 CdS, whose solution is the quadrature
    1/p(t) = 1/p(0) + int_0^t 1/2 rho CdS / (m + m_a)^2 dt' (p = (m + m_a) V), evaluated
    with scipy's quad at its kinks (independent of the engine's expanded form)."""
    from scipy.integrate import quad

    traj = simulate(_reefed_added_mass_run())
    assert traj.status.ok, traj.reason
    t = traj.time
    cds = np.array([_stage_cds(x) for x in t])
    np.testing.assert_allclose(traj["chute.cds"], cds, rtol=1e-12, atol=1e-12)
    m_a = MA_FULL * (cds / CDS) ** 1.5
    np.testing.assert_allclose(traj["chute.added_mass_axial"], m_a, rtol=1e-12, atol=1e-12)
    m = 20.0

    def integrand(x):
        c = _stage_cds(x)
        return 0.5 * RHO * c / (m + MA_FULL * (c / CDS) ** 1.5) ** 2

    p0 = (m + MA_FULL * (0.5 / CDS) ** 1.5) * V_LS
    kinks = [0.4, 1.0, 1.5]
    inv_p = np.empty_like(t)
    for j, x in enumerate(t):
        pts = [k for k in kinks if k < x]
        inv_p[j] = 1.0 / p0 + quad(integrand, 0.0, x, points=pts or None, epsabs=0, epsrel=1e-13)[0]
    v_ref = 1.0 / (inv_p * (m + m_a))
    # measured 6.3e-11 at dt = 1 ms; with the left-limit rate of d(m_a)/dt kept into the
    # step after each end of fill (the kinks), the error was 4.6e-4 (first order in dt)
    np.testing.assert_allclose(traj["chute.speed"], v_ref, rtol=1e-8)
    # the added mass matters here: without it the velocity would differ by far more
    inv_v0 = np.array(
        [
            1.0 / V_LS
            + quad(
                lambda x: 0.5 * RHO * _stage_cds(x) / m,
                0,
                x,
                points=[k for k in kinks if k < x] or None,
            )[0]
            for x in t[::50]
        ]
    )
    assert np.max(np.abs(traj["chute.speed"][::50] * inv_v0 - 1.0)) > 0.1


@pytest.mark.validation
def test_geometry_added_mass_follows_the_stages():
    """From geometry, m_a = k rho (pi/6) D^3 with D = D_full sqrt(CdS/CdS_full) at every row."""
    traj = simulate(_reefed_added_mass_run("geometry"))
    assert traj.status.ok, traj.reason
    frac = np.array([_stage_cds(x) for x in traj.time]) / CDS
    want = 2.0 / np.pi * RHO * np.pi / 6.0 * (6.0 * np.sqrt(frac)) ** 3
    np.testing.assert_allclose(traj["chute.added_mass_axial"], want, rtol=1e-12)


def test_instant_stage_with_added_mass_is_refused():
    import dataclasses as dc

    run = _reefed_added_mass_run()
    can = run.system.canopies[0]
    st = dc.replace(can.stages[1], inflation=Inflation(law="instant"))
    system = dc.replace(run.system, canopies=(dc.replace(can, stages=(can.stages[0], st)),))
    with pytest.raises(ValueError, match="instant stage would change the added mass"):
        simulate(dc.replace(run, system=system))


def test_a_fill_distance_stage_started_at_rest_is_said_never_to_fill():
    """A constant-fill-distance stage takes t_fill = n_fill D0 / V at its start: started
    at zero air speed that is infinite, and the canopy never filled, in silence (a run
    OK with the drag area of the bag)."""
    stage = CanopyStage("full", inflation=Inflation(n=2, fill_distance=12.0))
    run = _decel_run([stage], 50.0, t_end=0.5, cds_initial=0.5, dt=1e-2)
    rest = InitialState(bodies=(BodyInitial("chute", altitude=1000.0, velocity_enu=(0, 0, 0)),))
    traj = simulate(dataclasses.replace(run, initial=rest))
    (warning,) = traj.warnings
    assert "stage 'full' of canopy 'chute' started at t = 0.000000 s at zero" in warning
    assert "never filled" in warning
    assert np.all(np.asarray(traj.columns["chute.cds"]) == 0.5)  # the bag's drag area
    moving = simulate(run)
    assert moving.warnings == () and moving.columns["chute.cds"][-1] > 0.5


NEVER = """$run  t_max = 10.0, dt = 0.002, output_dt = 0.05  $end
$planet  mu = 3.986004418e14, r_equator = 6378137.0  $end
$atmosphere  model = 'constant', density = 1.0  $end
$body  name = 'main', dof = 3, mass = 20.0, shape = 'canopy', cd = 0.8, sref = 100.0,
       attach = 'riser', 0, 0, 0  $end
$body  name = 'veh', dof = 3, mass = 200.0, cd = 0.0, attach = 'a', 0, 0, 0  $end
$line  name = 'riser', from = 'main.riser', to = 'veh.a', l0 = 10.0, k = 5.0e4, c = 500.0  $end
$canopy  body = 'main', STRETCH, cds_initial = 1.0  $end
$stage  canopy = 'main', name = 'reefed', cds = 20.0, n = 2, fill_time = 0.5  $end
$stage  canopy = 'main', name = 'full', disreef = 'altitude', target = 'veh', value = 3500.0,
        direction = 'rising', n = 2, fill_time = 1.0  $end
$initial  body = 'veh', altitude = 3000.0, velocity_enu = 0, 0, -40  $end
$initial  body = 'main', relative_to = 'veh', offset_enu = 0, 0, 9.99, velocity_enu = 0, 0, -40  $end
$phase  name = 'p', end = 'time', value = 1.0  $end
"""


@pytest.mark.parametrize(
    "stretch, warning",
    [
        (  # a disreef event that never comes: the canopy landed reefed, the run said OK
            "stretch_line = 'riser'",
            "canopy 'main' ended the run in stage 'reefed' (1 of 2): stage 'full' never "
            "started (at its altitude of 'veh' rising through 3500.0 m)",
        ),
        (
            "stretch_time = 5.0",
            "canopy 'main' never reached line stretch (at t = 5.0 s): it flew the whole run "
            "at its cds_initial",
        ),
    ],
)
def test_a_run_that_ends_before_its_canopy_opens_says_so(stretch, warning):
    from posttraj.deck.load import loads_deck

    traj = simulate(loads_deck(NEVER.replace("STRETCH", stretch)).run)
    assert traj.status.ok and warning in traj.warnings, traj.warnings
