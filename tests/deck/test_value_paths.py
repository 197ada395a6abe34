"""Every model value path can be set in a ``$phase`` and reaches the physics (issue 8 item 1).

One grammar, one setter (``posttraj.model.paths``) for ``--set``, ``$phase set``, the
deck check and the executive.  For every path a ``$phase set`` accepts (on three
vehicles covering the three atmosphere models, a CD table, a wind table, a gust, a
rotating oblate planet, a point-mass and an equilibrium confluence and a 3DOF body):

* ``check`` accepts the deck and ``run`` does not crash;
* the value *reaches the physics as it implies*: a first phase that sets it gives,
  bit for bit, the trajectory of the deck written with that value (``--set``), and
  that trajectory differs from the nominal one;
* set by a later phase it changes nothing before that phase and something after.

Physical direction is checked for a few values where it is obvious (more drag area ->
slower descent, heavier lander -> faster, wind scaled -> more drift).
"""

from __future__ import annotations

import re

import numpy as np
import pytest
from deck_helpers import DECKS

from posttraj.deck.errors import DeckError
from posttraj.deck.load import loads_deck
from posttraj.executive.run import simulate
from posttraj.model import paths

T_A, T_B = 0.2, 0.4  # phase ends [s]

_ATMOSPHERES = {
    "table": """$atmosphere model = 'table'
  altitude = 0.0, 4000.0, 8000.0, 12000.0
  density = 0.015, 0.012, 0.0095, 0.0075
  speed_of_sound = 245.0, 240.0, 236.0, 232.0
$end
$wind altitude = 0.0, 8100.0, 12000.0, east = 2.0, 10.0, 12.0, north = 0.5, 2.0, 3.0
  up = 0.0, 0.3, 0.5, scale = 1.0 $end
$gust start_time = 0.05, duration = 0.3, east = 6.0, north = 1.0, up = -2.0 $end
""",
    "constant": """$atmosphere model = 'constant', density = 0.0135, speed_of_sound = 240.0 $end
$wind altitude = 0.0, east = 4.0, north = 1.0, up = 0.2 $end
""",
    "exponential": """$atmosphere model = 'exponential', density0 = 0.015, scale_height = 11000.0
  reference_altitude = 0.0, speed_of_sound = 240.0, density_scale = 1.0 $end
""",
}

# the parachute's drag: a CD vs Mach table with the table atmosphere, a plain CD otherwise
_CANOPY_DRAG = {
    "table": "cd_mach = 0.0, 0.05, 0.5, 2.0, cd_values = 0.46, 0.47, 0.55, 0.6",
    "constant": "cd = 0.46",
    "exponential": "cd = 0.46",
}


