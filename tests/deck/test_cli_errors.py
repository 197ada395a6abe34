"""`posttraj check`: one test per error class (line number, message, exit 1, no traceback)."""

from __future__ import annotations

import shutil

import pytest
from click.testing import CliRunner
from deck_helpers import DECKS, edit, line_of

from posttraj.cli import main

LANDER_INIT = "  body = 'lander', altitude = 8400.0, latitude_deg = 0.0, longitude_deg = 0.0"


def run_check(tmp_path, text: str, *extra: str, name: str = "bad.deck"):
    path = tmp_path / name
    path.write_text(text)
    result = CliRunner().invoke(main, ["check", str(path), *extra])
    return path, result


# (old text, new text, text on the reported line (None: same as new), message)
CASES = [
    ("mass = 16.0", "mas = 16.0", None, "unknown key 'mas' in $body; did you mean 'mass'?"),
    ("cd = 0.46", "cd 0.46", None, "missing '=' after key 'cd'"),
    ("sref = 178.47", "sref = 178.47.0", None, "bad number '178.47.0'"),
    ("name = 'parachute'", "name = 'parachute", None, "unterminated string"),
    (
        "$atmosphere  model = 'constant', density = 0.0135  $end",
        "$atmosphere  model = 'constant', density = 0.0135",
        None,
        "group '$atmosphere' is not closed",
    ),
    (
        "$confluence  name",
        "$confluense  name",
        None,
        "unknown group '$confluense'; did you mean 'confluence'?",
    ),
    (
        "$line  name = 'riser_2'",
        "$line  name = 'riser_1'",
        "to = 'lander.riser_2'",
        "duplicate name 'riser_1'",
    ),
    ("name = 'confluence', model", "name = 'lander', model", None, "duplicate name 'lander'"),
    (
        "to = 'lander.riser_3'",
        "to = 'lander.riser_9'",
        None,
        "body 'lander' has no attach point 'riser_9'",
    ),
    (
        "from = 'parachute.riser'",
        "from = 'parachut.riser'",
        None,
        "line end 'parachut.riser' is neither a confluence nor body.attach_point; did you mean 'parachute.riser'?",
    ),
    (
        "from = 'parachute.riser'",
        "from = 'parachute'",
        None,
        "'parachute' is a body: name one of its attach points",
    ),
    ("to = 'confluence',", "to = 'confluenc',", None, "neither a confluence"),
    (
        "end = 'time', value = 60.0",
        "end = 'tension', target = 'riser_4', value = 60.0",
        None,
        "event target 'riser_4' is not a line; did you mean",
    ),
    (
        "end = 'time', value = 60.0",
        "end = 'altitude', target = 'landr', value = 60.0",
        None,
        "event target 'landr' is not a body; did you mean 'lander'?",
    ),
    (
        "end = 'time', value = 60.0",
        "end = 'time', value = 60.0, release = 'riser_7'",
        None,
        "release names 'riser_7', which is not a line",
    ),
    ("mass = 761.0", "mass = 0.0", None, "mass of 'lander' must be > 0"),
    ("mass = 16.0", "mass = -16.0", None, "mass of 'parachute' must be > 0"),
    ("l0 = 1.832", "l0 = 0.0", None, "l0 of line 'single_riser' must be > 0"),
    ("k = 60000.0", "k = -1.0", None, "k of line 'single_riser' must be >= 0"),
    ("c = 600.0", "c = -600.0", None, "c of line 'single_riser' must be >= 0"),
    (
        "inertia = 238.02, 179.13, 212.51",
        "inertia = 238.02, -179.13, 212.51",
        None,
        "not positive definite",
    ),
    (
        "inertia = 253.7, 1126.5, 1126.5",
        "inertia = 2537.0, 1126.5, 1126.5",
        None,
        "triangle inequality",
    ),
    ("density = 0.0135", "density = -0.0135", None, "density must be >= 0"),
    (
        "r_polar = 3376780.0",
        "r_polar = 3476780.0",
        None,
        "r_polar (3476780.0 m) must not exceed r_equator",
    ),
    ("dt = 0.01", "dt = 0.0", None, "dt must be > 0"),
    ("altitude = 8400.0", "altitude = -5.0", None, "below the surface"),
    (
        "offset_enu = 0.0, 0.0, 11.333415",
        "offset_enu = 0.0, 0.0, -9000.0",
        None,
        "below the surface",
    ),
    # a body starting below run.ground_altitude could never reach the ground
    (
        "integrator = 'rk4'",
        "integrator = 'rk4', ground_altitude = 8500.0",
        LANDER_INIT,
        "below the ground (run.ground_altitude = 8500.0 m)",
    ),
    ("altitude = 8400.0", "altitude_deg = 8400.0", None, "unit 'deg' does not fit 'altitude'"),
    ("dof = 6, mass = 761.0", "dof = 4, mass = 761.0", None, "dof must be 3 or 6"),
    ("model = 'equilibrium'", "model = 'equilibrum'", None, "did you mean 'equilibrium'?"),
]


