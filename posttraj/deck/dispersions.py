"""``$dispersion`` and ``$montecarlo`` groups: parsed and validated, not sampled.

Keys of ``$dispersion`` (values in the target's SI unit, or with its unit suffix;
``*_percent`` keys are percent of the nominal, or of ``mean`` when given):

================  ==========================================================
target            value path (``posttraj.model.paths``), required
distribution      normal | truncated_normal | uniform | lognormal | choice
mean              normal / truncated_normal centre (default: the nominal)
sigma             standard deviation; or ``sigma_percent``, ``three_sigma``,
                  ``three_sigma_percent``
low, high         uniform / truncated_normal bounds; or ``half_width`` /
                  ``half_width_percent`` around the centre; truncated_normal may
                  use ``truncate_sigma = k`` (bounds mean -+ k sigma)
median            lognormal median (default: the nominal)
sigma_log         lognormal sigma of ln(x); or ``sigma_percent`` (ln(1 + p/100))
choices           choice values (numbers or quoted text); ``weights`` optional
lhs               .true. to draw by Latin hypercube (default from $montecarlo)
================  ==========================================================
"""

from __future__ import annotations

import math

from posttraj.deck.reader import GroupReader, describe, is_number, peek_text, suggest
from posttraj.deck.spec import (
    DISTRIBUTIONS,
    MAX_RUNS,
    SAMPLINGS,
    DispersionSpec,
    MonteCarloSpec,
)
from posttraj.model import paths

_PARAMS = {
    "normal": {"mean", "sigma", "sigma_percent", "three_sigma", "three_sigma_percent"},
    "truncated_normal": {
        "mean",
        "sigma",
        "sigma_percent",
        "three_sigma",
        "three_sigma_percent",
        "low",
        "high",
        "half_width",
        "half_width_percent",
        "truncate_sigma",
    },
    "uniform": {"mean", "low", "high", "half_width", "half_width_percent"},
    "lognormal": {"median", "sigma_log", "sigma_percent"},
    "choice": {"choices", "weights"},
}


def read_montecarlo(ctx, group) -> MonteCarloSpec | None:
    if group is None:
        return None
    r = GroupReader(ctx, group, {"n": None, "seed": None, "sampling": None}, prefix="montecarlo.")
    n = r.number("n", default=100, integer=True)
    seed = r.number("seed", integer=True)
    sampling = r.text("sampling", SAMPLINGS, default="random")
    if n is not None and not 1 <= n <= MAX_RUNS:
        ctx.error(
            r.loc("n"),
            f"n must be within 1..{MAX_RUNS:,}, not {n:.6g}: a campaign lists every run id in "
            "memory (and 1e7 runs of paper case 3 write ~1.4 TB of trajectories)",
        )
        n = None
    if seed is not None and not 0 <= seed <= 2**63 - 1:
        ctx.error(r.loc("seed"), f"seed must be a whole number in 0..2**63-1, not {seed}")
    return MonteCarloSpec(n=n or 1, seed=seed, sampling=sampling or "random", loc=group.loc)


def read_dispersion(ctx, group, run, lhs_default: bool) -> DispersionSpec | None:
    target = peek_text(group, "target")
    dim = None
    if target is not None and paths.is_path(run, target):
        dim = paths.path_dimension(run, target)
    allowed = {
        "target": None,
        "distribution": None,
        "mean": dim,
        "sigma": dim,
        "sigma_percent": None,
        "three_sigma": dim,
        "three_sigma_percent": None,
        "low": dim,
        "high": dim,
        "half_width": dim,
        "half_width_percent": None,
        "truncate_sigma": None,
        "median": dim,
        "sigma_log": None,
        "choices": dim,
        "weights": None,
        "lhs": None,
    }
    r = GroupReader(ctx, group, allowed, prefix=f"dispersion.{target}.")
    target = r.text("target", required=True)
    dist = r.text("distribution", DISTRIBUTIONS, required=True)
    lhs = r.logical("lhs", default=lhs_default)
    if target is None or dist is None:
        return None
    if not paths.is_path(run, target):
        numeric = paths.list_paths(run, numeric_only=True) + _virtual(run)
        ctx.error(
            r.loc("target"), f"unknown dispersion target '{target}'{suggest(target, numeric)}"
        )
        return None
    kind = paths.path_kind(run, target)
    if kind == "vector":
        ctx.error(
            r.loc("target"), f"'{target}' is a vector: disperse one component, as in '{target}[0]'"
        )
        return None
    nominal = paths.get_value(run, target)
    if kind == "str" and dist != "choice":
        ctx.error(
            r.loc("distribution"), f"'{target}' is text: only distribution = 'choice' applies"
        )
        return None
    if kind == "int" and dist != "choice":
        ctx.error(
            r.loc("distribution"),
            f"'{target}' takes a whole number: only distribution = 'choice' (of whole "
            "numbers) applies",
        )
        return None
    for key in r.found:
        if key not in _PARAMS[dist] | {"target", "distribution", "lhs"}:
            ctx.error(r.loc(key), f"'{key}' does not apply to distribution '{dist}'")
    n_before = len(ctx.problems)
    spec = DispersionSpec(
        target=target, distribution=dist, nominal=nominal, lhs=bool(lhs), loc=group.loc
    )
    if dist == "choice":
        spec = _choice(ctx, r, spec, kind, run)
    elif dist == "lognormal":
        spec = _lognormal(ctx, r, spec, nominal)
    else:
        spec = _normal_uniform(ctx, r, spec, nominal, dist)
        if spec is not None and dist in ("uniform", "truncated_normal"):
            for key, value in (("low", spec.low), ("high", spec.high)):
                problem = _value_problem(run, target, value)
                if problem:
                    where = key if r.has(key) else _bound_key(r)
                    ctx.error(
                        r.loc(where) if where else r.group.loc,
                        f"{key} = {value!r}: {problem} (the runs drawing near it would fail)",
                    )
    return spec if len(ctx.problems) == n_before and spec is not None else None


