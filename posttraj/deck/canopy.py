"""Deck groups of canopy stages, deployment and recontact (read and written back).

```
$canopy   body = 'main', stretch_line = 'main_lines', cds_initial = 0.0  $end
$stage    canopy = 'main', name = 'reefed', cds = 12.0, n = 2, fill_time = 0.6  $end
$stage    canopy = 'main', name = 'full', disreef_delay = 6.0, n = 2, fill_distance = 60.0  $end
$deploy   bag = 'main', vehicle = 'capsule', speed = 25.0, direction = 1.0, 0.0, 0.0  $end
$recontact  name = 'bag_recontact', bodies = 'main', 'capsule', distance = 2.0  $end
```
Stages of a canopy take the order of their ``$stage`` groups.  A stage's disreef is
``disreef_delay`` [s] after line stretch, or an event (``disreef = 'altitude'``,
``target``, ``value``, ``direction``, as a phase's ``end``).  Provenance paths:
``canopy.<body>``, ``canopy.<body>.<stage>.<key>``, ``deploy.<bag>``,
``recontact.<name>``.
"""

from __future__ import annotations

import re

from posttraj.deck.reader import DIRECTIONS, EVENT_DIMENSION, GroupReader, peek_text, suggest
from posttraj.model.spec import (
    EVENT_KINDS,
    Canopy,
    CanopyStage,
    Deployment,
    Event,
    Inflation,
    Recontact,
)

GROUPS = ("canopy", "stage", "deploy", "recontact")
#: a stage's or recontact's name is part of value paths and event names (as a phase's)
_NAME_RE = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


def _bad_name(ctx, r, what: str, name) -> bool:
    """Report a ``name`` that is not letters, digits and _ (True if it was reported)."""
    if name is None or _NAME_RE.match(name):
        return False
    ctx.error(
        r.loc("name"),
        f"{what} name '{name}' must be letters, digits and _ (it is part of value paths "
        "and event names)",
    )
    return True


LAWS = ("exponent", "table", "instant")


def read_canopy_groups(ctx, groups, names, read_table, table_source):
    """(canopies, deployments, recontacts) from the deck's groups; problems go to ctx."""
    stages_of: dict[str, list] = {}
    failed: set[str] = set()  # canopies with a $stage that has problems of its own
    for g in groups.get("stage", []):
        before = len(ctx.problems)
        st = _read_stage(ctx, g, names, read_table, table_source)
        if st is None or len(ctx.problems) > before:
            failed.add(st[0] if st is not None else peek_text(g, "canopy") or "?")
        if st is not None:
            stages_of.setdefault(st[0], []).append(st[1])
    canopies = []
    seen = {}
    for g in groups.get("canopy", []):
        body = peek_text(g, "body") or "?"
        r = GroupReader(
            ctx,
            g,
            {"body": None, "stretch_line": None, "stretch_time": "time", "cds_initial": "area"},
            prefix=f"canopy.{body}.",
        )
        ctx.prov[f"canopy.{body}"] = g.loc
        body = r.text("body", required=True)
        if body is None:
            continue
        if body not in names.bodies:
            if body not in ctx.broken:
                ctx.error(
                    r.loc("body"),
                    f"canopy body '{body}' is not a body{suggest(body, names.bodies)}",
                )
            continue
        if body in seen:
            ctx.error(
                g.loc, f"body '{body}' has two $canopy groups (first on line {seen[body].line})"
            )
            continue
        seen[body] = g.loc
        stages = stages_of.pop(body, [])
        line, t_ls = r.text("stretch_line"), r.number("stretch_time")
        stretch = None
        if line is not None and t_ls is not None:
            ctx.error(r.loc("stretch_time"), "give one of stretch_line or stretch_time")
        elif line is not None:
            if line not in names.lines:
                if line not in ctx.broken:
                    ctx.error(
                        r.loc("stretch_line"),
                        f"stretch_line '{line}' is not a line{suggest(line, names.lines)}",
                    )
                continue
            stretch = Event("taut", target=line, direction=1)
        elif t_ls is not None:
            stretch = Event("time", t_ls)
        if not stages:
            if body not in failed:  # a $stage of it with problems: those are said
                ctx.error(g.loc, f"canopy '{body}' has no $stage groups (canopy = '{body}')")
            continue
        canopies.append(Canopy(body, tuple(stages), stretch, r.number("cds_initial", default=0.0)))
    for body in stages_of:
        ctx.error(
            ctx.prov.get(f"canopy.{body}.stage"),
            f"$stage names canopy '{body}', which has no $canopy group"
            f"{suggest(body, [c.body for c in canopies])}",
        )
    deployments = []
    for g in groups.get("deploy", []):
        d = _read_deploy(ctx, g, names)
        if d is not None and any(e.bag == d.bag for e in deployments):
            ctx.error(g.loc, f"bag '{d.bag}' has a $deploy group already: one per bag")
        elif d is not None:
            deployments.append(d)
    recontacts = [
        x for x in (_read_recontact(ctx, g, names) for g in groups.get("recontact", [])) if x
    ]
    return tuple(canopies), tuple(deployments), tuple(recontacts)


