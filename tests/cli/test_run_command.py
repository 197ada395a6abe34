"""``posttraj run``: products, failure reporting, several decks, --set, and no tracebacks."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest

ROOT = Path(__file__).resolve().parents[2]
CASE2 = (ROOT / "decks" / "case2_equilibrium.deck").read_text()


def _run(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "posttraj.cli", "run", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=cwd,
    )


def _short(text: str, t_end: float) -> str:
    return text.replace("t_max = 60.0", f"t_max = {t_end}").replace(
        "value = 60.0", f"value = {t_end}"
    )


def test_run_writes_every_product(tmp_path):
    deck = tmp_path / "short.deck"
    deck.write_text(_short(CASE2, 2.0))
    out = tmp_path / "out"
    proc = _run(deck, "-o", out)
    assert proc.returncode == 0, proc.stderr
    assert "single_riser" in proc.stdout and str(out) in proc.stdout
    for name in (
        "trajectory.parquet",
        "events.parquet",
        "summary.json",
        "short.deck",
        "tensions.png",
        "tensions_zoom.png",
        "altitude.png",
        "speed.png",
    ):
        assert (out / name).is_file(), name
    schema = pq.read_schema(out / "trajectory.parquet")
    assert schema.field("single_riser.tension").metadata[b"unit"] == b"N"
    assert schema.field("lander.r_BN_N[0]").metadata[b"frame"] == b"N"
    meta = json.loads(schema.metadata[b"posttraj"])
    assert meta["status"] == "COMPLETED" and not meta["partial"] and len(meta["deck_sha256"]) == 64
    summary = json.loads((out / "summary.json").read_text())
    assert summary["lines"]["single_riser"]["peak_tension"] > 0
    assert summary["first_event_times"]["single_riser.taut"] < 1.0


def test_failed_run_is_reported_and_kept_partial(tmp_path):
    """A run that hits the ground before its final event exits non-zero and its
    partial results are written, marked partial."""
    deck = tmp_path / "low.deck"
    low = CASE2.replace("altitude = 8400.0", "altitude = 30.0")
    assert "integrator = 'rk4'" in low
    deck.write_text(low.replace("integrator = 'rk4'", "integrator = 'rk4', touchdown = 'failure'"))
    out = tmp_path / "low"
    proc = _run(deck, "-o", out)
    assert proc.returncode == 2
    assert "GROUND_IMPACT" in proc.stderr and "partial" in proc.stderr
    assert "Traceback" not in proc.stderr
    meta = json.loads(pq.read_schema(out / "trajectory.parquet").metadata[b"posttraj"])
    assert meta["partial"] and meta["status"] == "GROUND_IMPACT"
    t = pq.read_table(out / "trajectory.parquet").column("time").to_numpy()
    assert 1.0 < t[-1] < 60.0


def test_touchdown_is_a_success_with_its_conditions(tmp_path):
    """Issue 10 item 5: ending at the ground is LANDED, exit 0, touchdown in summary.json."""
    deck = tmp_path / "land.deck"
    deck.write_text(CASE2.replace("altitude = 8400.0", "altitude = 30.0"))
    out = tmp_path / "land"
    proc = _run(deck, "-o", out)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "LANDED" and not summary["partial"]
    td = summary["touchdown"]
    assert td["body"] == "lander" and 1.0 < td["time"] < 60.0
    assert td["vertical_speed"] > 0 and abs(td["altitude"]) < 1e-6


def test_several_decks_and_set_override(tmp_path):
    for name, cd in (("a", "0.46"), ("b", "0.46")):
        (tmp_path / "decks").mkdir(exist_ok=True)
        (tmp_path / "decks" / f"{name}.deck").write_text(
            _short(CASE2, 1.0).replace("cd = 0.46", f"cd = {cd}")
        )
    out = tmp_path / "many"
    proc = _run(tmp_path / "decks", "-o", out, "--set", "parachute.cd=0.92", "--no-plots")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.count("OK ") == 2
    for name in ("a", "b"):
        text = (out / name / f"{name}.deck").read_text()
        assert "with overrides: parachute.cd=0.92" in text.splitlines()[1]
        summary = json.loads((out / name / "summary.json").read_text())
        assert summary["overrides"] == ["parachute.cd=0.92"]


def test_bad_deck_gives_located_error_and_exit_1(tmp_path):
    deck = tmp_path / "bad.deck"
    deck.write_text(CASE2.replace("mass = 761.0", "mas = 761.0"))
    proc = _run(deck)
    assert proc.returncode == 1
    assert "bad.deck:" in proc.stderr and "did you mean" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_run_failing_before_its_first_row_prints_fail_and_exits_2(tmp_path):
    """Issue 9 #6: a run that fails before its first output row (a one-iteration Newton
    solver) printed a TypeError traceback and exited 1."""
    deck = tmp_path / "one_iter.deck"
    deck.write_text(_short(CASE2, 1.0) + "\n$solver max_iter = 1 $end\n")
    proc = _run(deck, "-o", tmp_path / "out", "--no-plots")
    assert proc.returncode == 2, proc.stderr
    assert proc.stdout.startswith("FAIL one_iter.deck")
    assert "Traceback" not in proc.stderr and "EP_FAILED" in proc.stderr
    json.loads((tmp_path / "out" / "summary.json").read_text())  # strict JSON


def test_summary_json_is_strict_json_with_nulls_explained(tmp_path):
    """Issue 9 #5: NaN/Infinity are not JSON; they become null with the reason."""
    from posttraj.io.results import write_summary

    path = tmp_path / "summary.json"
    write_summary(path, {"status": "NONFINITE", "lines": {"r": {"peak_tension": float("nan")}}})
    text = path.read_text()
    assert "NaN" not in text.replace("'nan'", "")
    data = json.loads(text, parse_constant=lambda c: pytest.fail(f"non-JSON constant {c}"))
    assert data["lines"]["r"]["peak_tension"] is None
    assert "NONFINITE" in data["null_values"]["lines.r.peak_tension"]


