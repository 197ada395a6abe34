"""Sampling: purity, per-run streams, LHS strata, distribution shapes, apply/read-back."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from posttraj.deck.spec import DispersionSpec
from posttraj.montecarlo.dispersions import (
    applied_values,
    apply,
    run_rng,
    sample_inputs,
    value_from_uniform,
)


def _d(**kw):
    base = dict(target="parachute.cd", distribution="normal", nominal=0.46)
    base.update(kw)
    return DispersionSpec(**base)


def test_same_seed_same_draws_and_run_independent_of_others(short_deck):
    disp = short_deck.dispersions
    all_runs = sample_inputs(disp, 50, 2026)
    assert all_runs == sample_inputs(disp, 50, 2026)
    some = sample_inputs(disp, 50, 2026, ids=[37, 3, 12])
    assert some == [all_runs[37], all_runs[3], all_runs[12]]
    # run i's draws do not depend on N (random sampling): a campaign can be extended
    assert sample_inputs(disp, 80, 2026, ids=[37])[0] == all_runs[37]
    assert sample_inputs(disp, 50, 2027)[0] != all_runs[0]


def test_stream_is_seedsequence_spawn_key():
    a = run_rng(7, 3).random(4)
    b = np.random.default_rng(np.random.SeedSequence(7, spawn_key=(3,))).random(4)
    assert np.array_equal(a, b)


def test_lhs_one_point_per_stratum_and_depends_on_n():
    disp = [
        _d(mean=0.46, sigma=0.02, lhs=True),
        _d(
            target="parachute.sref",
            distribution="uniform",
            nominal=178.47,
            low=170.0,
            high=190.0,
            lhs=True,
        ),
    ]
    n = 40
    rows = sample_inputs(disp, n, 11)
    u = np.array([[(r["parachute.sref"] - 170.0) / 20.0] for r in rows])[:, 0]
    assert sorted(np.floor(u * n).astype(int)) == list(range(n))
    from scipy.special import ndtr

    z = np.array([(r["parachute.cd"] - 0.46) / 0.02 for r in rows])
    assert sorted(np.floor(ndtr(z) * n).astype(int)) == list(range(n))
    assert sample_inputs(disp, n, 11, ids=[5]) == [rows[5]]
    assert sample_inputs(disp, n + 1, 11, ids=[5]) != [rows[5]]  # documented: rows depend on N
    with pytest.raises(ValueError):
        sample_inputs(disp, n, 11, ids=[n])


def test_distribution_shapes():
    n = 4000
    cases = {
        "normal": _d(mean=2.0, sigma=0.5),
        "uniform": _d(distribution="uniform", low=-1.0, high=3.0),
        "lognormal": _d(distribution="lognormal", median=2.0, sigma_log=0.3),
        "truncated_normal": _d(
            distribution="truncated_normal", mean=0.0, sigma=1.0, low=-0.5, high=2.0
        ),
        "choice": _d(distribution="choice", choices=(1.0, 2.0, 5.0), weights=(1.0, 2.0, 7.0)),
    }
    v = {
        k: np.array([r["parachute.cd"] for r in sample_inputs([d], n, 99)])
        for k, d in cases.items()
    }
    se = 4 / math.sqrt(n)  # about 4 standard errors of a unit-variance mean
    assert abs(v["normal"].mean() - 2.0) < 0.5 * se and abs(v["normal"].std() - 0.5) < 0.5 * se
    assert v["uniform"].min() >= -1.0 and v["uniform"].max() <= 3.0
    assert abs(v["uniform"].mean() - 1.0) < 1.2 * se
    assert abs(np.median(np.log(v["lognormal"])) - math.log(2.0)) < 0.3 * se * 1.3
    assert abs(np.log(v["lognormal"]).std() - 0.3) < 0.3 * se
    t = v["truncated_normal"]
    assert t.min() >= -0.5 and t.max() <= 2.0
    from scipy.stats import truncnorm

    assert abs(t.mean() - truncnorm.mean(-0.5, 2.0)) < se
    freq = {c: np.mean(v["choice"] == c) for c in (1.0, 2.0, 5.0)}
    assert set(np.unique(v["choice"])) == {1.0, 2.0, 5.0}
    assert abs(freq[5.0] - 0.7) < 0.03 and abs(freq[1.0] - 0.1) < 0.02


def test_inverse_cdf_edges_are_finite():
    for d in (
        _d(mean=1.0, sigma=1.0),
        _d(distribution="lognormal", median=1.0, sigma_log=1.0),
        _d(distribution="truncated_normal", mean=0.0, sigma=1.0, low=3.0 - 1e-9, high=3.0),
    ):
        for u in (2.0**-54, 0.5, 1 - 2.0**-53):
            assert math.isfinite(
                value_from_uniform(
                    replace(
                        d, mean=d.mean if d.distribution != "truncated_normal" else 3.0 - 5e-10
                    ),
                    u,
                )
            )
    assert value_from_uniform(_d(distribution="choice", choices=("a", "b")), 0.99) == "b"


def test_apply_reads_back_from_the_built_run(short_deck):
    disp = short_deck.dispersions
    draws = sample_inputs(disp, 10, 1)[4]
    run = apply(short_deck.run, draws)
    got = applied_values(run, [d.target for d in disp])
    assert got["parachute.cd"] == draws["parachute.cd"]
    assert [b.cd for b in run.system.bodies if b.name == "parachute"] == [draws["parachute.cd"]]
    # polar velocity: speed and heading together, read back from velocity_enu
    (v,) = [b.velocity_enu for b in run.initial.bodies if b.name == "lander"]
    assert math.isclose(
        math.hypot(v[0], v[1]), draws["initial.lander.horizontal_speed"], rel_tol=1e-14
    )
    assert math.isclose(
        math.atan2(v[0], v[1]) % (2 * math.pi), draws["initial.lander.heading"], abs_tol=1e-12
    )
    assert [b.cd for b in short_deck.run.system.bodies if b.name == "parachute"] == [
        0.46
    ]  # base untouched


def _edited_mc_deck(tmp_path, name, old, new):
    """The bundled campaign deck with its text ``old`` replaced by ``new``, in tmp_path."""
    text = (Path(__file__).resolve().parents[2] / "decks" / "case3_montecarlo.deck").read_text()
    assert old in text
    path = tmp_path / name
    path.write_text(text.replace(old, new))
    return path


def test_check_says_how_many_runs_an_unbounded_tail_will_fail(tmp_path):
    """A normal CD of 0.46 with sigma = 40 % (0.184) is negative below z = -2.5: check
    warns that Phi(-2.5) = 0.0062 of the runs will draw an impossible value (they end
    as 'exception' rows); the bundled deck's 10 % dispersions reach no such value."""
    from click.testing import CliRunner
    from scipy.stats import norm

    from posttraj.cli import main
    from posttraj.deck.dispersions import tail_warnings
    from posttraj.deck.load import load_deck

    deck = Path(__file__).resolve().parents[2] / "decks" / "case3_montecarlo.deck"
    old = "target = 'parachute.cd', distribution = 'normal', three_sigma_percent = 10.0"
    wide = old.replace("three_sigma_percent = 10.0", "sigma_percent = 40.0")
    bad = _edited_mc_deck(tmp_path, "wide.deck", old, wide)
    spec = load_deck(bad)
    (warning,) = tail_warnings(spec.run, spec.dispersions, 1000)
    assert "'parachute.cd' (normal): draws below 0 (2.5 sigma) are impossible" in warning
    fraction = float(warning.split("about ")[1].split(" of the runs")[0])
    assert fraction == pytest.approx(norm.cdf(-2.5), rel=0.01)
    assert f"({1000 * norm.cdf(-2.5):.3g} of 1000)" in warning
    nominal = load_deck(deck)
    assert tail_warnings(nominal.run, nominal.dispersions, 1000) == []
    r = CliRunner().invoke(main, ["check", str(bad)])
    assert r.exit_code == 0 and "draws below 0 (2.5 sigma)" in r.output