def _deck(atm: str, set_a=(), set_b=()) -> str:
    def sets(items):
        return "\n".join(f"  set = '{p}', {_literal(v)}" for p, v in items)

    probe = atm == "constant"  # a 3DOF body hanging under the lander
    return f"""
$run t_max = 5.0, dt = 0.002, output_dt = 0.01 $end
$planet mu = 4.2828286853e13, r_equator = 3393940.0, r_polar = 3376780.0
  omega = 7.0882e-5, j2 = 1.96045e-3, j3 = 3.1e-5, j4 = -1.5e-5 $end
{_ATMOSPHERES[atm]}
$body name = 'parachute', dof = 6, mass = 16.0, inertia = 253.7, 1126.5, 1126.5
  {_CANOPY_DRAG[atm]}, sref = 178.47, cp = 1.57, 0.05, -0.03
  attach = 'riser', -8.0, 0.0, 0.0 $end
$body name = 'lander', dof = 6, mass = 761.0, inertia = 238.02, 179.13, 212.51
  cd = 0.8, sref = 2.0, cp = 0.2, 0.01, 0.02
  attach = 'riser_1', 1.0, 0.5, 0.0, 'riser_2', 1.0, -0.25, 0.4330127018922193,
           'riser_3', 1.0, -0.25, -0.4330127018922193{", 'tether', -1.0, 0.0, 0.0" if probe else ""}
$end
{"$body name = 'probe', dof = 3, mass = 20.0, cd = 1.0, sref = 0.3, attach = 'top', 0.0, 0.0, 0.0 $end" if probe else ""}
$confluence name = 'swivel', model = 'point_mass', mass = 1.0 $end
$confluence name = 'confluence', model = 'equilibrium' $end
$line name = 'single_riser', from = 'parachute.riser', to = 'swivel', l0 = 1.832, k = 60000.0, c = 600.0 $end
$line name = 'bridle', from = 'swivel', to = 'confluence', l0 = 1.0, k = 60000.0, c = 600.0 $end
$line name = 'riser_1', from = 'confluence', to = 'lander.riser_1', l0 = 0.71524, k = 47000.0, c = 470.0 $end
$line name = 'riser_2', from = 'confluence', to = 'lander.riser_2', l0 = 0.71524, k = 47000.0, c = 470.0 $end
$line name = 'riser_3', from = 'confluence', to = 'lander.riser_3', l0 = 0.71524, k = 47000.0, c = 470.0 $end
{"$line name = 'tether', from = 'lander.tether', to = 'probe.top', l0 = 2.95, k = 500.0, c = 20.0 $end" if probe else ""}
$initial body = 'lander', altitude = 8000.0, latitude_deg = 30.0, longitude_deg = 137.4
  velocity_enu = 3.0, 1.0, -60.0, euler_deg = 2.0, 3.0, 4.0, omega = 0.01, 0.02, 0.03 $end
$initial body = 'parachute', relative_to = 'lander', offset_enu = 0.0, 0.0, 12.34
  velocity_enu = 3.0, 1.0, -60.0, omega = 0.01, 0.0, 0.0 $end
$initial confluence = 'swivel', relative_to = 'lander', offset_enu = 0.0, 0.0, 2.52 $end
{"$initial body = 'probe', relative_to = 'lander', offset_enu = 0.0, 0.0, -4.0, velocity_enu = 3.0, 1.0, -60.5 $end" if probe else ""}
$phase name = 'a', end = 'time', value = {T_A}
{sets(set_a)}
$end
$phase name = 'b', end = 'time', value = {T_B}
{sets(set_b)}
$end
"""


def _literal(v) -> str:
    return f"'{v}'" if isinstance(v, str) else repr(float(v))


def _run(text):
    deck = loads_deck(text, source="paths.deck")
    return deck.run, simulate(deck.run)


# values that act only together with another one (set in the same phase)
def _companions(run, path):
    names = path.split(".")
    conf = {c.name: c for c in run.system.confluences}
    if names[0] in conf and names[1] == "mass" and conf[names[0]].model == "equilibrium":
        return [(f"{names[0]}.model", "point_mass")]  # a massless solved point has no mass
    if names[0] in conf and names[1] == "model" and conf[names[0]].model == "equilibrium":
        return [(f"{names[0]}.mass", 2.0)]  # a point mass needs a mass
    m = re.fullmatch(r"(\w+)\.inertia\[(\d)\]", path)
    if m and int(m.group(2)) not in (0, 4, 8):  # an off-diagonal term and its transpose
        i = int(m.group(2))
        return [(f"{m.group(1)}.inertia[{3 * (i % 3) + i // 3}]", None)]
    return []


def _inert(run, path) -> str:
    """Why setting ``path`` legitimately changes nothing in this vehicle ('' if it must)."""
    wind = run.system.wind
    calm = not any(any(getattr(wind, c)) for c in ("east", "north", "up"))
    if path == "wind.scale" and calm:
        return "no wind to scale"
    if path.startswith("wind.altitude") and (calm or len(wind.altitude) == 1):
        return "a one-row (or calm) wind table is the same at every altitude"
    return ""


