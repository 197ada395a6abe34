"""Value paths: the one grammar (and the one setter) for the numbers of a run.

Used by ``--set``, ``$phase set`` (deck check *and* the executive at each phase start)
and ``$dispersion target``.  A path is dotted names with an optional ``[i]`` index at
the end; values are SI:

==================================  ===========================================
``run.t_max|dt|output_dt``          run defaults [s]; ``run.integrator`` (text)
``run.ground_altitude``             geodetic altitude of the ground [m]
``planet.<field>``                  ``mu``, ``r_equator``, ``r_polar``, ``omega``, ``j2``...
``atmosphere.<field>``              fields of the atmosphere in use (``density``,
                                    ``density0``, ``scale_height``, ``density_scale``,
                                    table columns ``density`` / ``density[3]``...)
``wind.<field>``                    ``scale``; table columns ``east``, ``east[i]``...
``gust.<field>``                    ``start_time``, ``duration``, ``amplitude_enu[i]``
``solver.<field>``                  ``f_tol``, ``x_tol``, ``max_iter``...
``<body>.<field>``                  ``mass``, ``cd``, ``sref``, ``cp[i]``, ``inertia[i]``
                                    (row-major 3x3), ``cd_mach`` / ``cd_values`` (table);
                                    virtual ``ixx|iyy|izz|ixy|ixz|iyz`` (keep the tensor
                                    symmetric); ``attach.<point>[i]``
``<line>.<field>``                  ``l0``, ``k``, ``c``; ``material.ea``,
                                    ``material.loss_factor``, ``material.load[i]``...
``<confluence>.<field>``            ``mass``, ``model`` (text)
``initial.time``                    start time [s]
``initial.<body>.<field>``          ``altitude``, ``latitude``, ``longitude``,
                                    ``offset_enu[i]``, ``velocity_enu[i]``, ``euler[i]``,
                                    ``omega_B[i]``; virtual ``horizontal_speed`` [m/s] and
                                    ``heading`` [rad from north toward east] of
                                    ``velocity_enu[0:2]``
``initial.<confluence>.<field>``    ``offset_enu[i]``, ``velocity_enu[i]``
``phase.<name>.<field>``            ``dt``, ``output_dt``, ``value`` (end event),
                                    ``fill_time``, ``fill_initial_fraction``
``<body>.canopy.<field>``           ``cds_initial``, ``stretch_time`` (a canopy's
                                    line stretch at a time)
``<body>.canopy.<stage>.<field>``   ``cds``, ``cds_ratio`` (virtual: ``cds`` over the
                                    body's full ``cd * sref``), ``n``, ``fill_time``,
                                    ``fill_distance``, ``disreef_delay``,
                                    ``disreef_value`` (a disreef event's value),
                                    ``tau[i]``, ``cds_fraction[i]`` (a table curve)
``<bag>.deploy.<field>``            ``speed``, ``direction[i]`` (vehicle B frame)
==================================  ===========================================

Canopy and deployment values hold for the whole run (a canopy's stages belong to the
run, not to a phase): ``--set`` and dispersions change them, ``$phase set`` does not.

Paths are not a table built per run: each one is resolved on demand by walking the
frozen dataclasses of ``model.spec`` (one lookup per name), so a table of 10^6 rows is
one value (``atmosphere.density``; ``atmosphere.density[i]`` is resolved by index,
never listed) and setting a value costs a few ``dataclasses.replace`` calls.

**Adding a key.** Any new float / int / str / tuple field of a spec dataclass (or of a
dataclass nested in one) is a value path by itself.  Give it a dimension for unit
suffixes in :data:`FIELD_DIMENSION` (or ``field(metadata={"dim": "length"})``), list
structural fields that must not be set in :data:`_HIDDEN`, and add its name to
:data:`_VECTOR_FIELDS` if it is a fixed-size vector rather than a table.

Only the *model* (planet, atmosphere, wind, gust, bodies, lines, confluences) can be
changed by a phase (:func:`is_phase_path`, :func:`set_system_value`); ``run.*``,
``solver.*``, ``initial.*`` and ``phase.*`` are fixed for the whole run.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import numbers
import re
from dataclasses import dataclass, fields, is_dataclass, replace
from typing import Any

from posttraj.model.spec import (
    CONFLUENCE_MODELS,
    DAMPING_RATES,
    INTEGRATORS,
    STANDARD_ATMOSPHERES,
    TOUCHDOWN,
    RunSpec,
    System,
)

# text values that are keywords: like a deck's keyword values, case-insensitive
_KEYWORD_SETS = (CONFLUENCE_MODELS, DAMPING_RATES, INTEGRATORS, STANDARD_ATMOSPHERES, TOUCHDOWN)

RESERVED = ("run", "planet", "atmosphere", "wind", "gust", "solver", "initial", "phase")
#: path heads a ``$phase set`` may change (plus the names of bodies, lines, confluences)
PHASE_ROOTS = ("planet", "atmosphere", "wind", "gust")

# dimension of each field name (None: dimensionless); used for unit suffixes
FIELD_DIMENSION: dict[str, str | None] = {
    "t_max": "time",
    "ground_altitude": "length",
    "dt": "time",
    "output_dt": "time",
    "time": "time",
    "start_time": "time",
    "duration": "time",
    "fill_time": "time",
    "mu": "gm",
    "r_equator": "length",
    "r_polar": "length",
    "omega": "rate",
    "j2": None,
    "j3": None,
    "j4": None,
    "density": "density",
    "density0": "density",
    "scale_height": "length",
    "reference_altitude": "length",
    "altitude": "length",
    "temperature": "temperature",
    "pressure": "pressure",
    "speed_of_sound": "speed",
    "density_scale": None,
    "east": "speed",
    "north": "speed",
    "up": "speed",
    "scale": None,
    "amplitude_enu": "speed",
    "f_tol": "force",
    "f_rel": None,
    "x_tol": "length",
    "max_iter": None,
    "damping_onset": "length",
    "rtol": None,
    "atol": None,
    "mass": "mass",
    "cd": None,
    "sref": "area",
    "cp": "length",
    "inertia": "inertia",
    "ixx": "inertia",
    "iyy": "inertia",
    "izz": "inertia",
    "ixy": "inertia",
    "ixz": "inertia",
    "iyz": "inertia",
    "attach": "length",
    "l0": "length",
    "k": "stiffness",
    "c": "damping",
    "ea": "force",
    "loss_factor": None,
    "strain": None,
    "load": "force",
    "unload_strain": None,
    "unload_load": "force",
    "latitude": "angle",
    "longitude": "angle",
    "offset_enu": "length",
    "velocity_enu": "speed",
    "euler": "angle",
    "omega_B": "rate",
    "horizontal_speed": "speed",
    "heading": "angle",
    "fill_initial_fraction": None,
    "cd_mach": None,
    "cd_values": None,
    "aero_alpha": "angle",
    "lref": "length",
    "added_mass": "mass",
    "added_mass_lateral": "mass",
    "inflated_diameter": "length",
    "added_inertia": "inertia",
    "added_inertia_coefficient": None,
    "value": None,  # an event value: its dimension depends on the event kind
}

#: structural fields that are not values (per dataclass name; "*" applies to all)
_HIDDEN: dict[str, frozenset[str]] = {
    "*": frozenset({"name"}),
    "RunSpec": frozenset({"system", "initial", "phases"}),
    "System": frozenset({"bodies", "lines", "confluences"}),
    "Wind": frozenset({"gust"}),
    "Body": frozenset({"dof", "shape", "attach"}),
    "Line": frozenset({"end_a", "end_b"}),
    "BodyInitial": frozenset({"relative_to"}),
    "ConfluenceInitial": frozenset({"relative_to"}),
    "Phase": frozenset({"end", "integrator", "set", "release", "fill"}),
}
#: tuple fields of fixed size (their elements are listed); other tuples are tables
_VECTOR_FIELDS = frozenset(
    {
        "cp",
        "inertia",
        "offset_enu",
        "velocity_enu",
        "euler",
        "omega_B",
        "amplitude_enu",
        "attach",
        "direction_B",
    }
)
_INERTIA_INDEX = {
    "ixx": (0,),
    "iyy": (4,),
    "izz": (8,),
    "ixy": (1, 3),
    "ixz": (2, 6),
    "iyz": (5, 7),
}
_POLAR = ("horizontal_speed", "heading")
_PATH_RE = re.compile(r"([A-Za-z_][A-Za-z0-9_]*(?:\.[A-Za-z_][A-Za-z0-9_]*)*)(?:\[(\d{1,9})\])?\Z")


class PathError(ValueError):
    """Unknown value path, or a value of the wrong type for it."""


@dataclass(frozen=True)
class Ref:
    """A resolved path: ``steps`` from the root (field names and tuple indices)."""

    path: str
    steps: tuple
    kind: str  # 'float' | 'int' | 'str' | 'vector' | 'table'
    dim: str | None
    optional: bool = False  # None allowed (a phase's dt: inherit)
    virtual: str = ""  # '' | an _INERTIA_INDEX key | 'horizontal_speed' | 'heading'
    size: int = 0  # number of values of a vector or table


# -- walking frozen dataclasses -------------------------------------------------
def _get(obj, steps):
    for s in steps:
        obj = obj[s] if isinstance(s, int) else getattr(obj, s)
    return obj


def _put(obj, steps, value):
    if not steps:
        return value
    head, rest = steps[0], steps[1:]
    if isinstance(head, int):
        items = list(obj)
        items[head] = _put(obj[head], rest, value)
        return tuple(items)
    return replace(obj, **{head: _put(getattr(obj, head), rest, value)})


def _hidden(obj) -> frozenset[str]:
    return _HIDDEN["*"] | _HIDDEN.get(type(obj).__name__, frozenset())


def _value_fields(obj, canopies=frozenset()) -> list[dataclasses.Field]:
    hidden = _hidden(obj)
    return [
        f for f in fields(obj) if f.name not in hidden and _unused(obj, f.name, canopies) is None
    ]


def _unused(obj, name: str, canopies=frozenset()) -> str | None:
    """Why field ``name`` of ``obj`` does not act in the physics (None if it does);
    ``canopies``: the names of the bodies with a $canopy group (their stages read cd)."""
    if type(obj).__name__ == "Line" and name == "k" and obj.material is not None:
        return (
            f"line '{obj.name}' has a material, which replaces k: change "
            f"'{obj.name}.material.ea' (or its load table) instead"
        )
    if type(obj).__name__ != "Body":
        return None
    if obj.dof == 3 and name in ("cp", "inertia", *_INERTIA_INDEX):
        return f"'{obj.name}' is a point mass (dof = 3): it has no {name}"
    if name == "cd" and obj.cd_mach and obj.name not in canopies:
        # a canopy's stages read cd beside a CD(Mach) table: each stage's drag area is
        # scaled by CD(M) / cd, and its fill fraction is over cd * sref
        return (
            f"'{obj.name}' has a CD vs Mach table, which replaces cd: "
            f"change '{obj.name}.cd_values[i]' instead"
        )
    return _unused_aero(obj, name)


def _unused_aero(obj, name: str) -> str | None:
    """Why a coefficient-table or added-mass field of body ``obj`` does not act."""
    table = obj.has_coefficient_table
    if name in ("cd", "cd_mach", "cd_values") and table:
        return f"'{obj.name}' has coefficient tables (ca, cn, cm), which replace the CD model"
    if name in ("lref", "cmq", "clp", "aero_axis") and not table:
        return f"'{obj.name}' has no coefficient tables: {name} acts only with them"
    model = obj.added_mass_model
    if name in ("added_mass", "added_mass_lateral") and model == "geometry":
        return f"'{obj.name}' takes its added mass from inflated_diameter: {name} is not used"
    if name == "added_mass_lateral" and (obj.dof == 3 or model == "none"):
        return f"'{obj.name}' uses the axial added mass in every direction (set added_mass)"
    if name.startswith("added_mass_coefficient") and model != "geometry":
        return f"'{obj.name}' has no inflated_diameter: {name} is not used"
    if name.startswith("added_inertia") and obj.dof == 3:
        return f"'{obj.name}' is a point mass (dof = 3): it has no {name}"
    if name == "added_inertia" and model == "geometry":
        return f"'{obj.name}' takes its added inertia from inflated_diameter: {name} is not used"
    if name == "added_inertia_coefficient" and model != "geometry":
        return f"'{obj.name}' has no inflated_diameter: {name} is not used"
    return None


def _field(obj, name: str, canopies=frozenset()) -> dataclasses.Field | None:
    known = obj.__dataclass_fields__
    f = known.get(name)
    if f is None:  # deck keys are lower case: omega_b -> omega_B
        f = next((g for key, g in known.items() if key.lower() == name.lower()), None)
    if f is None or f.name in _hidden(obj) or _unused(obj, f.name, canopies) is not None:
        return None
    return f


def _named(items, name: str) -> int | None:
    for i, item in enumerate(items):
        if getattr(item, "name", None) == name:
            return i
    return None


def _dim(f: dataclasses.Field, name: str) -> str | None:
    if "dim" in f.metadata:
        return f.metadata["dim"]
    return FIELD_DIMENSION.get(name)


def _leaf(path, steps, value, f, name, index) -> Ref:
    """Ref of field ``name`` (value ``value``), or of its element ``index``."""
    dim = _dim(f, name) if f is not None else FIELD_DIMENSION.get(name)
    optional = f is not None and "None" in str(f.type)
    if isinstance(value, bool):
        raise PathError(f"'{path}' is a logical, not a value path")
    if isinstance(value, tuple) and value and isinstance(value[0], numbers.Real):
        if index is None:
            kind = "vector" if name in _VECTOR_FIELDS else "table"
            return Ref(path, steps, kind, dim, size=len(value))
        if index >= len(value):
            raise PathError(
                f"'{path}': index {index} is out of range ('{path.rpartition('[')[0]}' "
                f"has {len(value)} values, indices 0..{len(value) - 1})"
            )
        return Ref(path, (*steps, index), "float", dim)
    if index is not None:
        raise PathError(f"'{path}': '{name}' is a single value and takes no [index]")
    if isinstance(value, int):
        return Ref(path, steps, "int", dim)
    if isinstance(value, float):
        return Ref(path, steps, "float", dim, optional=optional)
    if isinstance(value, str):
        return Ref(path, steps, "str", dim)
    if value is None and optional and "float" in str(f.type) and "tuple" not in str(f.type):
        return Ref(path, steps, "float", dim, optional=True)
    raise PathError(f"'{path}' is not set in this run (it has no value to change)")


def _walk(path, steps, obj, names, index, canopies=frozenset()) -> Ref:
    """Resolve the dotted ``names`` inside dataclass ``obj`` reached by ``steps``
    (``canopies`` as :func:`_unused`)."""
    for pos, name in enumerate(names):
        last = pos == len(names) - 1
        if not is_dataclass(obj):
            raise _unknown(path, None)
        if type(obj).__name__ == "Body" and name == "attach" and not last:
            return _attach(path, steps, obj, names[pos + 1 :], index)
        why = _unused(obj, name, canopies)
        if why is not None:
            raise PathError(f"'{path}': {why}")
        if type(obj).__name__ == "Body" and name in _INERTIA_INDEX and last and index is None:
            return Ref(path, (*steps, "inertia"), "float", "inertia", virtual=name)
        if type(obj).__name__ == "Phase" and name == "value" and last:
            end = obj.end  # type: ignore[union-attr]  # a Phase, checked above
            return _leaf(path, (*steps, "end", "value"), end.value, None, "value", index)
        f = _field(obj, name, canopies)
        if f is None:
            raise _unknown(path, None)
        value = getattr(obj, f.name)
        steps = (*steps, f.name)
        if last:
            return _leaf(path, steps, value, f, f.name, index)
        if is_dataclass(value):
            obj = value
            continue
        if isinstance(value, tuple) and value and is_dataclass(value[0]):
            i = _named(value, names[pos + 1])
            if i is None:
                raise _unknown(path, None)
            return _walk(path, (*steps, i), value[i], names[pos + 2 :], index)
        raise _unknown(path, None)
    raise _unknown(path, None)


def _attach(path, steps, body, rest, index) -> Ref:
    if len(rest) != 1:
        raise _unknown(path, None)
    points = [p for p, _ in body.attach]
    if body.dof == 3:
        raise PathError(
            f"'{path}': '{body.name}' is a point mass (dof = 3): its attach points are at its centre"
        )
    if rest[0] not in points:
        raise PathError(
            f"'{path}': body '{body.name}' has no attach point '{rest[0]}'; "
            f"its attach points are {', '.join(points) or 'none'}"
        )
    j = points.index(rest[0])
    return _leaf(path, (*steps, "attach", j, 1), body.attach[j][1], None, "attach", index)


def _system_ref(path, steps, system: System, names, index) -> Ref:
    head = names[0]
    if head in ("planet", "atmosphere", "wind", "solver"):
        return _walk(path, (*steps, head), getattr(system, head), names[1:], index)
    if head == "gust":
        if system.wind.gust is None:
            raise PathError(f"'{path}': the deck has no $gust group")
        return _walk(path, (*steps, "wind", "gust"), system.wind.gust, names[1:], index)
    for group in ("bodies", "lines", "confluences"):
        i = _named(getattr(system, group), head)
        if i is not None:
            item = getattr(system, group)[i]
            return _walk(path, (*steps, group, i), item, names[1:], index, _canopies(system))
    raise _unknown(path, system)


def _split(path: str):
    if not isinstance(path, str):
        raise PathError(f"a value path is text, not {path!r}")
    m = _PATH_RE.match(path)
    if m is None:
        raise PathError(
            f"bad value path '{path}': names separated by '.', with an optional [index] at the end"
        )
    names = m.group(1).split(".")
    return names, (int(m.group(2)) if m.group(2) is not None else None)


def _resolve_run(run: RunSpec, path: str) -> Ref:
    names, index = _split(path)
    head = names[0]
    if len(names) < 2:
        raise _unknown(path, run)
    if head == "run":
        if len(names) != 2:
            raise _unknown(path, run)
        return _walk(path, (), run, names[1:], index)
    if head == "initial":
        if names[1:] == ["time"]:
            return _leaf(path, ("initial", "time"), run.initial.time, None, "time", index)
        for group in ("bodies", "confluences"):
            items = getattr(run.initial, group)
            i = _named(items, names[1])
            if i is None:
                continue
            if group == "bodies" and len(names) == 3 and names[2] in _POLAR and index is None:
                steps = ("initial", group, i, "velocity_enu")
                return Ref(path, steps, "float", FIELD_DIMENSION[names[2]], virtual=names[2])
            return _walk(path, ("initial", group, i), items[i], names[2:], index)
        raise _unknown(path, run)
    if head == "phase":
        i = _named(run.phases, names[1])
        if i is None:
            raise _unknown(path, run)
        ref = _walk(path, ("phases", i), run.phases[i], names[2:], index)
        if names[-1] in ("dt", "output_dt"):
            ref = replace(ref, kind="float", optional=True)
        return ref
    if names[1] in ("canopy", "deploy") and _named(run.system.bodies, head) is not None:
        return _canopy_ref(path, run.system, names, index)
    return _system_ref(path, ("system",), run.system, names, index)


# -- canopies and deployments (run values: not phase-settable) -----------------------
#: <body>.canopy.<stage>.<name> -> (steps inside the CanopyStage, dimension)
_STAGE_FIELDS = {
    "cds": (("cds",), "area"),
    "cds_ratio": (("cds",), None),  # virtual: cds / (cd * sref) of the body
    "n": (("inflation", "n"), None),
    "fill_time": (("inflation", "fill_time"), "time"),
    "fill_distance": (("inflation", "fill_distance"), "length"),
    "disreef_delay": (("delay",), "time"),
    "disreef_value": (("event", "value"), None),  # its dimension depends on the event kind
    "tau": (("inflation", "tau"), None),
    "cds_fraction": (("inflation", "cds_fraction"), None),
}


def _stage_unused(can, k: int, name: str, body) -> str | None:
    """Why field ``name`` of stage ``k`` of canopy ``can`` does not act (None if it does)."""
    st = can.stages[k]
    inf = st.inflation
    what = f"stage '{st.name}' of canopy '{can.body}'"
    if name in ("cds", "cds_ratio") and st.cds is None:
        return f"{what} inflates to the body's cd * sref: change '{body.name}.sref' instead"
    if name == "n" and inf.law != "exponent":
        return f"{what} uses law '{inf.law}': n is not used"
    if name in ("tau", "cds_fraction") and inf.law != "table":
        return f"{what} uses law '{inf.law}': it has no table curve"
    if name in ("fill_time", "fill_distance"):
        if inf.law == "instant":
            return f"{what} is instant: it has no fill"
        other = "fill_distance" if name == "fill_time" else "fill_time"
        if not getattr(inf, name) > 0:
            return f"{what} gives {other}: {name} is not used (change '{other}')"
    if name == "disreef_delay" and st.delay is None:
        return (
            f"{what} starts at line stretch"
            if k == 0
            else f"{what} starts at an event: change 'disreef_value'"
        )
    if name == "disreef_value" and st.event is None:
        return (
            f"{what} starts at line stretch"
            if k == 0
            else f"{what} starts on a timer: change 'disreef_delay'"
        )
    return None


def _canopy_ref(path, system: System, names, index) -> Ref:
    ib = _named(system.bodies, names[0])
    if ib is None:
        raise _unknown(path)
    body = system.bodies[ib]
    if names[1] == "deploy":
        j = next((i for i, d in enumerate(system.deployments) if d.bag == body.name), None)
        if j is None or len(names) != 3 or names[2] not in ("speed", "direction"):
            raise _unknown(path)
        field_name = "speed" if names[2] == "speed" else "direction_B"
        value = getattr(system.deployments[j], field_name)
        ref = _leaf(path, ("system", "deployments", j, field_name), value, None, field_name, index)
        return replace(ref, dim="speed" if names[2] == "speed" else None)
    j = next((i for i, c in enumerate(system.canopies) if c.body == body.name), None)
    if j is None:
        raise _unknown(path)
    can = system.canopies[j]
    steps = ("system", "canopies", j)
    if len(names) == 3 and names[2] == "cds_initial":
        return replace(
            _leaf(path, (*steps, "cds_initial"), can.cds_initial, None, "", index), dim="area"
        )
    if len(names) == 3 and names[2] == "stretch_time":
        ev = can.line_stretch
        if ev is None or ev.kind != "time":
            raise PathError(
                f"'{path}': canopy '{can.body}' has no line stretch at a time "
                "(it is an event or the run's start)"
            )
        return replace(
            _leaf(path, (*steps, "line_stretch", "value"), ev.value, None, "", index), dim="time"
        )
    if len(names) != 4 or names[3] not in _STAGE_FIELDS:
        raise _unknown(path)
    k = _named(can.stages, names[2])
    if k is None:
        raise _unknown(path)
    why = _stage_unused(can, k, names[3], body)
    if why is not None:
        raise PathError(f"'{path}': {why}")
    inner, dim = _STAGE_FIELDS[names[3]]
    st_steps = (*steps, "stages", k, *inner)
    value = _get(system, st_steps[1:])
    ref = _leaf(path, st_steps, value, None, "", index)
    if names[3] == "cds_ratio":
        return replace(ref, virtual="cds_ratio", dim=None)
    return replace(ref, dim=dim)


def _full_cds(run: RunSpec, ref: Ref) -> float:
    """cd * sref [m^2] of the body whose canopy stage ``ref`` names (a ``cds_ratio``)."""
    can = run.system.canopies[ref.steps[2]]
    body = next(b for b in run.system.bodies if b.name == can.body)
    return float(body.cd * body.sref)


def _canopy_paths(system: System) -> list[str]:
    out = []
    bodies = {b.name: b for b in system.bodies}
    for can in system.canopies:
        pre = f"{can.body}.canopy."
        out.append(pre + "cds_initial")
        if can.line_stretch is not None and can.line_stretch.kind == "time":
            out.append(pre + "stretch_time")
        for k, st in enumerate(can.stages):
            for name in _STAGE_FIELDS:
                if _stage_unused(can, k, name, bodies[can.body]) is None:
                    out.append(f"{pre}{st.name}.{name}")
    for dep in system.deployments:
        pre = f"{dep.bag}.deploy."
        out.append(pre + "speed")
        out.append(pre + "direction")
        out.extend(f"{pre}direction[{i}]" for i in range(len(dep.direction_B)))
    return out


class _Unknown(PathError):
    """No such path (the message with suggestions is made by the caller)."""


def resolve(run: RunSpec, path: str) -> Ref:
    """The :class:`Ref` of ``path`` in ``run``; PathError (with suggestions) if none."""
    try:
        return _resolve_run(run, path)
    except _Unknown:
        raise PathError(unknown_path_message(path, list_paths(run))) from None


def _unknown(path: str, root=None) -> PathError:
    return _Unknown(path)


def unknown_path_message(path: str, candidates) -> str:
    close = difflib.get_close_matches(str(path), list(candidates), n=3, cutoff=0.6)
    hint = f"; did you mean {' or '.join(repr(c) for c in close)}?" if close else ""
    return f"unknown value path '{path}'{hint}"


# -- values -----------------------------------------------------------------------
def _read(root, ref: Ref):
    value = _get(root, ref.steps)
    if ref.virtual == "cds_ratio":
        return value / _full_cds(root, ref)
    if ref.virtual in _INERTIA_INDEX:
        return value[_INERTIA_INDEX[ref.virtual][0]]
    if ref.virtual in _POLAR:
        e, n, _ = value
        return math.hypot(e, n) if ref.virtual == "horizontal_speed" else math.atan2(e, n)
    return value


def _coerce_number(path: str, kind: str, value):
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise PathError(f"'{path}' takes a number, not {value!r}")
    if kind == "int":
        x = float(value)
        if not math.isfinite(x) or x != int(x):
            raise PathError(f"'{path}' takes a whole number, not {value!r}")
        return int(x)
    return float(value)


def fold_keyword(value, old):
    """``value`` in the spelling of the keyword it names if ``old`` (the value it
    replaces) is a keyword of a choice (a confluence model, an integrator, ...) that
    ``value`` names in any case: 'Point_Mass' -> 'point_mass'; else ``value``."""
    if not isinstance(value, str):
        return value
    for keywords in _KEYWORD_SETS:
        if old in keywords:
            return next((k for k in keywords if k.lower() == value.lower()), value)
    return value


def _coerce(ref: Ref, value, old):
    path = ref.path
    if value is None and ref.optional:
        return None
    if ref.kind == "str":
        if not isinstance(value, str):
            raise PathError(f"'{path}' takes text, not {value!r}")
        return fold_keyword(value, old)
    if ref.kind in ("vector", "table"):
        if isinstance(value, str) or not hasattr(value, "__len__"):
            raise PathError(f"'{path}' takes a list of numbers, not {value!r}")
        new = tuple(_coerce_number(path, "float", v) for v in value)
        if len(new) != len(old):
            raise PathError(f"'{path}' takes {len(old)} values, not {len(new)}")
        return new
    return _coerce_number(path, ref.kind, value)


def _write(root, ref: Ref, value):
    old = _get(root, ref.steps)
    if ref.virtual == "cds_ratio":
        v = _coerce_number(ref.path, "float", value)
        return _put(root, ref.steps, v * _full_cds(root, ref))
    if ref.virtual in _INERTIA_INDEX:
        v = _coerce_number(ref.path, "float", value)
        tensor = list(old)
        for i in _INERTIA_INDEX[ref.virtual]:
            tensor[i] = v
        return _put(root, ref.steps, tuple(tensor))
    if ref.virtual in _POLAR:
        v = _coerce_number(ref.path, "float", value)
        e, n, u = old
        speed, heading = math.hypot(e, n), math.atan2(e, n)
        if ref.virtual == "horizontal_speed":
            speed = v
        else:
            heading = v
        return _put(root, ref.steps, (speed * math.sin(heading), speed * math.cos(heading), u))
    return _put(root, ref.steps, _coerce(ref, value, old))


def get_value(run: RunSpec, path: str):
    """Value at ``path`` in ``run`` (SI)."""
    return _read(run, resolve(run, path))


def set_value(run: RunSpec, path: str, value) -> RunSpec:
    """A copy of ``run`` with the value at ``path`` replaced (SI)."""
    return _write(run, resolve(run, path), value)


def set_values(run: RunSpec, items) -> RunSpec:
    """Apply several ``(path, value)`` pairs in order.

    ``initial.<b>.horizontal_speed`` and ``initial.<b>.heading`` given together are
    applied jointly (velocity_enu[0:2] = speed * (sin, cos) heading), so the result does
    not depend on their order, nor on the nominal speed being non-zero.

    Writes of plain numbers to distinct places commute: they are made together, one
    ``dataclasses.replace`` per object they change (:func:`_set_together`; a Monte Carlo
    run's 13 draws rebuilt the run, its system and its lists 39 times), with the same
    result as one at a time, which every other set of writes takes.
    """
    writes = _joint_polar(list(items))
    together = _set_together(run, writes)
    return together if together is not None else _set_in_order(run, writes)


def _set_in_order(run: RunSpec, writes: list[tuple[Any, Any]]) -> RunSpec:
    """The run after ``writes`` (:func:`_joint_polar`) made one at a time, in order."""
    for path, value in writes:
        if isinstance(value, _Polar):
            path, value = value.velocity(run)
        run = set_value(run, path, value)
    return run


class _Polar:
    """A body's drawn ``horizontal_speed`` and ``heading``, written together as its
    ``velocity_enu`` (``base`` is ``initial.<body>``)."""

    __slots__ = ("base", "heading", "speed")

    def __init__(self, base: str, speed, heading):
        self.base, self.speed, self.heading = base, speed, heading

    def velocity(self, run: RunSpec) -> tuple[str, tuple[float, float, float]]:
        """(the velocity's path, its value in ``run``): speed * (sin, cos) heading, and
        the vertical component that ``run`` has."""
        speed = _coerce_number(self.base + ".horizontal_speed", "float", self.speed)
        heading = _coerce_number(self.base + ".heading", "float", self.heading)
        up = get_value(run, self.base + ".velocity_enu[2]")
        return self.base + ".velocity_enu", (
            speed * math.sin(heading),
            speed * math.cos(heading),
            up,
        )


def _joint_polar(items: list) -> list[tuple[Any, Any]]:
    """``items`` with each pair of a body's ``horizontal_speed`` and ``heading`` as one
    write (a :class:`_Polar`) at the place of the speed."""
    paired: dict[str, dict[str, Any]] = {}
    for path, value in items:
        if isinstance(path, str) and path.startswith("initial."):
            base, _, which = path.rpartition(".")
            if which in _POLAR:
                paired.setdefault(base, {})[which] = value
    out: list[tuple[Any, Any]] = []
    for path, value in items:
        base, _, which = path.rpartition(".") if isinstance(path, str) else ("", "", "")
        pair = paired.get(base)
        if pair is not None and which in _POLAR and len(pair) == 2:
            if which == "horizontal_speed":
                out.append((path, _Polar(base, pair["horizontal_speed"], pair["heading"])))
        else:
            out.append((path, value))
    return out


#: number fields whose value decides whether another field acts (``_unused``,
#: ``_stage_unused``): writing one may change what a later path resolves to
SWITCHES = frozenset(
    {
        "inflated_diameter",
        "added_mass",
        "added_mass_lateral",
        "added_inertia",
        "fill_time",
        "fill_distance",
    }
)


class _Leaf:
    """A value to write at the end of a path of :func:`_set_together`'s tree."""

    __slots__ = ("value",)

    def __init__(self, value):
        self.value = value


def _set_together(run: RunSpec, writes: list[tuple[Any, Any]]) -> RunSpec | None:
    """The run after ``writes`` (:func:`_joint_polar`) made together, or None if they
    might not commute, for :func:`set_values` to make them one at a time (which also
    raises any error with its own message).

    They commute when each writes a number, or a list of numbers, that is set (a None
    may switch a model, and so what a later path resolves to) and is not one of the
    SWITCHES (fields whose value decides whether another acts), none of them virtual
    (a polar velocity alone, an inertia component, a stage's drag-area ratio: these
    read other values), and no two at the same place or one inside another.  Then no
    write changes what another resolves to, and the run they make is the same.  A
    velocity written jointly from a polar pair read its vertical component from the
    run given: the same as one at a time unless another write touches that vector,
    which is a clash."""
    tree: dict = {}
    for path, value in writes:
        try:
            if isinstance(value, _Polar):
                path, value = value.velocity(run)
            ref = _resolve_run(run, path)  # (no suggestions: one at a time makes them)
            if ref.virtual or ref.kind not in ("float", "vector", "table"):
                return None
            if next(s for s in reversed(ref.steps) if isinstance(s, str)) in SWITCHES:
                return None
            old = _get(run, ref.steps)
            if old is None:
                return None
            new = _coerce(ref, value, old)
        except Exception:  # noqa: BLE001 - one at a time then raises its own error
            return None
        node = tree
        for step in ref.steps[:-1]:
            node = node.setdefault(step, {})
            if not isinstance(node, dict):
                return None  # inside a place another write sets
        if ref.steps[-1] in node:
            return None  # the same place twice, or around another write
        node[ref.steps[-1]] = _Leaf(new)
    return _rebuilt(run, tree)


def _rebuilt(obj, node):
    """``obj`` with the values of the tree ``node`` (keys: field names, or indices of a
    tuple) written in: one ``replace`` (or tuple) per object on the way."""
    if isinstance(node, _Leaf):
        return node.value
    if isinstance(next(iter(node)), int):  # (as _put: an index step is into a tuple)
        items = list(obj)
        for i, sub in node.items():
            items[i] = _rebuilt(obj[i], sub)
        return tuple(items)
    return replace(obj, **{name: _rebuilt(getattr(obj, name), sub) for name, sub in node.items()})


RUN_CANOPY_MESSAGE = (
    "'{path}' is not a model value a phase can change (a canopy's stages and a "
    "deployment hold for the whole run; use --set {path}=...)"
)


#: a body's added-mass fields: run values, not phase-settable (a jump of the added mass
#: is an impulse the equations do not carry, as an 'instant' stage of a canopy with added
#: mass, which check refuses; and the added-mass columns would come and go with it)
ADDED_MASS_FIELDS = frozenset(
    {
        "added_mass",
        "added_mass_lateral",
        "inflated_diameter",
        "added_mass_coefficient",
        "added_mass_coefficient_lateral",
        "added_inertia",
        "added_inertia_coefficient",
    }
)
ADDED_MASS_MESSAGE = (
    "'{path}' is not a model value a phase can change (a body's added mass that changes "
    "at once would be an impulse the equations do not carry; it holds for the whole run: "
    "use --set {path}=..., or let it follow a canopy's stages)"
)


def _is_added_mass_path(bodies, names) -> bool:
    return (
        len(names) == 2
        and names[1] in ADDED_MASS_FIELDS
        and any(b.name == names[0] for b in bodies)
    )


def is_run_added_mass_path(run: RunSpec, path: str) -> bool:
    """True if ``path`` is a body's added-mass value (run-wide, not phase-settable)."""
    try:
        names, _ = _split(path)
    except PathError:
        return False
    return _is_added_mass_path(run.system.bodies, names)


def is_run_canopy_path(run: RunSpec, path: str) -> bool:
    """True if ``path`` is a canopy or deployment value (run-wide, not phase-settable)."""
    try:
        names, _ = _split(path)
    except PathError:
        return False
    return len(names) > 2 and names[1] in ("canopy", "deploy") and is_path(run, path)


def is_phase_path(run: RunSpec, path: str) -> bool:
    """True if ``path`` names a model value a ``$phase set`` may change."""
    try:
        names, _ = _split(path)
        resolve(run, path)
    except PathError:
        return False
    if is_run_canopy_path(run, path) or _is_added_mass_path(run.system.bodies, names):
        return False
    return names[0] in PHASE_ROOTS or names[0] not in RESERVED


def set_system_value(system: System, path: str, value) -> System:
    """A copy of ``system`` with the model value at ``path`` replaced (a phase's ``set``).

    Same grammar and coercion as :func:`set_value` (which is this on ``run.system``);
    ``run.*``, ``solver.*``, ``initial.*`` and ``phase.*`` are not model values.
    """
    names, index = _split(path)
    if names[0] in RESERVED and names[0] not in PHASE_ROOTS:
        raise PathError(f"'{path}' is not a model value a phase can change")
    if len(names) > 1 and names[1] in ("canopy", "deploy"):
        raise PathError(RUN_CANOPY_MESSAGE.format(path=path))
    if _is_added_mass_path(system.bodies, names):
        raise PathError(ADDED_MASS_MESSAGE.format(path=path))
    try:
        if len(names) < 2:
            raise _unknown(path)
        ref = _system_ref(path, (), system, names, index)
    except _Unknown:
        raise PathError(unknown_path_message(path, _system_paths(system))) from None
    return _write(system, ref, value)


# -- listing ------------------------------------------------------------------------
def _canopies(system: System) -> frozenset[str]:
    """The names of the bodies with a $canopy group (see :func:`_unused`)."""
    return frozenset(c.body for c in system.canopies)


def _list_obj(prefix: str, obj, out: list[str], canopies=frozenset()) -> None:
    for f in _value_fields(obj, canopies):
        value = getattr(obj, f.name)
        name = prefix + f.name
        if isinstance(value, bool):
            continue
        if isinstance(value, int | float | str):
            out.append(name)
        elif value is None and "float" in str(f.type) and "tuple" not in str(f.type):
            out.append(name)
        elif is_dataclass(value):
            _list_obj(name + ".", value, out)
        elif isinstance(value, tuple) and value and is_dataclass(value[0]):
            for item in value:
                _list_obj(f"{name}.{item.name}.", item, out)
        elif isinstance(value, tuple) and value and isinstance(value[0], int | float):
            out.append(name)
            if f.name in _VECTOR_FIELDS:
                out.extend(f"{name}[{i}]" for i in range(len(value)))
    if type(obj).__name__ == "Body":
        if obj.dof == 6:
            out.extend(prefix + k for k in _INERTIA_INDEX)
        for point, r_B in obj.attach if obj.dof == 6 else ():
            out.append(f"{prefix}attach.{point}")
            out.extend(f"{prefix}attach.{point}[{i}]" for i in range(len(r_B)))


def _system_paths(system: System) -> list[str]:
    out: list[str] = []
    for head in ("planet", "atmosphere", "wind"):
        _list_obj(head + ".", getattr(system, head), out)
    if system.wind.gust is not None:
        _list_obj("gust.", system.wind.gust, out)
    for group in ("bodies", "lines", "confluences"):
        for item in getattr(system, group):
            _list_obj(item.name + ".", item, out, _canopies(system))
    return out


def list_paths(run: RunSpec, numeric_only: bool = False, phase: bool = False) -> list[str]:
    """Every value path of ``run``; table elements (``density[i]``) are valid but not listed.

    ``numeric_only``: numbers only (no text, vectors or tables); ``phase``: only the
    model values a ``$phase set`` may change.
    """
    out: list[str] = []
    if not phase:
        _list_obj("run.", run, out)
    if phase:
        bodies = run.system.bodies
        out.extend(
            p for p in _system_paths(run.system) if not _is_added_mass_path(bodies, p.split("."))
        )
    else:
        out.extend(_system_paths(run.system))
        _list_obj("solver.", run.system.solver, out)
        out.append("initial.time")
        for bi in run.initial.bodies:
            pre = f"initial.{bi.name}."
            _list_obj(pre, bi, out)
            out.extend(pre + k for k in _POLAR)
        for ci in run.initial.confluences:
            _list_obj(f"initial.{ci.name}.", ci, out)
        out.extend(_canopy_paths(run.system))
        for ph in run.phases:
            pre = f"phase.{ph.name}."
            out.extend(pre + k for k in ("dt", "output_dt", "value"))
            out.extend(pre + k for k in ("fill_time", "fill_initial_fraction"))
    if numeric_only:
        return [p for p in out if path_kind(run, p) in ("float", "int")]
    return out


def path_kind(run: RunSpec, path: str) -> str:
    """'float', 'int', 'str', 'vector' (fixed size) or 'table' (a column)."""
    return resolve(run, path).kind


def path_dimension(run: RunSpec, path: str) -> str | None:
    """Physical dimension of a path ('length', 'angle', ...; None if dimensionless)."""
    return resolve(run, path).dim


def is_path(run: RunSpec, path: str) -> bool:
    try:
        resolve(run, path)
    except PathError:
        return False
    return True
