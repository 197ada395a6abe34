"""Values that are possible but far outside anything flown: (value path, message) pairs.

``posttraj check`` prints them as warnings at the value's deck location; the run goes on
(a warning, not an error: a study may mean them).  What is *impossible* (a mass or a
scale height <= 0, an inertia violating the triangle inequality, a density < 0) is an
error of :func:`posttraj.model.checks.check_system`; these checks assume it passed.

Each bound is a factor of a few beyond the extreme known value it names, so a real
vehicle or planet never reaches one, while a unit slip (km for m, g for kg, mm^2 for
m^2) or a typo of an exponent does.
"""

from __future__ import annotations

import math

from posttraj.model.spec import (
    ConstantAtmosphere,
    ExponentialAtmosphere,
    System,
    TabulatedAtmosphere,
    canopy_bodies,
)

# Newtonian constant of gravitation [m^3 kg^-1 s^-2] (CODATA 2018)
GRAVITATIONAL_CONSTANT = 6.67430e-11
# A surface gravity below this [m/s^2] is a planet without gravity on purpose (a test
# frame, mu = 1e-20); its size and density are not looked at.  A mu in km^3/s^2 for m^3/s^2
# gives ~4e-9 (Mars) to ~1e-8 (Earth).
NO_GRAVITY = 1e-12
# Surface gravity mu / r_equator^2 [m/s^2] of a body one can fly a parachute on: Pluto
# 0.62 and Titan 1.35 to Jupiter 24.8 (at 1 bar) (NASA planetary fact sheets).
SURFACE_GRAVITY_RANGE = (0.1, 100.0)
# Equatorial radius [m]: Pluto 1.19e6 to Jupiter 7.15e7 (fact sheets); below 1e5 m a km slip.
MIN_PLANET_RADIUS = 1e5
# A radius above this [m] (14 Jupiters) with a plausible surface gravity is a flat-ground
# frame on purpose (mu = g r^2 on a 1e10 m planet): its mean density is not looked at.
FLAT_FRAME = 1e9
# Mean density of a planet or moon [kg/m^3]: Saturn 687 to Earth 5514 (fact sheets).
PLANET_DENSITY_RANGE = (200.0, 20000.0)
# Flattening 1 - r_polar / r_equator: Saturn's, the largest of the planets, is 0.098.
MAX_FLATTENING = 0.3
# Zonal harmonic |J_n|: Saturn's J2 = 0.0163 is the largest of the planets.
MAX_ZONAL = 0.1
# Air density [kg/m^3]: Venus's surface, the densest of the solar system's solid-surface
# atmospheres, is ~65 kg/m^3 (92 bar, 737 K); three times that.
MAX_AIR_DENSITY = 200.0
# density_scale: atmospheric density departs from a model by tens of percent (Mars' dust
# seasons ~+-50 %, Earth's lower atmosphere ~+-15 %); a factor 10 is a slip (110 for +10 %).
# 0 (a vacuum on purpose) is not warned of.
DENSITY_SCALE_RANGE = (0.1, 10.0)
# Density scale height [m]: Earth ~8.5 km, Mars ~11 km, Venus ~16 km, Titan ~40 km,
# Saturn ~60 km (fact sheets).
SCALE_HEIGHT_RANGE = (1000.0, 500_000.0)
# Speed of sound [m/s]: ~130 m/s in Triton's 38 K nitrogen to ~2000 m/s in Jupiter's hot
# hydrogen deep down.
SPEED_OF_SOUND_RANGE = (50.0, 5000.0)
# Absolute temperature of an atmosphere [K]: Triton's 38 K to thermospheres' ~2000 K.
TEMPERATURE_RANGE = (20.0, 5000.0)
# Mass of one body [kg]: the heaviest load recovered under parachutes is a Space Shuttle
# solid rocket booster casing (~75 t); a gram is below any pilot chute.
BODY_MASS_RANGE = (1e-3, 1e6)
# The densest material, osmium, 22590 kg/m^3 (CRC Handbook of Chemistry and Physics).
DENSEST_MATERIAL = 22590.0
# RMS distance of a body's mass from its CG, sqrt(trace(I) / 2m) [m]: a 45.7 m canopy
# (Ares I main, the largest flown) has ~20 m.
MAX_GYRATION = 200.0
# Drag coefficient on a body's own reference area: ~0.3 to ~1 for parachutes on their
# nominal area, up to ~2 for a flat plate or a cup normal to the flow (Hoerner, Fluid-
# Dynamic Drag, 1965, ch. 3).
MAX_CD = 5.0
# Drag area of the canopies per kg of all the bodies [m^2/kg]: a spacecraft's drogues
# ~5e-3 (Orion: two ~20 m^2 on ~9.5 t), mains ~0.1 (Mars, paper case 2) to ~0.4, a
# personnel canopy ~0.6.
CANOPY_AREA_PER_MASS = (1e-4, 100.0)
# Reference area [m^2]: the largest parachute flown (Ares I main, 45.7 m) has ~1640 m^2.
MAX_SREF = 10000.0


