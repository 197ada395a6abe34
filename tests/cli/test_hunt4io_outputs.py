"""Run products as docs/FORMATS.md describes them: every Arrow field of both parquet
files carries its metadata, and summary.json agrees with the columns."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from posttraj.batch import run_deck

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    folder = tmp_path_factory.mktemp("outputs")
    deck = folder / "short.deck"
    text = (ROOT / "decks" / "case2_equilibrium.deck").read_text()
    deck.write_text(
        text.replace("t_max = 60.0", "t_max = 1.0").replace("value = 60.0", "value = 1.0")
    )
    run_deck(deck, folder / "run", plots=False)
    return folder / "run"


@pytest.mark.parametrize("name", ["trajectory.parquet", "events.parquet"])
def test_every_field_carries_unit_and_description(run_dir, name):
    """FORMATS: 'Every Arrow field carries metadata'; events.parquet's event, phase and
    target columns had none."""
    schema = pq.read_schema(run_dir / name)
    missing = [f.name for f in schema if b"unit" not in (f.metadata or {})]
    assert not missing
    # the bodies' state columns (r_BN_N, v_BN_N, q_NB, omega_BN_B) had an empty one
    undescribed = [f.name for f in schema if not f.metadata.get(b"description")]
    assert not undescribed, undescribed
    if name == "events.parquet":
        assert schema.field("time").metadata[b"unit"] == b"s"


def test_summary_agrees_with_the_columns(run_dir):
    table = pq.read_table(run_dir / "trajectory.parquet")
    s = json.loads((run_dir / "summary.json").read_text())
    assert s["t_final"] == table.column("time").to_numpy()[-1]
    for line, rec in s["lines"].items():
        col = table.column(f"{line}.tension").to_numpy()
        assert rec["final_tension"] == col[-1]
        assert rec["peak_tension"] >= col.max() - 1e-9 * max(1.0, col.max())
    events = pq.read_table(run_dir / "events.parquet")
    t = events.column("time").to_numpy()
    assert np.all(np.diff(t) >= 0)
    for name, first in s["first_event_times"].items():
        names = events.column("event").to_pylist()
        assert first == t[names.index(name)]


@pytest.mark.parametrize("option", ["--viser", "--rrd"])
def test_export_into_a_folder_that_is_a_file_is_a_message(run_dir, tmp_path, option):
    """export --rrd/--viser FILE/x was a FileExistsError traceback (mkdir of the folder)."""
    from click.testing import CliRunner

    from posttraj.cli import main

    if option == "--rrd":
        pytest.importorskip("rerun")
    afile = tmp_path / "afile"
    afile.write_text("keep")
    res = CliRunner().invoke(main, ["export", str(run_dir), option, str(afile / "x.out")])
    assert res.exit_code == 1, res.output
    assert not isinstance(res.exception, OSError)
    assert f"cannot write {afile / 'x.out'}: {afile} is a file, not a folder" in res.output
    assert afile.read_text() == "keep"


def test_a_run_with_a_table_from_outside_its_folder_is_reproduced_by_its_copied_deck(tmp_path):
    """A table read with --allow-path ('../ext/atm.csv') was not copied and the deck
    was copied verbatim: running the run folder's deck failed ('table path leaves the
    deck's folder'), the run was not traceable (issue 8 #4). The effective deck now
    writes such tables inline."""
    (tmp_path / "ext").mkdir()
    (tmp_path / "ext" / "atm.csv").write_text(
        "altitude_km,density,speed_of_sound\n0,0.015,240\n10,0.008,235\n20,0.004,230\n"
    )
    (tmp_path / "src").mkdir()
    deck = tmp_path / "src" / "outside.deck"
    text = (ROOT / "decks" / "case2_equilibrium.deck").read_text()
    deck.write_text(
        text.replace(
            "$atmosphere  model = 'constant', density = 0.0135  $end",
            "$atmosphere  model = 'table', file = '../ext/atm.csv'  $end",
        )
        .replace("t_max = 60.0", "t_max = 0.3")
        .replace("value = 60.0", "value = 0.3")
    )
    first = run_deck(deck, tmp_path / "first", allow_outside_paths=[tmp_path / "ext"], plots=False)
    copied = first.outdir / deck.name
    assert "written inline: ../ext/atm.csv" in copied.read_text()
    second = run_deck(copied, tmp_path / "second", plots=False)  # no --allow-path needed
    for name in ("trajectory.parquet", "events.parquet"):
        a, b = pq.read_table(first.outdir / name), pq.read_table(second.outdir / name)
        assert a.column_names == b.column_names
        for col in a.column_names:
            x, y = a.column(col).to_numpy(), b.column(col).to_numpy()
            if x.dtype.kind == "f":  # bit for bit, NaN included
                x, y = x.view(np.uint64), y.view(np.uint64)
            assert np.array_equal(x, y), col


def test_a_killed_runs_hidden_stage_folders_are_cleaned_and_its_replaced_run_put_back(tmp_path):
    """SIGKILL of `posttraj run` (no handler runs) left its hidden stage folder beside
    the output folder for good; killed between the two renames of the swap it left the
    output folder missing, the earlier run inside a hidden folder.  The next stage for the
    same folder removes the folders of dead processes and puts that run back."""
    import os
    import subprocess
    import sys

    from posttraj.batch import staged_folder

    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)  # fmt: skip
    pid = int(dead.stdout)  # exited: no process has this pid now (short of reuse)
    target = tmp_path / "out"
    stale = tmp_path / f".out.{pid}.abc123"
    (stale / "sub").mkdir(parents=True)
    swapped = tmp_path / f".out.old.{pid}.def456"
    (swapped / "run").mkdir(parents=True)
    (swapped / "run" / "summary.json").write_text("{}")
    live = tmp_path / f".out.{os.getppid()}.ghi789"  # a live process's stage: kept
    live.mkdir()
    other = tmp_path / f".out2.{pid}.jkl012"  # another folder's: not this target's
    other.mkdir()
    try:
        with staged_folder(target) as stage:
            assert not stale.exists() and not swapped.exists()
            assert (target / "summary.json").read_text() == "{}"  # the earlier run is back
            assert live.exists() and other.exists()
            assert stage.name.startswith(f".out.{os.getpid()}.")
            raise RuntimeError("this run fails")
    except RuntimeError:
        pass
    assert (target / "summary.json").exists() and not stage.exists()  # still the earlier run
