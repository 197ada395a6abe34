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
    if name == "events.parquet":
        assert all(b"description" in f.metadata for f in schema)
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