def _outside(value: float, bounds: tuple[float, float]) -> bool:
    return math.isfinite(value) and not bounds[0] <= value <= bounds[1]


def implausible_values(system: System, ground_altitude: float = 0.0) -> list[tuple[str, str]]:
    """Warnings for the planet, atmosphere and bodies of ``system`` (see the module); an
    exponential atmosphere's density is also read at ``ground_altitude`` [m] (its surface)."""
    return _planet(system) + _atmosphere(system, ground_altitude) + _bodies(system)


def _planet(system: System) -> list[tuple[str, str]]:
    out: list[tuple[str, str]] = []
    pl = system.planet
    if not (pl.mu > 0 and pl.r_equator > 0 and pl.r_polar > 0):
        return out  # check_system's errors
    g = pl.mu / pl.r_equator / pl.r_equator  # not r**2: a float power raises on overflow
    if g < NO_GRAVITY:
        return out  # a frame without gravity on purpose (mu = 1e-20 on a 1 m planet)
    if pl.r_equator < MIN_PLANET_RADIUS:
        out.append(
            (
                "planet.r_equator",
                f"r_equator = {pl.r_equator:.6g} m is below {MIN_PLANET_RADIUS:g} m (planets "
                "and moons with an atmosphere: 1.19e6 m (Pluto) to 7.15e7 m (Jupiter)); is the "
                "unit m?",
            )
        )
        return out  # gravity and density follow from the same slip
    # of the sphere of radius r_equator: a slip in r_polar is the flattening's warning
    rho = 3.0 * g / (4.0 * math.pi * GRAVITATIONAL_CONSTANT * pl.r_equator)
    why = []
    if _outside(g, SURFACE_GRAVITY_RANGE):
        lo, hi = SURFACE_GRAVITY_RANGE
        why.append(
            f"surface gravity mu / r_equator^2 = {g:.3g} m/s^2 (planets and moons with an "
            f"atmosphere: 0.6 (Pluto) to 25 (Jupiter); expected {lo:g} to {hi:g})"
        )
    if pl.r_equator <= FLAT_FRAME and _outside(rho, PLANET_DENSITY_RANGE):
        lo, hi = PLANET_DENSITY_RANGE
        why.append(
            f"mean density 3 mu / (4 pi G r_equator^3) = {rho:.3g} kg/m^3 (planets: "
            f"687 (Saturn) to 5514 (Earth); expected {lo:g} to {hi:g})"
        )
    if why:
        out.append(
            (
                "planet.mu",
                f"planet mu = {pl.mu:.6g} m^3/s^2 with r_equator = {pl.r_equator:.6g} m gives "
                f"{' and '.join(why)}: is mu in m^3/s^2?",
            )
        )
    flattening = 1.0 - pl.r_polar / pl.r_equator
    if flattening > MAX_FLATTENING:
        out.append(
            (
                "planet.r_polar",
                f"r_polar = {pl.r_polar:.6g} m is {pl.r_polar / pl.r_equator:.3g} of r_equator "
                f"= {pl.r_equator:.6g} m: a flattening of {flattening:.3g}, above "
                f"{MAX_FLATTENING:g} (Saturn's, the largest, is 0.098); is r_polar in m?",
            )
        )
    for name in ("j2", "j3", "j4"):
        v = getattr(pl, name)
        if math.isfinite(v) and abs(v) > MAX_ZONAL:
            out.append(
                (
                    f"planet.{name}",
                    f"planet {name} = {v:.6g}: above {MAX_ZONAL:g} in size (Saturn's J2, the "
                    "largest zonal harmonic of the planets, is 0.0163); it is unnormalised "
                    "and dimensionless",
                )
            )
    return out


