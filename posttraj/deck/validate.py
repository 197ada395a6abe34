"""Schema layer: RawDeck -> RunSpec (+ dispersions), SI, every name resolved.

Units are converted here once.  Every problem is reported with its file, line and
column, and all problems of a deck are collected before :class:`DeckError` is raised.
Physical checks (:mod:`posttraj.deck.checks`) run on the built RunSpec, after any
``--set`` overrides, and point back at the deck line each value came from.
"""

from __future__ import annotations

import difflib
import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields
from typing import Any

from posttraj.deck.canopy import GROUPS as CANOPY_GROUPS
from posttraj.deck.canopy import read_canopy_groups
from posttraj.deck.checks import check_run, check_system, run_warnings
from posttraj.deck.dispersions import read_dispersion, read_montecarlo
from posttraj.deck.errors import DeckError, Loc
from posttraj.deck.parse import RawDeck, RawGroup, is_non_finite_word, parse_values
from posttraj.deck.reader import (
    DIRECTIONS,
    EVENT_DIMENSION,
    Context,
    GroupReader,
    _prefixes,
    peek_text,
    suggest,
    unit_mismatch,
    unknown_unit,
)
from posttraj.deck.spec import DeckSpec, DispersionSpec
from posttraj.deck.tables import parse_table
from posttraj.model import paths
from posttraj.model.spec import (
    CONFLUENCE_MODELS,
    DAMPING_RATES,
    EVENT_KINDS,
    INTEGRATORS,
    STANDARD_ATMOSPHERES,
    TOUCHDOWN,
    Body,
    BodyInitial,
    Confluence,
    ConfluenceInitial,
    ConstantAtmosphere,
    Event,
    ExponentialAtmosphere,
    Gust,
    InitialState,
    Line,
    LineMaterial,
    Phase,
    Planet,
    RunSpec,
    SolverOptions,
    StandardAtmosphere,
    System,
    TabulatedAtmosphere,
    Wind,
    inertia_tensor,
)
from posttraj.units import UNIT_TO_SI, split_unit

SINGLE_GROUPS = ("run", "planet", "atmosphere", "wind", "gust", "solver", "montecarlo")
LIST_GROUPS = ("body", "confluence", "line", "initial", "phase", "dispersion", *CANOPY_GROUPS)
SHAPES = ("canopy", "capsule", "box", "sphere")
_NAME_RE = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")

#: read_table(relative path, loc of the key) -> (label, text), or a message saying why not
TableReader = Callable[[str, Loc], "tuple[str, str] | str"]


@dataclass
class _Names:
    bodies: dict
    lines: dict
    confluences: dict


def validate(
    raw: RawDeck,
    read_table: TableReader | None = None,
    overrides: Sequence[str] = (),
    text: str = "",
) -> DeckSpec:
    """Build a :class:`DeckSpec` from a parsed deck; raise DeckError with every problem."""
    ctx = Context(raw.source, raw.lines)
    groups: dict[str, list[RawGroup]] = {}
    guessed: set[str] = set()  # groups offered as "did you mean": not reported missing too
    for g in raw.groups:
        if g.name not in SINGLE_GROUPS + LIST_GROUPS:
            ctx.error(
                g.loc, f"unknown group '${g.name}'{suggest(g.name, SINGLE_GROUPS + LIST_GROUPS)}"
            )
            guessed.update(difflib.get_close_matches(g.name, SINGLE_GROUPS + LIST_GROUPS, 3, 0.6))
            continue
        if g.name in SINGLE_GROUPS and g.name in groups:
            first = groups[g.name][0].loc.line
            ctx.error(g.loc, f"${g.name} is given twice (first on line {first}); merge them")
            continue
        groups.setdefault(g.name, []).append(g)
        ctx.prov.setdefault(g.name, g.loc)
    for name in ("planet", "atmosphere", "body", "phase"):
        if name not in groups and name not in guessed:
            ctx.error(Loc(raw.source, 1, 1), f"the deck has no ${name} group")

    one = lambda name: groups.get(name, [None])[0]  # noqa: E731
    run_opts = _read_run(ctx, one("run"))
    planet = _read_planet(ctx, one("planet")) if one("planet") else None
    atmosphere = _read_atmosphere(ctx, one("atmosphere"), read_table) if one("atmosphere") else None
    wind = _read_wind(ctx, one("wind"), one("gust"), read_table)
    solver = _read_solver(ctx, one("solver"))
    bodies = [b for b in (_read_body(ctx, g, read_table) for g in groups.get("body", [])) if b]
    confluences = [c for c in (_read_confluence(ctx, g) for g in groups.get("confluence", [])) if c]
    names = _check_names(ctx, bodies, confluences, groups)
    lines = [
        x for x in (_read_line(ctx, g, names, read_table) for g in groups.get("line", [])) if x
    ]
    names.lines.update({ln.name: ln for ln in lines})
    _check_confluences_used(ctx, confluences, lines)
    initial = _read_initials(ctx, groups.get("initial", []), names, run_opts.get("t_start", 0.0))
    canopies, deployments, recontacts = read_canopy_groups(
        ctx, groups, names, read_table, _table_source
    )

    run = None
    if planet and atmosphere and bodies and initial is not None and not ctx.problems:
        system = System(
            planet,
            atmosphere,
            tuple(bodies),
            tuple(lines),
            tuple(confluences),
            wind,
            solver,
            canopies,
            deployments,
            recontacts,
        )
        run = RunSpec(
            system=system,
            initial=initial,
            phases=(),
            **{
                k: v
                for k, v in run_opts.items()
                if k
                in (
                    "t_max",
                    "dt",
                    "integrator",
                    "output_dt",
                    "title",
                    "ground_altitude",
                    "touchdown",
                    "strict",
                    "verify_dt",
                )
            },
        )
        before = len(ctx.problems)
        phases = _read_phases(ctx, groups.get("phase", []), names, run)
        run = RunSpec(**{**run.__dict__, "phases": tuple(phases)})
        if len(ctx.problems) > before and not overrides:
            # the model's own values too, in the same pass (check_run, which also needs
            # the phases, is not reached)
            for path, message in check_system(run.system):
                ctx.error(_where(ctx, path), message)
    else:  # the problems of the phases' own keys and names too, in the same pass
        _read_phases(ctx, groups.get("phase", []), names, None)
    dispersions: tuple[DispersionSpec, ...] = ()
    montecarlo = None
    if run is not None and not ctx.problems:
        run = _apply_overrides(ctx, run, overrides)
    if run is not None and not ctx.problems:
        for path, message in check_run(run):
            ctx.error(_where(ctx, path), message)
        montecarlo = read_montecarlo(ctx, one("montecarlo"))
        lhs_default = montecarlo is not None and montecarlo.sampling == "lhs"
        dispersions = tuple(
            d
            for d in (
                read_dispersion(ctx, g, run, lhs_default) for g in groups.get("dispersion", [])
            )
            if d
        )
        seen: dict[str, Loc] = {}
        for d in dispersions:
            if d.target in seen:
                ctx.error(
                    d.loc, f"'{d.target}' is dispersed twice (first on line {seen[d.target].line})"
                )
            if d.loc is not None:
                seen.setdefault(d.target, d.loc)
        _unused_confluence_initials(ctx, run, dispersions)
        if not ctx.problems:
            from posttraj.deck.dispersions import overlapping_dispersions

            for later, earlier in overlapping_dispersions(run, dispersions):
                line = earlier.loc.line if earlier.loc is not None else "?"
                ctx.error(
                    later.loc,
                    f"'{later.target}' also sets '{earlier.target}' (dispersed on line {line}): "
                    f"a run would not get the value drawn for '{earlier.target}' (the later "
                    "draw replaces it); disperse only one of them",
                )
    if ctx.problems or run is None:
        raise DeckError(ctx.problems)
    warnings = tuple(
        ctx.problem(ctx.values.get(path) or _where(ctx, path), msg)
        for path, msg in run_warnings(run)
    )
    seed = (
        montecarlo.seed
        if montecarlo is not None and montecarlo.seed is not None
        else run_opts.get("seed")
    )
    return DeckSpec(
        run=run,
        dispersions=dispersions,
        source=raw.source,
        text=text,
        seed=seed,
        montecarlo=montecarlo,
        provenance=dict(ctx.prov),
        value_locs=dict(ctx.values),
        warnings=warnings,
    )