def _bound_key(r) -> str | None:
    """The key that set a bound not given as ``low``/``high``."""
    for key in ("half_width", "half_width_percent", "truncate_sigma"):
        if r.has(key):
            return key
    return None


def _value_problem(run, target: str, value) -> str | None:
    """Why a run whose ``target`` is ``value`` is impossible (the deck check's values, no
    estimates), or None: a dispersion's bound or choice no run can use (a uniform mass
    from -5 kg, a t_max below the start) made every run drawing it fail, or worse."""
    from posttraj.deck.checks import check_run

    try:
        trial = paths.set_values(run, [(target, value)])
    except paths.PathError as exc:
        return str(exc)
    try:
        problems = check_run(trial, estimates=False)
    except (ArithmeticError, ValueError):
        return None
    return "; ".join(msg for _, msg in problems) or None


def _virtual(run) -> list[str]:
    return [p for p in paths.list_paths(run) if p.endswith((".horizontal_speed", ".heading"))]


def _percent_base(ctx, r, key, centre, nominal):
    value = r.number(key)
    if value is None:
        return None
    base = centre if centre is not None else nominal
    if base == 0:
        ctx.error(
            r.loc(key), f"'{key}' is relative to a nominal of 0: give an absolute value instead"
        )
        return None
    return abs(base) * value / 100.0


def _sigma(ctx, r, centre, nominal):
    given = [
        k for k in ("sigma", "sigma_percent", "three_sigma", "three_sigma_percent") if r.has(k)
    ]
    if len(given) > 1:
        ctx.error(r.loc(given[1]), f"give only one of {', '.join(given)}")
        return None
    if not given:
        return None
    key = given[0]
    if key.endswith("_percent"):
        value = _percent_base(ctx, r, key, centre, nominal)
    else:
        value = r.number(key)
    if value is None:
        return None
    if key.startswith("three_sigma"):
        value /= 3.0
    if not value >= 0:
        ctx.error(r.loc(key), f"{key} must be >= 0, not {r.number(key)!r}")
        return None
    return value