def test_rerunning_into_a_folder_of_another_deck_is_refused(tmp_path):
    """Issue 8 #3: a run folder holds one run; another deck's folder is refused unless
    --overwrite, which replaces it as a whole (no stale products left beside)."""
    a, b = tmp_path / "a.deck", tmp_path / "b.deck"
    a.write_text(_short(CASE2, 0.5))
    b.write_text(_short(CASE2, 0.5))
    out = tmp_path / "out"
    assert _run(a, "-o", out).returncode == 0
    assert (out / "tensions.png").is_file()
    proc = _run(b, "-o", out, "--no-plots")
    assert proc.returncode == 1 and "holds the results of" in proc.stderr
    assert "--overwrite" in proc.stderr and "Traceback" not in proc.stderr
    assert (out / "a.deck").is_file()  # untouched
    proc = _run(b, "-o", out, "--no-plots", "--overwrite")
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in out.iterdir()) == [
        "b.deck",
        "events.parquet",
        "summary.json",
        "trajectory.parquet",
    ]
    # the same deck again: replaced as a whole without a flag
    assert _run(b, "-o", out).returncode == 0
    assert (out / "tensions.png").is_file()
    (tmp_path / "foreign").mkdir()
    (tmp_path / "foreign" / "notes.txt").write_text("mine")
    proc = _run(b, "-o", tmp_path / "foreign")
    assert proc.returncode == 1 and "not a posttraj run" in proc.stderr
    assert (tmp_path / "foreign" / "notes.txt").read_text() == "mine"


def test_products_are_written_with_the_users_umask(tmp_path):
    """Issue 8 #5: temporary files are 0600; products must be 0666 & ~umask like PNGs."""
    import os

    deck = tmp_path / "u.deck"
    deck.write_text(_short(CASE2, 0.5))
    out = tmp_path / "out"
    old = os.umask(0o022)
    try:
        assert _run(deck, "-o", out).returncode == 0
    finally:
        os.umask(old)
    modes = {p.name: p.stat().st_mode & 0o777 for p in out.iterdir()}
    assert set(modes.values()) == {0o644}, modes
    assert out.stat().st_mode & 0o777 == 0o755


