"""`posttraj check` warns of values that are possible but far outside anything flown, each
at its value's FILE:LINE:COL with the reason and what was expected (model/plausibility.py):
a 1.6e31 kg parachute, a 1e30 kg/m^3 atmosphere, a planet radius in km passed check
silently and ran.  Impossible values stay errors (exit 1); implausible ones exit 0."""

from __future__ import annotations

import pytest
from click.testing import CliRunner
from deck_helpers import DECKS, edit, line_of

from posttraj.cli import main
from posttraj.deck.load import load_deck, loads_deck

# (old text, new text, the value's text on its line, words of the message)
CASES = [
    ("mass = 16.0", "mass = 1.6e31", "mass = 1.6e31", "outside 0.001 to 1e+06 kg"),
    ("mass = 16.0", "mass = 16000.0", "mass = 16000.0", "more than the 761 kg of the bodies"),
    ("density = 0.0135", "density = 1e30", "density = 1e30", "above 200 kg/m^3"),
    (
        "r_equator = 3393940.0, r_polar = 3376780.0",
        "r_equator = 3393.94, r_polar = 3376.78",
        "r_equator = 3393.94",
        "r_equator = 3393.94 m is below 100000 m",
    ),
    ("mu = 4.2828286853e13", "mu = 4.2828286853e4", "mu = 4.2828286853e4", "surface gravity"),
    ("mu = 4.2828286853e13", "mu = 4.2828286853e14", "mu = 4.2828286853e14", "mean density"),
    ("r_polar = 3376780.0", "r_polar = 3376.78", "r_polar = 3376.78", "a flattening of 0.999"),
    ("j2 = 0.0", "j2 = 1960.45", "j2 = 1960.45", "above 0.1 in size"),
    (
        "model = 'constant', density = 0.0135",
        "model = 'exponential', density0 = 0.0135, scale_height = 11.1",
        "scale_height = 11.1",
        "outside 1000 to 500000 m",
    ),
    (
        "model = 'constant', density = 0.0135",
        "model = 'exponential', density0 = 0.0135, scale_height = 11100.0, "
        "reference_altitude_km = 200.0",
        "reference_altitude_km = 200.0",
        "density at the ground (0 m; density0 at reference_altitude 200000 m",
    ),
    ("sref = 178.47", "sref = 178470.0", "sref = 178470.0", "above 10000 m^2"),
    ("sref = 178.47", "sref = 0.017847", "sref = 0.017847", "m^2 per kg of the 777 kg"),
    ("cd = 0.46", "cd = 46.0", "cd = 46.0", "drag coefficient 46 of 'parachute' is above 5"),
    (
        "density = 0.0135",
        "density = 0.0135, density_scale = 110.0",
        "density_scale = 110.0",
        "density_scale = 110 is outside 0.1 to 10",
    ),
    (
        "density = 0.0135  $end",
        "density = 0.0135, speed_of_sound = 0.24  $end",
        "speed_of_sound = 0.24",
        "is outside 50 to 5000 m/s",
    ),
]


@pytest.mark.parametrize(("old", "new", "at", "words"), CASES, ids=[c[1] for c in CASES])
def test_an_implausible_value_is_a_located_warning(case2_text, old, new, at, words):
    text = edit(case2_text, old, new)
    (warning,) = [w for w in loads_deck(text, source="x.deck").warnings if words in w.message]
    line = line_of(text, new.split(",")[-1].strip() if "scale_height" in new else at)
    assert (warning.file, warning.line) == ("x.deck", line)
    assert warning.source_line[warning.col - 1 :].startswith(at.split(" = ")[1])  # the value


def test_check_prints_the_warning_at_the_value_and_exits_0(tmp_path, case2_text):
    path = tmp_path / "heavy.deck"
    text = edit(case2_text, "mass = 16.0", "mass = 1.6e31")
    path.write_text(text)
    result = CliRunner().invoke(main, ["check", str(path)])
    assert result.exit_code == 0, result.output
    line = line_of(text, "mass = 1.6e31")
    col = text.split("\n")[line - 1].index("1.6e31") + 1
    assert f"warning: {path}:{line}:{col}: mass of 'parachute' is 1.6e+31 kg" in result.output
    assert "Traceback" not in result.output