def test_check_says_when_a_phase_set_replaces_a_dispersed_value(tmp_path):
    """A phase that sets a dispersed value gives every run the phase's value from its
    start: the dispersion then acts only before that phase (or never, in the first), and
    check and mc said nothing (the spread of the campaign was silently smaller)."""
    from click.testing import CliRunner

    from posttraj.cli import main
    from posttraj.deck.dispersions import overwritten_warnings
    from posttraj.deck.load import load_deck

    deck = Path(__file__).resolve().parents[2] / "decks" / "case3_montecarlo.deck"
    two = _edited_mc_deck(
        tmp_path,
        "two.deck",
        "$phase  name = 'descent', end = 'time', value = 60.0  $end",
        "$phase  name = 'early', set = 'single_riser.k', 5.0d4, end = 'time', value = 1.0 $end\n"
        "$phase  name = 'late', set = 'parachute.cd', 0.5, end = 'time', value = 60.0 $end",
    )
    spec = load_deck(two)
    cd, riser = overwritten_warnings(spec.run, spec.dispersions)
    assert "'parachute.cd': phase 'late' sets it to 0.5" in cd and "only until" in cd
    assert "'single_riser.k': phase 'early' sets it to 50000.0" in riser
    assert "no run flies the drawn value" in riser
    nominal = load_deck(deck)
    assert overwritten_warnings(nominal.run, nominal.dispersions) == []
    r = CliRunner().invoke(main, ["check", str(two)])
    assert r.exit_code == 0 and "phase 'late' sets it to 0.5" in r.output