def test_deck_file_names_cannot_escape_the_output_folder(tmp_path):
    """Issue 9 #17: a deck named '...deck' wrote into OUT/..; two decks of one file name
    from different folders overwrote each other."""
    (tmp_path / "d1").mkdir()
    (tmp_path / "d2").mkdir()
    weird = tmp_path / "d1" / "...deck"
    weird.write_text(_short(CASE2, 0.3))
    (tmp_path / "d1" / "same.deck").write_text(_short(CASE2, 0.3))
    (tmp_path / "d2" / "same.deck").write_text(_short(CASE2, 0.3).replace("0.46", "0.5"))
    out = tmp_path / "nest" / "out"
    proc = _run(
        weird, tmp_path / "d1" / "same.deck", tmp_path / "d2" / "same.deck", "-o", out, "--no-plots"
    )
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in out.iterdir()) == ["d1-same", "d2-same", "deck"]
    assert sorted(p.name for p in (tmp_path / "nest").iterdir()) == ["out"]
    s1 = json.loads((out / "d1-same" / "summary.json").read_text())
    s2 = json.loads((out / "d2-same" / "summary.json").read_text())
    assert s1["deck_path"].endswith("d1/same.deck") and s2["deck_path"].endswith("d2/same.deck")


@pytest.mark.parametrize("option", ["--workers", "--batch-size"])
@pytest.mark.parametrize("value", ["0", "-2"])
def test_mc_refuses_a_worker_or_batch_count_below_one(tmp_path, option, value):
    """`--workers 0` silently meant "the cores" and `--batch-size 0` the default."""
    from click.testing import CliRunner

    from posttraj.cli import main

    deck = Path(__file__).resolve().parents[2] / "decks" / "case3_montecarlo.deck"
    out = tmp_path / "o"
    r = CliRunner().invoke(main, ["mc", str(deck), "-n", "2", option, value, "-o", str(out)])
    assert r.exit_code == 2 and "is not in the range x>=1" in r.output, r.output
    assert not out.exists()


@pytest.mark.parametrize(
    "args, message",
    [
        # viser's server thread died on bind() and the command waited for it forever
        (["view", "{out}", "--port", "70000"], "70000 is not in the range 0<=x<=65535"),
        (["view", "{out}", "--run", "abc"], "'abc': give a run id (an integer >= 0) or 'worst'"),
        (["export", "{out}", "--run", "-3", "--viser", "{out}/x.viser"], "'-3': give a run id"),
    ],
)
def test_viewer_options_out_of_range_are_usage_errors(tmp_path, args, message):
    from click.testing import CliRunner

    from posttraj.cli import main

    r = CliRunner().invoke(main, [a.format(out=tmp_path) for a in args])
    assert r.exit_code == 2, r.output
    assert message in r.output and "Traceback" not in r.output
    assert not (tmp_path / "x.viser").exists()


MACH_TABLE = """
$run  t_max = 5.0, dt = 1.0d-2, output_dt = 0.1 $end
$planet  mu = 3.986004418e14, r_equator = 6378137.0 $end
$atmosphere  model = 'constant', density = 0.5, speed_of_sound = 300.0 $end
$body  name = 'b', dof = 3, mass = 50.0, sref = 0.2, aero_alpha = 0.0,
       aero_mach = 0.3, 0.5, 0.9, ca = 0.5, 0.7, 1.1 $end
$initial body = 'b', altitude = 9000.0, velocity_enu = 0.0, 0.0, -350.0 $end
$phase name = 'fall', end = 'time', value = 1.0 $end
"""


def test_a_run_outside_a_table_says_warn_not_ok(tmp_path):
    """Mach 1.17 above a 0.3-0.9 coefficient table: the end values are held, the run is
    COMPLETED with a warning (not strict), and the console said 'OK' without it."""
    from click.testing import CliRunner

    from posttraj.cli import main

    deck = tmp_path / "mach.deck"
    deck.write_text(MACH_TABLE)
    proc = CliRunner().invoke(main, ["run", str(deck), "-o", str(tmp_path / "out"), "--no-plots"])
    assert proc.exit_code == 0, proc.output
    assert proc.stdout.startswith("WARN mach.deck"), proc.stdout
    assert "warning: b left the coefficients table's aero_mach range at t = 0.000000 s" in (
        proc.stderr
    )
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["status"] == "COMPLETED" and len(summary["warnings"]) == 1