def _normal_uniform(ctx, r, spec, nominal, dist):
    centre = r.number("mean")
    mean = centre if centre is not None else nominal
    sigma = _sigma(ctx, r, centre, nominal) if dist != "uniform" else None
    low, high = r.number("low"), r.number("high")
    half = None
    if r.has("half_width") or r.has("half_width_percent"):
        if r.has("half_width") and r.has("half_width_percent"):
            ctx.error(
                r.loc("half_width_percent"), "give only one of half_width, half_width_percent"
            )
            return None
        half = (
            r.number("half_width")
            if r.has("half_width")
            else _percent_base(ctx, r, "half_width_percent", centre, nominal)
        )
        if half is None:
            return None
        if not half > 0:
            ctx.error(
                r.loc("half_width" if r.has("half_width") else "half_width_percent"),
                "half_width must be > 0",
            )
            return None
        if low is not None or high is not None:
            ctx.error(r.loc("half_width"), "give half_width or low/high, not both")
            return None
        low, high = mean - half, mean + half
    if dist == "uniform" and centre is not None and (r.has("low") or r.has("high")):
        ctx.error(
            r.loc("mean"),
            "a uniform's 'mean' only centres half_width: with low and high it is not used "
            "(give low and high, or mean with half_width)",
        )
        return None
    if dist == "truncated_normal" and r.has("truncate_sigma"):
        given = [k for k in ("low", "high", "half_width", "half_width_percent") if r.has(k)]
        if given:
            ctx.error(
                r.loc("truncate_sigma"),
                f"give truncate_sigma or {'/'.join(given)} for the bounds, not both",
            )
            return None
        k = r.number("truncate_sigma")
        if k is None or not k > 0:
            ctx.error(r.loc("truncate_sigma"), "truncate_sigma must be > 0")
            return None
        if sigma is not None and low is None and high is None:
            low, high = mean - k * sigma, mean + k * sigma
    reported = r.suggested  # keys given but refused (a unit that does not fit): said once
    sigma_keys = ("sigma", "sigma_percent", "three_sigma", "three_sigma_percent")
    refused = sigma is None and any(r.has(k) or k in reported for k in sigma_keys)
    if dist in ("normal", "truncated_normal") and refused:
        return None  # the sigma given was refused, and said why: one error, not two
    if dist in ("uniform", "truncated_normal") and any(k in reported for k in ("low", "high")):
        return None
    if dist in ("normal", "truncated_normal") and sigma is None:
        ctx.error(
            r.group.loc,
            f"distribution '{dist}' needs sigma (or sigma_percent, three_sigma, three_sigma_percent)",
        )
        return None
    if dist in ("uniform", "truncated_normal"):
        if low is None or high is None:
            ctx.error(
                r.group.loc,
                f"distribution '{dist}' needs low and high (or half_width"
                + (", truncate_sigma" if dist == "truncated_normal" else "")
                + ")",
            )
            return None
        if not low < high:
            ctx.error(
                r.loc("high") if r.has("high") else r.group.loc,
                f"low ({low!r}) must be below high ({high!r})",
            )
            return None
    if dist == "truncated_normal" and not low <= mean <= high:
        ctx.error(
            r.loc("mean") if r.has("mean") else r.group.loc,
            f"mean {mean!r} lies outside [low, high] = [{low!r}, {high!r}]",
        )
        return None
    if dist == "uniform":
        mean = None
    from dataclasses import replace

    return replace(spec, mean=mean, sigma=sigma, low=low, high=high)


def _lognormal(ctx, r, spec, nominal):
    median = r.number("median", default=nominal)
    if not median > 0:
        where = r.loc("median") if r.has("median") else r.loc("target")
        ctx.error(
            where,
            f"lognormal needs a positive quantity; the {'median' if r.has('median') else 'nominal'} is {median!r}",
        )
        return None
    if r.has("sigma_log") and r.has("sigma_percent"):
        ctx.error(r.loc("sigma_percent"), "give only one of sigma_log, sigma_percent")
        return None
    if r.has("sigma_percent"):
        p = r.number("sigma_percent")
        if p is None or not p >= 0:
            ctx.error(r.loc("sigma_percent"), f"sigma_percent must be >= 0, not {p!r}")
            return None
        sigma_log = math.log1p(p / 100.0)
    else:
        sigma_log = r.number("sigma_log", required=True)
        if sigma_log is None:
            return None
        if not sigma_log >= 0:
            ctx.error(r.loc("sigma_log"), f"sigma_log must be >= 0, not {sigma_log!r}")
            return None
    from dataclasses import replace

    return replace(spec, median=median, sigma_log=sigma_log)


def _text_choice_problem(run, target: str, value: str) -> str | None:
    """The check's message if text ``value`` is not a valid value of ``target`` (a
    confluence model, an integrator, a touchdown): a campaign must not find it run by run."""
    from posttraj.model.checks import check_run_choices, check_system

    try:
        trial = paths.set_values(run, [(target, value)])
    except paths.PathError as exc:
        return str(exc)
    for path, message in check_system(trial.system) + check_run_choices(trial):
        if path == target:
            return message
    from posttraj.deck.checks import _point_mass_initials

    # a confluence made a point mass needs an initial state: every run drawing it failed
    for _, message in _point_mass_initials(trial, target):
        if f"'{target.rsplit('.', 1)[0]}'" in message:
            return message.replace("the first phase makes", "it makes")
    return None