LONE = """
$run  t_max = 1.0 $end
$planet  mu = 4.2828286853e13, r_equator = 3393940.0 $end
$atmosphere  model = 'constant', density = 0.0135 $end
$body  name = 'lander', mass = 761.0, inertia = 238.02, 179.13, 212.51 $end
$initial  body = 'lander', altitude = 8400.0 $end
$phase  name = 'fall', end = 'time', value = 1.0 $end
"""


def test_moments_too_small_for_the_mass_are_a_warning():
    """A 761 kg lander with moments of 1.35 kg m^2: denser than osmium (the sum of the
    moments of a mass is least for a uniform ball of the densest material)."""
    text = edit(LONE, "inertia = 238.02, 179.13, 212.51", "inertia = 0.5, 0.4, 0.45")
    (warning,) = loads_deck(text, source="x.deck").warnings
    assert "inertia of 'lander' is too small for its 761 kg" in warning.message
    assert "osmium" in warning.message
    assert warning.line == line_of(text, "inertia = 0.5, 0.4, 0.45")
    # moments in kg mm^2 (x 1e6): the mass 0.64 km from the CG
    text = edit(LONE, "inertia = 238.02, 179.13, 212.51", "inertia = 238.02e6, 179.13e6, 212.51e6")
    (warning,) = loads_deck(text, source="x.deck").warnings
    assert "at an RMS distance sqrt(trace / 2m) = 643" in warning.message
    # the paper's lander, 0.64 m RMS radius: no warning
    assert loads_deck(LONE, source="x.deck").warnings == ()


def test_a_phase_set_of_an_implausible_value_is_located_at_the_set(case2_text):
    text = edit(
        case2_text,
        "$phase  name = 'descent', end = 'time', value = 60.0  $end",
        "$phase  name = 'descent', end = 'time', value = 60.0,\n"
        "        set = 'atmosphere.density', 2.0e3  $end",
    )
    (warning,) = loads_deck(text, source="x.deck").warnings
    assert warning.line == line_of(text, "set = 'atmosphere.density'")
    assert "after phase 'descent' sets its values" in warning.message


def test_an_implausible_table_value_is_located_at_its_csv_cell(tmp_path, case2_text):
    (tmp_path / "atm.csv").write_text("altitude,density\n0,0.02\n5000,1.5e3\n20000,0.004\n")
    text = edit(
        case2_text,
        "$atmosphere  model = 'constant', density = 0.0135  $end",
        "$atmosphere  model = 'table', file = 'atm.csv'  $end",
    )
    path = tmp_path / "t.deck"
    path.write_text(text)
    (warning,) = load_deck(path).warnings
    assert warning.file.endswith("atm.csv") and (warning.line, warning.col) == (3, 6)
    assert "table density 1500 kg/m^3" in warning.message


def test_a_planet_without_gravity_or_a_flat_frame_is_not_a_warning(case2_text):
    """mu = 1e-20 on a 1 m planet: the suite's gravity-free frame, meant; a mu in km^3/s^2
    (Mars: g = 3.7e-9 m/s^2) is still a warning."""
    text = edit(case2_text, "mu = 4.2828286853e13, r_equator = 3393940.0, r_polar = 3376780.0",
                "mu = 1.0d-20, r_equator = 1.0, r_polar = 1.0")  # fmt: skip
    assert loads_deck(text, source="x.deck").warnings == ()
    # nor a flat-ground frame: Mars's gravity on a 1e10 m planet
    text = edit(case2_text, "mu = 4.2828286853e13, r_equator = 3393940.0, r_polar = 3376780.0",
                "mu = 3.7e20, r_equator = 1.0e10, r_polar = 1.0e10")  # fmt: skip
    assert loads_deck(text, source="x.deck").warnings == ()


