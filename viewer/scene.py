"""Trajectory results -> what a 3D viewer draws: body poses, line segments, colours, trails.

Numpy (and the core's kinematics): no viser or rerun here, no file access. Both backends (``viser_app``,
``rerun_app``) draw a :class:`Scene`.

Frames (STYLE.md naming): **N** planet-centred inertial, **B** body, **S** the scene frame,
a local east-north-up frame fixed in N at a reference point near the vehicle. Scene
coordinates are ``dcm_SN @ (r_N - r_ref_N)`` computed in float64 and only then cast to
float32: at Mars radius float32 resolves about 0.25 m, near the origin it resolves
micrometres. Quaternions are scalar first (``q_NB``: ``v_N = dcm_NB(q_NB) v_B``; viser's
``wxyz`` is the same order; rerun wants ``xyzw``, see :func:`wxyz_to_xyzw`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from posttraj.core.kinematics import dcm_NB_array, quat_from_dcm_array

SLACK_RGB = (150, 150, 150)
"""Colour of a slack (or released) line, distinct from every colour of the tension map."""

_TENSION_STOPS = np.array(
    [[0.0, 0.0, 200.0, 80.0], [0.5, 255.0, 200.0, 0.0], [1.0, 220.0, 20.0, 20.0]]
)


# --------------------------------------------------------------------------- kinematics
# one formula for the whole project: the core's (viewer readers get it vectorised)
dcm_from_quaternion = dcm_NB_array
quaternion_from_dcm = quat_from_dcm_array


def quaternion_multiply(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton product ``p ⊗ q`` of scalar-first quaternions (broadcasts over ``...``)."""
    p = np.asarray(p, dtype=np.float64)
    q = np.asarray(q, dtype=np.float64)
    pw, px, py, pz = np.moveaxis(p, -1, 0)
    qw, qx, qy, qz = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ],
        axis=-1,
    )


def wxyz_to_xyzw(q: np.ndarray) -> np.ndarray:
    """Reorder scalar-first quaternions to rerun's scalar-last convention."""
    q = np.asarray(q)
    return np.concatenate([q[..., 1:], q[..., :1]], axis=-1)


def attach_point_N(r_BN_N: np.ndarray, q_NB: np.ndarray, offset_B: np.ndarray) -> np.ndarray:
    """Inertial position of a point fixed in a body: ``r_BN_N + dcm_NB(q_NB) @ offset_B``.

    ``r_BN_N`` (..., 3) [m], ``q_NB`` (..., 4), ``offset_B`` (3,) [m] -> (..., 3) [m].
    """
    dcm_NB = dcm_from_quaternion(q_NB)
    return np.asarray(r_BN_N, dtype=np.float64) + dcm_NB @ np.asarray(offset_B, dtype=np.float64)


def enu_dcm_SN(r_ref_N: np.ndarray) -> np.ndarray:
    """Rows east, north, up (geocentric) at ``r_ref_N``: ``v_S = dcm_SN @ v_N``.

    At latitude 0, longitude 0 this is east = +y_N, north = +z_N, up = +x_N. Near a pole
    (up within 1e-9 of the planet's z axis) east is taken along +y_N.
    """
    r = np.asarray(r_ref_N, dtype=np.float64)
    up = r / np.linalg.norm(r)
    east = np.cross([0.0, 0.0, 1.0], up)
    if np.linalg.norm(east) < 1e-9:
        east = np.array([0.0, 1.0, 0.0])
    east = east / np.linalg.norm(east)
    north = np.cross(up, east)
    return np.stack([east, north, up])


@dataclass(frozen=True)
class LocalFrame:
    """The scene frame S: ENU axes fixed in N at ``r_ref_N`` [m]."""

    r_ref_N: np.ndarray
    dcm_SN: np.ndarray

    @classmethod
    def at(cls, r_ref_N) -> LocalFrame:
        r = np.asarray(r_ref_N, dtype=np.float64).reshape(3)
        return cls(r, enu_dcm_SN(r))

    def to_scene(self, r_N: np.ndarray) -> np.ndarray:
        """Float32 scene coordinates of inertial positions (..., 3) [m]."""
        d = np.asarray(r_N, dtype=np.float64) - self.r_ref_N
        return (d @ self.dcm_SN.T).astype(np.float32)

    def q_SB(self, q_NB: np.ndarray) -> np.ndarray:
        """Body attitude in the scene frame, scalar first (viser ``wxyz``)."""
        q_SN = quaternion_from_dcm(self.dcm_SN)
        return quaternion_multiply(q_SN, q_NB)


# --------------------------------------------------------------------------- colours
def tension_rgb(tension: np.ndarray, taut: np.ndarray | None, t_max: float) -> np.ndarray:
    """RGB (uint8, (..., 3)) for line tensions [N]: green -> yellow -> red up to ``t_max``.

    Lines that are slack (``taut`` False, or tension <= 0 when ``taut`` is None) get
    :data:`SLACK_RGB`.
    """
    tension = np.asarray(tension, dtype=np.float64)
    slack = tension <= 0.0 if taut is None else ~np.asarray(taut, dtype=bool) | (tension <= 0.0)
    frac = np.clip(tension / t_max, 0.0, 1.0) if t_max > 0 else np.zeros_like(tension)
    rgb = np.stack(
        [np.interp(frac, _TENSION_STOPS[:, 0], _TENSION_STOPS[:, c]) for c in (1, 2, 3)], -1
    )
    rgb[slack] = SLACK_RGB
    return np.round(rgb).astype(np.uint8)