@pytest.mark.parametrize("old, new, marker, message", CASES, ids=[c[3][:40] for c in CASES])
def test_error_class(tmp_path, case2_text, old, new, marker, message):
    text = edit(case2_text, old, new)
    path, result = run_check(tmp_path, text)
    assert result.exit_code == 1, result.output
    assert "Traceback" not in result.output
    line = line_of(text, marker or new)
    assert f"{path}:{line}:" in result.stderr, result.stderr
    assert message in result.stderr, result.stderr
    assert "^" in result.stderr


def test_body_without_initial(tmp_path, case2_text):
    start = case2_text.index("$initial                                  ! 1 cm")
    end = case2_text.index("$end", start) + 4
    text = case2_text[:start] + case2_text[end:]
    path, result = run_check(tmp_path, text)
    assert result.exit_code == 1 and "Traceback" not in result.output
    body_line = line_of(text, "name = 'parachute'") - 1
    assert f"{path}:{body_line}:" in result.stderr
    assert "body 'parachute' has no $initial group" in result.stderr


def test_all_problems_in_one_pass(tmp_path, case2_text):
    text = edit(case2_text, "mass = 16.0", "mas = 16.0")
    text = edit(text, "to = 'lander.riser_3'", "to = 'lander.riser_9'")
    text = edit(text, "density = 0.0135", "density = 0.0135, colour = 'red'")
    path, result = run_check(tmp_path, text)
    assert result.exit_code == 1
    assert "unknown key 'mas'" in result.stderr
    assert "no attach point 'riser_9'" in result.stderr
    assert "unknown key 'colour'" in result.stderr
    assert "problems found" in result.stderr


def test_missing_table_file(tmp_path, case2_text):
    text = edit(
        case2_text, "model = 'constant', density = 0.0135", "model = 'table', file = 'nope.csv'"
    )
    path, result = run_check(tmp_path, text)
    assert result.exit_code == 1 and "Traceback" not in result.output
    assert f"{path}:{line_of(text, 'nope.csv')}:" in result.stderr
    assert "cannot read table file 'nope.csv'" in result.stderr


def test_table_path_cannot_escape_deck_folder(tmp_path, case2_text):
    outside = tmp_path / "atm.csv"
    outside.write_text("altitude,density\n0,0.02\n10000,0.01\n")
    deck_dir = tmp_path / "decks"
    deck_dir.mkdir()
    text = edit(
        case2_text, "model = 'constant', density = 0.0135", "model = 'table', file = '../atm.csv'"
    )
    path = deck_dir / "x.deck"
    path.write_text(text)
    result = CliRunner().invoke(main, ["check", str(path)])
    assert result.exit_code == 1 and "Traceback" not in result.output
    assert "leaves the deck's folder" in result.stderr
    assert f"{path}:{line_of(text, 'atm.csv')}:" in result.stderr
    ok = CliRunner().invoke(main, ["check", str(path), "--allow-path", str(outside)])
    assert ok.exit_code == 0, ok.output


