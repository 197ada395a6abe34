"""Deck text from a RawDeck (round-trip tests) or from a RunSpec (Monte Carlo replay).

Floats are written with ``repr`` so that reading the text back gives the same bits.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from posttraj.deck.canopy import canopy_group_items
from posttraj.deck.checks import unused_confluence_initials
from posttraj.deck.parse import RawDeck
from posttraj.deck.spec import DispersionSpec, MonteCarloSpec
from posttraj.model.spec import (
    ConstantAtmosphere,
    ExponentialAtmosphere,
    RunSpec,
    SolverOptions,
    StandardAtmosphere,
    TabulatedAtmosphere,
)


def format_value(value) -> str:
    """One deck value: ``.true.``, ``'text'`` (quotes doubled), an int, or a float's repr."""
    if isinstance(value, bool):
        return ".true." if value else ".false."
    if isinstance(value, str):
        return "'" + value.replace("'", "''") + "'"
    if isinstance(value, int):
        return str(value)
    return repr(float(value))


def _entry(key: str, values) -> str:
    if isinstance(values, (str, bool, int, float)):
        values = (values,)
    return f"  {key} = " + ", ".join(format_value(v) for v in values)


def write_deck(raw: RawDeck) -> str:
    """Deck text with the same groups, keys and values as ``raw`` (locations not kept)."""
    out = []
    for group in raw.groups:
        out.append(f"${group.name}")
        for entry in group.entries:
            out.append(_entry(entry.key, [v.value for v in entry.values]))
        out.append("$end")
        out.append("")
    return "\n".join(out)


def _group(name: str, items: list[tuple[str, object]]) -> str:
    lines = [f"${name}"] + [_entry(k, v) for k, v in items] + ["$end", ""]
    return "\n".join(lines)