def _atmosphere(system: System, ground: float) -> list[tuple[str, str]]:
    out: list[tuple[str, str]] = []
    atm = system.atmosphere
    scale = atm.density_scale if math.isfinite(atm.density_scale) else 1.0
    if isinstance(atm, ConstantAtmosphere):
        densities = [("atmosphere.density", "density", atm.density)]
    elif isinstance(atm, ExponentialAtmosphere):
        densities = [("atmosphere.density0", "density0", atm.density0)]
        rise = (atm.reference_altitude - ground) / atm.scale_height  # e-folds to the ground
        if 0 < rise < 700 and atm.density0 <= MAX_AIR_DENSITY and atm.scale_height > 0:
            at_ground = atm.density0 * math.exp(rise)
            densities.append(
                (
                    "atmosphere.reference_altitude",
                    f"density at the ground ({ground:g} m; density0 at reference_altitude "
                    f"{atm.reference_altitude:g} m, scale_height {atm.scale_height:g} m) is",
                    at_ground,
                )
            )
    elif isinstance(atm, TabulatedAtmosphere) and atm.density:
        i = max(range(len(atm.density)), key=lambda j: atm.density[j])
        densities = [(f"atmosphere.density[{i}]", "table density", atm.density[i])]
    else:
        densities = []
    for path, what, rho in densities:
        if math.isfinite(rho * scale) and rho * scale > MAX_AIR_DENSITY:
            scaled = f" times density_scale {scale:g} is {rho * scale:.3g} kg/m^3" * (scale != 1.0)
            where = "atmosphere.density_scale" if rho <= MAX_AIR_DENSITY else path
            out.append(
                (
                    where,
                    f"atmosphere {what} {rho:.6g} kg/m^3{scaled}: above {MAX_AIR_DENSITY:g} kg/m^3, three times the densest surface air in "
                    "the solar system (Venus, ~65 kg/m^3); is the unit kg/m^3?",
                )
            )
    if (
        scale != 0.0
        and _outside(scale, DENSITY_SCALE_RANGE)
        and not any(where == "atmosphere.density_scale" for where, _ in out)
    ):
        lo, hi = DENSITY_SCALE_RANGE
        out.append(
            (
                "atmosphere.density_scale",
                f"density_scale = {scale:g} is outside {lo:g} to {hi:g} (a model's density "
                "is off by tens of percent at most; +10 % is 1.1, not 110)",
            )
        )
    if isinstance(atm, ExponentialAtmosphere) and _outside(atm.scale_height, SCALE_HEIGHT_RANGE):
        lo, hi = SCALE_HEIGHT_RANGE
        out.append(
            (
                "atmosphere.scale_height",
                f"scale_height = {atm.scale_height:.6g} m is outside {lo:g} to {hi:g} m (Earth "
                "~8.5 km, Mars ~11 km, Titan ~40 km, Saturn ~60 km); is the unit m?",
            )
        )
    sound = getattr(atm, "speed_of_sound", None)
    values = sound if isinstance(sound, tuple) else (() if sound is None else (sound,))
    for i, a in enumerate(values):
        if _outside(a, SPEED_OF_SOUND_RANGE) and a > 0:
            lo, hi = SPEED_OF_SOUND_RANGE
            path = f"atmosphere.speed_of_sound[{i}]" if isinstance(sound, tuple) else ""
            out.append(
                (
                    path or "atmosphere.speed_of_sound",
                    f"speed_of_sound {a:.6g} m/s is outside {lo:g} to {hi:g} m/s (~130 in "
                    "Triton's cold nitrogen to ~2000 in Jupiter's hot hydrogen; Earth 340, "
                    "Mars 240); is the unit m/s?",
                )
            )
            break
    temps = getattr(atm, "temperature", None) or ()
    for i, temp in enumerate(temps):
        if _outside(temp, TEMPERATURE_RANGE) and temp > 0:
            lo, hi = TEMPERATURE_RANGE
            out.append(
                (
                    f"atmosphere.temperature[{i}]",
                    f"table temperature {temp:.6g} K is outside {lo:g} to {hi:g} K (38 K on "
                    "Triton to ~2000 K in thermospheres); is it in kelvin, not degrees C?",
                )
            )
            break
    return out


def _bodies(system: System) -> list[tuple[str, str]]:
    out: list[tuple[str, str]] = []
    canopies = canopy_bodies(system)
    carried = sum(b.mass for b in system.bodies if b.name not in canopies and b.mass > 0)
    for b in system.bodies:
        if not (math.isfinite(b.mass) and b.mass > 0):
            continue  # check_system's error
        if _outside(b.mass, BODY_MASS_RANGE):
            lo, hi = BODY_MASS_RANGE
            out.append(
                (
                    f"{b.name}.mass",
                    f"mass of '{b.name}' is {b.mass:.6g} kg, outside {lo:g} to {hi:g} kg (the "
                    "heaviest load recovered under parachutes, a Shuttle solid rocket booster, "
                    "is ~75 t); is the unit kg?",
                )
            )
            continue  # its inertia and share follow from the same slip
        if b.dof == 6:
            if msg := _inertia_size(b):
                out.append((f"{b.name}.inertia", msg))
        if b.name in canopies and carried > 0 and b.mass > carried:
            out.append(
                (
                    f"{b.name}.mass",
                    f"canopy '{b.name}' weighs {b.mass:.6g} kg, more than the "
                    f"{carried:.6g} kg of the bodies it carries (the bodies that are not "
                    "canopies): a parachute is typically 1 to 10 % of its load; is the unit kg?",
                )
            )
        cds = [(f"{b.name}.cd", b.cd)] + [
            (f"{b.name}.cd_values[{i}]", c) for i, c in enumerate(b.cd_values)
        ]
        for path, cd in cds:
            if math.isfinite(cd) and cd > MAX_CD:
                out.append(
                    (
                        path,
                        f"drag coefficient {cd:.6g} of '{b.name}' is above {MAX_CD:g}: on the "
                        "body's own reference area it is ~0.3 to 1 for a parachute, up to ~2 "
                        "for a plate or cup normal to the flow; is it in percent, or a drag "
                        "area CdS (give sref the area)?",
                    )
                )
                break
        if math.isfinite(b.sref) and b.sref > MAX_SREF:
            out.append(
                (
                    f"{b.name}.sref",
                    f"sref of '{b.name}' is {b.sref:.6g} m^2 (a disk {2 * math.sqrt(b.sref / math.pi):.3g}"
                    f" m across): above {MAX_SREF:g} m^2, six times the largest parachute flown "
                    "(Ares I main, 45.7 m, ~1640 m^2); is the unit m^2?",
                )
            )
    if not out:  # one slip at a time: a mass or an sref already said
        out.extend(_canopy_area(system, canopies))
    return out