_INDEXED = re.compile(r"(.+)\[([0-9]+)\]\Z")


def _where(ctx: Context, path: str) -> Loc | None:
    """Deck location of a checked value path; value i of a column read from a CSV file
    (``atmosphere.density[3]``) is located at its own cell in that file."""
    from posttraj.deck.spec import locate

    m = _INDEXED.match(path)
    if m and path not in ctx.prov:
        loc = ctx.cell(m.group(1), int(m.group(2)))
        if loc is not None:
            return loc
    return locate(ctx.prov, path)


# -- simple groups -----------------------------------------------------------
def _read_run(ctx, group) -> dict:
    if group is None:
        return {}
    allowed = {
        "title": None,
        "t_max": "time",
        "dt": "time",
        "output_dt": "time",
        "integrator": None,
        "seed": None,
        "t_start": "time",
        "ground_altitude": "length",
        "touchdown": None,
        "strict": None,
        "verify_dt": None,
    }
    r = GroupReader(ctx, group, allowed, prefix="run.")
    out = {
        "title": r.text("title"),
        "t_max": r.number("t_max"),
        "dt": r.number("dt"),
        "output_dt": r.number("output_dt"),
        "integrator": r.text("integrator", INTEGRATORS),
        "seed": r.number("seed", integer=True),
        "t_start": r.number("t_start"),
        "ground_altitude": r.number("ground_altitude"),
        "touchdown": r.text("touchdown", TOUCHDOWN),
        "strict": r.logical("strict"),
        "verify_dt": r.logical("verify_dt"),
    }
    if "run.t_start" in ctx.prov:
        ctx.prov["initial.time"] = ctx.prov["run.t_start"]
    if out["seed"] is not None and out["seed"] < 0:
        ctx.error(r.loc("seed"), "seed must be >= 0")
    return {k: v for k, v in out.items() if v is not None}


def _read_planet(ctx, group) -> Planet | None:
    allowed = {
        "name": None,
        "mu": "gm",
        "r_equator": "length",
        "r_polar": "length",
        "omega": "rate",
        "j2": None,
        "j3": None,
        "j4": None,
    }
    r = GroupReader(ctx, group, allowed, prefix="planet.")
    vals = {k: r.number(k, required=True) for k in ("mu", "r_equator")}
    vals["r_polar"] = r.number("r_polar", default=vals["r_equator"])
    for k in ("omega", "j2", "j3", "j4"):
        vals[k] = r.number(k, default=0.0)
    name = r.text("name", default="planet")
    if any(v is None for v in vals.values()):
        return None
    return Planet(name=name, **vals)


def _read_atmosphere(ctx, group, read_table):
    model = peek_text(group, "model")
    columns = {
        "altitude": "length",
        "density": "density",
        "temperature": "temperature",
        "pressure": "pressure",
        "speed_of_sound": "speed",
    }
    allowed = {
        "model": None,
        "density": "density",
        "density0": "density",
        "scale_height": "length",
        "reference_altitude": "length",
        "density_scale": None,
        "file": None,
        **columns,
    }
    per_model = {
        "constant": {"model", "density", "density_scale", "speed_of_sound"},
        "exponential": {
            "model",
            "density0",
            "scale_height",
            "reference_altitude",
            "density_scale",
            "speed_of_sound",
        },
        "table": {"model", "file", "density_scale", *columns},
        **{name: {"model", "density_scale"} for name in STANDARD_ATMOSPHERES},
    }
    r = GroupReader(ctx, group, allowed, prefix="atmosphere.")
    model = r.text("model", tuple(per_model), required=True)
    if model is None:
        return None
    for key in r.found:
        if key not in per_model[model]:
            ctx.error(r.loc(key), f"'{key}' does not apply to model '{model}'")
    scale = r.number("density_scale", default=1.0)
    if model == "constant":
        density = r.number("density", required=True)
        sound = r.number("speed_of_sound", default=None)
        return None if density is None else ConstantAtmosphere(density, scale, sound)
    if model == "exponential":
        rho0, h_s = r.number("density0", required=True), r.number("scale_height", required=True)
        h_ref = r.number("reference_altitude", default=0.0)
        sound = r.number("speed_of_sound", default=None)
        return (
            None if None in (rho0, h_s) else ExponentialAtmosphere(rho0, h_s, h_ref, scale, sound)
        )
    if model in STANDARD_ATMOSPHERES:
        return StandardAtmosphere(model, scale)
    table = _table_source(ctx, r, read_table, columns, ("altitude", "density"))
    if table is None:
        return None
    return TabulatedAtmosphere(
        altitude=table["altitude"],
        density=table["density"],
        temperature=table.get("temperature"),
        pressure=table.get("pressure"),
        speed_of_sound=table.get("speed_of_sound"),
        density_scale=scale,
    )


def _table_source(ctx, r: GroupReader, read_table, columns, required, file_key="file", rename=None):
    """Columns from ``file = '...'`` or from inline arrays; equal lengths checked.

    ``rename`` maps a CSV header to the column it fills (e.g. ``cd`` -> ``cd_values``).
    """
    if r.has(file_key):
        path = r.text(file_key)
        for key in columns:
            if r.has(key):
                ctx.error(r.loc(key), f"give '{key}' either inline or in the file, not both")
        if path is None:
            return None
        if read_table is None:
            ctx.error(r.loc(file_key), "tables cannot be read here (no deck folder)")
            return None
        got = read_table(path, r.loc(file_key))
        if isinstance(got, str):
            ctx.error(r.loc(file_key), got)
            return None
        label, text = got
        csv_columns = {(rename or {}).get(k, k): v for k, v in columns.items()}
        csv_required = tuple((rename or {}).get(k, k) for k in required)
        cells: dict = {}
        table = parse_table(ctx, label, text, csv_columns, csv_required, cells)
        if table is not None:
            back = {v: k for k, v in (rename or {}).items()}
            table = {back.get(k, k): v for k, v in table.items()}
            for key in table:
                ctx.prov[r.prefix + key] = r.loc(file_key)
            for csv_key, (k, rows) in cells.items():
                ctx.cells[r.prefix + back.get(csv_key, csv_key)] = (label, k, rows)
        return table
    table = {}
    for key in columns:
        values = r.numbers(key, required=key in required)
        if values is not None:
            table[key] = values
    if any(k not in table for k in required):
        return None
    n = len(table[required[0]])
    for key, values in table.items():
        if len(values) != n:
            ctx.error(r.loc(key), f"'{key}' has {len(values)} values but '{required[0]}' has {n}")
            return None
    return table


