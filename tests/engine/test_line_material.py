"""Line materials: EA and load-strain tables, checked against what they must reproduce.

References
----------
* A massless line with no damping carries T = T_load(strain) at every instant, so a slow
  pull through an equilibrium point must put every output row on the table's
  piecewise-linear curve, and extrapolating each segment's rows to its end nodes must
  give the table's loads (the table is the outside reference here).
* Energy conservation: with no air and (practically) no gravity, the kinetic energy the
  bodies lose equals the work absorbed by the lines, L0 * int T d(strain).
* A linear material (EA) is the K line with K = EA / L0, to the bit.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from posttraj.core.params import LF_K, LF_MODEL, MAT_LINEAR, MAT_TABLE
from posttraj.deck.errors import DeckError
from posttraj.deck.load import load_deck, loads_deck
from posttraj.deck.writer import runspec_to_deck
from posttraj.executive.run import simulate
from posttraj.model.paths import PathError, set_system_value
from posttraj.model.spec import Body, BodyInitial, Confluence, Line, LineMaterial, System

from .helpers import NO_AIR, VACUUM_SMALL, params_of, time_run

REPO = Path(__file__).resolve().parents[2]
# an illustrative nylon-like curve: soft at first, stiffening (strain [-], load [N])
NYLON_STRAIN = (0.0, 0.02, 0.05, 0.10, 0.15, 0.20, 0.25)
NYLON_LOAD = (0.0, 400.0, 1200.0, 3000.0, 5200.0, 7800.0, 11000.0)
NYLON = LineMaterial(strain=NYLON_STRAIN, load=NYLON_LOAD)


def _pull(material, l0=5.0, v0=0.05, mass=1e8, t_end=60.0, dt=0.01):
    """anchor --line_a-- knot (equilibrium point) --line_b-- puller, the puller leaving
    at v0 along local up with both lines straight at free length."""
    anchor = Body("anchor", mass=1e12, dof=3, attach=(("p", (0.0, 0.0, 0.0)),))
    puller = Body("puller", mass=mass, dof=3, attach=(("p", (0.0, 0.0, 0.0)),))
    lines = (
        Line("line_a", "anchor.p", "knot", l0, material=material),
        Line("line_b", "knot", "puller.p", l0, material=material),
    )
    system = System(VACUUM_SMALL, NO_AIR, (anchor, puller), lines, (Confluence("knot"),))
    init = (
        BodyInitial("anchor", altitude=5.0),
        BodyInitial(
            "puller", relative_to="anchor", offset_enu=(0.0, 0.0, 2 * l0), velocity_enu=(0, 0, v0)
        ),
    )
    return simulate(time_run(system, init, t_end, dt))


def test_slow_pull_reproduces_the_load_strain_table():
    traj = _pull(NYLON)
    cols = traj.columns
    strain, tension = cols["line_b.strain"], cols["line_b.tension"]
    assert strain.max() > NYLON_STRAIN[-1]  # the pull covers the whole table
    # the equilibrium point shares the load: both lines carry the same tension
    np.testing.assert_allclose(cols["line_a.tension"], tension, rtol=0, atol=2e-6)
    # every row on the curve
    on = (strain > 0) & (strain <= NYLON_STRAIN[-1])
    np.testing.assert_allclose(
        tension[on], np.interp(strain[on], NYLON_STRAIN, NYLON_LOAD), rtol=1e-9, atol=1e-6
    )
    # beyond the table the last segment is extended
    past = strain > NYLON_STRAIN[-1]
    assert past.sum() > 20
    last_slope = (NYLON_LOAD[-1] - NYLON_LOAD[-2]) / (NYLON_STRAIN[-1] - NYLON_STRAIN[-2])
    np.testing.assert_allclose(
        tension[past], NYLON_LOAD[-1] + last_slope * (strain[past] - NYLON_STRAIN[-1]), rtol=1e-9
    )
    # each segment's rows, extrapolated to its end nodes, give the table's loads
    for i in range(len(NYLON_STRAIN) - 1):
        e0, e1 = NYLON_STRAIN[i], NYLON_STRAIN[i + 1]
        sel = np.flatnonzero((strain > e0 + 1e-4) & (strain < e1 - 1e-4))
        assert len(sel) > 20
        fit = np.polyfit(strain[sel], tension[sel], 1)
        assert np.polyval(fit, e0) == pytest.approx(NYLON_LOAD[i], rel=1e-8, abs=1e-6)
        assert np.polyval(fit, e1) == pytest.approx(NYLON_LOAD[i + 1], rel=1e-8)


def test_energy_column_is_the_work_absorbed():
    """Puller's kinetic energy lost = sum of the line energies; the energy column is
    L0 * int T d(strain) (also the trapezoidal int T dL of the rows)."""
    l0, v0, mass = 5.0, 0.05, 1e8
    traj = _pull(NYLON, l0=l0, v0=v0, mass=mass, t_end=40.0)
    cols = traj.columns
    v = np.sqrt(sum(cols[f"puller.v_BN_N[{a}]"] ** 2 for a in range(3)))
    va = np.sqrt(sum(cols[f"anchor.v_BN_N[{a}]"] ** 2 for a in range(3)))
    ke = 0.5 * mass * v**2 + 0.5 * 1e12 * va**2
    absorbed = cols["line_a.energy"] + cols["line_b.energy"]
    assert absorbed[-1] > 5e3
    np.testing.assert_allclose(ke[0] - ke, absorbed, rtol=0, atol=1e-6 * absorbed[-1])
    work = np.concatenate(
        [
            [0.0],
            np.cumsum(
                np.diff(cols["line_b.length"])
                * 0.5
                * (cols["line_b.tension"][1:] + cols["line_b.tension"][:-1])
            ),
        ]
    )
    np.testing.assert_allclose(cols["line_b.energy"], work, rtol=0, atol=1e-4 * absorbed[-1])


def test_linear_material_is_the_k_line_bit_for_bit():
    deck = load_deck(REPO / "decks/case2_equilibrium.deck")
    run = dataclasses.replace(
        deck.run, phases=(dataclasses.replace(deck.run.phases[0], end=deck.run.phases[0].end),)
    )
    run = dataclasses.replace(run, t_max=3.0)
    lines_k, lines_ea = [], []
    for ln in run.system.lines:
        ea = ln.k * ln.l0 * 1.37  # a different stiffness from the deck's, on purpose
        lines_k.append(dataclasses.replace(ln, k=ea / ln.l0))
        lines_ea.append(dataclasses.replace(ln, k=0.0, material=LineMaterial(ea=ea)))
    runs = [
        dataclasses.replace(run, system=dataclasses.replace(run.system, lines=tuple(ls)))
        for ls in (lines_k, lines_ea)
    ]
    P = params_of(runs[1].system)
    assert np.all(P.line_f[:, LF_MODEL] == MAT_LINEAR)
    a, b = simulate(runs[0]), simulate(runs[1])
    assert a.status == b.status and len(a.columns["time"]) > 100
    for name, col in a.columns.items():
        assert np.array_equal(col, b.columns[name], equal_nan=col.dtype.kind == "f"), name


def test_ea_stiffness_follows_a_changed_l0(case2_ea_text):
    run = loads_deck(case2_ea_text).run
    P = params_of(run.system)
    riser = run.system.lines[0]
    assert P.line_f[0, LF_K] == 2.0e5 / riser.l0
    run2 = loads_deck(case2_ea_text, overrides=[f"{riser.name}.l0=2.5"]).run
    assert params_of(run2.system).line_f[0, LF_K] == 2.0e5 / 2.5
    # and a dispersed EA is a value path, also for a phase's set
    run3 = loads_deck(case2_ea_text, overrides=[f"{riser.name}.material.ea=3e5"]).run
    assert params_of(run3.system).line_f[0, LF_K] == 3.0e5 / riser.l0
    changed = set_system_value(run.system, f"{riser.name}.material.ea", 4e5)
    assert params_of(changed).line_f[0, LF_K] == 4.0e5 / riser.l0
    with pytest.raises(PathError, match="has a material, which replaces k"):
        set_system_value(run.system, f"{riser.name}.k", 4e5)


@pytest.fixture
def case2_text() -> str:
    return (REPO / "decks/case2_equilibrium.deck").read_text()


@pytest.fixture
def case2_ea_text(case2_text) -> str:
    import re

    first = re.search(r"k = [0-9.eE+]+", case2_text)
    return case2_text[: first.start()] + "ea = 2.0e5" + case2_text[first.end() :]


def test_deck_table_material_inline_and_from_csv(case2_text, tmp_path):
    import re

    first = re.search(r"k = [0-9.eE+]+", case2_text)
    inline = (
        case2_text[: first.start()]
        + "strain = 0.0, 0.02, 0.05, load = 0.0, 400.0, 1500.0"
        + case2_text[first.end() :]
    )
    run = loads_deck(inline).run
    assert run.system.lines[0].material == LineMaterial(
        strain=(0.0, 0.02, 0.05), load=(0.0, 400.0, 1500.0)
    )
    assert params_of(run.system).line_f[0, LF_MODEL] == MAT_TABLE
    assert loads_deck(runspec_to_deck(run)).run.system == run.system  # writer round trip
    (tmp_path / "nylon.csv").write_text("# illustrative\nstrain,load\n0,0\n0.02,400\n0.05,1500\n")
    from_file = (
        case2_text[: first.start()] + "material_file = 'nylon.csv'" + case2_text[first.end() :]
    )
    run_f = loads_deck(from_file, base_dir=tmp_path).run
    assert run_f.system.lines[0].material == run.system.lines[0].material


def test_deck_material_errors_are_located(case2_text):
    import re

    first = re.search(r"k = [0-9.eE+]+", case2_text)
    both = case2_text[: first.end()] + ", ea = 1e5" + case2_text[first.end() :]
    with pytest.raises(DeckError, match="give one of k, ea") as err:
        loads_deck(both)
    assert f":{case2_text[: first.start()].count(chr(10)) + 1}:" in str(err.value)
    bad = (
        case2_text[: first.start()]
        + "strain = 0.0, 0.02, 0.05, load = 0.0, 400.0, 300.0"
        + case2_text[first.end() :]
    )
    with pytest.raises(DeckError, match="loads must not decrease"):
        loads_deck(bad)
    lossy_k = case2_text[: first.end()] + ", loss_factor = 0.3" + case2_text[first.end() :]
    with pytest.raises(DeckError, match="needs a line material"):
        loads_deck(lossy_k)


@pytest.mark.parametrize(
    "table, key, value",
    [
        ("strain = 0.0, 0.05, 0.02, load = 0.0, 400.0, 1500.0", "strain", "0.02"),  # not rising
        ("strain = 0.01, 0.02, 0.05, load = 0.0, 400.0, 1500.0", "strain", "0.01"),  # not from 0
        ("strain = 0.0, 0.02, 0.05, load = 0.0, 400.0, 300.0", "load", "300.0"),  # a load falls
    ],
)
def test_a_table_problem_is_located_at_the_column_it_is_about(case2_text, table, key, value):
    """'strains must be strictly increasing' pointed at the load column; the problem is
    now located at the value at fault, among its own key's values."""
    import re

    first = re.search(r"k = [0-9.eE+]+", case2_text)
    text = case2_text[: first.start()] + table + case2_text[first.end() :]
    with pytest.raises(DeckError) as err:
        loads_deck(text, source="bad.deck")
    row = text[: first.start()].count("\n") + 1
    line = text.splitlines()[row - 1]
    col = line.index(value, line.index(f"{key} = ")) + 1
    assert f"bad.deck:{row}:{col}:" in str(err.value), str(err.value)
