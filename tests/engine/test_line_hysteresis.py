"""Line hysteresis: the unloading law, checked by independent quadrature.

References
----------
* The loop area of a load-unload cycle to the peak strain e_m is
  L0 (int_0^e_m T_load de - int_0^e_m T_unload de); with a loss factor eta the law is
  built so that this is eta L0 int_0^e_m T_load de.  Here both integrals are computed by
  scipy's adaptive quadrature of the tension law itself, independently of the closed
  forms the energy column uses.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import quad

from posttraj.core.confluence import elastic_tension, line_energy
from posttraj.deck.errors import DeckError
from posttraj.deck.load import loads_deck
from posttraj.deck.writer import runspec_to_deck
from posttraj.model.spec import Line, LineMaterial
from posttraj.model.system import line_rows

NYLON_STRAIN = (0.0, 0.02, 0.05, 0.10, 0.15, 0.20, 0.25)
NYLON_LOAD = (0.0, 400.0, 1200.0, 3000.0, 5200.0, 7800.0, 11000.0)
L0 = 5.0
REPO = Path(__file__).resolve().parents[2]


def _row(material):
    return np.ascontiguousarray(line_rows([Line("x", "a.p", "b.p", L0, material=material)])[0])


LOSSY = LineMaterial(strain=NYLON_STRAIN, load=NYLON_LOAD, loss_factor=0.3)
# a measured unloading curve from its own peak (0.20, 7000 N), with 0.03 permanent set
UNLOAD = LineMaterial(
    strain=NYLON_STRAIN,
    load=NYLON_LOAD,
    unload_strain=(0.03, 0.08, 0.14, 0.20),
    unload_load=(0.0, 900.0, 3200.0, 7000.0),
)


def _quad(f, a, b, nodes=()):
    pts = [p for p in nodes if a < p < b]
    return quad(f, a, b, points=pts or None, limit=200, epsabs=0.0, epsrel=1e-12)[0]


@pytest.mark.parametrize("peak", [0.013, 0.05, 0.137, 0.25, 0.31])
def test_loss_factor_cycle_loses_eta_of_the_loading_work(peak):
    lf = _row(LOSSY)
    loading = _quad(lambda e: elastic_tension(e, lf, 0.0)[0], 0.0, peak, NYLON_STRAIN)
    unloading = _quad(lambda e: elastic_tension(e, lf, peak)[0], 0.0, peak, NYLON_STRAIN)
    assert (loading - unloading) == pytest.approx(0.3 * loading, rel=1e-9)
    # the energy column: dissipated energy left after unloading, and elastic energy at the peak
    assert line_energy(0.0, L0, 0.0, lf, peak) == pytest.approx(L0 * (loading - unloading), 1e-9)
    assert line_energy(peak * L0, L0, 0.0, lf, peak) == pytest.approx(L0 * loading, rel=1e-12)


@pytest.mark.parametrize("peak", [0.05, 0.137, 0.25])
def test_unloading_curve_is_scaled_to_the_peak(peak):
    lf = _row(UNLOAD)
    t_m = float(np.interp(peak, NYLON_STRAIN, NYLON_LOAD))
    # the measured curve, scaled so that its peak (0.20, 7000) lands on (peak, T_load(peak))
    for u in (0.1, 0.15, 0.3, 0.55, 0.8, 0.99):
        want = t_m * max(0.0, np.interp(u * 0.20, UNLOAD.unload_strain, UNLOAD.unload_load)) / 7000
        got = elastic_tension(u * peak, lf, peak)[0]
        assert got == pytest.approx(want, rel=1e-12, abs=1e-9)
    loading = _quad(lambda e: elastic_tension(e, lf, 0.0)[0], 0.0, peak, NYLON_STRAIN)
    unl_nodes = [x * peak / 0.20 for x in UNLOAD.unload_strain]
    unloading = _quad(lambda e: elastic_tension(e, lf, peak)[0], 0.0, peak, unl_nodes)
    assert line_energy(0.0, L0, 0.0, lf, peak) == pytest.approx(L0 * (loading - unloading), 1e-9)


@pytest.mark.parametrize("material", [LOSSY, UNLOAD], ids=["loss_factor", "unload_curve"])
def test_tension_is_continuous_and_rising_for_newton(material):
    """T(strain) continuous at the peak (the branch switch) and non-decreasing below it;
    dT/dstrain matches a central difference away from nodes."""
    lf = _row(material)
    peak = 0.137
    below = elastic_tension(peak * (1 - 1e-12), lf, peak)[0]
    above = elastic_tension(peak * (1 + 1e-12), lf, peak)[0]
    assert below == pytest.approx(above, rel=1e-9)
    e = np.linspace(1e-4, peak, 400)
    T = np.array([elastic_tension(x, lf, peak)[0] for x in e])
    assert np.all(np.diff(T) >= 0.0)
    for x in (0.061, 0.097, 0.121):
        h = 1e-7
        fd = (elastic_tension(x + h, lf, peak)[0] - elastic_tension(x - h, lf, peak)[0]) / (2 * h)
        assert elastic_tension(x, lf, peak)[1] == pytest.approx(fd, rel=1e-5)


def _bounce(material, v0=2.0, mass=1000.0, t_end=6.0, dt=1e-3):
    """anchor --line_a-- knot (equilibrium point) --line_b-- puller: the puller leaves at
    v0, both lines load to a peak, throw it back and go slack: one hysteresis cycle."""
    from posttraj.executive.run import simulate
    from posttraj.model.spec import Body, BodyInitial, Confluence, System

    from .helpers import NO_AIR, VACUUM_SMALL, time_run

    anchor = Body("anchor", mass=1e12, dof=3, attach=(("p", (0.0, 0.0, 0.0)),))
    puller = Body("puller", mass=mass, dof=3, attach=(("p", (0.0, 0.0, 0.0)),))
    lines = (
        Line("line_a", "anchor.p", "knot", L0, material=material),
        Line("line_b", "knot", "puller.p", L0, material=material),
    )
    system = System(VACUUM_SMALL, NO_AIR, (anchor, puller), lines, (Confluence("knot"),))
    init = (
        BodyInitial("anchor", altitude=5.0),
        BodyInitial(
            "puller", relative_to="anchor", offset_enu=(0.0, 0.0, 2 * L0), velocity_enu=(0, 0, v0)
        ),
    )
    return simulate(time_run(system, init, t_end, dt))


@pytest.mark.parametrize("material", [LOSSY, UNLOAD], ids=["loss_factor", "unload_curve"])
def test_energy_lost_in_a_cycle_is_the_loop_area(material):
    """Kinetic energy the puller loses over one load-unload cycle = the loop area of the
    two lines at the peak strain reached (independent quadrature)."""
    traj = _bounce(material)
    cols = traj.columns
    v = cols["puller.v_BN_N[0]"], cols["puller.v_BN_N[1]"], cols["puller.v_BN_N[2]"]
    ke = 0.5 * 1000.0 * (v[0] ** 2 + v[1] ** 2 + v[2] ** 2)
    strain = cols["line_b.strain"]
    assert strain[-1] < 0.0 and cols["line_b.tension"][-1] == 0.0  # slack again at the end
    peak = float(strain.max())
    lf = _row(material)
    unl_nodes = NYLON_STRAIN + tuple(peak * x / 0.20 for x in material.unload_strain)
    loading = _quad(lambda e: elastic_tension(e, lf, 0.0)[0], 0.0, peak, NYLON_STRAIN)
    unloading = _quad(lambda e: elastic_tension(e, lf, peak)[0], 0.0, peak, unl_nodes)
    loop = 2 * L0 * (loading - unloading)
    lost = ke[0] - ke[-1]
    assert loop > 0.1 * ke[0]  # a real loss, not a rounding effect
    assert lost == pytest.approx(loop, rel=1e-4)  # the issue asks 1 %; measured 1e-9 / 1.3e-7
    # the energy columns hold the dissipated energy once the lines are slack
    absorbed = cols["line_a.energy"][-1] + cols["line_b.energy"][-1]
    assert absorbed == pytest.approx(lost, rel=1e-4)
    # the memory column: the peak strain, monotone, reached once and then held
    peak_col = cols["line_b.peak_strain"]
    assert np.all(np.diff(peak_col) >= 0.0) and peak_col[-1] == pytest.approx(peak, rel=1e-6)


def test_deck_hysteresis_keys_round_trip():
    text = (REPO / "decks/case2_equilibrium.deck").read_text()
    first = re.search(r"k = [0-9.eE+]+", text)
    lossy = text[: first.start()] + "ea = 2e5, loss_factor = 0.25" + text[first.end() :]
    run = loads_deck(lossy).run
    assert run.system.lines[0].material == LineMaterial(ea=2e5, loss_factor=0.25)
    assert loads_deck(runspec_to_deck(run)).run.system == run.system
    curve = (
        text[: first.start()]
        + "strain = 0, 0.1, load = 0, 2e4, unload_strain = 0.02, 0.1, unload_load = 0, 2e4"
        + text[first.end() :]
    )
    run = loads_deck(curve).run
    assert run.system.lines[0].material.unload_strain == (0.02, 0.1)
    assert loads_deck(runspec_to_deck(run)).run.system == run.system
    both = (
        text[: first.start()]
        + "ea = 2e5, loss_factor = 0.25, unload_strain = 0, 0.1, unload_load = 0, 1"
        + text[first.end() :]
    )
    with pytest.raises(DeckError, match="loss_factor or an unloading curve"):
        loads_deck(both)


def test_an_unloading_curve_above_the_loading_curve_is_refused():
    """Unloading on a curve that rises faster than the loading one returns more work than
    the loading took: a bounce on such a line gained 80 % kinetic energy per cycle and
    ended OK.  The check refuses it (the second law); a measured curve passes."""
    from posttraj.model.checks import material_problems

    bad = LineMaterial(
        strain=NYLON_STRAIN,
        load=NYLON_LOAD,
        unload_strain=(0.0, 0.02, 0.20),
        unload_load=(0.0, 6300.0, 7000.0),
    )
    (problem,) = material_problems(Line("x", "a.p", "b.p", L0, material=bad))
    assert problem[0] == "unload_load" and "energy from nowhere" in problem[1]
    # independent: the quadrature of a cycle to the table's end returns more than it took
    lf, peak = _row(bad), 0.25
    load_fn = lambda e: float(np.interp(e, NYLON_STRAIN, NYLON_LOAD))  # noqa: E731
    loading = _quad(load_fn, 0.0, peak, NYLON_STRAIN)
    unloading = _quad(lambda e: elastic_tension(e, lf, peak)[0], 0.0, peak, (0.02 * 1.25,))
    assert unloading > loading
    assert material_problems(Line("x", "a.p", "b.p", L0, material=UNLOAD)) == []
    assert material_problems(Line("x", "a.p", "b.p", L0, material=LOSSY)) == []
    linear = LineMaterial(ea=1e5, unload_strain=(0.0, 1.0), unload_load=(0.0, 1.0))
    assert material_problems(Line("x", "a.p", "b.p", L0, material=linear)) == []  # no loss