def _new_value(run, path):
    old = paths.get_value(run, path)
    if isinstance(old, str):
        return "equilibrium" if old == "point_mass" else "point_mass"
    name = re.sub(r"\[\d+\]$", "", path).split(".")[-1]
    special = {
        "r_polar": old - 50.0,  # a planet a little less (or more) oblate
        "r_equator": old + 50.0,
        "omega": 1.3 * old if old else 1e-4,
        "start_time": 0.5 * old,
        "altitude": old + 300.0,  # a table's altitude column: shift the profile
        "l0": old * 1.002,
        "mass": old * 1.5 if old else 2.0,
    }
    if name in special and "inertia" not in path:
        return special[name]
    if re.search(r"inertia\[[123567]\]", path):
        return 5.0
    if "attach" in path or name in ("cp",):
        return old + 0.05
    if old == 0.0:
        return 0.01
    return old * 1.1


def _table_row(run, path):
    """``path[i]`` for a table column: the row just above the lander's altitude."""
    ref = paths.resolve(run, path)
    if ref.kind != "table":
        return path
    if path.startswith(("atmosphere.", "wind.")):
        alts = paths.get_value(run, path.split(".")[0] + ".altitude")
        i = next((k for k, a in enumerate(alts) if a > 8000.0), len(alts) - 1)
    else:  # CD vs Mach: Mach ~0.25 at 60 m/s
        mach = paths.get_value(run, path.split(".")[0] + ".cd_mach")
        i = next(k for k, m in enumerate(mach) if m > 0.25)
    return f"{path}[{i}]"


def _phase_paths(run):
    out = []
    for p in paths.list_paths(run, phase=True):
        kind = paths.path_kind(run, p)
        if kind == "vector":
            continue  # set by element
        out.append(_table_row(run, p))
    return out


def _cases():
    cases = []
    for atm in _ATMOSPHERES:
        run = loads_deck(_deck(atm), source="paths.deck").run
        cases += [(atm, p) for p in _phase_paths(run)]
    return cases


CASES = _cases()
NOMINAL: dict[str, tuple] = {}


def _nominal(atm):
    if atm not in NOMINAL:
        NOMINAL[atm] = _run(_deck(atm))
    return NOMINAL[atm]


def _same(a, b) -> bool:
    keys = [k for k in a.columns if k != "phase"]
    return keys == [k for k in b.columns if k != "phase"] and all(
        np.array_equal(a.columns[k], b.columns[k], equal_nan=True) for k in keys
    )


def test_every_documented_family_is_covered():
    """Each phase path's field appears in decks/README.md's value-path table, and the
    cases cover bodies, lines, confluences, planet, atmosphere, wind and gust."""
    text = (DECKS / "README.md").read_text()
    section = text[text.index("## Value paths") : text.index("## Errors")]
    heads = set()
    for _atm, path in CASES:
        field = re.sub(r"\[\d+\]$", "", path).split(".")[-1]
        if ".attach." in path:
            field = "attach"
        assert re.search(rf"[.`]{re.escape(field)}\b", section), path
        heads.add(path.split(".")[0])
    assert {"planet", "atmosphere", "wind", "gust", "parachute", "lander", "probe"} <= heads
    assert {"single_riser", "riser_1", "swivel", "confluence", "tether"} <= heads
    assert len(CASES) > 150


@pytest.mark.parametrize(("atm", "path"), CASES, ids=[f"{a}:{p}" for a, p in CASES])
def test_phase_set_reaches_the_physics(atm, path):
    run0, nominal = _nominal(atm)
    assert nominal.status.ok, nominal.reason
    value = _new_value(run0, path)
    items = [(path, value)]
    for other, v in _companions(run0, path):
        items.append((other, value if v is None else v))
    to_point_mass = any(p.endswith(".model") for p, _ in items) and "point_mass" in [
        v for _, v in items
    ]
    if to_point_mass:
        # equilibrium -> point mass from the start needs an $initial: a check error
        with pytest.raises(DeckError, match="initial"):
            _run(_deck(atm, set_a=items))
    else:
        # the same value written in the deck (what --set does)
        expected = simulate(paths.set_values(run0, items))
        assert expected.status.ok, expected.reason
        if _inert(run0, path):
            assert _same(expected, nominal), path
            return
        assert not _same(expected, nominal), f"{path} = {value!r} changes nothing"
        # a first phase that sets it
        _, got = _run(_deck(atm, set_a=items))
        assert got.status.ok, got.reason
        assert _same(got, expected), f"{path}: phase set differs from the deck value"
    # a later phase that sets it: nothing changes before, something after
    _, later = _run(_deck(atm, set_b=items))
    assert later.status.ok, later.reason
    t = nominal.time
    before = t < T_A
    k = int(before.sum())
    assert np.array_equal(later.time[:k], t[:k])
    for col in nominal.columns:
        if col != "phase":
            assert np.array_equal(later.columns[col][:k], nominal.columns[col][:k], equal_nan=True)
    assert not _same(later, nominal), f"{path} set in phase 'b' changes nothing"