def test_bad_table_contents_point_at_csv_line(tmp_path, case2_text):
    (tmp_path / "atm.csv").write_text("altitude_km,density\n0,0.02\n1,oops\n")
    text = edit(
        case2_text, "model = 'constant', density = 0.0135", "model = 'table', file = 'atm.csv'"
    )
    path, result = run_check(tmp_path, text)
    assert result.exit_code == 1
    assert "atm.csv:3:3: bad number 'oops'" in result.stderr


@pytest.mark.parametrize(
    "group, message",
    [
        (
            "target = 'parachute.cdd', distribution = 'normal', sigma = 0.1",
            "unknown dispersion target 'parachute.cdd'; did you mean 'parachute.cd'",
        ),
        ("target = 'parachute.cd', distribution = 'normal', sigma = -0.1", "sigma must be >= 0"),
        (
            "target = 'parachute.cd', distribution = 'uniform', low = 0.5, high = 0.4",
            "must be below high",
        ),
        ("target = 'confluence.model', distribution = 'choice', choices = ", "no value after '='"),
        (
            "target = 'initial.lander.euler[1]', distribution = 'lognormal', sigma_percent = 5",
            "lognormal needs a positive quantity",
        ),
        ("target = 'parachute.cd', distribution = 'normall', sigma = 0.1", "did you mean 'normal'"),
        ("target = 'parachute.cd', distribution = 'uniform', sigma = 0.1", "needs low and high"),
        # bounds and choices no run can use: check said OK and the runs drawing them
        # failed (a mass), ran backwards and said LANDED (t_max), or every run failed
        (
            "target = 'parachute.mass', distribution = 'uniform', low = -5, high = 5",
            "low = -5.0: mass of 'parachute' must be > 0, not -5.0 kg",
        ),
        (
            "target = 'parachute.mass', distribution = 'truncated_normal', sigma = 2, half_width = 20",
            "low = -4.0: mass of 'parachute' must be > 0",
        ),
        ("target = 'run.t_max', distribution = 'uniform', low = -5, high = 1", "t_max must be > 0"),
        (
            "target = 'parachute.mass', distribution = 'choice', choices = 16, -1",
            "choice -1.0: mass of 'parachute' must be > 0",
        ),
        (
            "target = 'solver.max_iter', distribution = 'uniform', low = 3, high = 10",
            "'solver.max_iter' takes a whole number: only distribution = 'choice'",
        ),
        (
            "target = 'solver.max_iter', distribution = 'choice', choices = 5, 7.5",
            "'solver.max_iter' takes a whole number, not 7.5",
        ),
        # keys that were silently not used
        (
            "target = 'parachute.cd', distribution = 'uniform', mean = 0.3, low = 0.4, high = 0.5",
            "a uniform's 'mean' only centres half_width",
        ),
        (
            "target = 'parachute.cd', distribution = 'truncated_normal', sigma = 0.01, "
            "truncate_sigma = 2, low = 0.3, high = 0.6",
            "give truncate_sigma or low/high for the bounds, not both",
        ),
        (
            "target = 'parachute.cd', distribution = 'truncated_normal', sigma = 0.01, "
            "half_width = 0.02, truncate_sigma = 3",
            "give truncate_sigma or half_width for the bounds, not both",
        ),
    ],
)
def test_dispersion_errors(tmp_path, case2_text, group, message):
    text = case2_text + f"\n$dispersion  {group}  $end\n"
    path, result = run_check(tmp_path, text)
    assert result.exit_code == 1 and "Traceback" not in result.output
    assert f"{path}:{line_of(text, group)}:" in result.stderr, result.stderr
    assert message in result.stderr, result.stderr