# --------------------------------------------------------------------------- the scene
@dataclass(frozen=True)
class BodyTrack:
    """One body over time in the scene frame."""

    name: str
    shape: str  # "canopy", "capsule" or "point"
    position: np.ndarray  # (T, 3) float32, CG [m]
    wxyz: np.ndarray  # (T, 4) float64, q_SB scalar first (identity for a point mass)
    attach_B: dict  # attach name -> (3,) [m] in B
    sref: float | None


@dataclass(frozen=True)
class LineTrack:
    """One line over time: scene endpoints, tension [N], taut flag."""

    name: str
    end_a: str
    end_b: str
    points: np.ndarray  # (T, 2, 3) float32
    tension: np.ndarray  # (T,) [N]
    taut: np.ndarray  # (T,) bool


@dataclass(frozen=True)
class Scene:
    """Everything a viewer draws for one run, on the trajectory's time grid."""

    time: np.ndarray  # (T,) [s]
    frame: LocalFrame
    bodies: tuple[BodyTrack, ...]
    lines: tuple[LineTrack, ...]
    confluences: dict  # name -> (T, 3) float32
    phase: np.ndarray  # (T,) str
    max_tension: float  # [N], largest tension of any line in the run (colour scale)
    alpha_total: dict = field(default_factory=dict)  # body -> (T,) total angle of attack [rad]

    def index_at(self, t: float) -> int:
        """Index of the last output row at or before time ``t`` [s] (clamped)."""
        i = int(np.searchsorted(self.time, t, side="right")) - 1
        return min(max(i, 0), len(self.time) - 1)

    def segments(self, i: int) -> np.ndarray:
        """(n_lines, 2, 3) float32 line segments at row ``i``."""
        return (
            np.stack([ln.points[i] for ln in self.lines])
            if self.lines
            else np.zeros((0, 2, 3), np.float32)
        )

    def segment_rgb(self, i: int, t_max: float | None = None) -> np.ndarray:
        """(n_lines, 3) uint8 colours at row ``i`` (scale: the run's maximum tension)."""
        t_max = self.max_tension if t_max is None else t_max
        ten = np.array([ln.tension[i] for ln in self.lines])
        taut = np.array([ln.taut[i] for ln in self.lines], dtype=bool)
        return tension_rgb(ten, taut, t_max)

    def centroid(self, i: int) -> np.ndarray:
        """Mean of the body CGs at row ``i`` (float64, scene frame): the camera target."""
        return np.mean([b.position[i].astype(np.float64) for b in self.bodies], axis=0)

    def trail(self, body: str, i: int | None = None, max_points: int = 2000) -> np.ndarray:
        """CG path of ``body`` up to row ``i`` (all rows if None), at most ``max_points``."""
        pos = self.body(body).position
        pos = pos if i is None else pos[: i + 1]
        step = max(1, int(np.ceil(len(pos) / max_points)))
        out = pos[::step]
        if len(pos) and not np.array_equal(out[-1], pos[-1]):
            out = np.concatenate([out, pos[-1:]])
        return out

    def body(self, name: str) -> BodyTrack:
        for b in self.bodies:
            if b.name == name:
                return b
        raise KeyError(name)


def polyline_segments(points: np.ndarray) -> np.ndarray:
    """(P, 3) polyline -> (P-1, 2, 3) segments for ``add_line_segments``."""
    points = np.asarray(points)
    if len(points) < 2:
        return np.zeros((0, 2, 3), dtype=np.float32)
    return np.stack([points[:-1], points[1:]], axis=1)


def _vec(df, stem: str, n: int) -> np.ndarray:
    return np.column_stack([df[f"{stem}[{k}]"].to_numpy(np.float64) for k in range(n)])


def _shape_of(body: dict) -> str:
    if int(body.get("dof", 6)) != 6:
        return "point"
    return (
        "canopy" if body.get("shape") == "canopy" else "capsule"
    )  # the deck's shape, never the name


def body_positions_N(df, meta: dict) -> dict[str, np.ndarray]:
    """CG positions (T, 3) [m] in N of every body in ``meta``."""
    return {b["name"]: _vec(df, f"{b['name']}.r_BN_N", 3) for b in meta.get("bodies", [])}


