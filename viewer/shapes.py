"""Body meshes in body axes (+x along the body's axis of symmetry), built with numpy.

A canopy is a spherical cap open towards -x with suspension lines to the riser attach
point; a capsule is a backshell cone on a blunt heat shield. Sizes come from the body's
reference area and attach points so the drawing matches the run's geometry.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Mesh:
    """Triangle mesh: ``vertices`` (V, 3) float32 [m] in B, ``faces`` (F, 3) uint32."""

    vertices: np.ndarray
    faces: np.ndarray


def revolve(profile_xr: np.ndarray, n_around: int = 32) -> Mesh:
    """Surface of revolution about +x of a (P, 2) profile of (x, radius) points."""
    prof = np.asarray(profile_xr, dtype=np.float64)
    ang = np.linspace(0.0, 2 * np.pi, n_around, endpoint=False)
    x = np.repeat(prof[:, 0], n_around)
    r = np.repeat(prof[:, 1], n_around)
    a = np.tile(ang, len(prof))
    verts = np.column_stack([x, r * np.cos(a), r * np.sin(a)]).astype(np.float32)
    faces = []
    for p in range(len(prof) - 1):
        for k in range(n_around):
            i0 = p * n_around + k
            i1 = p * n_around + (k + 1) % n_around
            j0, j1 = i0 + n_around, i1 + n_around
            faces += [(i0, j0, i1), (i1, j0, j1)]
    return Mesh(verts, np.asarray(faces, dtype=np.uint32))


def canopy_mesh(skirt_radius: float, height: float, n_around: int = 32, n_rings: int = 10) -> Mesh:
    """Spherical cap: skirt circle at x = 0, apex at x = ``height`` [m]."""
    rho = (skirt_radius**2 + height**2) / (2 * height)
    phi_max = np.arctan2(skirt_radius, rho - height)
    phi = np.linspace(0.0, phi_max, n_rings)
    prof = np.column_stack([(height - rho) + rho * np.cos(phi), rho * np.sin(phi)])
    return revolve(prof[::-1], n_around)


def canopy_geometry(sref: float | None, attach_B: dict) -> tuple[Mesh, np.ndarray]:
    """Canopy mesh and its suspension lines ((n, 2, 3) segments) for a parachute body.

    The skirt radius is 0.35 nominal diameters (an inflated canopy is ~0.7 D0 across),
    capped at 0.7 of the riser attach distance so the lines stay visible.
    """
    d0 = np.sqrt(4.0 * sref / np.pi) if sref else 10.0
    attach = [np.asarray(v, dtype=np.float64) for v in attach_B.values()]
    below = [p for p in attach if p[0] < 0]
    radius = 0.35 * d0
    if below:
        radius = min(radius, 0.7 * abs(min(p[0] for p in below)))
    mesh = canopy_mesh(radius, 0.55 * radius)
    lines = []
    ang = np.linspace(0, 2 * np.pi, 16, endpoint=False)
    rim = np.column_stack([np.zeros_like(ang), radius * np.cos(ang), radius * np.sin(ang)])
    for p in below:
        lines += [np.stack([r, p]) for r in rim]
    segs = np.asarray(lines, dtype=np.float32).reshape(-1, 2, 3)
    return mesh, segs


def capsule_mesh(sref: float | None, attach_B: dict) -> Mesh:
    """Entry capsule: backshell cone from the top attach plane down to a blunt heat shield."""
    radius = np.sqrt(sref / np.pi) if sref else 1.2
    attach = [np.asarray(v, dtype=np.float64) for v in attach_B.values()]
    top = max([p[0] for p in attach], default=0.6 * radius)
    prof = np.array(
        [
            [top, 0.0],
            [top, 0.4 * radius],
            [top - 0.9 * radius, radius],
            [top - 1.05 * radius, radius],
            [top - 1.35 * radius, 0.5 * radius],
            [top - 1.45 * radius, 0.0],
        ]
    )
    return revolve(prof, 32)