def test_polar_velocity_is_read_back_as_drawn(short_deck):
    # case3_montecarlo's heading is uniform 0..360 deg: a draw of 3.898 rad was read back
    # as atan2's -2.385 rad (2 in 3 of the first 20 runs), and a negative drawn speed as
    # |v| with the heading turned: the columns did not follow the deck's distribution
    from posttraj.model.paths import get_value

    base = short_deck.run
    for speed, heading in ((2.5, 3.897742203066814), (-1.5, 1.0), (0.75, 6.2), (2.0, -0.5)):
        draws = {"initial.lander.horizontal_speed": speed, "initial.lander.heading": heading}
        run = apply(base, draws)
        got = applied_values(run, list(draws), draws)
        assert got == pytest.approx(draws, rel=1e-13, abs=1e-13)
        (v,) = [b.velocity_enu for b in run.initial.bodies if b.name == "lander"]
        assert math.isclose(v[0], speed * math.sin(heading), abs_tol=1e-13)
        assert math.isclose(v[1], speed * math.cos(heading), abs_tol=1e-13)
    # the heading alone keeps the nominal speed (1 m/s east): on the drawn branch too
    run = apply(base, {"initial.lander.heading": 5.0})
    got = applied_values(run, ["initial.lander.heading"], {"initial.lander.heading": 5.0})
    assert got["initial.lander.heading"] == pytest.approx(5.0, abs=1e-13)
    assert get_value(run, "initial.lander.heading") == pytest.approx(5.0 - 2 * math.pi)


PROBE_DECK = """
$run  title = 'two 3dof bodies', t_max = 20.0, dt = 0.01, output_dt = 0.05, integrator = 'rk4'  $end
$planet name = 'earth', mu = 3.986004418e14, r_equator = 6378137.0, r_polar = 6378137.0, omega = 0.0 $end
$atmosphere  model = 'constant', density = 1.2  $end
$body name = 'chute', dof = 3, mass = 5.0, cd = 1.0, sref = 20.0, attach = 'p', 0.0, 0.0, 0.0 $end
$body name = 'load', dof = 3, mass = 100.0, attach = 'p', 0.0, 0.0, 0.0 $end
$line name = 'riser', from = 'chute.p', to = 'load.p', l0 = 5.0, k = 20000.0, c = 200.0 $end
$initial body = 'load', altitude = 2000.0, velocity_enu = 5.0, 0.0, -15.0 $end
$initial body = 'chute', relative_to = 'load', offset_enu = 0.0, 0.0, 4.99, velocity_enu = 5.0, 0.0, -15.0 $end
$phase name = 'fall', end = 'time', value = 20.0 $end
$montecarlo n = 8, seed = 7 $end
$dispersion target = 'riser.k', distribution = 'choice', choices = 20000.0, 2.0e7, weights = 3, 1 $end
$dispersion target = 'load.mass', distribution = 'uniform', low = 0.01, high = 100.0 $end
$dispersion target = 'chute.cd', distribution = 'normal', sigma_percent = 10.0 $end
"""


def test_check_warns_of_a_dispersion_reaching_an_unstable_step(tmp_path):
    """check refuses K = 2e7 N/m at dt = 0.01 s in a deck (RK4's stability region), but a
    'choice' dispersion reaching it passed check with OK, and 3 of 8 runs of the campaign
    ended NUMERICAL_INSTABILITY: bounds, choices and 3-sigma values are now tried with the
    check's estimates too (a warning: the runs that do not draw them are fine)."""
    from click.testing import CliRunner

    from posttraj.cli import main
    from posttraj.deck.dispersions import estimate_warnings
    from posttraj.deck.load import load_deck

    deck = tmp_path / "probe.deck"
    deck.write_text(PROBE_DECK)
    spec = load_deck(deck)
    warnings = estimate_warnings(spec.run, spec.dispersions)
    assert len(warnings) == 2, warnings
    k, mass = warnings
    assert k.startswith("dispersion of 'riser.k' (choice): the 25 % of the runs drawing 20000000.0")
    assert "outside RK4's stability region for line 'riser'" in k
    assert "'load.mass' (uniform): the runs drawing near low = 0.01 will likely fail" in mass
    nominal = load_deck(Path(__file__).resolve().parents[2] / "decks" / "case3_montecarlo.deck")
    assert estimate_warnings(nominal.run, nominal.dispersions) == []
    r = CliRunner().invoke(main, ["check", str(deck)])
    assert r.exit_code == 0 and "25 % of the runs drawing 20000000.0 will likely fail" in r.output
