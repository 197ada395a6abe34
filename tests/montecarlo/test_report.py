"""The campaign report on a real (short) case-3 campaign: tables equal numpy/scipy on
samples.parquet's columns, the envelope keeps every peak, and report.html in Debian's
chromium loads with no request outside the file, renders every image and shows
samples.parquet's numbers."""

from __future__ import annotations

import csv
import io
import math
import os
import subprocess
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from mc_common import MC_DECK, POSTTRAJ, SHORT
from mc_runners import BadDrawAt
from scipy import stats as sps

from posttraj.montecarlo import stats as st
from posttraj.montecarlo.campaign import run_campaign
from posttraj.montecarlo.envelope import bin_reduce
from posttraj.montecarlo.html import fmt
from posttraj.montecarlo.report import write_report

N = 40
FAILED = 7  # this run raises (injected runner): the report lists it with its reason


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    out = tmp_path_factory.mktemp("report") / "c3"
    run_campaign(
        MC_DECK, N, 11, out, workers=2, overrides=SHORT, runner=BadDrawAt(frozenset({FAILED}))
    )
    rep = write_report(out)
    return out, rep


def _samples(out):
    t = pq.read_table(out / "samples.parquet")
    ok = np.array([s == "ok" for s in t["status"].to_pylist()])
    return t, ok


def _col(t, name, ok):
    v = np.array([np.nan if x is None else x for x in t[name].to_pylist()], dtype=float)
    return v[ok]


def test_files_and_failure(campaign):
    out, rep = campaign
    for name in ("statistics.csv", "percentiles.csv", "sensitivities.csv", "footprint.csv"):
        assert (out / name).stat().st_size > 100, name
    for p in rep["plots"]:
        assert Path(p).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    names = {os.path.basename(p) for p in rep["plots"]}
    assert names == {
        "tension_envelope.png", "histograms.png", "convergence.png", "tornado.png", "footprint.png"
    }  # fmt: skip
    assert rep["over"] == f"the {N - 1} completed runs of {N}"
    page = (out / "report.html").read_text()
    assert f'data-run="{FAILED}"' in page and "PathError while applying" in page


def test_statistics_equal_numpy_on_samples(campaign):
    out, _ = campaign
    t, ok = _samples(out)
    rows = list(csv.DictReader(io.StringIO((out / "statistics.csv").read_text())))
    assert len(rows) > 20
    checked = 0
    for r in rows:
        v = _col(t, r["metric"], ok)
        v = v[np.isfinite(v)]
        assert int(r["n"]) == v.size
        if v.size < 2:
            continue
        assert float(r["min"]) == v.min() and float(r["max"]) == v.max()
        assert abs(float(r["mean"]) - v.mean()) <= 1e-12 * max(1.0, abs(v.mean()))
        assert abs(float(r["std"]) - v.std(ddof=1)) <= 1e-12 * max(1.0, v.std())
        for q in st.PERCENTILES:
            assert abs(float(r[st.pct_label(q)]) - np.percentile(v, q)) <= 1e-12 * max(
                1.0, abs(v.max())
            )
        ids = np.array(t["run_id"].to_pylist())[ok]
        vals = _col(t, r["metric"], ok)
        assert vals[list(ids).index(int(r["max_run"]))] == v.max()
        lo, hi = float(r["p99_ci_lo"]), float(r["p99_ci_hi"])
        assert v.min() <= lo <= hi <= v.max()
        checked += 1
    assert checked > 20


def test_sensitivities_equal_scipy_on_samples(campaign):
    out, _ = campaign
    t, ok = _samples(out)
    rows = list(csv.DictReader(io.StringIO((out / "sensitivities.csv").read_text())))
    by_metric: dict = {}
    for r in rows:
        by_metric.setdefault(r["metric"], []).append(r)
    assert "single_riser.peak_tension" in by_metric
    for m, rs in by_metric.items():
        y = _col(t, m, ok)
        rho = [abs(float(r["spearman"])) for r in rs]
        assert rho == sorted(rho, reverse=True)  # sorted table
        for r in rs:
            x = _col(t, r["input"], ok)
            good = np.isfinite(x) & np.isfinite(y)
            ref = sps.spearmanr(x[good], y[good]).statistic
            assert abs(float(r["spearman"]) - ref) < 1e-12, (m, r["input"])


