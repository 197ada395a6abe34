"""``posttraj check`` refuses a phase whose fixed RK4 step lies outside the integrator's
stability region for the model's stiffest line mode, and an initial state that already
loads a line beyond 100 x the system weight (issue 10, item 3).

References: RK4's stability polynomial R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24; its region
reaches z = -2.7853 on the real axis and 2 sqrt(2) on the imaginary axis (Hairer & Wanner,
*Solving ODEs II*, Sec. IV.2, Fig. 2.1).  The undamped 1-DOF oscillator m x'' + k x = 0 has
eigenvalues +-i sqrt(k/m).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from deck_helpers import DECKS

from posttraj.deck.errors import DeckError
from posttraj.deck.load import load_deck
from posttraj.model.stability import rk4_stable_step

STIFF = [f"{n}.k={k}" for n, k in (("single_riser", 6e6), ("riser_1", 4.7e6))] + [
    f"riser_{i}.k=4.7e6" for i in (2, 3)
]


def _refusal(deck, overrides):
    with pytest.raises(DeckError) as info:
        load_deck(DECKS / deck, overrides)
    return str(info.value)


def test_rk4_stability_limits_on_the_axes():
    assert rk4_stable_step(1j) == pytest.approx(2 * math.sqrt(2), rel=1e-9)
    assert rk4_stable_step(-1.0) == pytest.approx(2.785293563405282, rel=1e-9)
    # and a real RK4 run of x'' = -omega^2 x is bounded just below the limit, grows above it
    omega = 50.0
    h_max = rk4_stable_step(1j * omega)

    def amplitude(h, n=2000):
        a = np.array([[0.0, 1.0], [-(omega**2), 0.0]])
        y = np.array([1.0, 0.0])
        for _ in range(n):
            k1 = a @ y
            k2 = a @ (y + h / 2 * k1)
            k3 = a @ (y + h / 2 * k2)
            k4 = a @ (y + h * k3)
            y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return abs(y[0]) + abs(y[1]) / omega

    assert amplitude(0.99 * h_max) < 1.01
    assert amplitude(1.01 * h_max) > 2.0


def test_stiff_risers_at_the_default_step_are_refused_with_the_largest_stable_dt():
    """Issue 10: case 3 with every K x 100 at RK4 dt 0.01 ended COMPLETED with 8297 N
    (630 N converged).  Series stiffness 6e6 | 3 x 4.7e6 against the chute's 7.8 kg reduced
    mass (8 m lever arm): omega ~ 733 rad/s, so dt <= 2.83 / 733 ~ 0.0039 s."""
    msg = _refusal("case3_equilibrium.deck", STIFF)
    assert "outside RK4's stability region" in msg and "single_riser" in msg
    h = float(msg.split("largest stable dt is ")[1].split(" s")[0])
    assert 0.0030 < h < 0.0045
    assert "case3_equilibrium.deck:" in msg  # located at the deck's dt
    load_deck(DECKS / "case3_equilibrium.deck", [*STIFF, f"run.dt={0.9 * h}"])  # accepted


def test_point_mass_at_the_equilibrium_point_step_is_refused():
    """The paper's 1 kg confluence on 2.01e5 N/m of lines (omega 448 rad/s, damping ratio
    2.24: real eigenvalues, the stiffer -1900 1/s) needs dt <= 2.785 / 1900 ~ 1.5e-3 s."""
    msg = _refusal("case2_pointmass.deck", ["run.dt=0.01"])
    assert "point-mass confluence 'confluence'" in msg
    lam = (-2010.0 - math.sqrt(2010.0**2 - 4 * 2.01e5)) / 2  # m = 1 kg, c = 2010, k = 2.01e5
    h = float(msg.split("largest stable dt is ")[1].split(" s")[0])
    assert h == pytest.approx(2.785293563405282 / abs(lam), rel=2e-3)
    load_deck(DECKS / "case2_pointmass.deck")  # its own dt = 1e-4 s passes


@pytest.mark.parametrize("deck", sorted(DECKS.glob("*.deck")), ids=lambda p: p.stem)
def test_bundled_decks_pass_the_guards(deck):
    load_deck(deck)


def test_canopy_placed_20_m_too_far_is_refused_with_the_line_and_stretch():
    msg = _refusal("case2_equilibrium.deck", ["initial.parachute.offset_enu=0,0,31.333415"])
    assert "single_riser" in msg and "19.79" in msg and "100 x the system weight" in msg
    load_deck(DECKS / "case2_equilibrium.deck", ["initial.parachute.offset_enu=0,0,11.4"])


def test_damping_rate_is_a_solver_key(tmp_path):
    """``$solver damping_rate = 'backward_difference'`` selects the paper's scheme by name;
    an unknown name is a located error."""
    text = (DECKS / "case2_equilibrium.deck").read_text()
    deck = tmp_path / "paper_rate.deck"
    deck.write_text(text + "\n$solver  damping_rate = 'backward_difference'  $end\n")
    assert load_deck(deck).run.system.solver.damping_rate == "backward_difference"
    assert load_deck(DECKS / "case2_equilibrium.deck").run.system.solver.damping_rate == "bdf2"
    deck.write_text(text + "\n$solver  damping_rate = 'bdf3'  $end\n")
    with pytest.raises(DeckError) as info:
        load_deck(deck)
    assert "paper_rate.deck:" in str(info.value) and "damping_rate" in str(info.value)


def _material_deck(tmp_path, factor=100.0, extra=""):
    """case3_equilibrium.deck with every line given by EA = factor x K x L0 (so K is
    factor x the deck's) instead of k, plus ``extra`` keys on every line."""
    text = (DECKS / "case3_equilibrium.deck").read_text()
    for k, l0 in ((60000.0, 1.832), (47000.0, 0.71524)):
        text = text.replace(f"k = {k}", f"ea = {factor * k * l0!r}{extra}")
    deck = tmp_path / "case3_ea.deck"
    deck.write_text(text)
    return deck


def test_lines_given_by_a_material_are_in_the_stability_estimate(tmp_path):
    """A line with a material (EA, or a load-strain table) has k = 0 in the model: the
    estimate left such lines out, so case 3 with EA lines 100 x stiff passed `check` at dt
    0.01 s (and stopped NUMERICAL_INSTABILITY at run time).  Now the same refusal and
    largest stable dt as the k lines, and a hysteretic line's stiffer unloading branch
    (loss factor eta: (1 + eta) / (1 - eta) x K for a linear material) refuses a dt the
    loading curve alone allows (at 0.0035 s with eta = 0.5 the run ends COMPLETED with a
    single-riser peak of 570 N; 731 N converged)."""
    with pytest.raises(DeckError) as info:
        load_deck(_material_deck(tmp_path))
    msg = str(info.value)
    assert "outside RK4's stability region" in msg and "single_riser" in msg
    h = float(msg.split("largest stable dt is ")[1].split(" s")[0])
    assert h == float(_refusal("case3_equilibrium.deck", STIFF).split("dt is ")[1].split(" s")[0])
    load_deck(_material_deck(tmp_path), [f"run.dt={0.9 * h}"])  # accepted
    with pytest.raises(DeckError, match="outside RK4's stability region"):
        load_deck(_material_deck(tmp_path, extra=", loss_factor = 0.5"), [f"run.dt={0.9 * h}"])
    # a table's steepest segment counts: 0.1 strain at 0.5 x, then 1.5 x the EA slope
    table = ", strain = 0.0, 0.1, 0.2, load = 0.0, {a!r}, {b!r}"
    text = (DECKS / "case3_equilibrium.deck").read_text()
    for k, l0 in ((60000.0, 1.832), (47000.0, 0.71524)):
        ea = 100 * k * l0
        text = text.replace(f"k = {k}", table.format(a=0.05 * ea, b=0.2 * ea)[2:])
    deck = tmp_path / "case3_table.deck"
    deck.write_text(text)
    with pytest.raises(DeckError) as info:
        load_deck(deck, [f"run.dt={0.9 * h}"])
    h_table = float(str(info.value).split("largest stable dt is ")[1].split(" s")[0])
    assert h_table == pytest.approx(h / math.sqrt(1.5), rel=0.1)


def test_an_initial_stretch_of_a_material_line_is_refused(tmp_path):
    with pytest.raises(DeckError) as info:
        load_deck(_material_deck(tmp_path, 1.0), ["initial.parachute.offset_enu=0,0,31.333415"])
    msg = str(info.value)
    assert "single_riser" in msg and "19.79" in msg and "100 x the system weight" in msg


def _chain_deck(tmp_path):
    """Case 2 with the single riser ending at a second equilibrium point 'swivel', joined to
    the confluence by a 1 m bridle (1.2e5 N/m)."""
    text = (DECKS / "case2_equilibrium.deck").read_text()
    text = text.replace("to = 'confluence',\n", "to = 'swivel',\n")
    text = text.replace("offset_enu = 0.0, 0.0, 11.333415", "offset_enu = 0.0, 0.0, 12.333415")
    text += (
        "\n$confluence  name = 'swivel', model = 'equilibrium'  $end\n"
        "$line  name = 'bridle', from = 'swivel', to = 'confluence', l0 = 1.0, k = 1.2d5,"
        " c = 300.0  $end\n"
    )
    deck = tmp_path / "chain.deck"
    deck.write_text(text)
    return deck


def test_an_initial_stretch_through_two_equilibrium_points_in_series_is_refused(tmp_path):
    """The pair check looked only at two lines of one point with known far ends, so the
    canopy of the chain deck placed 20 m too far (a 4e5 N snatch at t = 0) passed check.
    The chain single_riser -> swivel -> bridle -> confluence -> riser_1 is stretched by its
    ends' distance less its free lengths: at least that times its series stiffness."""
    deck = _chain_deck(tmp_path)
    load_deck(deck, ["initial.parachute.offset_enu=0,0,12.4"])  # slack: accepted
    with pytest.raises(DeckError) as info:
        load_deck(deck, ["initial.parachute.offset_enu=0,0,32.333415"])
    msg = str(info.value)
    assert "'single_riser', 'bridle' and 'riser_1'" in msg, msg
    assert "equilibrium points 'swivel', 'confluence'" in msg and "19.79" in msg


def test_lines_through_equilibrium_points_in_series_are_in_the_stability_estimate(tmp_path):
    """Every K x 100 on the chain deck at dt 0.01 s passed check: a line into a point was
    estimated only against known far ends of that point, and the bridle's far end is
    another point.  Run anyway it ended COMPLETED at 6 s with an 11 kN single-riser peak
    (450 N at dt 0.001 s).  Now each line from a known end into the group of points sees
    their network against the other known ends (a Laplacian solve; for one point it is the
    series formula): refused with the largest stable dt, accepted below it."""
    deck = _chain_deck(tmp_path)
    stiff = [f"{n}.k={k}" for n, k in (("single_riser", 6e6), ("bridle", 1.2e7))] + [
        f"riser_{i}.k=4.7e6" for i in (1, 2, 3)
    ]
    load_deck(deck)  # the nominal chain passes
    with pytest.raises(DeckError) as info:
        load_deck(deck, stiff)
    msg = str(info.value)
    assert "through equilibrium points 'confluence', 'swivel'" in msg, msg
    h = float(msg.split("largest stable dt is ")[1].split(" s")[0])
    h_one = float(_refusal("case2_equilibrium.deck", STIFF).split("dt is ")[1].split(" s")[0])
    assert h_one < h < 1.2 * h_one  # the bridle in series: a little softer than one point
    load_deck(deck, [*stiff, f"run.dt={0.9 * h}"])


ASYMMETRIC = [
    "single_riser.k=2.622282e5",
    "riser_1.k=4.303363e4",
    "riser_2.k=4.562514e6",
    "riser_3.k=6.381521e5",
]


def test_one_stiff_leg_of_a_soft_network_is_not_refused_and_runs_stably():
    """A campaign of case 3 drew one stiff leg (riser_2 4.56e6 N/m, the others soft): check
    refused dt = 0.01 s (omega 316 rad/s, the leg in series with the single riser and the
    other legs as if they all led to the 8.4 kg chute), yet the run at 0.01 s agrees with
    one at 1e-3 s.  The network's modes (its far ends as masses) give 198 rad/s: accepted,
    and the run at the accepted dt is stable and converged."""
    from posttraj.executive.run import simulate

    deck = load_deck(
        DECKS / "case3_equilibrium.deck", [*ASYMMETRIC, "run.t_max=3", "phase.descent.value=3"]
    )
    fine = load_deck(
        DECKS / "case3_equilibrium.deck",
        [*ASYMMETRIC, "run.t_max=3", "phase.descent.value=3", "run.dt=1e-3"],
    )
    coarse, ref = simulate(deck.run), simulate(fine.run)
    assert coarse.status.name == "COMPLETED", coarse.reason
    for name in ("single_riser", "riser_2"):
        peak, peak_ref = (float(np.max(r[f"{name}.tension"])) for r in (coarse, ref))
        assert peak == pytest.approx(peak_ref, rel=0.01)


def _star(k, c, m):
    """Lines k[i], c[i] from one equilibrium point 'ep' to point masses m[i] (point-mass
    confluences 'e0', 'e1', ...): the arguments of stability._network_modes."""
    from types import SimpleNamespace

    lines = [
        SimpleNamespace(name=f"l{i}", end_a="ep", end_b=f"e{i}", c=float(c[i]))
        for i in range(len(k))
    ]
    stiff = {f"l{i}": float(k[i]) for i in range(len(k))}
    masses = {f"e{i}": float(m[i]) for i in range(len(m))}
    return lines, stiff, masses.get


def test_network_modes_are_the_massless_limit_of_a_massive_point():
    """The modes of lines into an equilibrium point are those of the same system with a
    point of mass eps -> 0 (its own mode going to infinity): an independent eigen-analysis
    of the full undamped system M x'' + L x = 0 (L the lines' Laplacian) at eps = 1e-9 kg."""
    from posttraj.model.stability import _network_modes

    k = np.array([6.0e4, 4.7e4, 9.0e5, 2.0e5])
    m = np.array([8.0, 120.0, 40.0, 300.0])
    lines, stiff, mass_of = _star(k, np.zeros(4), m)
    modes = _network_modes(["ep"], lines, stiff, mass_of, {})
    omegas = sorted(w for _, w, _ in modes)
    n = len(k) + 1
    lap = np.zeros((n, n))
    for i, ki in enumerate(k):
        lap[0, 0] += ki
        lap[i + 1, i + 1] += ki
        lap[0, i + 1] -= ki
        lap[i + 1, 0] -= ki
    mass = np.concatenate([[1e-9], m])
    w2 = np.linalg.eigvals(lap / mass[:, None])
    full = sorted(float(np.sqrt(w)) for w in w2.real if 1e-6 < w < 1e12)
    assert len(omegas) == len(full) == 3
    assert omegas == pytest.approx(full, rel=1e-6)


def test_network_mode_of_two_ends_is_the_series_formula():
    """Two lines through a point: one mode, k1 k2 / (k1 + k2) on the ends' reduced mass,
    with the dampers' series c1 c2 / (c1 + c2) (a massless point between two
    spring-dampers of proportional damping, c_i = beta k_i, is exactly that)."""
    from posttraj.model.stability import _network_modes

    k, c, m = np.array([6.0e4, 1.5e5]), np.array([600.0, 1500.0]), np.array([8.0, 760.0])
    lines, stiff, mass_of = _star(k, c, m)
    ((_, omega, zeta),) = _network_modes(["ep"], lines, stiff, mass_of, {})
    k_s, c_s, m_r = k.prod() / k.sum(), c.prod() / c.sum(), m.prod() / m.sum()
    assert omega == pytest.approx(math.sqrt(k_s / m_r), rel=1e-12)
    assert zeta == pytest.approx(c_s / (2.0 * math.sqrt(k_s * m_r)), rel=1e-12)


def test_an_initial_rate_the_step_cannot_resolve_is_refused():
    """An initial body rate of 1e6 rad/s (1e4 rad a step at dt = 0.01 s) passed check and
    the run said OK, its attitude noise; 100 rad/s is 1 rad a step, the limit."""
    msg = _refusal("case2_equilibrium.deck", ["initial.lander.omega_B[0]=1e6"])
    assert "initial rate of 'lander' |omega| = 1e+06 rad/s turns it 1e+04 rad in a step" in msg
    assert "dt <= 1e-06 s here" in msg
    load_deck(DECKS / "case2_equilibrium.deck", ["initial.lander.omega_B[0]=100"])
    load_deck(  # an adaptive step follows the rate
        DECKS / "case2_equilibrium.deck", ["initial.lander.omega_B[0]=1e6", "run.integrator=dp54"]
    )


TWO_PHASES = (
    "$phase  name = 'descent', end = 'time', value = 60.0  $end",
    "$phase  name = 'first', end = 'time', value = 1.0  $end\n"
    "$phase  name = 'coarse', DT end = 'time', value = 60.0  $end",
)


def _two_phase_check(tmp_path, first_integrator: str, dt: str):
    from click.testing import CliRunner

    from posttraj.cli import main

    text = (DECKS / "case2_equilibrium.deck").read_text()
    text = text.replace(TWO_PHASES[0], TWO_PHASES[1].replace("DT", dt))
    text = text.replace(
        "dt = 0.01, output_dt = 0.01, integrator = 'rk4'",
        f"dt = 0.001, output_dt = 0.01, integrator = '{first_integrator}'",
    )
    text = text.replace("omega = 0.0, 0.0, 0.0", "omega = 100.0, 0.0, 0.0")  # the lander's
    (tmp_path / "t.deck").write_text(text)
    return CliRunner().invoke(main, ["check", str(tmp_path / "t.deck")])


@pytest.mark.parametrize(
    "first_integrator, dt",
    [
        ("rk4", "dt = 0.02,"),  # a coarser later phase: 2 rad a step (0.1 in the first)
        ("dp54", "integrator = 'rk4', dt = 0.02,"),  # adaptive first, RK4 later
    ],
)
def test_an_initial_rate_is_looked_at_in_every_rk4_phase(tmp_path, first_integrator, dt):
    """The initial-rate check read only the first phase: a later phase with a coarser fixed
    step (or RK4 after a dp54 first phase) passed without a word, its attitude noise if
    the spin lasts. The rate there is the run's, so it is a warning that says so."""
    result = _two_phase_check(tmp_path, first_integrator, dt)
    assert result.exit_code == 0, result.output
    assert (
        "phase 'coarse': 'lander' starts the run at |omega| = 100 rad/s; if it keeps that "
        "rate, a step of dt = 0.02 s turns it 2 rad" in result.stderr
    ), result.stderr
    assert "dt <= 0.01 s here" in result.stderr


def test_an_initial_rate_a_later_phase_resolves_is_not_warned(tmp_path):
    result = _two_phase_check(tmp_path, "rk4", "dt = 0.01,")  # 1 rad a step: the limit
    assert result.exit_code == 0, result.output
    assert "starts the run at |omega|" not in result.stderr