def test_phase_set_direction():
    """More canopy area -> slower; heavier lander -> faster; more wind -> more drift."""
    run0, nominal = _nominal("exponential")

    def speed(traj):
        # inertial; the planet's rotation is the same in both
        return np.linalg.norm([traj.columns[f"lander.v_BN_N[{i}]"][-1] for i in range(3)])

    _, bigger = _run(_deck("exponential", set_b=[("parachute.sref", 300.0)]))
    _, heavier = _run(_deck("exponential", set_b=[("lander.mass", 2000.0)]))
    assert speed(bigger) < speed(nominal) < speed(heavier)
    _, calm = _run(_deck("constant", set_a=[("wind.scale", 0.0)]))
    _, windy = _run(_deck("constant", set_a=[("wind.scale", 3.0)]))
    east = lambda tr: tr.columns["lander.longitude"][-1]  # noqa: E731
    assert east(calm) < east(windy)


@pytest.mark.parametrize(
    ("path", "value"), [("parachute.cp[0]", 1.0), ("planet.j2", 1e-3), ("wind.scale", 2.0)]
)
def test_issue8_minimal_phase_sets_run(path, value, case2_text):
    """Issue 8 item 1: these passed check, then crashed the run (TypeError / KeyError)."""
    text = case2_text.replace(
        "$phase  name = 'descent', end = 'time', value = 60.0  $end",
        "$phase name = 'a', end = 'time', value = 0.1 $end\n"
        f"$phase name = 'b', end = 'time', value = 0.2, set = '{path}', {value} $end",
    )
    deck = loads_deck(text, source="case2.deck")
    traj = simulate(deck.run)
    assert traj.status.ok, traj.reason


@pytest.mark.parametrize(
    ("path", "message"),
    [
        ("run.dt", r"not a model value a phase can change \(run\.\* holds for the whole run"),
        ("initial.lander.altitude", "initial.* holds for the whole run"),
        ("solver.max_iter", "solver.* holds for the whole run"),
        ("parachute.cdd", "did you mean 'parachute.cd'"),
    ],
)
def test_phase_set_of_a_run_value_is_a_located_error(path, message, case2_text):
    text = case2_text.replace("value = 60.0  $end", f"value = 60.0, set = '{path}', 1.0 $end")
    with pytest.raises(DeckError, match=message) as err:
        loads_deck(text, source="case2.deck")
    assert err.value.problems[0].line == len(case2_text[: case2_text.index("$phase")].split("\n"))
    assert len(err.value.problems) == 1


def test_set_system_value_is_the_run_setter():
    """The executive's setter is set_value on run.system (one implementation)."""
    run = loads_deck(_deck("table"), source="paths.deck").run
    for path in _phase_paths(run):
        if paths.path_kind(run, path) == "str":
            continue
        v = _new_value(run, path)
        assert paths.set_system_value(run.system, path, v) == paths.set_value(run, path, v).system
    with pytest.raises(paths.PathError, match="not a model value"):
        paths.set_system_value(run.system, "run.dt", 0.1)