def runspec_to_deck(
    run: RunSpec,
    dispersions: Sequence[DispersionSpec] = (),
    montecarlo: MonteCarloSpec | None = None,
    header: str = "",
) -> str:
    """A deck that loads back to ``run`` exactly (all values SI, no unit suffixes)."""
    system = run.system
    parts = [f"! {line}" for line in header.splitlines()] if header else []
    parts.append("! written by posttraj.deck.writer.runspec_to_deck; all values SI\n")
    run_items = [
        ("title", run.title),
        ("t_max", run.t_max),
        ("dt", run.dt),
        ("output_dt", run.output_dt),
        ("integrator", run.integrator),
    ]
    if run.initial.time != 0.0:
        run_items.append(("t_start", run.initial.time))
    if run.ground_altitude != 0.0:
        run_items.append(("ground_altitude", run.ground_altitude))
    if run.touchdown != "expected":
        run_items.append(("touchdown", run.touchdown))
    if run.strict:
        run_items.append(("strict", True))
    if run.verify_dt:
        run_items.append(("verify_dt", True))
    parts.append(_group("run", run_items))
    pl = system.planet
    parts.append(
        _group(
            "planet",
            [
                ("name", pl.name),
                ("mu", pl.mu),
                ("r_equator", pl.r_equator),
                ("r_polar", pl.r_polar),
                ("omega", pl.omega),
                ("j2", pl.j2),
                ("j3", pl.j3),
                ("j4", pl.j4),
            ],
        )
    )
    atm = system.atmosphere
    if isinstance(atm, ConstantAtmosphere):
        items = [("model", "constant"), ("density", atm.density)]
    elif isinstance(atm, ExponentialAtmosphere):
        items = [
            ("model", "exponential"),
            ("density0", atm.density0),
            ("scale_height", atm.scale_height),
            ("reference_altitude", atm.reference_altitude),
        ]
    elif isinstance(atm, TabulatedAtmosphere):
        items = [("model", "table"), ("altitude", atm.altitude), ("density", atm.density)]
        for col in ("temperature", "pressure", "speed_of_sound"):
            if getattr(atm, col) is not None:
                items.append((col, getattr(atm, col)))
    elif isinstance(atm, StandardAtmosphere):
        items = [("model", atm.model)]
    else:
        raise TypeError(f"unknown atmosphere {type(atm).__name__}")
    if (
        isinstance(atm, ConstantAtmosphere | ExponentialAtmosphere)
        and atm.speed_of_sound is not None
    ):
        items.append(("speed_of_sound", atm.speed_of_sound))
    parts.append(_group("atmosphere", items + [("density_scale", atm.density_scale)]))
    wind = system.wind
    parts.append(
        _group(
            "wind",
            [
                ("altitude", wind.altitude),
                ("east", wind.east),
                ("north", wind.north),
                ("up", wind.up),
                ("scale", wind.scale),
            ],
        )
    )
    if wind.gust is not None:
        g = wind.gust
        parts.append(
            _group(
                "gust",
                [
                    ("start_time", g.start_time),
                    ("duration", g.duration),
                    ("east", g.amplitude_enu[0]),
                    ("north", g.amplitude_enu[1]),
                    ("up", g.amplitude_enu[2]),
                ],
            )
        )
    solver = system.solver
    parts.append(
        _group("solver", [(f, getattr(solver, f)) for f in SolverOptions.__dataclass_fields__])
    )
    for b in system.bodies:
        items = [("name", b.name), ("dof", b.dof), ("mass", b.mass)]
        if b.dof == 6:
            items.append(("inertia", b.inertia))
        items += [("cd", b.cd), ("sref", b.sref), ("cp", b.cp), ("shape", b.shape)]
        if b.cd_mach:
            items += [("cd_mach", b.cd_mach), ("cd_values", b.cd_values)]
        if b.has_coefficient_table:
            items += [("aero_alpha", b.aero_alpha)]
            if b.aero_mach:
                items.append(("aero_mach", b.aero_mach))
            items += [("ca", b.ca), ("cn", b.cn), ("cm", b.cm)]
            items += [("lref", b.lref), ("cmq", b.cmq), ("clp", b.clp)]
        if b.aero_axis:
            items.append(("aero_axis", b.aero_axis))
        if b.added_mass_model == "given":
            items.append(("added_mass", b.added_mass))
            if b.added_mass_lateral is not None:
                items.append(("added_mass_lateral", b.added_mass_lateral))
            if b.added_inertia:
                items.append(("added_inertia", b.added_inertia))
        elif b.added_mass_model == "geometry":
            items += [
                ("inflated_diameter", b.inflated_diameter),
                ("added_mass_coefficient", b.added_mass_coefficient),
                ("added_mass_coefficient_lateral", b.added_mass_coefficient_lateral),
                ("added_inertia_coefficient", b.added_inertia_coefficient),
            ]
        items += [("attach", (p,) + tuple(r)) for p, r in b.attach]
        parts.append(_group("body", items))
    for c in system.confluences:
        parts.append(_group("confluence", [("name", c.name), ("model", c.model), ("mass", c.mass)]))
    for ln in system.lines:
        items = [("name", ln.name), ("from", ln.end_a), ("to", ln.end_b), ("l0", ln.l0)]
        mat = ln.material
        if mat is None:
            items.append(("k", ln.k))
        elif mat.ea is not None:
            items.append(("ea", mat.ea))
        else:
            items += [("strain", mat.strain), ("load", mat.load)]
        items.append(("c", ln.c))
        if mat is not None and mat.loss_factor > 0.0:
            items.append(("loss_factor", mat.loss_factor))
        if mat is not None and mat.unload_strain:
            items += [("unload_strain", mat.unload_strain), ("unload_load", mat.unload_load)]
        parts.append(_group("line", items))
    parts += [_group(name, items) for name, items in canopy_group_items(system)]
    for bi in run.initial.bodies:
        items = [("body", bi.name)]
        if bi.relative_to is None:
            items += [
                ("altitude", bi.altitude),
                ("latitude", bi.latitude),
                ("longitude", bi.longitude),
            ]
        else:
            items += [("relative_to", bi.relative_to)]
        items += [
            ("offset_enu", bi.offset_enu),
            ("velocity_enu", bi.velocity_enu),
            ("euler", bi.euler),
            ("omega", bi.omega_B),
        ]
        parts.append(_group("initial", items))
    unused = set(unused_confluence_initials(run, [d.target for d in dispersions]))
    for ci in run.initial.confluences:
        if ci.name in unused:  # a run that drew the equilibrium model: not read
            continue
        parts.append(
            _group(
                "initial",
                [
                    ("confluence", ci.name),
                    ("relative_to", ci.relative_to),
                    ("offset_enu", ci.offset_enu),
                    ("velocity_enu", ci.velocity_enu),
                ],
            )
        )
    for ph in run.phases:
        items = [("name", ph.name)]
        for key in ("dt", "integrator", "output_dt"):
            if getattr(ph, key) is not None:
                items.append((key, getattr(ph, key)))
        items.append(("end", ph.end.kind))
        if ph.end.kind not in ("taut", "slack"):
            items.append(("value", ph.end.value))
        if ph.end.target:
            items.append(("target", ph.end.target))
        items.append(("direction", ph.end.direction))
        items += [("set", (p, *v) if isinstance(v, tuple) else (p, v)) for p, v in ph.set]
        if ph.release:
            items.append(("release", ph.release))
        if ph.fill:
            items += [
                ("fill", ph.fill),
                ("fill_time", ph.fill_time),
                ("fill_initial_fraction", ph.fill_initial_fraction),
            ]
        parts.append(_group("phase", items))
    if montecarlo is not None:
        items = [("n", montecarlo.n), ("sampling", montecarlo.sampling)]
        if montecarlo.seed is not None:
            items.append(("seed", montecarlo.seed))
        parts.append(_group("montecarlo", items))
    for d in dispersions:
        parts.append(_group("dispersion", _dispersion_items(d)))
    return "\n".join(parts)


def _dispersion_items(d: DispersionSpec) -> list:
    items: list[tuple[str, Any]] = [("target", d.target), ("distribution", d.distribution)]
    if d.distribution in ("normal", "truncated_normal"):
        items += [("mean", d.mean), ("sigma", d.sigma)]
    if d.distribution in ("uniform", "truncated_normal"):
        items += [("low", d.low), ("high", d.high)]
    if d.distribution == "lognormal":
        items += [("median", d.median), ("sigma_log", d.sigma_log)]
    if d.distribution == "choice":
        items.append(("choices", d.choices))
        if d.weights:
            items.append(("weights", d.weights))
    items.append(("lhs", d.lhs))
    return items