def endpoint_N(df, meta: dict, endpoint: str) -> np.ndarray:
    """Inertial positions (T, 3) [m] of a line endpoint name.

    ``"body.attach"`` is a body attach point, a confluence name is its ``r_CN_N``, and a bare
    body name is its CG.
    """
    bodies = {b["name"]: b for b in meta.get("bodies", [])}
    confs = {c["name"] for c in meta.get("confluences", [])}
    if endpoint in confs:
        return _vec(df, f"{endpoint}.r_CN_N", 3)
    body_name, _, attach = endpoint.partition(".")
    if body_name not in bodies:
        raise KeyError(f"line endpoint {endpoint!r} names no body or confluence")
    r = _vec(df, f"{body_name}.r_BN_N", 3)
    if not attach:
        return r
    offset = bodies[body_name].get("attach", {})[attach]
    if int(bodies[body_name].get("dof", 6)) != 6:
        return r + np.asarray(offset, dtype=np.float64)
    return attach_point_N(r, _vec(df, f"{body_name}.q_NB", 4), offset)


def line_end_N(df, meta: dict, line: dict, end: str) -> np.ndarray:
    """Inertial positions (T, 3) [m] of end ``end`` ("a" or "b") of ``line`` (a meta entry).

    Read from the recorded ``<line>.r_end_<end>_N`` columns (FORMATS.md) when the table has
    them, so the drawn line is the engine's own; older tables (and trajectories thinned to
    fewer columns) fall back to :func:`endpoint_N`, which re-derives it from the body states.
    """
    stem = f"{line['name']}.r_end_{end}_N"
    if f"{stem}[0]" in df.columns:
        return _vec(df, stem, 3)
    return endpoint_N(df, meta, line[f"end_{end}"])


def reference_point_N(df, meta: dict, row: int = 0) -> np.ndarray:
    """Mean body CG at ``row`` [m], N: the default origin of the scene frame."""
    pos = body_positions_N(df.iloc[[row]], meta)
    return np.mean([p[0] for p in pos.values()], axis=0)


def build_scene(df, meta: dict, frame: LocalFrame | None = None) -> Scene:
    """Turn a trajectory table (FORMATS.md) and its metadata into a :class:`Scene`.

    ``frame`` defaults to ENU at the mean body CG of the first row; pass one frame to put
    several runs (a Monte Carlo cloud) in the same coordinates. Works on a partial
    trajectory (any number of rows >= 1).
    """
    if len(df) == 0:
        raise ValueError("trajectory has no rows")
    frame = frame or LocalFrame.at(reference_point_N(df, meta))
    n = len(df)
    bodies = []
    for b in meta.get("bodies", []):
        name = b["name"]
        r = _vec(df, f"{name}.r_BN_N", 3)
        shape = _shape_of(b)
        if shape == "point" or f"{name}.q_NB[0]" not in df.columns:
            q_SB = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
        else:
            q_SB = frame.q_SB(_vec(df, f"{name}.q_NB", 4))
        attach = {k: np.asarray(v, dtype=np.float64) for k, v in b.get("attach", {}).items()}
        bodies.append(BodyTrack(name, shape, frame.to_scene(r), q_SB, attach, b.get("sref")))
    lines = []
    for ln in meta.get("lines", []):
        a = frame.to_scene(line_end_N(df, meta, ln, "a"))
        bb = frame.to_scene(line_end_N(df, meta, ln, "b"))
        ten_col = f"{ln['name']}.tension"
        tension = df[ten_col].to_numpy(np.float64) if ten_col in df.columns else np.zeros(n)
        taut_col = f"{ln['name']}.taut"
        taut = df[taut_col].to_numpy(bool) if taut_col in df.columns else tension > 0
        lines.append(
            LineTrack(ln["name"], ln["end_a"], ln["end_b"], np.stack([a, bb], 1), tension, taut)
        )
    confs = {
        c["name"]: frame.to_scene(_vec(df, f"{c['name']}.r_CN_N", 3))
        for c in meta.get("confluences", [])
        if f"{c['name']}.r_CN_N[0]" in df.columns
    }
    phase = df["phase"].to_numpy(str) if "phase" in df.columns else np.full(n, "")
    t_max = max([float(np.max(ln.tension)) for ln in lines] + [0.0])
    alpha = {
        b["name"]: df[f"{b['name']}.alpha_total"].to_numpy(np.float64)
        for b in meta.get("bodies", [])
        if f"{b['name']}.alpha_total" in df.columns
    }
    return Scene(
        df["time"].to_numpy(np.float64),
        frame,
        tuple(bodies),
        tuple(lines),
        confs,
        phase,
        t_max,
        alpha,
    )


def alpha_text(scene: Scene, i: int) -> str:
    """Readout of every body's total angle of attack at row ``i`` ('' if none has one;
    'no flow' where it is NaN: no air-relative speed, no direction)."""
    parts = [
        f"{name} {np.degrees(a[i]):.1f}°" if np.isfinite(a[i]) else f"{name} no flow"
        for name, a in scene.alpha_total.items()
    ]
    return ("α_t " + ", ".join(parts)) if parts else ""


def first_taut_time(scene: Scene, line: str) -> float | None:
    """Time [s] of the first row where ``line`` is taut, or None."""
    for ln in scene.lines:
        if ln.name == line:
            idx = np.flatnonzero(ln.taut & (ln.tension > 0))
            return float(scene.time[idx[0]]) if len(idx) else None
    raise KeyError(line)