def _choice(ctx, r, spec, kind, run=None):
    entries = r.entries("choices")
    if not entries or not entries[0][0].values:
        ctx.error(r.loc("choices"), "distribution 'choice' needs a non-empty choices = ...")
        return None
    entry, factor = entries[0]
    choices = []
    for v in entry.values:
        if kind == "str" and not isinstance(v.value, str):
            ctx.error(
                v.loc, f"'{spec.target}' is text: choices must be quoted, not {describe(v.value)}"
            )
            return None
        if kind != "str" and not is_number(v.value):
            ctx.error(
                v.loc,
                f"'{spec.target}' is a number: choices must be numbers, not {describe(v.value)}",
            )
            return None
        value = v.value if kind == "str" else float(v.value) * factor
        if kind == "str" and run is not None:
            value = paths.fold_keyword(value, paths.get_value(run, spec.target))
            problem = _text_choice_problem(run, spec.target, value)
            if problem:
                ctx.error(v.loc, f"choice {v.value!r}: {problem}")
                return None
        if kind != "str" and run is not None:
            problem = _value_problem(run, spec.target, value)
            if problem:
                ctx.error(v.loc, f"choice {value!r}: {problem}")
                return None
        choices.append(value)
    weights = r.numbers("weights", default=())
    if weights and len(weights) != len(choices):
        ctx.error(r.loc("weights"), f"{len(weights)} weights for {len(choices)} choices")
        return None
    if weights and (any(not w >= 0 for w in weights) or not sum(weights) > 0):
        ctx.error(r.loc("weights"), "weights must be >= 0 with a positive sum")
        return None
    from dataclasses import replace

    return replace(spec, choices=tuple(choices), weights=tuple(weights))


def _perturbed(v, k: int):
    """A generic value near ``v`` (never equal to it, different for each ``k``: two paths
    of one value moved the same way would look independent), or None for text."""
    if isinstance(v, bool) or not isinstance(v, int | float):
        return None
    return v + (0.25 + 0.0625 * k) * abs(v) + 0.125 * (k + 1)


def overlapping_dispersions(run, dispersions) -> list[tuple]:
    """Pairs ``(later, earlier)`` of dispersions where setting the later one's target
    changes the earlier one's value: two paths of one model value (``lander.ixx`` and
    ``lander.inertia[0]``; ``initial.lander.horizontal_speed`` and
    ``initial.lander.velocity_enu[0]``). Draws are applied in deck order, so the
    earlier draw was silently replaced (its read-back column then repeats the later).
    Tried from a draw-like state: every earlier target moved off its nominal."""
    out = []
    base = run
    for j, later in enumerate(dispersions):
        v = _perturbed(later.nominal, j)
        if v is None:
            continue
        try:
            trial = paths.set_values(base, [(later.target, v)])
        except Exception:  # noqa: BLE001 - a value this path refuses: nothing to compare
            continue
        for earlier in dispersions[:j]:
            a, b = paths.get_value(base, earlier.target), paths.get_value(trial, earlier.target)
            if isinstance(a, int | float) and isinstance(b, int | float):
                changed = abs(a - b) > 1e-12 * max(abs(a), abs(b), 1e-300)
            else:
                changed = a != b
            if changed:
                out.append((later, earlier))
                break
        base = trial
    return out


# An unbounded draw (normal, lognormal) this far into a tail (4.75 sigma) is looked at
# by tail_warnings: a campaign of 10^6 runs draws beyond it about once.
TAIL_P = 1e-6


def dispersion_warnings(run, dispersions, n_runs: int) -> list[str]:
    """What ``check`` and ``mc`` say of a campaign's dispersions before it runs:
    :func:`tail_warnings`, :func:`estimate_warnings` and :func:`overwritten_warnings`."""
    return (
        tail_warnings(run, dispersions, n_runs)
        + estimate_warnings(run, dispersions)
        + overwritten_warnings(run, dispersions)
    )


# An unbounded draw is looked at by estimate_warnings at this many sigma (0.135 % of the
# runs draw beyond it on each side).
ESTIMATE_Z = 3.0