def _read_wind(ctx, group, gust_group, read_table) -> Wind:
    gust = None
    if gust_group is not None:
        allowed = {
            "start_time": "time",
            "duration": "time",
            "east": "speed",
            "north": "speed",
            "up": "speed",
        }
        r = GroupReader(ctx, gust_group, allowed, prefix="gust.")
        t0, dur = r.number("start_time", required=True), r.number("duration", required=True)
        amp = tuple(r.number(k, default=0.0) for k in ("east", "north", "up"))
        for i, k in enumerate(("east", "north", "up")):
            if r.has(k):
                ctx.prov[f"gust.amplitude_enu[{i}]"] = r.loc(k)
        if t0 is not None and dur is not None:
            gust = Gust(t0, dur, amp)
    if group is None:
        return Wind(gust=gust)
    columns = {"altitude": "length", "east": "speed", "north": "speed", "up": "speed"}
    r = GroupReader(ctx, group, {"file": None, "scale": None, **columns}, prefix="wind.")
    scale = r.number("scale", default=1.0)
    if not r.has("file") and not any(r.has(k) for k in columns):
        return Wind(gust=gust, scale=scale)
    table = _table_source(ctx, r, read_table, columns, ("altitude",))
    if table is None:
        return Wind(gust=gust, scale=scale)
    zeros = tuple(0.0 for _ in table["altitude"])
    return Wind(
        altitude=table["altitude"],
        east=table.get("east", zeros),
        north=table.get("north", zeros),
        up=table.get("up", zeros),
        gust=gust,
        scale=scale,
    )


def _read_solver(ctx, group) -> SolverOptions:
    if group is None:
        return SolverOptions()
    default = SolverOptions()
    allowed = {f.name: paths.FIELD_DIMENSION.get(f.name) for f in fields(SolverOptions)}
    r = GroupReader(ctx, group, allowed, prefix="solver.")
    vals = {}
    for k in allowed:
        if k == "damping_rate":
            vals[k] = r.text(k, DAMPING_RATES, default=default.damping_rate)
            continue
        integer = isinstance(getattr(default, k), int)
        vals[k] = r.number(k, default=getattr(default, k), integer=integer)
    return SolverOptions(**vals)


# -- bodies, confluences, lines ----------------------------------------------
def _read_body(ctx, group, read_table=None) -> Body | None:
    allowed = {
        "name": None,
        "dof": None,
        "mass": "mass",
        "inertia": "inertia",
        "cd": None,
        "sref": "area",
        "cp": "length",
        "attach": "length",
        "shape": None,
        "cd_mach": None,
        "cd_values": None,
        "aero_file": None,
        "aero_table": None,
        "aero_alpha": "angle",
        "aero_mach": None,
        "ca": None,
        "cn": None,
        "cm": None,
        "lref": "length",
        "cmq": None,
        "clp": None,
        "aero_axis": None,
        "added_mass": "mass",
        "added_mass_lateral": "mass",
        "inflated_diameter": "length",
        "added_mass_coefficient": None,
        "added_mass_coefficient_lateral": None,
        "added_inertia": "inertia",
        "added_inertia_coefficient": None,
    }
    name = peek_text(group, "name") or "?"
    r = GroupReader(ctx, group, allowed, multi=("attach",), prefix=name + ".")
    ctx.prov[name] = group.loc
    name = r.text("name", required=True)
    dof = r.number("dof", default=6, integer=True)
    if dof not in (3, 6):
        ctx.error(r.loc("dof"), f"dof must be 3 or 6, not {dof}")
    mass = r.number("mass", required=True)
    inertia = r.numbers("inertia", counts=(3, 6, 9), required=(dof == 6))
    if dof == 3 and inertia is not None:
        ctx.error(r.loc("inertia"), "a dof = 3 body (point mass) takes no inertia")
    cd, sref = r.number("cd", default=0.0), r.number("sref", default=0.0)
    cp = r.numbers("cp", counts=(3,), default=(0.0, 0.0, 0.0))
    if dof == 3 and r.has("cp") and any(cp):
        ctx.error(
            r.loc("cp"), "a dof = 3 body (point mass) takes no cp: its drag acts at its centre"
        )
    shape = r.text("shape", SHAPES, default="capsule")
    cd_mach, cd_values = (), ()
    if r.has("aero_file") or r.has("cd_mach") or r.has("cd_values"):
        # CD vs Mach: aero_file = 'tables/x.csv' (columns mach, cd) or inline cd_mach/cd_values
        table = _table_source(
            ctx,
            r,
            read_table,
            {"cd_mach": None, "cd_values": None},
            ("cd_mach", "cd_values"),
            file_key="aero_file",
            rename={"cd_mach": "mach", "cd_values": "cd"},
        )
        if table is not None:
            cd_mach, cd_values = tuple(table["cd_mach"]), tuple(table["cd_values"])
    aero = _read_coefficients(ctx, r, read_table)
    attach: list[tuple[str, tuple[float, float, float]]] = []
    before = len(ctx.problems)  # an attach point refused: no follow-on "has no attach point"
    for entry, factor in r.entries("attach"):
        vals = entry.values
        if not vals or len(vals) % 4:
            ctx.error(
                entry.loc,
                "'attach' takes groups of a quoted name and x, y, z: attach = 'riser', -8.0, 0.0, 0.0",
            )
            continue
        for i in range(0, len(vals), 4):
            pname, xyz = vals[i], vals[i + 1 : i + 4]
            if not isinstance(pname.value, str) or not all(
                isinstance(v.value, int | float) and not isinstance(v.value, bool) for v in xyz
            ):
                ctx.error(
                    pname.loc,
                    "'attach' takes groups of a quoted name and x, y, z: attach = 'riser', -8.0, 0.0, 0.0",
                )
                continue
            if not _NAME_RE.match(pname.value):
                ctx.error(
                    pname.loc, f"attach point name '{pname.value}' must be letters, digits and _"
                )
                continue
            if any(p == pname.value for p, _ in attach):
                ctx.error(
                    pname.loc, f"attach point '{pname.value}' is defined twice on body '{name}'"
                )
                continue
            if dof == 3 and any(v.value for v in xyz):
                ctx.error(
                    pname.loc,
                    f"a dof = 3 body (point mass) has its attach points at its centre: "
                    f"attach = '{pname.value}', 0.0, 0.0, 0.0",
                )
                continue
            x, y, z = (float(v.value) * factor for v in xyz)
            attach.append((pname.value, (x, y, z)))
            ctx.prov[f"{name}.attach.{pname.value}"] = pname.loc
    if len(ctx.problems) > before and name:
        ctx.broken.add(name)
    if name is None or mass is None or dof not in (3, 6) or (dof == 6 and inertia is None):
        if name:
            ctx.broken.add(name)
        return None
    tensor: tuple[float, ...] = (
        inertia_tensor(inertia)
        if (dof == 6 and inertia)
        else Body.__dataclass_fields__["inertia"].default  # type: ignore[assignment]
    )
    return Body(
        name=name,
        mass=mass,
        dof=dof,
        inertia=tensor,
        cd=cd,
        sref=sref,
        cp=cp,
        attach=tuple(attach),
        shape=shape,
        cd_mach=cd_mach,
        cd_values=cd_values,
        **aero,
    )