def _read_stage(ctx, g, names, read_table, table_source):
    body = peek_text(g, "canopy") or "?"
    sname = peek_text(g, "name") or "?"
    kind = peek_text(g, "disreef")
    allowed = {
        "canopy": None,
        "name": None,
        "cds": "area",
        "law": None,
        "n": None,
        "fill_time": "time",
        "fill_distance": "length",
        "tau": None,
        "cds_fraction": None,
        "curve_file": None,
        "disreef_delay": "time",
        "disreef": None,
        "target": None,
        "value": EVENT_DIMENSION.get(kind),
        "direction": None,
        "cds_ratio": None,  # a value path, not a key: said below, with the key to use
    }
    r = GroupReader(ctx, g, allowed, prefix=f"canopy.{body}.{sname}.")
    if r.has("cds_ratio"):
        b = names.bodies.get(body)
        full = f"; here cd * sref = {b.cd * b.sref:.6g} m^2" if b is not None else ""
        ctx.error(
            r.loc("cds_ratio"),
            f"$stage takes the stage's drag area, not its reefing ratio: give "
            f"cds = ratio * cd * sref (the full canopy's drag area{full}); cds_ratio is the value "
            f"path '{body}.canopy.{sname}.cds_ratio' of --set and $dispersion",
        )
    named = r.found.get("canopy")
    at = named[0][0].values[0].loc if named and named[0][0].values else g.loc
    ctx.prov.setdefault(f"canopy.{body}.stage", at)  # the canopy it names
    ctx.prov[f"canopy.{body}.{sname}"] = g.loc
    body, sname = r.text("canopy", required=True), r.text("name", required=True)
    if _bad_name(ctx, r, "stage", sname):
        sname = None
    law = r.text("law", LAWS, default="exponent")
    tau, frac = (), ()
    if law == "table":
        table = table_source(
            ctx,
            r,
            read_table,
            {"tau": None, "cds_fraction": None},
            ("tau", "cds_fraction"),
            file_key="curve_file",
        )
        if table is None:
            return None
        tau, frac = tuple(table["tau"]), tuple(table["cds_fraction"])
        if r.has("n"):
            ctx.error(
                r.loc("n"),
                "'n' does not apply to law = 'table' (the curve gives the fill); "
                "it is the exponent of law = 'exponent'",
            )
    else:
        for key in ("tau", "cds_fraction", "curve_file"):
            if r.has(key):
                ctx.error(r.loc(key), f"'{key}' needs law = 'table'")
    if law == "instant":
        for key in ("n", "fill_time", "fill_distance"):
            if r.has(key):
                ctx.error(r.loc(key), f"'{key}' does not apply to law = 'instant'")
    inflation = Inflation(
        law=law or "exponent",
        n=r.number("n", default=1.0),
        fill_time=r.number("fill_time", default=0.0),
        fill_distance=r.number("fill_distance", default=0.0),
        tau=tau,
        cds_fraction=frac,
    )
    delay = r.number("disreef_delay")
    event = None
    kind = r.text("disreef", EVENT_KINDS)
    if kind is not None:
        if delay is not None:
            ctx.error(r.loc("disreef"), "give one of disreef_delay or disreef (an event)")
        target = r.text("target", default="")
        line_kind = kind in ("tension", "taut", "slack")
        pool = names.lines if line_kind else names.bodies
        if kind in ("time", "phase_time"):
            if target:
                ctx.error(r.loc("target"), f"disreef = '{kind}' takes no target")
        elif not target:
            ctx.error(r.loc("disreef"), f"disreef = '{kind}' needs target = '...'")
        elif target not in pool and target not in ctx.broken:
            what = "a line" if line_kind else "a body"
            ctx.error(
                r.loc("target"),
                f"disreef target '{target}' is not {what} (disreef = '{kind}' watches "
                f"{what}){suggest(target, pool)}",
            )
        if kind in ("taut", "slack") and r.has("value"):
            ctx.error(r.loc("value"), f"disreef = '{kind}' takes no value")
        value = r.number("value", default=0.0, required=kind not in ("taut", "slack"))
        direction = 0
        if r.has("direction"):
            d = r.text("direction", tuple(DIRECTIONS))
            direction = DIRECTIONS.get(d, 0)
        event = Event(kind, value, target, direction)
    else:
        for key in ("target", "value", "direction"):
            if r.has(key):
                ctx.error(r.loc(key), f"'{key}' belongs to a disreef event (disreef = '...')")
    if body is None or sname is None:
        return None
    return body, CanopyStage(sname, r.number("cds"), inflation, delay, event)