def test_a_title_with_dollar_signs_is_plotted_as_text(tmp_path):
    """A deck's title is data: matplotlib read 'bad $\\frac{$' as mathtext and the plots
    raised a ParseSyntaxException traceback, exit 0, no products written."""
    from posttraj.batch import run_deck

    text = _short(CASE2, 1.0)
    start = text.index("title = '") + len("title = '")
    text = text[:start] + "bad $\\frac{$ and $x^{2}$ " + text[start:]
    deck = tmp_path / "dollar.deck"
    deck.write_text(text)
    run_deck(deck, tmp_path / "out", plots=True)
    for name in ("tensions.png", "altitude.png", "speed.png"):
        assert (tmp_path / "out" / name).stat().st_size > 0


def test_a_failing_plot_leaves_every_other_product_and_says_so(tmp_path, monkeypatch):
    """Any exception in the plots (the '$' title was one) made posttraj run lose the run:
    the staged folder was dropped, no parquet, no summary.  Now the products are written,
    the summary's warnings name the plot failure and the run line says WARN."""
    import json

    import pandas as pd

    import posttraj.io.plots as plots
    from posttraj.batch import run_deck

    def broken(traj, outdir, zoom_s=2.0, deck_name=""):
        raise RuntimeError("a figure bug")

    monkeypatch.setattr(plots, "plot_run", broken)
    deck = tmp_path / "short.deck"
    deck.write_text(_short(CASE2, 1.0))
    result = run_deck(deck, tmp_path / "out", plots=True)
    out = tmp_path / "out"
    summary = json.loads((out / "summary.json").read_text())
    assert any("the plots failed (RuntimeError: a figure bug)" in w for w in summary["warnings"])
    assert result.summary["status"] == summary["status"]
    assert len(pd.read_parquet(out / "trajectory.parquet")) > 10
    assert (out / "events.parquet").stat().st_size > 0


BALLISTIC = """
$run t_max = 20, dt = 0.01 $end
$planet mu = 4.282837e13, r_equator = 3396200.0, r_polar = 3376200.0 $end
$atmosphere model = 'constant', density = 0.02, speed_of_sound = 240.0 $end
$body name = 'probe', dof = 3, mass = 50.0, cd = 1.0, sref = 0.5 $end
$initial body = 'probe', altitude = 200.0, velocity_enu = 10.0, 0.0, -50.0 $end
$phase name = 'fall', end = 'altitude', target = 'probe', value = 0.0, direction = 'falling' $end
"""


def test_a_run_without_lines_has_no_empty_tension_plots_and_untitled_plots_say_the_deck(
    tmp_path, monkeypatch
):
    """A one-body deck (no lines) wrote two empty tension plots and its run table printed a
    header over no rows; an untitled deck's plot titles began with ': '.  Now the tension
    plots are written only for a run with lines, the table says 'no lines', and an
    untitled deck's plots are titled with its file name."""
    from click.testing import CliRunner

    from posttraj.cli import main
    from posttraj.io import plots

    titles = {}
    save = plots._save

    def recording(fig, path):
        titles[path.name] = [ax.get_title() for ax in fig.axes]
        return save(fig, path)

    monkeypatch.setattr(plots, "_save", recording)
    deck = tmp_path / "ballistic.deck"
    deck.write_text(BALLISTIC)
    result = CliRunner().invoke(main, ["run", str(deck), "-o", str(tmp_path / "out")])
    assert result.exit_code == 0, result.output
    assert "no lines" in result.output and "peak [N]" not in result.output
    assert sorted(titles) == ["altitude.png", "speed.png"]
    assert sorted(p.name for p in (tmp_path / "out").glob("*.png")) == sorted(titles)
    assert titles["altitude.png"] == ["ballistic: altitude"]
    assert titles["speed.png"] == ["ballistic: speed"]