_COEFF_KEYS = ("aero_alpha", "aero_mach", "ca", "cn", "cm")


def _read_coefficients(ctx, r: GroupReader, read_table) -> dict:
    """Coefficient tables, damping derivatives and added mass of a $body (Body fields).

    ``aero_table = 'x.csv'`` holds long-form rows ``alpha[_deg], [mach,] ca, cn, cm`` on a
    full grid (any row order); inline, ``aero_alpha`` and ``aero_mach`` are the grid and
    ``ca``/``cn``/``cm`` its values alpha-major (omitted cn/cm: zero).
    """
    out: dict = {}
    for key in ("lref", "cmq", "clp", "added_mass", "inflated_diameter"):
        v = r.number(key)
        if v is not None:
            out[key] = v
    for key in (
        "added_mass_coefficient",
        "added_mass_coefficient_lateral",
        "added_inertia",
        "added_inertia_coefficient",
    ):
        v = r.number(key)
        if v is not None:
            out[key] = v
    lat = r.number("added_mass_lateral")
    if lat is not None:
        out["added_mass_lateral"] = lat
    axis = r.number("aero_axis", integer=True)
    if axis is not None:
        if axis not in (1, -1):
            ctx.error(r.loc("aero_axis"), f"aero_axis must be 1 or -1, not {axis}")
        else:
            out["aero_axis"] = axis
    if r.has("aero_table"):
        for key in _COEFF_KEYS:
            if r.has(key):
                ctx.error(r.loc(key), f"give '{key}' either inline or in aero_table, not both")
        path = r.text("aero_table")
        if path is None:
            return out
        if read_table is None:
            ctx.error(r.loc("aero_table"), "tables cannot be read here (no deck folder)")
            return out
        got = read_table(path, r.loc("aero_table"))
        if isinstance(got, str):
            ctx.error(r.loc("aero_table"), got)
            return out
        label, text = got
        cols = {"alpha": "angle", "mach": None, "ca": None, "cn": None, "cm": None}
        cells: dict = {}
        table = parse_table(ctx, label, text, cols, ("alpha", "ca"), cells)
        if table is None:
            return out
        grid, rows = _grid_from_rows(table)
        if isinstance(grid, str):  # a row twice: at its alpha cell; one missing: at the key
            k, lines = cells["alpha"]
            if rows:
                ctx.error(ctx.cell_at(label, k, lines[rows[0]]), grid)
            else:
                ctx.error(r.loc("aero_table"), f"{label}: {grid}")
            return out
        out.update(grid)
        for key in _COEFF_KEYS:
            ctx.prov[r.prefix + key] = r.loc("aero_table")
        # value i of each grid field is located at the cell of the row it came from
        for key, column in zip(_COEFF_KEYS, ("alpha", "mach", "ca", "cn", "cm"), strict=True):
            if column in cells:
                k, lines = cells[column]
                ctx.cells[r.prefix + key] = (label, k, tuple(lines[j] for j in rows[key]))
        return out
    if not any(r.has(k) for k in _COEFF_KEYS):
        return out
    alpha = r.numbers("aero_alpha", required=True)
    mach = r.numbers("aero_mach", default=())
    ca = r.numbers("ca", required=True)
    if alpha is None or ca is None:
        return out
    n = len(alpha) * max(1, len(mach))
    cn = r.numbers("cn", default=(0.0,) * n)
    cm = r.numbers("cm", default=(0.0,) * n)
    for key, vals in (("ca", ca), ("cn", cn), ("cm", cm)):
        if len(vals) != n:
            ctx.error(
                r.loc(key),
                f"'{key}' has {len(vals)} values; the grid aero_alpha x aero_mach needs "
                f"{len(alpha)} x {max(1, len(mach))} = {n} (alpha-major)",
            )
            return out
    out.update(aero_alpha=alpha, aero_mach=mach, ca=ca, cn=cn, cm=cm)
    return out


def _grid_from_rows(table: dict):
    """Grid fields from long-form rows and, for each field, the data row each of its
    values came from: ``(fields, {field: row indices})``; or why the rows are not a full
    grid: ``(message, [the offending row])`` (``[]`` for a row missing from the grid)."""
    alpha = table["alpha"]
    mach = table.get("mach") or (0.0,) * len(alpha)
    a_grid, m_grid = sorted(set(alpha)), sorted(set(mach))
    cells: dict[tuple[float, float], int] = {}  # (alpha, mach) -> its data row
    for j, (a, m) in enumerate(zip(alpha, mach, strict=True)):
        if (a, m) in cells:
            return (
                f"two rows for alpha = {math.degrees(a):.6g} deg, mach = {m!r} (data rows "
                f"{cells[(a, m)] + 1} and {j + 1})"
            ), [j]
        cells[(a, m)] = j
    missing = [(a, m) for a in a_grid for m in m_grid if (a, m) not in cells]
    if missing:
        a, m = missing[0]
        return (
            f"rows do not fill the grid of {len(a_grid)} angles x {len(m_grid)} Mach numbers "
            f"({len(missing)} missing, e.g. alpha = {math.degrees(a):.6g} deg, mach = {m:.6g})"
        ), []
    rows = [cells[(a, m)] for a in a_grid for m in m_grid]  # alpha-major
    first = {}  # the first row of each grid value
    for j in range(len(alpha) - 1, -1, -1):
        first[("a", alpha[j])], first[("m", mach[j])] = j, j
    zeros = (0.0,) * len(alpha)
    fields = dict(
        aero_alpha=tuple(a_grid),
        aero_mach=tuple(m_grid) if "mach" in table else (),
        ca=tuple(table["ca"][j] for j in rows),
        cn=tuple((table.get("cn") or zeros)[j] for j in rows),
        cm=tuple((table.get("cm") or zeros)[j] for j in rows),
    )
    sources = {
        "aero_alpha": [first[("a", a)] for a in a_grid],
        "aero_mach": [first[("m", m)] for m in m_grid],
        "ca": rows,
        "cn": rows,
        "cm": rows,
    }
    return fields, sources


def _read_confluence(ctx, group) -> Confluence | None:
    name = peek_text(group, "name") or "?"
    ctx.prov[name] = group.loc
    r = GroupReader(ctx, group, {"name": None, "model": None, "mass": "mass"}, prefix=name + ".")
    name = r.text("name", required=True)
    model = r.text("model", CONFLUENCE_MODELS, default="equilibrium")
    mass = r.number("mass", default=0.0)
    if name is None or model is None:
        if name:
            ctx.broken.add(name)
        return None
    return Confluence(name=name, model=model, mass=mass)