@pytest.mark.parametrize(
    "group, key",
    [
        ("target = 'parachute.mass', distribution = 'uniform', low = -5, high = 5", "low"),
        ("target = 'parachute.mass', distribution = 'uniform', low = 1, high = -0.5", "high"),
        ("target = 'parachute.mass', distribution = 'choice', choices = 16, -1", "-1"),
        ("target = 'solver.max_iter', distribution = 'normal', sigma = 1", "distribution"),
        (
            "target = 'parachute.cd', distribution = 'uniform', mean = 0.3, low = 0.4, high = 0.5",
            "mean",
        ),
    ],
)
def test_dispersion_value_errors_point_at_the_key(tmp_path, case2_text, group, key):
    text = case2_text + f"\n$dispersion  {group}  $end\n"
    path, result = run_check(tmp_path, text)
    assert result.exit_code == 1 and "Traceback" not in result.output
    line = line_of(text, group)
    col = text.splitlines()[line - 1].index(key) + 1
    assert f"{path}:{line}:{col}:" in result.stderr, result.stderr


def test_dispersion_bounds_a_run_can_use_pass(tmp_path, case2_text):
    groups = [
        "target = 'parachute.mass', distribution = 'uniform', low = 0.5, high = 30",
        "target = 'single_riser.c', distribution = 'uniform', low = 0, high = 900",  # c >= 0
        "target = 'solver.max_iter', distribution = 'choice', choices = 20, 40",
        "target = 'run.t_max', distribution = 'truncated_normal', sigma = 1, truncate_sigma = 2",
    ]
    text = case2_text + "".join(f"\n$dispersion  {g}  $end\n" for g in groups)
    path, result = run_check(tmp_path, text)
    assert result.exit_code == 0, result.output


def test_override_errors_and_success(tmp_path):
    deck = tmp_path / "case2.deck"
    shutil.copy(DECKS / "case2_equilibrium.deck", deck)
    bad = CliRunner().invoke(main, ["check", str(deck), "--set", "parachute.cdd=0.5"])
    assert bad.exit_code == 1 and "Traceback" not in bad.output
    assert (
        "--set#1:1:1: unknown value path 'parachute.cdd'; did you mean 'parachute.cd'" in bad.stderr
    )
    neg = CliRunner().invoke(main, ["check", str(deck), "--set", "lander.mass=-1"])
    assert neg.exit_code == 1 and "mass of 'lander' must be > 0" in neg.stderr
    assert "--set#1:1:1" in neg.stderr
    good = CliRunner().invoke(
        main,
        ["check", str(deck), "--set", "parachute.cd=0.5", "--set", "initial.lander.altitude_km=9"],
    )
    assert good.exit_code == 0, good.output


def test_good_decks_print_ok(tmp_path):
    result = CliRunner().invoke(main, ["check", str(DECKS)])
    assert result.exit_code == 0, result.output
    assert result.stdout.count("OK ") == len(list(DECKS.glob("*.deck")))


def test_unreadable_and_binary_files(tmp_path):
    result = CliRunner().invoke(main, ["check", str(tmp_path / "missing.deck")])
    assert result.exit_code == 1 and "cannot read the deck" in result.stderr
    binary = tmp_path / "bin.deck"
    binary.write_bytes(b"$run\n\xff\xfe $end")
    result = CliRunner().invoke(main, ["check", str(binary)])
    assert result.exit_code == 1 and f"{binary}:2:1: the file is not UTF-8 text" in result.stderr
    assert "Traceback" not in result.output


@pytest.mark.parametrize(
    "first, second",
    [
        ("initial.lander.velocity_enu[0]", "initial.lander.horizontal_speed"),
        ("lander.ixx", "lander.inertia[0]"),
        ("lander.inertia[0]", "lander.ixx"),
    ],
)
def test_two_dispersions_of_one_value_are_refused(tmp_path, case2_text, first, second):
    # check said OK; the later draw silently replaced the earlier (its read-back column
    # repeated the later one's values)
    groups = [
        f"$dispersion  target = '{first}', distribution = 'uniform', half_width = 0.5  $end",
        f"$dispersion  target = '{second}', distribution = 'uniform', half_width = 0.5  $end",
    ]
    text = case2_text + "\n" + "\n".join(groups) + "\n"
    path, result = run_check(tmp_path, text)
    assert result.exit_code == 1 and "Traceback" not in result.output
    line = line_of(text, groups[1])
    assert f"{path}:{line}:1: '{second}' also sets '{first}'" in result.stderr, result.stderr
    assert "disperse only one of them" in result.stderr