def _canopy_area(system: System, canopies: set[str]) -> list[tuple[str, str]]:
    """The canopies' largest drag area against the mass of all the bodies: far too small
    to slow them (an area in cm^2) or far too large (mm^2 read as m^2 the other way)."""
    bodies = [b for b in system.bodies if b.name in canopies]
    total = sum(b.mass for b in system.bodies)
    if not bodies or not (math.isfinite(total) and total > 0):
        return []
    stages = {
        can.body: [st.cds for st in can.stages if st.cds is not None] for can in system.canopies
    }
    area = 0.0
    for b in bodies:
        coefficient = max(b.ca) if b.ca else max(b.cd_values) if b.cd_values else b.cd
        area += max([coefficient * b.sref, *stages.get(b.name, [])])
    lo, hi = CANOPY_AREA_PER_MASS
    per_kg = area / total
    if not (math.isfinite(per_kg) and per_kg > 0) or lo <= per_kg <= hi:
        return []
    names = ", ".join(f"'{b.name}'" for b in bodies)
    return [
        (
            f"{bodies[0].name}.sref",
            f"the drag area of the canopies ({names}: {area:.6g} m^2, CD * sref or their "
            f"largest stage) is {per_kg:.3g} m^2 per kg of the {total:.6g} kg of all the "
            f"bodies, outside {lo:g} to {hi:g} m^2/kg (a spacecraft's drogues ~5e-3, a main "
            "parachute ~0.1 to 0.4, a personnel canopy ~0.6); is sref in m^2 and the mass in kg?",
        )
    ]


def _inertia_size(b) -> str | None:
    """Why a 6DOF body's moments are implausible for its mass: its mass packed closer to
    the CG than the densest material allows, or spread farther than any vehicle's.

    The sum of the principal moments is 2 * integral(rho |r|^2 dV) about the CG; for a
    mass m of density at most rho_max it is least for a uniform ball of rho_max around
    the CG (each shell filled innermost first), 6/5 m R^2 with m = 4/3 pi R^3 rho_max.
    """
    trace = b.inertia[0] + b.inertia[4] + b.inertia[8]
    if not (math.isfinite(trace) and trace > 0):
        return None
    rms = math.sqrt(trace / (2.0 * b.mass))  # RMS distance of the mass from the CG
    radius = (3.0 * b.mass / (4.0 * math.pi * DENSEST_MATERIAL)) ** (1.0 / 3.0)
    least = 1.2 * b.mass * radius**2
    if trace < least:
        packed = 3.0 * b.mass / (4.0 * math.pi * (5.0 * trace / (6.0 * b.mass)) ** 1.5)
        return (
            f"inertia of '{b.name}' is too small for its {b.mass:.6g} kg: its principal "
            f"moments sum to {trace:.6g} kg m^2, below the {least:.6g} kg m^2 of a uniform "
            f"sphere of that mass in osmium ({DENSEST_MATERIAL:g} kg/m^3, the densest "
            f"material); no body denser than {packed:.3g} kg/m^3 has them. Are the moments "
            "in kg m^2 and the mass in kg?"
        )
    if rms > MAX_GYRATION:
        return (
            f"inertia of '{b.name}' puts its {b.mass:.6g} kg at an RMS distance "
            f"sqrt(trace / 2m) = {rms:.6g} m from its CG: above {MAX_GYRATION:g} m (a 45.7 m "
            "canopy, the largest flown, has ~20 m); are the moments in kg m^2?"
        )
    return None