def _read_deploy(ctx, g, names):
    bag = peek_text(g, "bag") or "?"
    allowed = {"bag": None, "vehicle": None, "speed": "speed", "direction": None}
    r = GroupReader(ctx, g, allowed, prefix=f"deploy.{bag}.")
    ctx.prov.setdefault(f"deploy.{bag}", g.loc)
    bag, vehicle = r.text("bag", required=True), r.text("vehicle", required=True)
    for key, v in (("bag", bag), ("vehicle", vehicle)):
        if v is not None and v not in names.bodies and v not in ctx.broken:
            ctx.error(r.loc(key), f"{key} '{v}' is not a body{suggest(v, names.bodies)}")
            return None
    speed = r.number("speed", required=True)
    direction = r.numbers("direction", counts=(3,), default=(1.0, 0.0, 0.0))
    if None in (bag, vehicle, speed):
        return None
    return Deployment(bag, vehicle, speed, tuple(direction))


def _read_recontact(ctx, g, names):
    name = peek_text(g, "name") or "?"
    r = GroupReader(
        ctx, g, {"name": None, "bodies": None, "distance": "length"}, prefix=f"recontact.{name}."
    )
    ctx.prov[f"recontact.{name}"] = g.loc
    name = r.text("name", required=True)
    if _bad_name(ctx, r, "recontact", name):
        return None
    pair = []
    for entry, _ in r.entries("bodies"):
        pair = [v.value for v in entry.values]
    if len(pair) != 2 or not all(isinstance(p, str) for p in pair):
        ctx.error(r.loc("bodies"), "bodies takes two quoted body names: bodies = 'bag', 'capsule'")
        return None
    for p in pair:
        if p not in names.bodies and p not in ctx.broken:
            ctx.error(r.loc("bodies"), f"'{p}' is not a body{suggest(p, names.bodies)}")
            return None
    distance = r.number("distance", required=True)
    if name is None or distance is None:
        return None
    return Recontact(name, pair[0], pair[1], distance)


def canopy_group_items(system) -> list[tuple[str, list]]:
    """(group name, items) of the canopy, stage, deploy and recontact groups of a system,
    for the deck writer (SI values, loads back to the same model)."""
    out = []
    for can in system.canopies:
        items = [("body", can.body), ("cds_initial", can.cds_initial)]
        ls = can.line_stretch
        if ls is not None and ls.kind == "taut":
            items.append(("stretch_line", ls.target))
        elif ls is not None:
            items.append(("stretch_time", ls.value))
        out.append(("canopy", items))
        for st in can.stages:
            inf = st.inflation
            items = [("canopy", can.body), ("name", st.name), ("law", inf.law)]
            if st.cds is not None:
                items.append(("cds", st.cds))
            if inf.law == "exponent":
                items.append(("n", inf.n))
            if inf.law != "instant":
                items.append(
                    ("fill_time", inf.fill_time)
                    if inf.fill_time > 0
                    else ("fill_distance", inf.fill_distance)
                )
            if inf.law == "table":
                items += [("tau", inf.tau), ("cds_fraction", inf.cds_fraction)]
            if st.delay is not None:
                items.append(("disreef_delay", st.delay))
            elif st.event is not None:
                ev = st.event
                items.append(("disreef", ev.kind))
                if ev.target:
                    items.append(("target", ev.target))
                if ev.kind not in ("taut", "slack"):
                    items.append(("value", ev.value))
                items.append(("direction", {-1: "falling", 1: "rising", 0: "either"}[ev.direction]))
            out.append(("stage", items))
    for d in system.deployments:
        out.append(
            (
                "deploy",
                [
                    ("bag", d.bag),
                    ("vehicle", d.vehicle),
                    ("speed", d.speed),
                    ("direction", d.direction_B),
                ],
            )
        )
    for rc in system.recontacts:
        out.append(
            (
                "recontact",
                [("name", rc.name), ("bodies", (rc.body_a, rc.body_b)), ("distance", rc.distance)],
            )
        )
    return out