def test_impossible_values_stay_errors(tmp_path, case2_text):
    for old, new in (
        ("inertia = 238.02, 179.13, 212.51", "inertia = 238.02, 17.913, 212.51"),
        ("mass = 16.0", "mass = -16.0"),
        ("density = 0.0135", "density = -1.0"),
    ):
        path = tmp_path / "bad.deck"
        path.write_text(edit(case2_text, old, new))
        result = CliRunner().invoke(main, ["check", str(path)])
        assert result.exit_code == 1, (new, result.output)
        assert "Traceback" not in result.output


def test_a_negative_mach_point_of_a_cd_table_is_an_error(tmp_path, case2_text):
    """A CD vs Mach table's Mach points must be >= 0 (-1.0 passed check; the coefficient
    tables' Mach grid was already checked)."""
    text = edit(case2_text, "cd = 0.46", "cd_mach = -1.0, 0.5, cd_values = 0.46, 0.5")
    text = edit(text, "density = 0.0135", "density = 0.0135, speed_of_sound = 240.0")
    path = tmp_path / "bad.deck"
    path.write_text(text)
    result = CliRunner().invoke(main, ["check", str(path)])
    assert result.exit_code == 1, result.output
    assert "must be >= 0, found -1.0 (value 1 of 2)" in result.output
    assert f"{path}:{line_of(text, 'cd_mach = -1.0')}:" in result.output


@pytest.mark.parametrize("path", sorted(DECKS.glob("*.deck")), ids=lambda p: p.name)
def test_no_bundled_deck_is_implausible(path):
    assert load_deck(path).warnings == ()


def test_a_run_of_an_implausible_deck_says_warn(tmp_path):
    """`posttraj run` of a deck check warns of says WARN and lists the warning in
    summary.json (it said a plain OK)."""
    import json

    path = tmp_path / "lone.deck"
    path.write_text(
        edit(LONE, "mass = 761.0", "mass = 7.61e8")
        .replace("t_max = 1.0", "t_max = 0.1")
        .replace("value = 1.0", "value = 0.1")
    )
    out = tmp_path / "out"
    result = CliRunner().invoke(main, ["run", str(path), "-o", str(out), "--no-plots"])
    assert result.exit_code == 0, result.output
    assert "WARN" in result.output and "mass of 'lander' is 7.61e+08 kg" in result.output
    (said,) = json.loads((out / "summary.json").read_text())["warnings"]
    assert said.startswith(f"{path}:5:") and "outside 0.001 to 1e+06 kg" in said


def test_a_campaign_of_an_implausible_deck_says_so(tmp_path):
    path = tmp_path / "lone.deck"
    text = edit(LONE, "mass = 761.0", "mass = 7.61e8").replace("value = 1.0", "value = 0.05")
    path.write_text(
        text + "$dispersion  target = 'lander.mass', distribution = 'uniform', "
        "half_width_percent = 1  $end\n"
    )
    args = ["mc", str(path), "-n", "2", "--workers", "1", "-o", str(tmp_path / "c")]
    result = CliRunner().invoke(main, [*args, "--no-report", "--no-trajectories"])
    assert result.exit_code == 0, result.output
    assert f"warning: {path}:5:" in result.output and "is 7.61e+08 kg" in result.output


def test_an_override_s_implausible_value_is_located_at_the_override(case2_text):
    deck = loads_deck(case2_text, source="x.deck", overrides=["parachute.mass=1.6e31"])
    (warning,) = deck.warnings
    assert (warning.file, warning.line, warning.col) == ("--set#1", 1, 1)
    assert warning.source_line == "parachute.mass=1.6e31"


@pytest.mark.parametrize("r_equator", ["1e300", "1e200"])
def test_a_huge_planet_radius_is_no_traceback(tmp_path, case2_text, r_equator):
    """r_equator = 1e300 m raised OverflowError in check's planet-spin check (r**3) and
    1e200 m in the plausibility checks (r**2): check printed a traceback."""
    path = tmp_path / "huge.deck"
    path.write_text(edit(case2_text, "r_equator = 3393940.0", f"r_equator = {r_equator}"))
    result = CliRunner().invoke(main, ["check", str(path)])
    assert result.exception is None or isinstance(result.exception, SystemExit), result.output
    assert "Traceback" not in result.output