def estimate_warnings(run, dispersions) -> list[str]:
    """Warnings for dispersions whose choices, bounds or 3-sigma values reach a model the
    deck check's estimates refuse (a step outside the integrator's stability region for
    a stiffer line or a lighter body, an initial stretch load).  A dispersion's bounds
    are checked with the values alone (the estimates are for the deck): a choice of
    K = 2e7 N/m for a line between 5 and 100 kg at dt = 0.01 s passed check with OK,
    and every run drawing it (3 of 8) ended NUMERICAL_INSTABILITY.  Nothing is said if
    the nominal run itself has such a problem (check reports it) or if the value is
    impossible (``tail_warnings`` and the bounds' errors say so)."""
    from posttraj.deck.checks import check_run

    try:
        if check_run(run):
            return []
    except (ArithmeticError, ValueError):
        return []

    def problem(target, value) -> str | None:
        try:
            trial = paths.set_values(run, [(target, value)])
            if check_run(trial, estimates=False):
                return None  # an impossible value: said by the bounds' errors or tails
            found = check_run(trial)
        except (paths.PathError, ArithmeticError, ValueError):
            return None
        return "; ".join(msg for _, msg in found) or None

    out = []
    for d in dispersions:
        cands: list[tuple[float, str]] = []  # (value, which runs draw it, in words)
        if d.distribution == "choice":
            w = list(d.weights) if d.weights else [1.0] * len(d.choices)
            total = float(sum(w))
            for c, wi in zip(d.choices, w, strict=True):
                if not isinstance(c, str) and wi > 0:
                    cands.append(
                        (float(c), f"the {100.0 * wi / total:.3g} % of the runs drawing {c!r}")
                    )
        elif d.distribution in ("uniform", "truncated_normal"):
            cands += [
                (float(d.low), f"the runs drawing near low = {d.low!r}"),
                (float(d.high), f"the runs drawing near high = {d.high!r}"),
            ]
        elif _unbounded(d):
            for z in (-ESTIMATE_Z, ESTIMATE_Z):
                v = d.at_z(z)
                cands.append(
                    (v, f"the runs drawing beyond {v:.6g} ({z:+g} sigma, 0.135 % of the runs)")
                )
        for value, who in cands:
            why = problem(d.target, value)
            if why:
                out.append(
                    f"dispersion of '{d.target}' ({d.distribution}): {who} will likely fail: "
                    f"{why} (check refuses this value in a deck)"
                )
    return out


def overwritten_warnings(run, dispersions) -> list[str]:
    """Warnings for dispersed values that a phase's ``set`` replaces: each run flies its
    drawn value only until that phase starts (not at all if it is the first phase), then
    the phase's value, the same in every run."""

    def steps(path):
        try:
            return paths.resolve(run, path).steps
        except paths.PathError:
            return None

    out = []
    for d in dispersions:
        target = steps(d.target)
        if target is None:
            continue
        for k, ph in enumerate(run.phases):
            hit = next((v for p, v in ph.set if steps(p) == target), None)
            if hit is None:
                continue
            until = (
                "so no run flies the drawn value (it is the first phase)"
                if k == 0
                else "so each run flies the drawn value only until that phase starts"
            )
            out.append(
                f"dispersion of '{d.target}': phase '{ph.name}' sets it to {hit!r}, {until}; "
                "from then on every run has the phase's value"
            )
            break
    return out


def _unbounded(d) -> bool:
    """True for a normal or lognormal dispersion with a spread (its draws unbounded)."""
    return bool(
        (d.distribution == "normal" and d.sigma) or (d.distribution == "lognormal" and d.sigma_log)
    )


def tail_warnings(run, dispersions, n_runs: int) -> list[str]:
    """Warnings for unbounded dispersions (normal, lognormal) whose tails hold values no
    run can use (a normal mass with sigma = 40 % reaches 0 kg at 2.5 sigma): where the
    values at the 1e-6 and 1 - 1e-6 quantiles (:data:`TAIL_P`) fail the deck check, the
    limit is found by bisection in z (assuming the impossible values lie beyond one
    point of each tail), with the fraction of runs that will draw beyond it (each ends
    with status 'exception' and the reason).  ``run`` the base run, ``n_runs`` the
    campaign's N (for the expected count)."""
    from scipy.special import ndtr, ndtri

    out = []
    for d in dispersions:
        if not _unbounded(d):
            continue
        value, centre = d.at_z, d.at_z(0.0)
        z_far = -float(ndtri(TAIL_P))
        for side, word in ((-1.0, "below"), (1.0, "above")):
            problem = _value_problem(run, d.target, value(side * z_far))
            if not problem or _value_problem(run, d.target, value(0.0)):
                continue
            ok, bad = 0.0, z_far  # |z| of a usable and of an impossible value
            for _ in range(50):
                mid = 0.5 * (ok + bad)
                if _value_problem(run, d.target, value(side * mid)):
                    bad = mid
                else:
                    ok = mid
            p = float(ndtr(-bad))
            limit = value(side * bad)
            if abs(limit) < 1e-9 * max(abs(centre), abs(value(side * z_far))):
                limit = 0.0  # a bisection's rounding of 0
            out.append(
                f"dispersion of '{d.target}' ({d.distribution}): draws {word} "
                f"{limit:.6g} ({bad:.3g} sigma) are impossible ({problem}); "
                f"about {p:.2g} of the runs ({p * n_runs:.3g} of {n_runs}) will draw one "
                "and end with status 'exception' (truncated_normal or uniform bounds it)"
            )
    return out