def _check_names(ctx, bodies, confluences, groups) -> _Names:
    seen: dict[str, tuple[str, Loc]] = {}
    items = [("body", g) for g in groups.get("body", [])]
    items += [("confluence", g) for g in groups.get("confluence", [])]
    items += [("line", g) for g in groups.get("line", [])]
    for kind, group in items:
        name = peek_text(group, "name")
        if name is None:
            continue
        loc = group.loc
        if not _NAME_RE.match(name):
            shown = "is empty" if not name else f"'{name}'"
            ctx.error(
                loc,
                f"{kind} name {shown}: a name must be letters, digits and _, not starting "
                "with a digit (it is used in value paths)",
            )
            ctx.broken.add(name)  # no follow-on errors about it
        elif name in paths.RESERVED:
            ctx.error(loc, f"'{name}' is a reserved word and cannot name a {kind}")
        elif name in seen:
            other, first = seen[name]
            ctx.error(
                loc, f"duplicate name '{name}': already used by the {other} on line {first.line}"
            )
        seen.setdefault(name, (kind, loc))
    # a body or confluence whose name was refused is no name to offer as "did you mean"
    return _Names(
        {b.name: b for b in bodies if _NAME_RE.match(b.name)},
        {},
        {c.name: c for c in confluences if _NAME_RE.match(c.name)},
    )


def _endpoints(names: _Names) -> list[str]:
    ends = [f"{b.name}.{p}" for b in names.bodies.values() for p, _ in b.attach]
    return ends + list(names.confluences)


def _read_line(ctx, group, names: _Names, read_table=None) -> Line | None:
    name = peek_text(group, "name") or "?"
    ctx.prov[name] = group.loc
    allowed = {
        "name": None,
        "from": None,
        "to": None,
        "l0": "length",
        "k": "stiffness",
        "c": "damping",
        "ea": "force",
        "material_file": None,
        "strain": None,
        "load": "force",
        "loss_factor": None,
        "unload_file": None,
        "unload_strain": None,
        "unload_load": "force",
    }
    r = GroupReader(ctx, group, allowed, prefix=name + ".")
    name = r.text("name", required=True)
    ends = []
    for key in ("from", "to"):
        end = r.text(key, required=True)
        if end is not None and not _endpoint_ok(ctx, r.loc(key), end, names):
            end = None
        ends.append(end)
    if ends[0] is not None and ends[0] == ends[1]:
        ctx.error(r.loc("to"), f"line '{name}' starts and ends at '{ends[0]}'")
    l0 = r.number("l0", required=True)
    c = r.number("c", default=0.0)
    stiffness_keys = [key for key in ("k", "ea", "material_file", "strain") if r.has(key)]
    if len(stiffness_keys) > 1:
        ctx.error(
            r.loc(stiffness_keys[1]),
            f"line '{name}': give one of k, ea, a load-strain table (strain/load or "
            f"material_file), not both '{stiffness_keys[0]}' and '{stiffness_keys[1]}'",
        )
    k, material, ok = 0.0, None, True
    if not stiffness_keys:
        if not r.suggested & {"k", "ea", "strain", "material_file"}:  # a misspelling said
            ctx.error(
                group.loc,
                f"line '{name or '?'}' has no stiffness: give k [N/m], ea [N] (the load per unit "
                "strain), or a load-strain table (strain and load, or material_file)",
            )
        ok = False
    elif stiffness_keys[0] == "k":
        k = r.number("k", required=True)
        ok = k is not None
    for key in ("loss_factor", "unload_file", "unload_strain", "unload_load"):
        if r.has(key) and (not stiffness_keys or stiffness_keys[0] == "k"):
            ctx.error(r.loc(key), f"'{key}' needs a line material (ea or a load-strain table)")
    if stiffness_keys and stiffness_keys[0] != "k":
        material = _read_material(ctx, r, name, stiffness_keys[0], read_table)
        ok = material is not None
    if None in (name, ends[0], ends[1], l0) or not ok:
        if name:
            ctx.broken.add(name)
        return None
    return Line(name=name, end_a=ends[0], end_b=ends[1], l0=l0, k=k, c=c, material=material)


def _read_material(ctx, r: GroupReader, name: str, kind: str, read_table) -> LineMaterial | None:
    """The line material of a $line: ea, or a load-strain table; optional hysteresis."""
    ea, strain, load = None, (), ()
    if kind == "ea":
        ea = r.number("ea", required=True)
        if ea is None:
            return None
    else:
        table = _table_source(
            ctx,
            r,
            read_table,
            {"strain": None, "load": "force"},
            ("strain", "load"),
            file_key="material_file",
        )
        if table is None:
            return None
        strain, load = table["strain"], table["load"]
    if r.has("loss_factor") and (r.has("unload_file") or r.has("unload_strain")):
        ctx.error(r.loc("loss_factor"), "give loss_factor or an unloading curve, not both")
    loss = r.number("loss_factor", default=0.0)
    unload_strain, unload_load = (), ()
    if r.has("unload_file") or r.has("unload_strain") or r.has("unload_load"):
        table = _table_source(
            ctx,
            r,
            read_table,
            {"unload_strain": None, "unload_load": "force"},
            ("unload_strain", "unload_load"),
            file_key="unload_file",
            rename={"unload_strain": "strain", "unload_load": "load"},
        )
        if table is None:
            return None
        unload_strain, unload_load = table["unload_strain"], table["unload_load"]
    return LineMaterial(
        ea=ea,
        strain=strain,
        load=load,
        loss_factor=0.0 if loss is None else loss,
        unload_strain=unload_strain,
        unload_load=unload_load,
    )


def _a_name_was_refused(ctx) -> bool:
    """True if a group's name was refused (not letters, digits and _): a reference to an
    unknown name may then be to it, and its error would only follow the first."""
    return any(not _NAME_RE.match(b) for b in ctx.broken)


def _endpoint_ok(ctx, loc, end: str, names: _Names) -> bool:
    if end in names.confluences:
        return True
    body, _, point = end.partition(".")
    if body in ctx.broken or any(end.startswith(b + ".") for b in ctx.broken if "." in b):
        return False
    if body in names.bodies:
        points = [p for p, _ in names.bodies[body].attach]
        if point in points:
            return True
        if not point:
            opts = ", ".join(f"'{body}.{p}'" for p in points) or "none defined"
            ctx.error(loc, f"'{end}' is a body: name one of its attach points ({opts})")
        else:
            have = (
                ", ".join(f"'{body}.{p}'" for p in points) or "none: add attach = 'name', x, y, z"
            )
            ctx.error(
                loc,
                f"body '{body}' has no attach point '{point}'; its attach points are {have}",
            )
        return False
    if _a_name_was_refused(ctx):
        return False  # the body or confluence whose name was refused may be the one meant
    ctx.error(
        loc,
        f"line end '{end}' is neither a confluence nor body.attach_point{suggest(end, _endpoints(names))}",
    )
    return False


def _check_confluences_used(ctx, confluences, lines) -> None:
    if ctx.broken:
        return  # a broken line may be the one that uses it
    for conf in confluences:
        if not any(conf.name in (ln.end_a, ln.end_b) for ln in lines):
            ctx.error(ctx.prov.get(conf.name), f"confluence '{conf.name}' has no lines")


