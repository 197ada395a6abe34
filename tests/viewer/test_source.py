"""Output folder detection and Monte Carlo run choice."""

from __future__ import annotations

import pytest
from viewer_synth import MC_RUNS, WORST_RUN

from viewer.source import WORST, load_run, open_folder


def test_single_run_folder(run_dir):
    f = open_folder(run_dir)
    assert f.kind == "run" and not f.is_montecarlo
    df, meta = load_run(f)
    assert len(df) == 301 and [b["name"] for b in meta["bodies"]] == ["parachute", "lander"]
    assert f.resolve_run(None) is None and f.resolve_run(WORST) is None
    with pytest.raises(ValueError, match="holds one run, not a Monte Carlo campaign: --run 3"):
        f.resolve_run("3")  # was ignored: the one run shown as if it were run 3


def test_montecarlo_folder_and_worst_run(mc_dir):
    f = open_folder(mc_dir)
    assert f.is_montecarlo and f.run_ids == tuple(range(len(MC_RUNS)))
    assert f.worst_run_id() == WORST_RUN
    assert f.resolve_run(WORST) == WORST_RUN and f.resolve_run("3") == 3
    assert f.status(4) == "EP_MAX_ITER"
    with pytest.raises(ValueError, match="no trajectory"):
        f.resolve_run(17)
    df, _ = load_run(f, 4)
    assert df["time"].iloc[-1] == pytest.approx(1.5)


def test_not_an_output_folder(tmp_path):
    with pytest.raises(FileNotFoundError, match="neither"):
        open_folder(tmp_path)


def test_a_run_without_rows_is_a_message_not_an_index_error(run_dir, tmp_path):
    """A run that failed before its first row (its folder has a 0-row trajectory): view
    and export raised a pandas IndexError traceback from the scene's reference point."""
    import json
    import shutil

    import pyarrow.parquet as pq
    from click.testing import CliRunner

    from posttraj.cli import main

    empty = tmp_path / "failed"
    shutil.copytree(run_dir, empty)
    table = pq.read_table(run_dir / "trajectory.parquet")
    meta = json.loads(table.schema.metadata[b"posttraj"])
    meta.update(status="EP_FAILED", reason="solve failed at t = 0")
    md = {**table.schema.metadata, b"posttraj": json.dumps(meta).encode()}
    pq.write_table(table.slice(0, 0).replace_schema_metadata(md), empty / "trajectory.parquet")
    with pytest.raises(ValueError, match="has no trajectory rows .*EP_FAILED, solve failed"):
        load_run(open_folder(empty))
    res = CliRunner().invoke(main, ["export", str(empty), "--viser", str(tmp_path / "x.viser")])
    assert res.exit_code == 1 and "has no trajectory rows" in res.output, res.output


def test_worst_is_the_worst_completed_run_and_export_says_which(mc_dir, tmp_path):
    """A failed run's peak (a numerically unstable run's 1.09e7 N blow-up) is no load:
    'worst' opened and exported it as the campaign's worst case, and export did not say
    which run it wrote."""
    import shutil

    import pyarrow as pa
    import pyarrow.parquet as pq

    from posttraj.cli import _shown_run

    out = tmp_path / "mc"
    shutil.copytree(mc_dir, out)
    t = pq.read_table(out / "samples.parquet")
    peak = t["single_riser.peak_tension"].to_numpy().copy()
    peak[4] = 1.09e7  # run 4 failed (EP_MAX_ITER) with the largest peak
    t = t.set_column(t.schema.get_field_index("single_riser.peak_tension"),
                     "single_riser.peak_tension", pa.array(peak))  # fmt: skip
    pq.write_table(t, out / "samples.parquet")
    f = open_folder(out)
    assert f.worst_run_id() == WORST_RUN and f.resolve_run(WORST) == WORST_RUN
    assert _shown_run(out, None).startswith(f": run {WORST_RUN} (ok, peak tension ")
    assert "of the completed runs" in _shown_run(out, None)
    assert _shown_run(out, "4").startswith(": run 4 (EP_MAX_ITER, peak tension 1.09e+07 N)")
    t = t.set_column(t.schema.get_field_index("status"), "status",
                     pa.array(["max_time"] * len(MC_RUNS)))  # fmt: skip
    pq.write_table(t, out / "samples.parquet")
    assert open_folder(out).worst_run_id() == 4  # none completed: the largest of all
    assert "of all runs: none completed" in _shown_run(out, None)