# --- canopy and deployment values: run-wide (--set, dispersions), not phase-settable ---
_CANOPY_DECK = """
$run t_max = 1.0, dt = 1.0d-3, output_dt = 0.01 $end
$planet mu = 3.986004418e14, r_equator = 6378137.0, r_polar = 6378137.0 $end
$atmosphere model = 'us1976' $end
$body name = 'main', dof = 3, mass = 5.0, cd = 0.8, sref = 60.0, attach = 'riser', 0.0, 0.0, 0.0 $end
$body name = 'drogue', dof = 3, mass = 1.0, cd = 0.6, sref = 4.0, attach = 'top', 0.0, 0.0, 0.0 $end
$body name = 'vehicle', dof = 6, mass = 100.0, inertia = 20.0, 30.0, 30.0, cd = 1.0, sref = 0.5
  attach = 'top', 0.5, 0.0, 0.0 $end
$line name = 'riser', from = 'main.riser', to = 'vehicle.top', l0 = 6.0, k = 20000.0, c = 200.0 $end
$line name = 'tether', from = 'drogue.top', to = 'vehicle.top', l0 = 4.0, k = 5000.0, c = 50.0 $end
$canopy body = 'main', stretch_line = 'riser', cds_initial = 0.1 $end
$stage canopy = 'main', name = 'reef', cds = 6.0, n = 2, fill_time = 0.05 $end
$stage canopy = 'main', name = 'mid', cds = 20.0, disreef_delay = 0.1, law = 'table',
  tau = 0, 0.5, 1.0, cds_fraction = 0, 0.7, 1.0, fill_distance = 1.5 $end
$stage canopy = 'main', name = 'full', disreef = 'speed', target = 'main', value = 30.0,
  direction = 'falling', n = 1, fill_time = 0.1 $end
$canopy body = 'drogue', stretch_time = 0.02, cds_initial = 0.05 $end
$stage canopy = 'drogue', name = 'open', n = 1, fill_time = 0.05 $end
$deploy bag = 'main', vehicle = 'vehicle', speed = 25.0, direction = 1.0, 0.0, 0.0 $end
$initial body = 'vehicle', altitude = 3000.0, latitude_deg = 10.0, longitude_deg = 20.0
  velocity_enu = 30.0, 0.0, -40.0 $end
$initial body = 'main', relative_to = 'vehicle', offset_enu = 0.0, 0.0, 1.0 $end
$initial body = 'drogue', relative_to = 'vehicle', offset_enu = 0.0, 0.0, -3.9 $end
$phase name = 'a', end = 'time', value = 0.6 $end
"""


def _canopy_paths(run):
    return [
        p
        for p in paths.list_paths(run)
        if (".canopy." in p or ".deploy." in p) and paths.path_kind(run, p) in ("float", "int")
    ]


@pytest.fixture(scope="module")
def canopy_nominal():
    run = loads_deck(_CANOPY_DECK, source="canopy.deck").run
    traj = simulate(run)
    assert traj.status.ok, traj.reason
    names = {e.event for e in traj.events}
    # every stage and trigger kind acts within the run (so each value can change it)
    assert {"main.line_stretch", "main.disreef", "drogue.line_stretch"} <= names
    assert sum(e.event == "main.disreef" for e in traj.events) == 2
    return run, traj


def test_canopy_paths_are_listed_and_documented(canopy_nominal):
    run, _ = canopy_nominal
    got = set(_canopy_paths(run))
    want = {
        "main.canopy.cds_initial",
        "drogue.canopy.stretch_time",
        "main.canopy.reef.cds",
        "main.canopy.reef.cds_ratio",
        "main.canopy.reef.n",
        "main.canopy.reef.fill_time",
        "main.canopy.mid.fill_distance",
        "main.canopy.mid.disreef_delay",
        "main.canopy.full.disreef_value",
        "main.deploy.speed",
        "main.deploy.direction[0]",
    }
    assert want <= got
    assert "main.canopy.mid.n" not in got and "main.canopy.full.cds" not in got
    section = (DECKS / "README.md").read_text()
    section = section[section.index("## Value paths") : section.index("## Errors")]
    for p in got:
        field = re.sub(r"\[\d+\]$", "", p).split(".")[-1]
        assert re.search(rf"[.`]{re.escape(field)}\b", section), p


def _canopy_value(run, path):
    old = paths.get_value(run, path)
    if ".direction[" in path:  # a direction is normalised: tilt it, or turn it around
        return -old if old else 0.3
    return old * 1.2 if old else 0.2