# -- initial state ------------------------------------------------------------
def _read_initials(ctx, groups, names: _Names, t_start) -> InitialState | None:
    bodies: dict[str, BodyInitial] = {}
    confs: dict[str, ConfluenceInitial] = {}
    locs: dict[str, Loc] = {}
    allowed = {
        "body": None,
        "confluence": None,
        "relative_to": None,
        "altitude": "length",
        "latitude": "angle",
        "longitude": "angle",
        "offset_enu": "length",
        "velocity_enu": "speed",
        "euler": "angle",
        "omega": "rate",
    }
    for g in groups:
        target = peek_text(g, "body") or peek_text(g, "confluence") or "?"
        r = GroupReader(ctx, g, allowed, prefix=f"initial.{target}.")
        ctx.prov[f"initial.{target}"] = g.loc
        body, conf = r.text("body"), r.text("confluence")
        if (body is None) == (conf is None):
            if not (r.has("body") or r.has("confluence")) or (body and conf):
                ctx.error(g.loc, "$initial needs exactly one of body = '...' or confluence = '...'")
            continue
        name = body if body is not None else conf
        assert name is not None
        if name in locs:
            ctx.error(g.loc, f"'{name}' has two $initial groups (first on line {locs[name].line})")
            continue
        pool = names.bodies if body is not None else names.confluences
        if name in ctx.broken:
            continue
        if name not in pool and _a_name_was_refused(ctx):
            continue  # it may name the body or confluence whose name was refused
        if name not in pool:
            kind = "body" if body is not None else "confluence"
            ctx.error(
                r.loc(kind),
                f"$initial names {kind} '{name}', which does not exist{suggest(name, pool)}",
            )
            continue
        locs[name] = g.loc
        rel = r.text("relative_to")
        vec = lambda key, r=r: r.numbers(key, counts=(3,), default=(0.0, 0.0, 0.0))  # noqa: E731
        if rel is not None and rel in ctx.broken:
            continue
        if rel is not None and rel not in names.bodies:
            ctx.error(
                r.loc("relative_to"),
                f"relative_to names '{rel}', which is not a body{suggest(rel, names.bodies)}",
            )
            continue
        if body:
            if rel is not None:
                for key in ("altitude", "latitude", "longitude"):
                    if r.has(key):
                        ctx.error(
                            r.loc(key), f"'{key}' does not apply with relative_to (use offset_enu)"
                        )
            omega = r.numbers("omega", counts=(3,), default=(0.0, 0.0, 0.0))
            if r.has("omega"):
                ctx.prov[f"initial.{name}.omega_B"] = r.loc("omega")
            bodies[name] = BodyInitial(
                name=name,
                latitude=r.number("latitude", default=0.0),
                longitude=r.number("longitude", default=0.0),
                altitude=r.number("altitude", default=0.0, required=(rel is None)),
                relative_to=rel,
                offset_enu=vec("offset_enu"),
                velocity_enu=vec("velocity_enu"),
                euler=vec("euler"),
                omega_B=omega,
            )
        else:
            for key in ("altitude", "latitude", "longitude", "euler", "omega"):
                if r.has(key):
                    ctx.error(r.loc(key), f"'{key}' does not apply to a confluence (it is a point)")
            if rel is None:
                ctx.error(g.loc, "a confluence's $initial needs relative_to = '<body>'")
                continue
            confs[name] = ConfluenceInitial(
                name=name,
                relative_to=rel,
                offset_enu=vec("offset_enu"),
                velocity_enu=vec("velocity_enu"),
            )
    for body in names.bodies:
        if body not in bodies and body not in locs and body not in ctx.broken:
            ctx.error(ctx.prov.get(body), f"body '{body}' has no $initial group")
    for conf in names.confluences.values():
        if conf.model == "point_mass" and conf.name not in confs:
            ctx.error(
                ctx.prov.get(conf.name),
                f"point-mass confluence '{conf.name}' has no $initial group",
            )
    for name, bi in bodies.items():  # relative_to chains must end at an absolute body
        chain = [name]
        cur: BodyInitial | None = bi
        while cur is not None and cur.relative_to is not None:
            nxt = cur.relative_to
            if nxt in chain:
                ctx.error(
                    locs[name], f"relative_to chain of '{name}' loops: {' -> '.join(chain + [nxt])}"
                )
                break
            chain.append(nxt)
            cur = bodies.get(nxt)
            if cur is None:
                ctx.error(
                    locs[name], f"'{nxt}' (relative_to of '{chain[-2]}') has no $initial group"
                )
                break
    for ci in confs.values():
        if ci.relative_to not in bodies:
            ctx.error(locs[ci.name], f"'{ci.relative_to}' (relative_to) has no $initial group")
    order = [b for b in names.bodies if b in bodies]
    return InitialState(
        time=t_start,
        bodies=tuple(bodies[b] for b in order),
        confluences=tuple(confs[c] for c in names.confluences if c in confs),
    )


def _unused_confluence_initials(ctx, run: RunSpec, dispersions) -> None:
    """An $initial for a confluence that starts as an equilibrium point is never read:
    it was accepted and silently ignored."""
    from posttraj.deck.checks import unused_confluence_initials

    for name in unused_confluence_initials(run, [d.target for d in dispersions]):
        ctx.error(
            ctx.prov.get(f"initial.{name}"),
            f"confluence '{name}' starts as an equilibrium point (its position is solved "
            "from its lines), so this $initial would not be used: remove it, or make the "
            "confluence model = 'point_mass'",
        )