def test_speed_and_heading_dispersions_do_not_overlap(tmp_path, case2_text):
    text = case2_text.replace("velocity_enu = 0.0, 0.0, 0.0", "velocity_enu = 1.0, 0.5, 0.0", 1)
    text += (
        "\n$dispersion  target = 'initial.lander.horizontal_speed', distribution = 'uniform', low = 0, high = 3  $end"
        "\n$dispersion  target = 'initial.lander.heading', distribution = 'uniform', low = 0, high = 6  $end\n"
    )
    path, result = run_check(tmp_path, text)
    assert result.exit_code == 0, result.output


def test_phase_and_model_problems_come_in_the_same_pass(tmp_path, case2_text):
    """A typo in a $phase was reported only once the rest of the deck was right, and a
    value no model can use (a negative mass) only once the phases were: each fix
    revealed the next problem, a pass per group."""
    text = edit(case2_text, "end = 'time', value = 60.0", "end = 'tme', value = 60.0, dirction = 1")
    typo = edit(text, "mass = 16.0", "mas = 16.0")
    path, result = run_check(tmp_path, typo)
    assert result.exit_code == 1
    for message in ("unknown key 'mas'", "not 'tme'; did you mean 'time'?", "'dirction'"):
        assert message in result.stderr, result.stderr
    assert f"bad.deck:{line_of(typo, 'dirction')}:" in result.stderr
    negative = edit(text, "mass = 16.0", "mass = -16.0")
    path, result = run_check(tmp_path, negative)
    assert "mass of 'parachute' must be > 0, not -16.0 kg" in result.stderr, result.stderr
    assert "unknown key 'dirction' in $phase; did you mean 'direction'?" in result.stderr
    assert "3 problems found" in result.stderr


@pytest.mark.parametrize("override", ["parachute.inertia[4]=-5", "parachute.iyy=-5"])
def test_an_override_that_breaks_a_whole_value_is_located_at_the_override(override):
    """--set of one inertia element made the tensor not positive definite, and the problem
    was located at the deck's inertia key (whose values are fine), not at the --set."""
    result = CliRunner().invoke(
        main, ["check", str(DECKS / "case2_equilibrium.deck"), "--set", override]
    )
    assert result.exit_code == 1 and "Traceback" not in result.output
    assert "--set#1:1:1: inertia of 'parachute' is not positive definite" in result.stderr, (
        result.stderr
    )


@pytest.mark.parametrize(
    "old, new, message",
    [
        (
            "name = 'parachute'",
            "name = 'para chute'",
            "body name 'para chute': a name must be letters, digits and _",
        ),
        ("name = 'parachute'", "name = ''", "body name is empty"),
        (
            "attach = 'riser', -8.0, 0.0, 0.0",
            "attach(1) = 'riser', -8.0, 0.0, 0.0",
            "'attach' is a single value, not a list",
        ),
    ],
)
def test_a_refused_name_or_attach_point_is_one_problem(tmp_path, case2_text, old, new, message):
    """A body whose name or attach point was refused gave follow-on problems for the same
    mistake: "line end 'parachute.riser' is neither ...; did you mean 'para chute.riser'?"
    (a name just refused), "$initial names body 'parachute', which does not exist", and
    "body 'parachute' has no attach point 'riser'"."""
    text = edit(case2_text, old, new)
    path, result = run_check(tmp_path, text)
    assert result.exit_code == 1 and "Traceback" not in result.output
    assert message in result.stderr and "1 problem found" in result.stderr, result.stderr