@pytest.mark.parametrize(
    "path",
    [
        *_canopy_paths(loads_deck(_CANOPY_DECK, source="canopy.deck").run),
        "main.canopy.mid.tau[1]",  # a table curve's elements (valid, not listed)
        "main.canopy.mid.cds_fraction[1]",
    ],
)
def test_canopy_value_reaches_the_physics(canopy_nominal, path):
    """--set PATH=VALUE (through the deck loader) gives, bit for bit, the run of
    ``set_values`` (the setter Monte Carlo uses), and it differs from the nominal run."""
    run0, nominal = canopy_nominal
    value = _canopy_value(run0, path)
    expected = simulate(paths.set_values(run0, [(path, value)]))
    assert expected.status.ok, expected.reason
    assert not _same(expected, nominal), f"{path} = {value!r} changes nothing"
    got = simulate(loads_deck(_CANOPY_DECK, source="c.deck", overrides=[f"{path}={value!r}"]).run)
    assert _same(got, expected), path


def test_canopy_values_are_not_phase_settable_and_disperse(canopy_nominal):
    text = _CANOPY_DECK.replace(
        "$phase name = 'a', end = 'time', value = 0.6 $end",
        "$phase name = 'a', end = 'time', value = 0.3 $end\n"
        "$phase name = 'b', end = 'time', value = 0.6, set = 'main.canopy.reef.cds', 5.0 $end",
    )
    with pytest.raises(DeckError, match="hold for the whole run; use --set") as err:
        loads_deck(text, source="canopy.deck")
    assert (
        err.value.problems[0].line
        == text.split("\n").index(next(ln for ln in text.split("\n") if "set = 'main.canopy" in ln))
        + 1
    )
    with pytest.raises(DeckError, match="inflates to the body's cd \\* sref"):
        loads_deck(_CANOPY_DECK, source="c.deck", overrides=["main.canopy.full.cds=9"])
    with pytest.raises(DeckError, match="unit 'km' does not fit"):
        loads_deck(_CANOPY_DECK, source="c.deck", overrides=["main.canopy.reef.fill_time_km=1"])
    # a dispersion on a canopy value (and a unit suffix): drawn, typed and applied
    from posttraj.montecarlo.dispersions import apply, sample_inputs

    disp = _CANOPY_DECK + (
        "$dispersion target = 'main.canopy.mid.disreef_delay', distribution = 'uniform',"
        " low_ms = 80.0, high_ms = 120.0 $end\n"
        "$dispersion target = 'main.canopy.reef.cds_ratio', distribution = 'normal',"
        " sigma_percent = 5.0 $end\n"
    )
    deck = loads_deck(disp, source="d.deck")
    for d in sample_inputs(deck.dispersions, 4, 7):
        r = apply(deck.run, d)
        assert 0.08 <= r.system.canopies[0].stages[1].delay <= 0.12
        ratio = r.system.canopies[0].stages[0].cds / (0.8 * 60.0)
        assert ratio == pytest.approx(d["main.canopy.reef.cds_ratio"], rel=1e-15)


def test_a_canopy_with_a_cd_table_takes_a_set_of_its_cd():
    """A canopy's stages read cd with a CD(Mach) table (each stage's drag area times
    CD(M) / cd, its fill fraction over cd * sref), yet --set / $dispersion of its cd were
    refused as 'replaced by the table'; a body without stages still refuses it."""
    text = (
        (DECKS / "earth_droptest.deck")
        .read_text()
        .replace(
            "cd = 0.795, sref = 490.87 ",
            "cd = 0.795, aero_file = 'tables/dgb_cd_mach.csv', sref = 490.87 ",
        )
    )
    run = loads_deck(text, base_dir=DECKS, overrides=["main.cd=0.9"]).run
    assert next(b for b in run.system.bodies if b.name == "main").cd == 0.9
    with pytest.raises(DeckError, match="has a CD vs Mach table, which replaces cd"):
        loads_deck(
            (DECKS / "showcase.deck").read_text(), base_dir=DECKS, overrides=["parachute.cd=0.9"]
        )
