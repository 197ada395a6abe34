"""The viewer on the engine's own output (short case 2), when the engine is importable."""

from __future__ import annotations

import numpy as np
import pytest

cases = pytest.importorskip("posttraj.cases")
run_mod = pytest.importorskip("posttraj.executive.run")

from posttraj.io.parquet import write_table  # noqa: E402
from viewer import scene as sc  # noqa: E402
from viewer.source import load_run, open_folder  # noqa: E402


@pytest.fixture(scope="module")
def engine_run_dir(tmp_path_factory):
    try:
        traj = run_mod.simulate(cases.paper_run(2, t_end=1.2))
    except Exception as exc:  # the engine is still moving; this test follows it
        pytest.skip(f"engine did not run: {exc!r}")
    out = tmp_path_factory.mktemp("engine") / "case2"
    write_table(out / "trajectory.parquet", traj.columns, traj.units, traj.meta)
    return out


def test_scene_from_engine_case2(engine_run_dir):
    df, meta = load_run(open_folder(engine_run_dir))
    s = sc.build_scene(df, meta)
    # the single riser goes taut near 0.7 s (paper, case 2)
    assert 0.6 < sc.first_taut_time(s, "single_riser") < 0.8
    i = s.index_at(1.0)
    lines = {ln.name: ln for ln in s.lines}
    for name in ("riser_1", "riser_2", "riser_3"):  # every riser meets the confluence
        ends = lines[name].points[i]
        assert min(np.linalg.norm(ends - s.confluences["confluence"][i], axis=1)) < 1e-5
    assert (
        abs(
            float(
                np.linalg.norm(lines["single_riser"].points[i, 0] - s.body("parachute").position[i])
            )
            - 8.0
        )
        < 1e-3
    )


def test_viewer_and_exports_on_engine_output(engine_run_dir, start_viewer, tmp_path):
    app = start_viewer(engine_run_dir)
    app.set_time(0.9)
    assert app.scene.index_at(0.9) > 0
    from viewer.viser_app import export_viser

    assert export_viser(engine_run_dir, tmp_path / "e.viser", fps=5).stat().st_size > 1000
    rr = pytest.importorskip("rerun")
    from viewer.rerun_app import export_rrd

    path = export_rrd(engine_run_dir, tmp_path / "e.rrd")
    assert "/world/lines/riser_1" in rr.chunk.RrdReader(path).store().schema().entity_paths()


def test_readout_shows_the_angle_of_attack(engine_run_dir):
    """Issue 12: the viewer's readout gives every 6DOF body's total angle of attack, read
    from the engine's alpha_total column (the canopy flies along -x: near 0 deg at rest)."""
    df, meta = load_run(open_folder(engine_run_dir))
    s = sc.build_scene(df, meta)
    i = s.index_at(1.0)
    text = sc.alpha_text(s, i)
    assert text.startswith("α_t ") and "parachute" in text and "lander" in text
    want = np.degrees(df["parachute.alpha_total"].to_numpy()[i])
    assert f"parachute {want:.1f}°" in text
    # at t = 0 the bodies are at rest: no flow, no angle (NaN), said as such
    assert sc.alpha_text(s, 0) == "α_t parachute no flow, lander no flow"


def test_lines_are_drawn_from_the_recorded_line_ends(engine_run_dir):
    """The scene draws each line from the engine's ``r_end_a_N``/``r_end_b_N`` columns, and
    those agree with the ends re-derived from the body states (attach point rotated by q_NB,
    or the confluence point) to round-off: two independent routes to one geometry."""
    df, meta = load_run(open_folder(engine_run_dir))
    s = sc.build_scene(df, meta)
    frame = sc.LocalFrame.at(sc.reference_point_N(df, meta))
    by_name = {ln["name"]: ln for ln in meta["lines"]}
    for track in s.lines:
        ln = by_name[track.name]
        for k, end in enumerate("ab"):
            recorded = sc._vec(df, f"{track.name}.r_end_{end}_N", 3)
            derived = sc.endpoint_N(df, meta, ln[f"end_{end}"])
            assert np.max(np.abs(recorded - derived)) < 1e-6  # m, at ~3.4e6 m from the centre
            np.testing.assert_array_equal(track.points[:, k], frame.to_scene(recorded))