# -- phases -------------------------------------------------------------------
def _read_phases(ctx, groups, names: _Names, run: RunSpec | None) -> list[Phase]:
    """The deck's phases; with ``run`` None (the model has problems of its own) only
    the problems of the phases' keys, events and names (no ``set`` paths, which need
    the model, and no canopy rule)."""
    phases: list[Phase] = []
    released: dict[str, int] = {}
    for g in groups:
        pname = peek_text(g, "name") or "?"
        kind = peek_text(g, "end")
        allowed = {
            "name": None,
            "dt": "time",
            "integrator": None,
            "output_dt": "time",
            "end": None,
            "value": EVENT_DIMENSION.get(kind),
            "target": None,
            "direction": None,
            "set": None,
            "release": None,
            "fill": None,
            "fill_time": "time",
            "fill_initial_fraction": None,
        }
        r = GroupReader(ctx, g, allowed, multi=("set", "release", "fill"), prefix=f"phase.{pname}.")
        ctx.prov[f"phase.{pname}"] = g.loc
        name = r.text("name", required=True)
        if name is not None and not _NAME_RE.match(name):
            ctx.error(r.loc("name"), f"phase name '{name}' must be letters, digits and _")
        if name is not None and any(p.name == name for p in phases):
            ctx.error(r.loc("name"), f"duplicate phase name '{name}'")
        kind = r.text("end", EVENT_KINDS, required=True)
        value = r.number("value", default=0.0, required=kind not in (None, "taut", "slack"))
        if kind in ("taut", "slack") and r.has("value"):
            ctx.error(r.loc("value"), f"end = '{kind}' takes no value")
        target = r.text("target", default="")
        if kind in ("time", "phase_time") and target:
            ctx.error(r.loc("target"), f"end = '{kind}' takes no target")
        elif kind in ("altitude", "speed", "dynamic_pressure"):
            if not target:
                ctx.error(r.loc("end"), f"end = '{kind}' needs target = '<body>'")
            elif target not in names.bodies and target not in ctx.broken:
                ctx.error(
                    r.loc("target"),
                    f"event target '{target}' is not a body{suggest(target, names.bodies)}",
                )
        elif kind in ("tension", "taut", "slack"):
            if not target:
                ctx.error(r.loc("end"), f"end = '{kind}' needs target = '<line>'")
            elif target not in names.lines and target not in ctx.broken:
                ctx.error(
                    r.loc("target"),
                    f"event target '{target}' is not a line{suggest(target, names.lines)}",
                )
            elif target in released:
                ctx.error(r.loc("target"), f"line '{target}' was released in an earlier phase")
        direction = _direction(ctx, r)
        sets = _read_sets(ctx, r, run) if run is not None else []
        release = []
        for entry, _ in r.entries("release"):
            for v in entry.values:
                if isinstance(v.value, str) and v.value in ctx.broken:
                    continue
                if not isinstance(v.value, str) or v.value not in names.lines:
                    ctx.error(
                        v.loc,
                        f"release names '{v.value}', which is not a line{suggest(str(v.value), names.lines)}",
                    )
                elif v.value in released:
                    ctx.error(
                        v.loc,
                        f"line '{v.value}' is already released (phase {released[v.value] + 1})",
                    )
                else:
                    release.append(v.value)
                    released[v.value] = len(phases)
        if kind in ("tension", "taut", "slack") and target in release:
            ctx.error(
                r.loc("target"),
                f"line '{target}' is released when this phase starts, so its end = '{kind}' "
                "never happens; end the phase on another event",
            )
        fill = []
        for entry, _ in r.entries("fill"):
            for v in entry.values:
                if isinstance(v.value, str) and v.value in ctx.broken:
                    continue
                if not isinstance(v.value, str) or v.value not in names.bodies:
                    ctx.error(
                        v.loc,
                        f"fill names '{v.value}', which is not a body{suggest(str(v.value), names.bodies)}",
                    )
                elif run is None:
                    pass  # the canopy rule needs the model
                elif any(c.body == v.value for c in run.system.canopies):
                    ctx.error(
                        v.loc,
                        f"fill names '{v.value}', which has a canopy model: its stages give "
                        "its drag area (and added mass); give the inflation as a $stage "
                        "(law = 'exponent', n = 1 is a linear fill) instead of a phase fill",
                    )
                elif _fills_nothing(names.bodies[v.value]):
                    ctx.error(
                        v.loc,
                        f"fill names '{v.value}', which has no drag area (cd * sref = 0, no "
                        "CD or coefficient table) and no added mass: the fill would change "
                        "nothing; fill the canopy body",
                    )
                else:
                    fill.append(v.value)
        fill_time = r.number("fill_time", default=0.0)
        fraction = r.number("fill_initial_fraction", default=0.0)
        if fill and not r.has("fill_time"):
            ctx.error(r.loc("fill"), "fill needs fill_time = <seconds>")
        if (r.has("fill_time") or r.has("fill_initial_fraction")) and not r.has("fill"):
            ctx.error(
                r.loc("fill_time" if r.has("fill_time") else "fill_initial_fraction"),
                "fill_time and fill_initial_fraction need fill = '<body>'",
            )
        dt, output_dt = r.number("dt"), r.number("output_dt")
        integrator = r.text("integrator", INTEGRATORS)
        if name is None or kind is None:
            continue
        phases.append(
            Phase(
                name=name,
                end=Event(kind=kind, value=value, target=target, direction=direction),
                dt=dt,
                integrator=integrator,
                output_dt=output_dt,
                set=tuple(sets),
                release=tuple(release),
                fill=tuple(fill),
                fill_time=fill_time,
                fill_initial_fraction=fraction,
            )
        )
    return phases


def _fills_nothing(body) -> bool:
    """A phase fill scales the drag area (and a geometric added mass): nothing for a body
    with neither."""
    drag = body.cd * body.sref > 0 or any(body.cd_values) or body.has_coefficient_table
    return not drag and body.added_mass_model == "none"


def _direction(ctx, r: GroupReader) -> int:
    if not r.has("direction"):
        return 0
    entry = r.found["direction"][0][0]
    ctx.prov[r.prefix + "direction"] = entry.loc
    v = entry.values[0].value if len(entry.values) == 1 else None
    if isinstance(v, str) and v.lower() in DIRECTIONS:
        return DIRECTIONS[v.lower()]
    if isinstance(v, int) and not isinstance(v, bool) and v in (-1, 0, 1):
        return v
    ctx.error(
        entry.loc,
        f"direction must be 'falling', 'rising', 'either' (or -1, 1, 0), not {v!r}"
        + (suggest(v, DIRECTIONS) if isinstance(v, str) else ""),
    )
    return 0


_SET_FORM = "'set' takes a quoted path and its value: set = 'parachute.cd', 0.5"


def _set_cells(run: RunSpec, path: str) -> set:
    """The model values ``path`` writes (``parachute.ixx`` and ``parachute.inertia[0]``
    write one; ``parachute.cp`` writes ``parachute.cp[0..2]``)."""
    ref = paths.resolve(run, path)
    if ref.virtual in ("horizontal_speed", "heading"):  # independent of each other
        return {ref.steps + (ref.virtual,)}
    if ref.virtual in paths._INERTIA_INDEX:
        return {ref.steps + (i,) for i in paths._INERTIA_INDEX[ref.virtual]}
    if ref.kind == "vector":
        return {ref.steps + (i,) for i in range(ref.size)}
    return {ref.steps}