def test_envelope_reaches_every_runs_peak(campaign):
    """With the samples' true peaks put into their bins the envelope's max is the largest
    peak of any run exactly; from the stored trajectories alone it cannot exceed it."""
    from posttraj.montecarlo.envelope import tension_envelope

    out, _ = campaign
    t, ok = _samples(out)
    lines = ["single_riser", "riser_1"]
    ids = np.array(t["run_id"].to_pylist())
    run_peaks = {
        int(i): {ln: (_col(t, f"{ln}.peak_tension", ok)[k], _col(t, f"{ln}.peak_tension_time", ok)[k])
                 for ln in lines}
        for k, i in enumerate(ids[ok])
    }  # fmt: skip
    centers, env, used, peaks = tension_envelope(out, lines, n_bins=37, run_peaks=run_peaks)
    _, raw, _, _ = tension_envelope(out, lines, n_bins=37)
    assert sorted(used) == [i for i in range(N) if i != FAILED]
    for ln in lines:
        peak = _col(t, f"{ln}.peak_tension", ok).max()
        assert np.nanmax(env[ln]["max"]) == peak == peaks[ln][0]
        # from the rows alone: float32 storage may round a row up by half an ulp
        assert np.nanmax(raw[ln]["max"]) <= peak * (1.0 + 2.0**-24)
        assert np.all(env[ln]["min"] <= env[ln]["p1"] + 1e-9)
        assert np.all(env[ln]["p99"] <= env[ln]["max"] + 1e-9)


def test_envelope_is_the_same_through_its_remapped_files(campaign, monkeypatch):
    """The envelope's files are mapped again every REMAP_RUNS runs (their pages then leave
    the process's resident memory): with a remap after every second run it is the same."""
    from posttraj.montecarlo import envelope as envm

    out, _ = campaign
    lines = ["single_riser", "riser_1"]
    ref = envm.tension_envelope(out, lines, n_bins=37, block=5)
    monkeypatch.setattr(envm, "REMAP_RUNS", 2)
    got = envm.tension_envelope(out, lines, n_bins=37, block=5)
    assert len(got[2]) > 2 * envm.REMAP_RUNS  # remapped more than once
    np.testing.assert_array_equal(got[0], ref[0])
    assert got[2] == ref[2] and got[3] == ref[3]
    for ln in lines:
        for kind, values in ref[1][ln].items():
            np.testing.assert_array_equal(got[1][ln][kind], values, err_msg=f"{ln} {kind}")


def test_bin_reduce_counts_a_bin_crossed_between_samples():
    t = np.array([0.0, 1.0, 4.0])
    y = np.array([0.0, 10.0, 40.0])
    hi, lo, mid = bin_reduce(t, y, np.array([0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0]))
    assert list(hi[:4]) == [10.0, 20.0, 30.0, 40.0] and list(lo[:4]) == [0.0, 10.0, 20.0, 30.0]
    assert hi[4] == lo[4] == 40.0  # the run's last sample touches this bin's left edge
    assert math.isnan(hi[5]) and math.isnan(mid[5]) and mid[1] == 15.0


