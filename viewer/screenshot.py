"""Save a PNG of the viewer at a chosen time (headless Debian chromium).

    python -m viewer.screenshot OUTDIR --out outputs/shot.png [--time T | --taut LINE]
                                [--run ID|worst] [--overview]
                                [--distance M --target BODY|CONFLUENCE]

``--taut LINE`` picks the first output time at which LINE is taut; ``--overview`` turns
"follow" off and frames every body path (and, for a Monte Carlo folder, the whole cloud).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from viewer import browser
from viewer import scene as sc


def _overview_camera(app) -> tuple[np.ndarray, np.ndarray]:
    """Camera position and target framing all paths (scene frame, follow off)."""
    pts = [app.scene.body(b.name).position for b in app.scene.bodies]
    if app.drawing and "cloud_final" in app.drawing._handles:
        pts.append(np.asarray(app.drawing._handles["cloud_final"].points))
    allp = np.concatenate(pts).astype(np.float64)
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    centre = 0.5 * (lo + hi)
    extent = max(float(np.linalg.norm(hi - lo)), 20.0)
    direction = np.array([0.55, -0.7, 0.45])
    return centre + direction / np.linalg.norm(direction) * 1.3 * extent, centre


def take_screenshot(outdir, png, *, time: float | None = None, taut: str | None = None,
                    run=None, overview: bool = False, distance: float | None = None,
                    target: str | None = None, width: int = 1280, height: int = 800) -> Path:
    """Start the viewer on a free loopback port, show ``time`` [s] and save ``png``.

    ``distance`` [m] moves the (following) camera closer to ``target``: a body or
    confluence name, default the system centroid.
    """
    from viewer.source import WORST
    from viewer.viser_app import serve

    app = serve(outdir, host="127.0.0.1", port=0, run=WORST if run in (None, "worst") else run)
    try:
        t = time
        if taut is not None:
            t = sc.first_taut_time(app.scene, taut)
            if t is None:
                raise SystemExit(f"{taut} is never taut in this run")
        if t is not None:
            app.set_time(t)
        if overview:
            app.gui["follow"].value = False
        with browser.chromium_page(width, height) as page:
            page.goto(app.url)
            browser.wait_for_scene(page)
            if overview:
                pos, target = _overview_camera(app)
                for client in app.server.get_clients().values():
                    client.camera.look_at = tuple(target)
                    client.camera.position = tuple(pos)
                page.wait_for_timeout(1500)
            elif distance is not None:
                i = app.drawing.index
                centre = app.scene.centroid(i)
                if target in app.scene.confluences:
                    aim = app.scene.confluences[target][i] - centre
                elif target:
                    aim = app.scene.body(target).position[i] - centre
                else:
                    aim = np.zeros(3)
                from viewer.viser_app import CAMERA_OFFSET

                pos = aim + CAMERA_OFFSET / np.linalg.norm(CAMERA_OFFSET) * distance
                for client in app.server.get_clients().values():
                    client.camera.look_at = tuple(float(v) for v in aim)
                    client.camera.position = tuple(float(v) for v in pos)
                page.wait_for_timeout(1500)
            browser.dismiss_notifications(page)
            page.wait_for_timeout(500)
            Path(png).parent.mkdir(parents=True, exist_ok=True)
            page.screenshot(path=str(png))
        return Path(png)
    finally:
        app.stop()


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("outdir")
    ap.add_argument("--out", required=True, help="PNG path (keep it under outputs/)")
    ap.add_argument("--time", type=float, default=None, help="simulation time [s]")
    ap.add_argument("--taut", default=None, help="line name: show its first taut time")
    ap.add_argument("--run", default=None, help="Monte Carlo run id or 'worst'")
    ap.add_argument("--overview", action="store_true", help="frame all paths / the MC cloud")
    ap.add_argument("--distance", type=float, default=None, help="camera distance [m]")
    ap.add_argument("--target", default=None, help="body or confluence the camera aims at")
    ap.add_argument("--width", type=int, default=1280)
    ap.add_argument("--height", type=int, default=800)
    a = ap.parse_args(argv)
    path = take_screenshot(a.outdir, a.out, time=a.time, taut=a.taut, run=a.run,
                           overview=a.overview, distance=a.distance,
                           target=a.target, width=a.width, height=a.height)
    print(path)


if __name__ == "__main__":
    main()
