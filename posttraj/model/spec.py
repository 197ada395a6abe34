"""Plain-Python model description: the objects a user (or the deck loader) builds.

Everything here is a frozen dataclass holding SI values; nothing computes in a
constructor.  ``posttraj.model.system.build_params`` turns a :class:`System` into
the flat arrays the compiled core integrates, and
``posttraj.executive.run.simulate`` runs it.

Frames: **N** planet-centred inertial (coincides with the planet-fixed frame P
at t = 0), **L** local level, **B** body (origin at the CG).  Angles are radians,
lengths metres, masses kilograms, times seconds.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class Planet:
    """Oblate, rotating planet with zonal gravity.

    Attributes
    ----------
    mu : float
        Gravitational parameter [m^3/s^2].
    r_equator, r_polar : float
        Semi-axes of the reference ellipsoid [m]; geodetic altitude is measured from it.
    omega : float
        Rotation rate about +z of N [rad/s].
    j2, j3, j4 : float
        Zonal harmonics (unnormalised), referred to ``r_equator``.
    """

    mu: float
    r_equator: float
    r_polar: float
    omega: float = 0.0
    j2: float = 0.0
    j3: float = 0.0
    j4: float = 0.0
    name: str = "planet"


@dataclass(frozen=True)
class ConstantAtmosphere:
    """Density independent of altitude [kg/m^3]; speed of sound [m/s] if known."""

    density: float
    density_scale: float = 1.0
    speed_of_sound: float | None = None


@dataclass(frozen=True)
class ExponentialAtmosphere:
    """rho = rho0 * exp(-(h - h_ref) / scale_height); h geodetic altitude [m]."""

    density0: float
    scale_height: float
    reference_altitude: float = 0.0
    density_scale: float = 1.0
    speed_of_sound: float | None = None  # m/s, constant, if known


@dataclass(frozen=True)
class TabulatedAtmosphere:
    """Profile versus geodetic altitude, linear in altitude, log-linear in density.

    ``altitude`` strictly increasing [m], ``density`` [kg/m^3]; the optional
    columns (temperature [K], pressure [Pa], speed_of_sound [m/s]) may be None.
    Outside the table the end values are held.
    """

    altitude: tuple[float, ...]
    density: tuple[float, ...]
    temperature: tuple[float, ...] | None = None
    pressure: tuple[float, ...] | None = None
    speed_of_sound: tuple[float, ...] | None = None
    density_scale: float = 1.0


STANDARD_ATMOSPHERES = ("us1976", "mars_grc")


@dataclass(frozen=True)
class StandardAtmosphere:
    """A built-in standard atmosphere, by name, versus geodetic altitude.

    ``model``: 'us1976' (U.S. Standard Atmosphere 1976, valid -5 to 86 km) or
    'mars_grc' (NASA Glenn Mars model, valid -8 to 40 km); formulas and sources in
    ``posttraj.core.environment`` and docs/PHYSICS.md.  Outside the valid range the
    end values are held, as for a table.  ``density_scale`` multiplies the density.
    """

    model: str
    density_scale: float = 1.0

    def altitude_range(self) -> tuple[float, float]:
        """Valid geodetic altitude range (low, high) [m]."""
        from posttraj.core import environment as env

        if self.model == "us1976":
            return (env.US1976_ALT_MIN, env.US1976_ALT_MAX)
        if self.model == "mars_grc":
            return (env.MARS_GRC_ALT_MIN, env.MARS_GRC_ALT_MAX)
        raise ValueError(f"unknown standard atmosphere {self.model!r}")

    def properties(self, altitude) -> dict[str, np.ndarray]:
        """Temperature [K], pressure [Pa], density [kg/m^3] (times ``density_scale``)
        and speed of sound [m/s] at geodetic ``altitude`` [m] (scalar or array)."""
        from posttraj.core import environment as env

        if self.model not in STANDARD_ATMOSPHERES:
            raise ValueError(f"unknown standard atmosphere {self.model!r}")
        fn = env.us1976 if self.model == "us1976" else env.mars_grc
        h = np.atleast_1d(np.asarray(altitude, dtype=float))
        out = np.array([fn(float(v)) for v in h.ravel()]).reshape(*h.shape, 4)
        names = ("temperature", "pressure", "density", "speed_of_sound")
        got = {k: out[..., i] for i, k in enumerate(names)}
        got["density"] = got["density"] * self.density_scale
        if np.ndim(altitude) == 0:
            got = {k: v.reshape(()) for k, v in got.items()}
        return got


Atmosphere = ConstantAtmosphere | ExponentialAtmosphere | TabulatedAtmosphere | StandardAtmosphere


@dataclass(frozen=True)
class Gust:
    """Discrete 1-cosine gust: w(t) = a/2 (1 - cos(2 pi (t - t0)/T)) for t0 <= t <= t0+T.

    ``amplitude_enu`` is the peak wind vector in local east, north, up [m/s].
    """

    start_time: float
    duration: float
    amplitude_enu: Vec3


@dataclass(frozen=True)
class Wind:
    """Wind relative to the rotating planet: table of east, north, up [m/s] vs altitude [m]."""

    altitude: tuple[float, ...] = (0.0,)
    east: tuple[float, ...] = (0.0,)
    north: tuple[float, ...] = (0.0,)
    up: tuple[float, ...] = (0.0,)
    gust: Gust | None = None
    scale: float = 1.0

    @property
    def blows(self) -> bool:
        """True if any air moves: a gust of some duration, or a nonzero table value (the
        engine then evaluates the wind, ``RHSParams.wind_on``)."""
        gust = self.gust is not None and self.gust.duration > 0
        return gust or any(v != 0.0 for col in (self.east, self.north, self.up) for v in col)


@dataclass(frozen=True)
class Body:
    """A 3DOF point mass or a 6DOF rigid body.

    Attributes
    ----------
    inertia : tuple of 9 floats
        Inertia tensor about the CG, B frame, row-major [kg m^2] (6DOF only).
    cd, sref : float
        Drag coefficient [-] and reference area [m^2]; drag D = 1/2 rho |V| V CD Sref
        against the air-relative velocity of the CG.
    cp : Vec3
        Centre of pressure, B frame from the CG [m]; the drag acts there.
    attach : tuple of (name, Vec3)
        Named attach points, B frame from the CG [m].
    cd_mach, cd_values : tuple of float
        Optional drag coefficient table versus Mach number (Mach strictly increasing,
        linear interpolation, end values held); when given it replaces ``cd`` and the
        atmosphere must give a speed of sound.
    shape : str
        Viewer hint: 'canopy', 'capsule', 'box' or 'sphere'.
    aero_alpha, aero_mach, ca, cn, cm : tuple of float
        Coefficient tables (axisymmetric convention, ``core/aero.py``): axial and normal
        force and pitching moment coefficients on the grid total angle of attack
        ``aero_alpha`` [rad, increasing, within 0..pi] x ``aero_mach`` (empty: a 1-D
        table in alpha), values alpha-major (``ca[i_alpha * n_mach + i_mach]``),
        bilinear interpolation, end values held.  When given they replace ``cd`` and
        its Mach table; the force acts at ``cp`` (the moment reference point, Cm is
        about it) and sees the air-relative velocity of that point.
    lref : float
        Reference length of Cm, Cmq, Clp [m].
    cmq, clp : float
        Pitch/yaw and roll damping derivatives per non-dimensional rate q Lref / (2 V)
        (negative damps).
    aero_axis : int
        +1 if the body flies along +x_B at zero angle of attack, -1 along -x_B (a canopy
        with +x_B towards its apex); 0 (default): -1 for shape 'canopy', else +1.
    added_mass, added_mass_lateral : float
        Given added (apparent) mass along x_B and across it [kg] (fully inflated; lateral
        None: the axial value).
    inflated_diameter : float
        If > 0, the added mass comes from geometry instead:
        k rho (pi/6) D^3 with ``added_mass_coefficient`` (axial, default 2/pi: the disk
        broadside, Lamb Sec. 108) and ``added_mass_coefficient_lateral`` (default 1/2:
        the sphere, Lamb Sec. 92), rho the local density.  Both models follow the fill.
    added_inertia : float
        Given apparent (added) moment of inertia about the lateral axes y_B, z_B at the CG
        [kg m^2] (fully inflated; 6DOF bodies).  With ``inflated_diameter`` it comes from
        geometry instead: ``added_inertia_coefficient`` rho D^5; 1/90 is the potential-flow
        disk rotating about a diameter, (16/45) rho a^5 (Lamb Sec. 108); the default 0
        leaves it out (it is opt-in: for a 25 m canopy at sea level rho D^5 / 90 is
        1.3e5 kg m^2).  The roll axis has none (a body of revolution turning about its
        axis moves no ideal fluid).
    """

    name: str
    mass: float
    dof: int = 6
    inertia: tuple[float, ...] = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
    cd: float = 0.0
    sref: float = 0.0
    cp: Vec3 = (0.0, 0.0, 0.0)
    attach: tuple[tuple[str, Vec3], ...] = ()
    shape: str = "capsule"
    cd_mach: tuple[float, ...] = ()
    cd_values: tuple[float, ...] = ()
    aero_alpha: tuple[float, ...] = ()
    aero_mach: tuple[float, ...] = ()
    ca: tuple[float, ...] = ()
    cn: tuple[float, ...] = ()
    cm: tuple[float, ...] = ()
    lref: float = 0.0
    cmq: float = 0.0
    clp: float = 0.0
    aero_axis: int = 0
    added_mass: float = 0.0
    added_mass_lateral: float | None = None
    inflated_diameter: float = 0.0
    added_mass_coefficient: float = 2.0 / np.pi
    added_mass_coefficient_lateral: float = 0.5
    added_inertia: float = 0.0
    added_inertia_coefficient: float = 0.0  # opt-in; 1/90: the disk (Lamb Sec. 108)

    @property
    def flight_axis(self) -> int:
        """The resolved ``aero_axis``: +1 or -1."""
        if self.aero_axis:
            return int(self.aero_axis)
        return -1 if self.shape == "canopy" else 1

    @property
    def has_coefficient_table(self) -> bool:
        return bool(self.aero_alpha)

    @property
    def added_mass_model(self) -> str:
        """'geometry', 'given' or 'none'."""
        if self.inflated_diameter > 0:
            return "geometry"
        if self.added_mass > 0 or (self.added_mass_lateral or 0.0) > 0 or self.added_inertia > 0:
            return "given"
        return "none"

    def attach_point(self, name: str) -> Vec3:
        for key, r_B in self.attach:
            if key == name:
                return r_B
        raise KeyError(name)


@dataclass(frozen=True)
class Confluence:
    """A point where lines meet: 'equilibrium' (massless, solved) or 'point_mass'."""

    name: str
    model: str = "equilibrium"
    mass: float = 0.0


@dataclass(frozen=True)
class LineMaterial:
    """What a line is made of, so that its stiffness follows its free length.

    Either ``ea`` [N] (linear: K = EA / L0) or a loading table: ``strain`` [-]
    strictly increasing from 0 and ``load`` [N] non-decreasing from 0 (tension
    T = load(strain), linear between nodes, the last segment extended beyond the
    table; strain = (L - L0) / L0).  Optional hysteresis, with the largest strain
    reached as the line's memory: below it the line unloads and reloads on one
    curve through (peak, load(peak)), either the normalised unloading table
    (``unload_strain``, ``unload_load``: a measured unloading curve ending at its
    own peak, scaled to the current one) or, with ``loss_factor`` eta in [0, 1), the
    power law T_m (strain / peak)^p whose load-unload cycle loses eta of the loading
    work.  Formulas in ``posttraj.core.confluence``.
    """

    ea: float | None = None
    strain: tuple[float, ...] = ()
    load: tuple[float, ...] = ()
    loss_factor: float = 0.0
    unload_strain: tuple[float, ...] = ()
    unload_load: tuple[float, ...] = ()

    @property
    def hysteretic(self) -> bool:
        return self.loss_factor > 0.0 or len(self.unload_strain) > 0


@dataclass(frozen=True)
class Line:
    """Tension-only spring-damper between two endpoints.

    ``end_a``/``end_b`` are 'body.attach' or a confluence name.
    T = K (L - L0) + C dL/dt while L > L0, else 0, never negative; with a
    ``material`` the elastic part K (L - L0) is the material's (``k`` unused, 0).
    """

    name: str
    end_a: str
    end_b: str
    l0: float
    k: float = 0.0
    c: float = 0.0
    material: LineMaterial | None = None


@dataclass(frozen=True)
class BodyInitial:
    """Initial state of one body.

    Either geodetic (``latitude``, ``longitude`` [rad], ``altitude`` [m]) or, when
    ``relative_to`` names a body, ``offset_enu`` [m] from that body's CG in its local
    east-north-up frame.  ``velocity_enu`` [m/s] is relative to the rotating planet.
    The nominal attitude has +x along local up, +y east, +z north; ``euler``
    (roll, pitch, yaw) [rad] rotates the body from it (3-2-1 sequence, body axes).
    ``omega_B`` [rad/s] are body rates relative to N.
    """

    name: str
    latitude: float = 0.0
    longitude: float = 0.0
    altitude: float = 0.0
    relative_to: str | None = None
    offset_enu: Vec3 = (0.0, 0.0, 0.0)
    velocity_enu: Vec3 = (0.0, 0.0, 0.0)
    euler: Vec3 = (0.0, 0.0, 0.0)
    omega_B: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class ConfluenceInitial:
    """Initial state of a point-mass confluence: ``offset_enu`` [m] from a body's CG,
    with that body's velocity plus ``velocity_enu`` [m/s].  Equilibrium points need
    none (they are solved)."""

    name: str
    relative_to: str
    offset_enu: Vec3 = (0.0, 0.0, 0.0)
    velocity_enu: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class InitialState:
    time: float = 0.0
    bodies: tuple[BodyInitial, ...] = ()
    confluences: tuple[ConfluenceInitial, ...] = ()


# Event criteria understood by the executive.  ``target`` names a body for
# altitude/speed/dynamic_pressure, a line for tension/taut/slack.
EVENT_KINDS = (
    "time",  # absolute time [s]
    "phase_time",  # time since the phase started [s]
    "altitude",  # geodetic altitude of target body [m]
    "speed",  # air-relative speed of target body [m/s]
    "dynamic_pressure",  # 1/2 rho V^2 of target body [Pa]
    "tension",  # tension of target line [N]
    "taut",  # target line goes taut (value ignored)
    "slack",  # target line goes slack (value ignored)
)
#: the SI unit of each event kind's value (taut and slack take none)
EVENT_UNITS = {
    "time": "s",
    "phase_time": "s",
    "altitude": "m",
    "speed": "m/s",
    "dynamic_pressure": "Pa",
    "tension": "N",
}
#: the event kinds whose quantity is a magnitude, never below 0
MAGNITUDE_EVENTS = ("speed", "dynamic_pressure", "tension")


@dataclass(frozen=True)
class Event:
    """Phase-ending criterion: g = quantity - value crosses zero in ``direction``
    (+1 rising, -1 falling, 0 either)."""

    kind: str
    value: float = 0.0
    target: str = ""
    direction: int = 0


@dataclass(frozen=True)
class Phase:
    """One phase of a run; fields left None keep the previous phase's value.

    ``set`` holds model changes applied when the phase starts, as
    ``(path, value)`` pairs: ``('parachute.cd', 0.5)``, ``('parachute.sref', 100.)``,
    ``('confluence.model', 'point_mass')``, ``('riser_1.k', 1e4)``.
    ``release`` names lines removed from the model when the phase starts.
    ``fill`` names bodies whose drag area grows over ``fill_time`` from
    ``fill_initial_fraction`` of its value, starting at the phase start.
    """

    name: str
    end: Event
    dt: float | None = None
    integrator: str | None = None  # 'rk4' | 'dp54'
    output_dt: float | None = None
    set: tuple[tuple[str, float | str], ...] = ()
    release: tuple[str, ...] = ()
    fill: tuple[str, ...] = ()
    fill_time: float = 0.0
    fill_initial_fraction: float = 0.0


# Damping-rate schemes at equilibrium points (docs/PHYSICS.md): the kinematic rate with the
# point's velocity by BDF2 (second order), or the paper's backward difference (first order).
DAMPING_RATES = ("bdf2", "backward_difference")
INTEGRATORS = ("rk4", "dp54")
TOUCHDOWN = ("expected", "failure")  # reaching the ground: LANDED (ok) or GROUND_IMPACT
CONFLUENCE_MODELS = ("equilibrium", "point_mass")


@dataclass(frozen=True)
class Inflation:
    """How a canopy's drag area grows from its value when a stage starts to the stage's.

    ``law`` 'exponent': CdS(t) = CdS_from + (CdS_stage - CdS_from) tau^n,
    tau = (t - t_start) / t_fill clipped to [0, 1] (Knacke, *Parachute Recovery Systems
    Design Manual*, NWC TP 6575, Sec. 5: the Pflanz opening-force method).
    ``law`` 'table': the same with tau^n replaced by the normalised curve
    ``cds_fraction`` versus ``tau`` (linear; starts at 0, may overshoot 1; the last
    value is held after the table, so it should end at 1).
    ``law`` 'instant': the stage's drag area at once (t_fill = 0).

    The fill time is ``fill_time`` [s], or ``fill_distance`` / V: n_fill D0 / V with
    ``fill_distance`` = n_fill D0 [m] and V the canopy body's air-relative speed when
    the stage starts (Knacke's constant fill distance).
    """

    law: str = "exponent"
    n: float = 1.0
    fill_time: float = 0.0  # s
    fill_distance: float = 0.0  # m (n_fill * D0)
    tau: tuple[float, ...] = ()
    cds_fraction: tuple[float, ...] = ()


@dataclass(frozen=True)
class CanopyStage:
    """One stage of a canopy: a reefed stage, or the full open canopy (``cds`` None).

    ``cds`` [m^2] is the stage's drag area CD*S once inflated; None means the body's
    own ``cd * sref`` (the full open canopy).  The first stage starts at line
    stretch; every later stage (a disreef) starts ``delay`` [s] after line stretch,
    or when ``event`` happens (one of ``delay`` / ``event``), never before the stage
    ahead of it.
    """

    name: str
    cds: float | None = None
    inflation: Inflation = field(default_factory=Inflation)
    delay: float | None = None  # s after line stretch
    event: Event | None = None


@dataclass(frozen=True)
class Canopy:
    """Event-started inflation and reefing of the drag of body ``body``.

    Before line stretch the body's drag area is ``cds_initial`` [m^2] (a bagged
    canopy: 0).  ``line_stretch`` is the event that marks line stretch (typically
    ``Event('taut', target='suspension_lines')``); None means the run's start.  The
    stages then follow one another; each one's inflation starts from the drag area
    the canopy has at that moment.  The state of a canopy belongs to the run, not to a
    phase: it carries over phase boundaries unchanged.

    With a CD(Mach) table on the body, every drag area is scaled by CD(M) / ``cd``.
    """

    body: str
    stages: tuple[CanopyStage, ...]
    line_stretch: Event | None = None
    cds_initial: float = 0.0


@dataclass(frozen=True)
class Deployment:
    """A bag (body ``bag``) ejected from body ``vehicle`` when the run starts.

    The bag's initial velocity becomes the vehicle's plus ``speed`` [m/s] along
    ``direction_B`` (a vector in the vehicle's B frame, normalised here; a mortar's
    axis), so a pilot-chute extraction or a mortar shot is an initial relative
    velocity.  Its lines pay out slack (no tension) until full stretch.
    """

    bag: str
    vehicle: str
    speed: float
    direction_B: Vec3 = (1.0, 0.0, 0.0)


@dataclass(frozen=True)
class Recontact:
    """Event ``<name>`` logged (located to 1e-9 s) each time the CG distance of bodies
    ``body_a`` and ``body_b`` falls below ``distance`` [m]; the run goes on."""

    name: str
    body_a: str
    body_b: str
    distance: float


@dataclass(frozen=True)
class SolverOptions:
    """Equilibrium-point Newton options."""

    f_tol: float = 1e-6  # N, |sum of line forces|: absolute floor of the tolerance
    f_rel: float = 1e-11  # tolerance relative to the sum of the tensions on the points
    x_tol: float = 1e-13  # m, Newton step in local coordinates
    # Newton iterations per solve: a re-contact at the edge of the all-slack region took 75
    # (tests/engine/test_ep_recontact.py); the bundled decks' converged solves take <= 9
    max_iter: int = 200
    damping_onset: float = 1e-5  # m of stretch over which line damping ramps in
    # line rate at equilibrium points: 'bdf2' (kinematic rate, second order) or the paper's
    # 'backward_difference' (first order); see docs/PHYSICS.md
    damping_rate: str = "bdf2"
    rtol: float = 1e-9  # dp54 only
    atol: float = 1e-9  # dp54 only


@dataclass(frozen=True)
class System:
    """A whole vehicle in its environment; the input to ``simulate``."""

    planet: Planet
    atmosphere: Atmosphere
    bodies: tuple[Body, ...]
    lines: tuple[Line, ...] = ()
    confluences: tuple[Confluence, ...] = ()
    wind: Wind = field(default_factory=Wind)
    solver: SolverOptions = field(default_factory=SolverOptions)
    canopies: tuple[Canopy, ...] = ()
    deployments: tuple[Deployment, ...] = ()
    recontacts: tuple[Recontact, ...] = ()


def canopy_bodies(system: System) -> set[str]:
    """Names of the canopies: bodies of shape 'canopy' or with a canopy model (their
    line loads add up to the canopies' total load, ``core.params.BI_CANOPY``)."""
    models = {c.body for c in system.canopies}
    return {b.name for b in system.bodies if b.shape == "canopy" or b.name in models}


@dataclass(frozen=True)
class RunSpec:
    """Everything needed for one run: system, initial state and phases."""

    system: System
    initial: InitialState
    phases: tuple[Phase, ...]
    t_max: float = 1.0e4
    dt: float = 0.01
    integrator: str = "rk4"
    output_dt: float = 0.01
    title: str = ""
    ground_altitude: float = 0.0  # m, geodetic: a body reaching it touches down
    touchdown: str = "expected"  # 'expected' (LANDED, ok) | 'failure' (GROUND_IMPACT)
    strict: bool = False  # leaving a table's range stops the run (TABLE_RANGE), not a warning
    verify_dt: bool = False  # rerun at dt/2 and report each peak's change (posttraj.verify)


def inertia_tensor(values) -> tuple[float, ...]:
    """Accept 3 (principal), 6 (Ixx Iyy Izz Ixy Ixz Iyz) or 9 values; return 9, row-major [kg m^2]."""
    v = [float(x) for x in values]
    if len(v) == 3:
        m = np.diag(v)
    elif len(v) == 6:
        ixx, iyy, izz, ixy, ixz, iyz = v
        m = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    elif len(v) == 9:
        m = np.array(v).reshape(3, 3)
    else:
        raise ValueError("inertia needs 3, 6 or 9 values")
    return tuple(float(x) for x in m.ravel())