def _is_number(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _read_sets(ctx, r: GroupReader, run: RunSpec) -> list:
    """``set = 'path', value`` (repeatable; several pairs in one entry; a vector path
    takes all its values: ``set = 'parachute.cp', 1.0, 0.0, 0.0``).  A value set twice
    in one phase is an error: only the later one would act."""
    out: list[tuple[str, Any]] = []
    written: dict = {}  # model value -> (path, loc) of the set that writes it
    for entry, _ in r.entries("set"):
        vals = entry.values
        if not vals:
            ctx.error(entry.loc, _SET_FORM)
            continue
        i = 0
        while i < len(vals):
            p = vals[i]
            i += 1
            if not isinstance(p.value, str):
                ctx.error(p.loc, _SET_FORM)
                while i < len(vals) and not isinstance(vals[i].value, str):
                    i += 1
                continue
            nums = []  # the values after the path, up to the next quoted text
            while i < len(vals) and not isinstance(vals[i].value, str):
                nums.append(vals[i])
                i += 1
            path, factor = p.value, 1.0
            if not paths.is_phase_path(run, path):
                got = _unit_path(run, path)
                if isinstance(got, str):
                    ctx.error(p.loc, f"'set' path: {got}")
                    continue
                if got is None or not paths.is_phase_path(run, got[0]):
                    ctx.error(p.loc, _set_path_message(run, got[0] if got else p.value))
                    continue
                path, factor = got
            kind = paths.path_kind(run, path)
            value: Any
            if kind == "str":
                if nums or i >= len(vals):
                    bad = nums[0] if nums else None
                    ctx.error(
                        bad.loc if bad else p.loc,
                        f"'{path}' takes quoted text"
                        + (f", not {bad.value!r}" if bad else ": set = 'path', 'text'"),
                    )
                    continue
                v = vals[i]
                i += 1
                value = paths.fold_keyword(v.value, paths.get_value(run, path))
                if path.endswith(".model") and value not in CONFLUENCE_MODELS:
                    ctx.error(
                        v.loc, f"confluence model must be one of {', '.join(CONFLUENCE_MODELS)}"
                    )
                    continue
            elif kind not in ("float", "int", "vector"):
                ctx.error(
                    p.loc,
                    f"'{path}' is a {kind} of values: a phase sets one of them, as "
                    f"set = '{path}[0]', value",
                )
                continue
            else:
                want = paths.resolve(run, path).size if kind == "vector" else 1
                if not nums and i < len(vals) and not paths.is_path(run, str(vals[i].value)):
                    ctx.error(vals[i].loc, f"'{path}' takes a number here, not {vals[i].value!r}")
                    i += 1
                    continue
                wrong = next((v for v in nums if not _is_number(v.value)), None)
                if wrong is not None:
                    ctx.error(wrong.loc, f"'{path}' takes a number here, not {wrong.value!r}")
                    continue
                if len(nums) != want:
                    what = f"{want} values" if kind == "vector" else "one value"
                    ctx.error(
                        nums[want].loc if len(nums) > want else p.loc,
                        f"'set' path '{path}' takes {what}, got {len(nums)}"
                        + (
                            f": set = '{path}', {', '.join(['0.0'] * want)}"
                            if kind == "vector"
                            else f" (a vector path takes all its values; '{path}' is one value)"
                            if len(nums) > 1
                            else ""
                        ),
                    )
                    continue
                if kind == "vector":
                    value = tuple(float(v.value) * factor for v in nums)
                elif kind == "float":
                    value = float(nums[0].value) * factor
                else:
                    value = nums[0].value
            cells = _set_cells(run, path)
            twice = next((written[c] for c in cells if c in written), None)
            if twice is not None:
                first = f"line {twice[1].line}, column {twice[1].col}"
                ctx.error(
                    p.loc,
                    f"this phase sets '{path}' twice (first on {first}): only the later "
                    "would act; set it once"
                    if twice[0] == path
                    else f"this phase sets '{path}' and '{twice[0]}' ({first}), which write "
                    "the same value: only the later would act; set it once",
                )
                continue
            written.update(dict.fromkeys(cells, (path, p.loc)))
            out.append((path, value))
            ctx.prov[f"{r.prefix}set.{path}"] = p.loc
    return out


def _unit_path(run: RunSpec, path: str):
    """``(base path, factor)`` of ``path`` with a unit suffix on its last name, a message
    (the deck's unit message) if the suffix does not fit, or None if it has none."""
    base, unit = split_unit(path)
    if unit and paths.is_path(run, base):
        dim = paths.path_dimension(run, base)
        if dim == UNIT_TO_SI[unit][1]:
            return base, UNIT_TO_SI[unit][0]
        return unit_mismatch(base, unit, dim)
    head, _, last = path.rpartition(".")
    for name in _prefixes(last):
        stem = f"{head}.{name}" if head else name
        if paths.is_path(run, stem) and paths.path_dimension(run, stem) is not None:
            return unknown_unit(stem, last[len(name) + 1 :], paths.path_dimension(run, stem))
    return None


def _set_path_message(run: RunSpec, path: str) -> str:
    head = path.split(".")[0]
    if paths.is_run_canopy_path(run, path):
        return "'set' path " + paths.RUN_CANOPY_MESSAGE.format(path=path)
    if paths.is_run_added_mass_path(run, path):
        return "'set' path " + paths.ADDED_MASS_MESSAGE.format(path=path)
    if head in paths.RESERVED and head not in paths.PHASE_ROOTS and paths.is_path(run, path):
        return (
            f"'set' path '{path}' is not a model value a phase can change "
            f"({head}.* holds for the whole run; use --set {path}=...)"
        )
    return f"'set' path '{path}' is not a model value{suggest(path, paths.list_paths(run, phase=True))}"


# -- overrides ----------------------------------------------------------------
def _apply_overrides(ctx, run: RunSpec, overrides: Sequence[str]) -> RunSpec:
    written: dict = {}  # model value -> (path, label) of the --set that writes it
    for i, text in enumerate(overrides, start=1):
        label = f"--set#{i}"
        ctx.lines[label] = (text,)
        loc = Loc(label, 1, 1)
        if "=" not in text:
            ctx.error(loc, f"--set needs key=value, got '{text}'")
            continue
        path, _, rhs = text.partition("=")
        path = path.strip()
        vloc = Loc(label, 1, len(path) + 2)
        try:
            values = parse_values(rhs.strip())
        except ValueError:
            values = (rhs.strip(),) if _NAME_RE.match(rhs.strip()) else ()
        if is_non_finite_word(rhs.strip()):
            ctx.error(
                vloc,
                f"'{rhs.strip()}' is not a value --set takes: every value must be finite",
            )
            continue
        if not values:
            ctx.error(vloc, f"bad value '{rhs.strip()}' in --set")
            continue
        value: Any = values[0] if len(values) == 1 else values
        factor = 1.0
        if not paths.is_path(run, path):
            got = _unit_path(run, path)
            if isinstance(got, str):
                ctx.error(loc, got)
                continue
            if got is not None:
                path, factor = got
        if factor != 1.0:
            try:
                value = (
                    tuple(float(v) * factor for v in values)
                    if len(values) > 1
                    else float(value) * factor
                )
            except (TypeError, ValueError):
                ctx.error(vloc, f"'{path}' takes numbers, not {rhs.strip()!r}")
                continue
        try:
            run = paths.set_value(run, path, value)
        except paths.PathError as exc:
            ctx.error(loc, str(exc))
            continue
        cells = _set_cells(run, path)
        twice = next((written[c] for c in cells if c in written), None)
        if twice is not None:
            ctx.error(
                loc,
                f"--set {path} and {twice[1]} ({twice[0]}) write the same value: only the "
                "later would act; give it once",
            )
            continue
        written.update(dict.fromkeys(cells, (path, label)))
        for key in list(ctx.prov):
            if key == path or key.startswith(path + "["):
                ctx.prov[key] = loc
        ctx.prov[path] = loc
        ctx.values.pop(path, None)  # the value is the override's now
        ctx.values.pop(_whole_value(run, path), None)
        # a problem of the whole value this one is part of (an inertia not positive
        # definite after --set parachute.inertia[4]=-5 or .ixx) is the override's: it was
        # located at the deck's key, whose values are fine
        whole = _whole_value(run, path)
        if whole != path:
            ctx.prov[whole] = loc
    return run


def _whole_value(run, path: str) -> str:
    """The path of the value that ``path`` is an element or a virtual part of
    (``parachute.inertia`` for ``parachute.inertia[4]`` or ``parachute.ixx``), else
    ``path``."""
    try:
        ref = paths.resolve(run, path)
    except paths.PathError:
        return path
    head = path.rsplit(".", 1)[0]
    if ref.virtual in ("horizontal_speed", "heading"):
        return f"{head}.velocity_enu"
    if ref.virtual:
        return f"{head}.inertia"
    return path.split("[", 1)[0]