def test_cli_report_and_bad_folder(campaign, tmp_path):
    out, _ = campaign
    before = (out / "statistics.csv").read_bytes()
    r = subprocess.run([POSTTRAJ, "report", str(out)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert f"wrote {out / 'report.html'}" in r.stdout
    assert (out / "statistics.csv").read_bytes() == before  # same files: seeded bootstrap
    r = subprocess.run([POSTTRAJ, "report", str(tmp_path)], capture_output=True, text=True)
    assert r.returncode == 1 and "no Monte Carlo campaign" in r.stderr
    assert "Traceback" not in r.stderr


# ----------------------------------------------------------------------------- the browser
@pytest.mark.browser
def test_report_in_chromium_is_offline_renders_and_shows_the_samples_numbers(campaign):
    from viewer import browser

    if not browser.Path(browser.CHROMIUM).exists():
        pytest.skip(f"{browser.CHROMIUM} not installed")
    out, _ = campaign
    t, ok = _samples(out)
    url = (out / "report.html").resolve().as_uri()
    with browser.chromium_page(1280, 900) as page:
        requests = []
        page.on("request", lambda r: requests.append(r.url))
        page.goto(url)
        page.wait_for_load_state("load")
        imgs = page.evaluate(
            "[...document.images].map(i => ({name: i.dataset.name, ok: i.complete,"
            " w: i.naturalWidth, h: i.naturalHeight}))"
        )
        cells = page.evaluate(
            "[...document.querySelectorAll('table.stats tr[data-metric]')].map(tr =>"
            " ({metric: tr.dataset.metric, cells: [...tr.querySelectorAll('td.num[data-v]')]"
            ".map(td => [td.dataset.v, td.innerText])}))"
        )
        seed = page.locator("span.seed").inner_text()
        failures = page.locator("table.failures tr[data-run]").count()
    assert [u for u in requests if not u.startswith("data:")] == [url]  # nothing else fetched
    assert len(imgs) == 5 and all(i["ok"] and i["w"] > 100 and i["h"] > 100 for i in imgs)
    assert seed == "11" and failures == 1
    order = ["n", "min", "mean", "std"] + [st.pct_label(q) for q in st.PERCENTILES] + ["max"]
    assert len(cells) > 20
    for row in cells:
        v = _col(t, row["metric"], ok)
        v = v[np.isfinite(v)]
        ref = [v.size, v.min(), v.mean(), v.std(ddof=1)] + list(np.percentile(v, st.PERCENTILES))
        ref.append(v.max())
        for name, (exact, shown), r in zip(order, row["cells"], ref, strict=False):
            assert abs(float(exact) - r) <= 1e-12 * max(1.0, abs(r)), (row["metric"], name)
            assert shown == fmt(int(exact) if name == "n" else float(exact))


def test_every_metric_column_has_a_description(campaign):
    """Each samples.parquet column the report lists says what it is (no generic fallback)."""
    from posttraj.montecarlo.analysis import SKIP_COLUMNS, SKIP_SUFFIXES, describe_metric

    out, _ = campaign
    t = pq.read_table(out / "samples.parquet")
    missing = []
    for f in t.schema:
        if f.name in SKIP_COLUMNS or f.name.endswith(SKIP_SUFFIXES):
            continue
        meta = {k.decode(): v.decode() for k, v in (f.metadata or {}).items()}
        text = describe_metric(f.name, meta.get("description", ""))
        generic = text.startswith(("solver statistic ", "touchdown ")) or not text
        if generic:
            missing.append(f.name)
    assert not missing, missing


def test_a_text_dispersion_is_shown_not_a_traceback():
    """A 'choice' dispersion of a text value (run.integrator, a confluence model) has a
    text nominal: the report's dispersion table raised ValueError (float('rk4'))."""
    from posttraj.montecarlo.html import dispersion_rows

    text = {"target": "run.integrator", "distribution": "choice", "nominal": "rk4",
            "mean": None, "choices": ["rk4", "dp54"], "weights": [], "lhs": False}  # fmt: skip
    num_ = {"target": "load.mass", "distribution": "uniform", "nominal": 190.0,
            "low": 150.0, "high": 250.0, "choices": [], "weights": [], "lhs": True}  # fmt: skip
    row_t, row_n = dispersion_rows([text, num_])
    assert "nominal = rk4" in row_t and "dp54" in row_t and "random" in row_t
    assert "nominal = 190, low = 150, high = 250" in row_n and "LHS" in row_n


def test_runs_without_a_footprint_point_are_said_not_dropped_silently(campaign):
    # a landing campaign whose last phase can end before touchdown: 31 of 60 completed
    # runs had no touchdown point, and the footprint (n = 29) said nothing of them
    from posttraj.montecarlo import analysis as an
    from posttraj.montecarlo.html import _footprint_html

    out, _ = campaign
    data = an.load(out)
    foot = an.footprint(data)
    assert foot["runs_without_point"] == 0 and "runs used have" not in _footprint_html(foot)
    lat = foot["columns"][0]
    data.columns[lat] = data.columns[lat].copy()
    data.columns[lat][np.flatnonzero(data.good)[:3]] = np.nan
    foot = an.footprint(data)
    n = int(data.good.sum())
    assert foot["runs_without_point"] == 3 and len(foot["east"]) == n - 3
    page = _footprint_html(foot)
    assert f"{n - 3} of the {n} runs used have a final point" in page
    assert "the other 3" in page


def test_report_of_an_interrupted_campaign_says_so_and_keeps_units(campaign, tmp_path):
    # Ctrl-C after 284 of 400 runs, then `posttraj report`: it said "over all 284 runs
    # (every run completed)" and had no units (the part files carry none)
    import json
    import shutil

    from posttraj.montecarlo import analysis as an

    out, _ = campaign
    cut = tmp_path / "cut"
    shutil.copytree(out, cut)
    (cut / "samples.parquet").unlink()  # as before the merge: only the part files
    m = json.loads((cut / "manifest.json").read_text())
    m.update(state="interrupted", n=N + 10)
    (cut / "manifest.json").write_text(json.dumps(m))
    data = an.load(cut)
    assert f"the campaign is not complete: {N} of its {N + 10} runs have a row" in data.over
    assert "'interrupted'" in data.over
    assert data.units["single_riser.peak_tension"] == "N"
    assert data.units["lander.final_speed"] == "m/s"
    assert "not complete" not in an.load(out).over


def test_envelope_leaves_out_the_runs_the_statistics_leave_out(campaign):
    # a numerically unstable run's blow-up (1.09e7 N) was the envelope's "max" while the
    # statistics, over the completed runs, said 2924 N: the envelope now covers the
    # statistics' runs and its title says how many failed runs it leaves out
    from posttraj.montecarlo import analysis as an
    from posttraj.montecarlo.report import envelope, envelope_runs_text

    out, _ = campaign
    data = an.load(out)
    peak = data.columns["single_riser.peak_tension"]
    k = int(np.argmax(np.where(data.good, peak, -np.inf)))
    data.good[k] = False  # as if the largest peak came from a failed run
    data.status[k] = "numerical_instability"
    _, env, used, peaks = envelope(data, n_bins=37)
    assert sorted(used) == sorted(int(i) for i in data.run_ids[data.good])
    assert int(data.run_ids[k]) not in used and len(used) == N - 2
    rest = float(peak[data.good].max())
    assert np.nanmax(env["single_riser"]["max"]) == rest == peaks["single_riser"][0] < peak[k]
    assert envelope_runs_text(data, used) == f"{N - 2} completed runs; 2 failed runs left out"
