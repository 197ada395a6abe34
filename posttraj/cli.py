"""Command line: ``posttraj run|check|mc|replay|view|export``.

Heavy libraries are imported inside the commands so that ``posttraj --help`` is fast.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

# options that several commands share
_set_option = click.option(
    "--set",
    "overrides",
    multiple=True,
    metavar="PATH=VALUE",
    help="Override a deck value (SI), e.g. --set parachute.cd=0.5; repeatable.",
)
_allow_path_option = click.option(
    "--allow-path",
    "allow_paths",
    multiple=True,
    type=click.Path(),
    help="Let tables name files under this path outside the deck's folder.",
)


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="posttraj")
def main() -> None:
    """posttraj: batch multibody parachute trajectories (POST II style)."""


# ----------------------------------------------------------------------------- viewer
# `view` and `export` (issue 5). The viewer package is imported inside the commands.
@main.command()
@click.argument("outdir", type=click.Path(exists=True, file_okay=False))
@click.option(
    "--host",
    default="127.0.0.1",
    show_default=True,
    help="Address to bind; 0.0.0.0 exposes the viewer to the network.",
)
@click.option(
    "--port",
    default=8080,
    show_default=True,
    type=click.IntRange(0, 65535),
    help="Port; if busy the next free one is used (0: any free port).",
)
@click.option(
    "--run",
    "run",
    default=None,
    help="Monte Carlo run id to show first, or 'worst' (largest peak tension of a completed run).",
)
def view(outdir: str, host: str, port: int, run: str | None) -> None:
    """Open a run or Monte Carlo folder in the browser viewer (viser).

    Ctrl-C (SIGINT) or SIGTERM at any moment stops the server and exits 0.
    """
    import signal
    import threading

    stop = threading.Event()

    def on_signal(signum, frame):  # runs in the main thread, between bytecodes
        stop.set()

    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    click.echo(f"posttraj viewer: loading {outdir} ...", err=True)
    try:
        _view(outdir, host, port, run, stop)
    finally:
        for sig, handler in previous.items():
            # after a signal, later ones are ignored until exit: SIG_IGN survives the
            # interpreter's finalization, which resets Python-level handlers to SIG_DFL
            # (a second Ctrl-C there would kill the process with -SIGINT)
            signal.signal(sig, signal.SIG_IGN if stop.is_set() else handler)


def _run_choice(run: str | None, worst: str) -> str:
    """``--run``: ``worst`` (or not given) or a run id (digits), else a usage error."""
    if run in (None, "worst"):
        return worst
    assert run is not None
    if not run.strip().isdigit():
        raise click.BadParameter(
            f"{run!r}: give a run id (an integer >= 0) or 'worst'", param_hint="--run"
        )
    return run


def _view(outdir: str, host: str, port: int, run: str | None, stop) -> None:
    from viewer.source import WORST
    from viewer.viser_app import serve

    choice = _run_choice(run, WORST)
    try:
        app = serve(outdir, host=host, port=port, run=choice)
    except (FileNotFoundError, ValueError) as exc:
        raise click.ClickException(str(exc)) from exc
    except OSError as exc:
        raise click.ClickException(f"cannot listen on {host}:{port}: {exc}") from exc
    try:
        if stop.is_set():  # Ctrl-C while the server started
            return
        if port and app.port != port:
            click.echo(f"port {port} is busy; using {app.port}", err=True)
        if host in ("0.0.0.0", "::", ""):
            import socket

            click.echo(
                f"warning: --host {host} binds every network interface: anyone who can "
                "reach this machine can open the viewer",
                err=True,
            )
            click.echo(f"posttraj viewer: http://{socket.gethostname()}:{app.port}/  (network)")
        click.echo(f"posttraj viewer: {app.url}  (Ctrl-C to stop)")
        while not stop.wait(0.25):
            pass
    finally:
        app.stop()


def _shown_run(outdir, choice) -> str:
    """': run 2 (ok, peak tension 5021.3 N)' for a campaign export ('' for one run): the
    default 'worst' did not say which run, nor that it is the worst completed one."""
    from viewer.source import GOOD_STATUSES, WORST, open_folder

    try:
        folder = open_folder(outdir)
        rid = folder.resolve_run(choice)
        text = folder.describe_run(rid)
    except (OSError, ValueError):
        return ""
    if not text or rid is None:
        return ""
    if choice in (None, WORST):
        done = folder.status(rid) in GOOD_STATUSES
        text += (
            ", the largest peak tension of the completed runs"
            if done
            else ", the largest peak tension of all runs: none completed"
        )
    return f": {text}"


@main.command()
@click.argument("outdir", type=click.Path(exists=True, file_okay=False))
@click.option(
    "--rrd",
    "rrd",
    type=click.Path(dir_okay=False),
    default=None,
    help="Write a rerun recording (needs rerun-sdk: pip install posttraj[rerun]).",
)
@click.option(
    "--viser",
    "viser_file",
    type=click.Path(dir_okay=False),
    default=None,
    help="Write a .viser playback (plus the client's index.html next to it).",
)
@click.option(
    "--run",
    "run",
    default=None,
    help="Monte Carlo run id to export, or 'worst' (largest peak tension of a completed run).",
)
def export(outdir: str, rrd: str | None, viser_file: str | None, run: str | None) -> None:
    """Export a run for offline viewing: a rerun .rrd and/or a static .viser playback."""
    import sys

    if not rrd and not viser_file:
        raise click.UsageError("give --rrd FILE and/or --viser FILE")
    from viewer.source import WORST

    choice = _run_choice(run, WORST)
    if rrd:
        try:
            import rerun  # noqa: F401
        except ImportError:
            click.echo("rerun-sdk is not installed: pip install posttraj[rerun]", err=True)
            sys.exit(1)
        from viewer.rerun_app import export_rrd

        try:
            path = export_rrd(outdir, rrd, run=choice)
        except (FileNotFoundError, ValueError) as exc:
            raise click.ClickException(str(exc)) from exc
        except OSError as exc:  # the file's folder is a file, read-only, ...
            raise click.ClickException(f"cannot write {rrd}: {_write_problem(rrd, exc)}") from exc
        click.echo(f"wrote {path}{_shown_run(outdir, choice)}  (open with: rerun {path})")
    if viser_file:
        from viewer.viser_app import export_viser

        try:
            path = export_viser(outdir, viser_file, run=choice)
        except (FileNotFoundError, ValueError) as exc:
            raise click.ClickException(str(exc)) from exc
        except OSError as exc:
            raise click.ClickException(
                f"cannot write {viser_file}: {_write_problem(viser_file, exc)}"
            ) from exc
        click.echo(
            f"wrote {path}{_shown_run(outdir, choice)}; play it with: python -m http.server "
            f"-b 127.0.0.1 -d "
            f"{path.parent} 8000  then open "
            f"http://127.0.0.1:8000/index.html?playbackPath=/{path.name}"
        )


# ----------------------------------------------------------------------------- check
# `check` (issue 3, deck language): validate decks without running them.
@main.command()
@click.argument("decks", nargs=-1, required=True, type=click.Path())
@_set_option
@_allow_path_option
def check(decks: tuple[str, ...], overrides: tuple[str, ...], allow_paths: tuple[str, ...]) -> None:
    """Validate DECKS (files or folders of *.deck); print problems and exit 1 if any."""
    import sys

    from posttraj.deck.errors import DeckError
    from posttraj.deck.load import load_deck

    files, empty = deck_files(decks)
    failed = len(empty)
    for folder in empty:
        click.echo(f"{folder}: no *.deck file in this folder", err=True)
    for path in files:
        try:
            deck = load_deck(path, overrides=overrides, allow_outside_paths=allow_paths)
        except DeckError as exc:
            failed += 1
            click.echo(exc.format(), err=True)
            continue
        system = deck.run.system
        count = lambda n, word: f"{n} {word}{'' if n == 1 else 's'}"  # noqa: E731
        parts = [
            count(len(system.bodies), "body").replace("bodys", "bodies"),
            count(len(system.lines), "line"),
            count(len(system.confluences), "confluence"),
            count(len(deck.run.phases), "phase"),
        ]
        if deck.dispersions:
            parts.append(count(len(deck.dispersions), "dispersion"))
        click.echo(f"OK {path}: {', '.join(parts)}; sha256 {deck.sha256[:12]}")
        from posttraj.executive.ranges import initial_range_warnings
        from posttraj.model.stability import resolution_warnings

        for located in deck.warnings:  # each at its value: FILE:LINE:COL, the line, a caret
            click.echo(f"warning: {located.format()}", err=True)
        warnings = (
            initial_range_warnings(deck.run)
            + _time_limit_warnings(deck.run)
            + _stretch_line_warnings(deck.run)
        )
        for warning in warnings + resolution_warnings(deck.run):
            click.echo(f"warning: {path}: {warning}", err=True)
        from posttraj.executive.start import start_warnings

        for where, warning in start_warnings(deck.run):
            click.echo(f"warning: {_located(deck, where, warning)}", err=True)
        if deck.dispersions:
            from posttraj.deck.dispersions import dispersion_warnings
            from posttraj.deck.spec import MonteCarloSpec

            mc_n = (deck.montecarlo or MonteCarloSpec()).n
            for warning in dispersion_warnings(deck.run, deck.dispersions, mc_n):
                click.echo(f"warning: {path}: {warning}", err=True)
    if failed:
        sys.exit(1)


def _time_limit_warnings(run) -> list[str]:
    """A phase that ends at a time after run.t_max cannot end: the run stops at
    t_max first, status MAX_TIME (a failure, exit 2). Said by check (a warning: a short
    --set run.t_max is a quick look on purpose)."""
    out: list[str] = []
    t = float(run.initial.time)
    for ph in run.phases:
        end = ph.end
        if end.kind == "time":
            t_end = float(end.value)
        elif end.kind == "phase_time":
            t_end = t + float(end.value)
        else:
            return out  # an event's time is not known before the run
        if t_end > run.t_max:
            out.append(
                f"phase '{ph.name}' ends at t = {t_end:g} s, after run.t_max = "
                f"{run.t_max:g} s: the run will stop at t_max with status MAX_TIME (a failure)"
            )
            return out
        t = t_end
    return out


def _located(deck, path: str, message: str) -> str:
    """``FILE:LINE:COL: message``, the deck line and a caret, at the deck value ``path``."""
    from posttraj.deck.errors import Problem

    loc = deck.where_value(path)
    if loc is None:
        return f"{deck.source}: {message}"
    lines = deck.text.split("\n") if loc.file == deck.source else []
    text = lines[loc.line - 1] if 0 < loc.line <= len(lines) else ""
    return Problem(loc.file, loc.line, loc.col, message, text).format()


def _stretch_line_warnings(run) -> list[str]:
    """A canopy whose line stretch is a line that does not end on the canopy body (its
    inflation then starts when a line elsewhere goes taut: a typo of the line's name?)."""
    lines = {ln.name: ln for ln in run.system.lines}
    out = []
    for can in run.system.canopies:
        ev = can.line_stretch
        if ev is None or ev.kind != "taut" or ev.target not in lines:
            continue
        ln = lines[ev.target]
        if can.body not in (ln.end_a.split(".")[0], ln.end_b.split(".")[0]):
            out.append(
                f"canopy '{can.body}' starts inflating when line '{ln.name}' goes taut, "
                f"but that line runs from '{ln.end_a}' to '{ln.end_b}': neither end is on "
                f"'{can.body}', so it inflates at another line's stretch (a typo of the line?)"
            )
    return out


def deck_files(names) -> tuple[list[Path], list[Path]]:
    """The deck files named on the command line (a folder stands for its ``*.deck`` files,
    sorted) and the folders that hold none (an error: nothing would be checked or run)."""
    files: list[Path] = []
    empty: list[Path] = []
    for name in names:
        p = Path(name)
        if p.is_dir():
            found = sorted(f for f in p.glob("*.deck") if not f.is_dir())
            files.extend(found)
            if not found:
                empty.append(p)
        else:
            files.append(p)
    return files, empty


# ----------------------------------------------------------------------------- run
@main.command()
@click.argument("decks", nargs=-1, required=True, type=click.Path())
@click.option(
    "-o",
    "--outdir",
    type=click.Path(),
    default=None,
    help="Output folder (default outputs/<deck name>/); with several decks, "
    "each goes to OUTDIR/<deck name>/.",
)
@_set_option
@_allow_path_option
@click.option("--no-plots", is_flag=True, help="Skip the PNG plots.")
@click.option(
    "--rerun",
    "to_rerun",
    is_flag=True,
    help="Also stream the run to a rerun viewer (needs posttraj[rerun]).",
)
@click.option(
    "--overwrite",
    is_flag=True,
    help="Replace an output folder that holds another deck's results (a folder of the "
    "same deck's earlier run is always replaced as a whole; a folder of other files, the "
    "working folder, or one holding the deck or its tables never is).",
)
@click.option(
    "--strict",
    is_flag=True,
    help="Leaving the range of an atmosphere, wind or aero table fails the run "
    "(TABLE_RANGE) instead of a warning (also $run strict = .true.).",
)
@click.option(
    "--verify-dt",
    "verify_dt",
    is_flag=True,
    help="Rerun at dt/2 and report each peak's change and a Richardson error estimate "
    "(also the deck's $run verify_dt = .true.).",
)
def run(
    decks, outdir, overrides, allow_paths, no_plots, to_rerun, overwrite, strict, verify_dt
) -> None:
    """Run DECKS (files or folders of *.deck) and write their results.

    Exit codes: 0 every run ended well, 1 a deck or output-folder problem, 2 a run failed
    (its partial results are written and marked partial), 130 interrupted (Ctrl-C: the
    deck being run is not written, its folder keeps what it held).
    """
    import sys

    from posttraj.batch import OutputFolderError, default_outdir, run_deck, run_outdirs
    from posttraj.deck.errors import DeckError

    files, empty = deck_files(decks)
    for folder in empty:
        click.echo(f"{folder}: no *.deck file in this folder", err=True)
    try:
        outdirs = run_outdirs(files, outdir)
    except OutputFolderError as exc:
        raise click.ClickException(str(exc)) from exc
    on_chunk = None
    if to_rerun:
        try:
            import rerun  # noqa: F401
        except ImportError:
            click.echo("rerun-sdk is not installed: pip install posttraj[rerun]", err=True)
            sys.exit(1)
        on_chunk = _rerun_live()
    compile_notice()
    bad_deck, failed = len(empty), 0
    for path, out in zip(files, outdirs, strict=True):
        try:
            res = run_deck(
                path,
                out,
                overrides,
                allow_paths,
                plots=not no_plots,
                on_chunk=on_chunk,
                overwrite=overwrite,
                strict=strict,
                verify_dt=verify_dt,
            )
        except DeckError as exc:
            bad_deck += 1
            click.echo(exc.format(), err=True)
            continue
        except OutputFolderError as exc:
            bad_deck += 1
            click.echo(f"{path}: {exc}", err=True)
            continue
        except KeyboardInterrupt:
            where = out or default_outdir(path)
            done = files.index(path)
            click.echo(
                f"interrupted: {path} was not written ({where} keeps what it held before)"
                + (f"; the {done} deck(s) before it are written" if done else ""),
                err=True,
            )
            sys.exit(EXIT_INTERRUPTED)
        s = res.summary
        ok = res.trajectory.status.ok
        failed += not ok
        click.echo(_summary_line(path.name, s, ok))
        if len(files) == 1:
            _print_run_table(s)
        if res.dispersions:
            click.echo(
                f"     note: this is the nominal run; the deck's {res.dispersions} "
                f"dispersion(s) are drawn by posttraj mc {path}",
                err=True,
            )
        for warning in s.get("warnings", []):  # e.g. a table's range left: not a clean OK
            click.echo(f"     warning: {warning}", err=True)
        if not ok:
            click.echo(f"     {s['status']}: {s['reason']} (partial results written)", err=True)
        click.echo(f"     results: {res.outdir}/")
    if bad_deck:
        sys.exit(1)
    if failed:
        sys.exit(2)


def compile_notice() -> None:
    """One line on stderr when the compiled kernels are not cached yet (first run of this
    version: numba compiles them, a few minutes on 2 cores; later runs load them in ~0.3 s)."""
    from posttraj.core._jit import cache_dir, cache_is_warm

    if not cache_is_warm():
        click.echo(
            "posttraj: compiling the numba kernels (first run of this version: a few "
            f"minutes on 2 cores); cache: {cache_dir()}",
            err=True,
        )


def _rerun_live():
    """An ``on_chunk`` callback streaming each block of rows to a rerun viewer as it is
    computed: to $POSTTRAJ_RERUN_URL if set (e.g. rerun+http://127.0.0.1:9876/proxy),
    else to a spawned native viewer. If the viewer cannot be reached, one warning and
    the run goes on."""
    import contextlib
    import os

    state: dict = {}

    def on_chunk(columns, units, meta):
        import pandas as pd

        from viewer.rerun_app import TrajectoryStreamer, blueprint, recording

        if state.get("off"):
            return
        try:
            if "streamer" not in state:
                rec = recording(recording_id=str(meta.get("title") or "run"))
                url = os.environ.get("POSTTRAJ_RERUN_URL")
                if url:
                    rec.connect_grpc(url, default_blueprint=blueprint())
                else:
                    _rerun_on_path()
                    rec.spawn(default_blueprint=blueprint())
                state["streamer"] = TrajectoryStreamer(rec, meta)
            state["streamer"].log(pd.DataFrame(columns))
            state["streamer"].rec.flush(timeout_sec=10.0)
        except Exception as exc:  # noqa: BLE001 - no viewer executable, nothing listening
            # the run goes on without the viewer: it was a traceback that lost the run
            state["off"] = True
            why = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
            click.echo(
                f"warning: cannot stream to a rerun viewer ({why}); the run goes on and "
                "writes its results (view them later: posttraj export OUTDIR --rrd FILE)",
                err=True,
            )
            if "streamer" in state:
                with contextlib.suppress(Exception):
                    state["streamer"].rec.disconnect()

    return on_chunk


def _rerun_on_path() -> None:
    """Put the ``rerun`` viewer that rerun-sdk installs beside this interpreter on PATH:
    rerun's spawn looks it up on PATH only, so a virtual environment used without
    activating it (``.venv/bin/posttraj run --rerun``) found no viewer."""
    import os
    import sys

    here = Path(sys.executable).parent
    path = os.environ.get("PATH", "")
    if (here / "rerun").exists() and str(here) not in path.split(os.pathsep):
        os.environ["PATH"] = str(here) + (os.pathsep + path if path else "")


def _fmt(value, spec: str, missing: str = "-") -> str:
    """``format(value, spec)``, or ``missing`` for None or a value that is not finite."""
    import math

    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return missing
    return format(value, spec)


def _summary_line(name: str, s: dict, ok: bool) -> str:
    """One line per run: OK / WARN (ended well, with warnings: a table's range left, the
    end values held) / FAIL, final time, the largest peak, the last body's state."""
    peaks = [kv for kv in s.get("lines", {}).items() if kv[1].get("peak_tension") is not None]
    peak = max(peaks, key=lambda kv: kv[1]["peak_tension"], default=None)
    bodies = s.get("bodies", {})
    last = list(bodies)[-1] if bodies else None
    word = ("WARN" if s.get("warnings") else "OK  ") if ok else "FAIL"
    parts = [f"{word} {name}", f"t={_fmt(s.get('t_final'), '.3f')} s"]
    if peak:
        rec = peak[1]
        parts.append(
            f"peak {peak[0]} {_fmt(rec['peak_tension'], '.1f')} N at "
            f"{_fmt(rec.get('peak_tension_time'), '.3f')} s"
        )
    if last:
        b = bodies[last]
        parts.append(
            f"{last} h={_fmt(b.get('final_altitude'), '.1f')} m "
            f"V={_fmt(b.get('final_speed'), '.2f')} m/s"
        )
    solver = s.get("solver", {})
    parts.append(f"{solver.get('steps', 0)} steps, {_fmt(solver.get('wall_time_s'), '.3f')} s")
    return "  ".join(parts)


def _print_run_table(s: dict) -> None:
    """Per-line table: peak tension, its time, final tension (and, with --verify-dt, the
    peak's change at dt/2 and its Richardson error estimate); and event times."""
    ver = (s.get("verify_dt") or {}).get("peaks", {})
    head = f"     {'line':16s} {'peak [N]':>12s} {'at [s]':>9s} {'final [N]':>11s}"
    if ver:
        head += f" {'dt/2 change':>12s} {'error est.':>11s}"
    click.echo(head if s["lines"] else "     no lines")
    for name, rec in s["lines"].items():
        row = (
            f"     {name:16s} {_fmt(rec.get('peak_tension'), '12.1f'):>12s} "
            f"{_fmt(rec.get('peak_tension_time'), '9.3f'):>9s} "
            f"{_fmt(rec.get('final_tension'), '11.1f'):>11s}"
        )
        v = ver.get(f"{name}.tension")
        if v:
            row += f" {100 * v['change_rel']:+11.3f}% {100 * v['error_estimate_rel']:10.3f}%"
        click.echo(row)
    if s.get("verify_dt") and not ver:
        v = s["verify_dt"]
        click.echo(
            f"     verify-dt: the dt/2 run ended {v['status_half_dt']}: {v['reason_half_dt']}"
        )
    firsts = ", ".join(
        f"{k} {v:.4f} s" for k, v in s["first_event_times"].items() if k != "run_end"
    )
    if firsts:
        click.echo(f"     first events: {firsts}")


# ----------------------------------------------------------------------------- mc, replay
# `mc` and `replay` (issue 4, Monte Carlo). posttraj.montecarlo is imported inside them.
# Exit codes of `mc`: 0 complete (failed runs are data, counted in samples.parquet),
# 1 deck or campaign-folder problem (another campaign's folder, locked), 3 the
# --scheduler address is unusable, 130 interrupted (Ctrl-C: the message says how to resume).
EXIT_INTERRUPTED = 130


def _parse_trajectories(text: str):
    """``--trajectories all|worst:K[:METRIC]|ids:1,2,5|none`` -> OutputPolicy kwargs."""
    text = text.strip()
    kind, _, arg = text.partition(":")
    if kind == "none" and not arg:
        return {"full": "none"}
    if kind == "all" and not arg:
        return {"full": "all"}
    if kind == "worst":
        k, _, metric = arg.partition(":")
        if k.isdigit() and int(k) > 0:
            return {"full": "worst", "worst_k": int(k), "worst_metric": metric}
    if kind == "ids" and arg:
        try:
            ids = frozenset(int(x) for x in arg.split(",") if x.strip())
        except ValueError:
            ids = frozenset()
        if ids and min(ids) >= 0:
            return {"full": "ids", "full_ids": ids}
    raise click.BadParameter(
        f"{text!r}: use all, none, worst:K (e.g. worst:10, worst:5:lander.final_speed) "
        "or ids:I,J,... (e.g. ids:0,7,42)",
        param_hint="--trajectories",
    )


def _repeat_options(until, until_step, verify_k, batch_size, no_report) -> list[str]:
    """The options a resumed campaign must repeat to finish the same way (the stopping
    rule, the dt verification, the batching and the report choice)."""
    out = []
    if until:
        out += ["--until", until]
        if until_step != 100:
            out += ["--until-step", str(until_step)]
    if verify_k:
        out += ["--verify-dt", str(verify_k)]
    if batch_size is not None:
        out += ["--batch-size", str(batch_size)]
    if no_report:
        out.append("--no-report")
    return out


def _resume_command(deck, n, seed, outdir, overrides, extra) -> str:
    import shlex

    cmd = ["posttraj", "mc", str(deck), "-n", str(n), "--seed", str(seed), "-o", str(outdir)]
    for o in overrides:
        cmd += ["--set", o]
    return shlex.join(cmd + list(extra))


@main.command()
@click.argument("deck", type=click.Path())
@click.option(
    "-n", "n", type=int, default=None, help="Number of runs (default: the deck's $montecarlo n)."
)
@click.option(
    "--seed",
    type=click.IntRange(min=0, max=2**63 - 1),
    default=None,
    help="Root seed (default: the deck's $montecarlo seed).",
)
@click.option(
    "--workers",
    type=click.IntRange(min=1),
    default=None,
    help="Local worker processes (default: the cores).",
)
@click.option(
    "--scheduler",
    default=None,
    metavar="ADDRESS",
    help="Send the runs to a dask.distributed scheduler, e.g. tcp://host:8786 "
    "(an unusable address exits 3 within about twice --scheduler-timeout).",
)
@click.option(
    "--scheduler-timeout",
    type=float,
    default=10.0,
    show_default=True,
    help="Seconds to wait for the scheduler's TCP connect and then its dask handshake.",
)
@click.option(
    "-o",
    "--outdir",
    type=click.Path(),
    default=None,
    help="Output folder (default: outputs/<deck name>-mc).",
)
@click.option(
    "--resume/--no-resume",
    default=True,
    show_default=True,
    help="Finish a campaign already in OUTDIR (runs with a row and intact files are "
    "skipped, broken ones rerun); --no-resume refuses a folder that holds one.",
)
@click.option(
    "--trajectories",
    "trajectories",
    default="none",
    show_default=True,
    metavar="all|worst:K|ids:I,J|none",
    help="Which runs also keep the full-resolution trajectory (runs/run_id=<i>/full.parquet); "
    "every run keeps a coarse one (see --coarse-dt).",
)
@click.option(
    "--coarse-dt",
    type=float,
    default=0.1,
    show_default=True,
    help="Grid of each run's coarse trajectory [s] (0: every output row, float64).",
)
@click.option(
    "--no-trajectories",
    is_flag=True,
    help="Write samples.parquet only: no per-run trajectory files at all.",
)
@click.option(
    "--set",
    "overrides",
    multiple=True,
    metavar="PATH=VALUE",
    help="Override a deck value (SI) before dispersing, e.g. --set run.t_max=5; repeatable.",
)
@click.option(
    "--batch-size",
    type=click.IntRange(min=1),
    default=None,
    help="Runs per task (default: about 10 tasks per worker).",
)
@click.option("--no-report", is_flag=True, help="Skip the report (tables, plots, report.html).")
@click.option(
    "--verify-dt",
    "verify_k",
    type=click.IntRange(min=0),
    default=0,
    metavar="K",
    help="Rerun K sampled runs (spread over the campaign) at dt and dt/2 and report the "
    "worst peak change and Richardson error estimate (verify_dt.json).",
)
@click.option(
    "--until",
    "until",
    default=None,
    metavar="METRIC:pQ:TOL",
    help="Run blocks of --until-step runs until the 95 % bootstrap interval of percentile Q "
    "of METRIC has a half-width below TOL (N% of the estimate, or SI units), or -n runs "
    "are done; e.g. single_riser.peak_tension:p99.865:1%.",
)
@click.option(
    "--until-step",
    type=click.IntRange(min=2),
    default=100,
    show_default=True,
    help="Runs per block between two checks of --until.",
)
def mc(
    deck,
    n,
    seed,
    workers,
    scheduler,
    scheduler_timeout,
    outdir,
    resume,
    trajectories,
    coarse_dt,
    no_trajectories,
    overrides,
    batch_size,
    no_report,
    verify_k,
    until,
    until_step,
) -> None:
    """Run a Monte Carlo campaign of DECK's dispersions (reproducible, resumable).

    Exit codes: 0 complete, 1 deck or folder problem, 3 unusable --scheduler,
    130 interrupted (the message gives the command that resumes).
    """
    import sys

    from posttraj.deck.errors import DeckError
    from posttraj.montecarlo.campaign import Campaign, CampaignError, OutputPolicy
    from posttraj.montecarlo.progress import Progress
    from posttraj.montecarlo.scheduler import Scheduler

    if workers is not None and scheduler:
        raise click.UsageError("give --workers or --scheduler, not both")
    if coarse_dt < 0 or coarse_dt != coarse_dt:
        raise click.BadParameter(f"{coarse_dt}: must be >= 0 s", param_hint="--coarse-dt")
    if scheduler and not 0 < scheduler_timeout < float("inf"):
        raise click.BadParameter(
            f"{scheduler_timeout}: must be a number of seconds > 0",
            param_hint="--scheduler-timeout",
        )
    policy = OutputPolicy(
        coarse=not no_trajectories, coarse_dt=coarse_dt, **_parse_trajectories(trajectories)
    )
    rule = None
    if until:
        from posttraj.montecarlo.stats import parse_until

        try:
            rule = parse_until(until)
        except ValueError as exc:
            click.echo(f"error: {exc}", err=True)
            sys.exit(1)
    if outdir is not None and _not_a_folder(Path(outdir)):
        click.echo(f"error: {_not_a_folder(Path(outdir))}", err=True)
        sys.exit(1)
    compile_notice()
    try:
        camp = Campaign.prepare(deck, n, seed, outdir, overrides=overrides, outputs=policy)
    except DeckError as exc:
        click.echo(exc.format(), err=True)
        sys.exit(1)
    except CampaignError as exc:
        click.echo(f"error: {exc}", err=True)
        sys.exit(1)
    from posttraj.deck.dispersions import dispersion_warnings

    for located in camp.spec.warnings:  # implausible deck values, at their FILE:LINE:COL
        click.echo(f"warning: {located.format()}", err=True)
    for warning in dispersion_warnings(camp.spec.run, camp.plan.dispersions, camp.n):
        click.echo(f"warning: {warning}", err=True)
    try:
        if rule is not None:
            from posttraj.montecarlo.until import check_rule_plan

            check_rule_plan(camp, until_step)  # before the folder is touched
        if rule is not None or camp.plan.outputs.worst_metric:
            camp.check_metric_names(rule)  # simulates the nominal run
    except CampaignError as exc:
        click.echo(f"error: {exc}", err=True)
        sys.exit(1)
    extra = []
    if trajectories != "none":
        extra += ["--trajectories", trajectories]
    if coarse_dt != 0.1:
        extra += ["--coarse-dt", repr(coarse_dt)]
    if no_trajectories:
        extra.append("--no-trajectories")
    if scheduler:
        extra += ["--scheduler", scheduler]
    elif workers:
        extra += ["--workers", str(workers)]
    extra += _repeat_options(until, until_step, verify_k, batch_size, no_report)
    resume_cmd = _resume_command(deck, camp.n, camp.seed, camp.outdir, overrides, extra)
    executor = client = None
    try:
        if scheduler:
            from posttraj.montecarlo.cluster import EXIT_SCHEDULER, SchedulerError, connect

            try:
                client = connect(scheduler, scheduler_timeout)
            except SchedulerError as exc:
                click.echo(f"error: {exc}", err=True)
                sys.exit(EXIT_SCHEDULER)
            executor = client.get_executor(pure=False)
            workers = max(1, sum(client.nthreads().values()))
            from posttraj.montecarlo.worker import warm

            client.run(warm, camp.plan)  # every worker loads the engine before its first task
        with (
            camp.open(resume=resume, command=resume_cmd),
            Scheduler(None, executor, workers) as sched,
            Progress("mc") as bar,
        ):
            if camp.todo():
                sched.prestart(camp.plan)  # the workers load the engine during the nominal
            if camp.todo() or not (camp.outdir / "nominal" / "trajectory.parquet").exists():
                camp.run_nominal()
            if rule is not None:
                from posttraj.montecarlo.until import describe_check, until_loop

                until_loop(
                    camp, sched, rule, until_step, batch_size=batch_size, progress=bar,
                    on_check=lambda c: click.echo(describe_check(rule, c), err=True),
                )  # fmt: skip
            else:
                camp.run(None, sched, batch_size=batch_size, progress=bar)
            result = camp.finish()
    except CampaignError as exc:
        click.echo(f"error: {exc}", err=True)
        sys.exit(1)
    except KeyboardInterrupt:
        safe = len(camp.done)
        click.echo(
            f"\ninterrupted: {safe} of {camp.n} runs are safe in {camp.outdir} "
            f"(rows and files written; the runs in flight are lost).\n"
            f"resume with:\n  {resume_cmd}",
            err=True,
        )
        sys.exit(EXIT_INTERRUPTED)
    finally:
        if client is not None:
            client.close()
    counts = ", ".join(f"{v} {k}" for k, v in sorted(result.counts.items()))
    click.echo(
        f"{result.outdir}: {result.n} runs ({counts}); ran {result.ran}, skipped {result.skipped}"
        + (f", retried {len(result.retried)} after a worker died" if result.retried else "")
        + f"; {result.wall_s:.1f} s (warm-up {result.warmup_s:.1f} s)"
    )
    for rid, why in sorted(result.repaired.items()):
        click.echo(f"  reran run {rid}: {why}", err=True)
    beyond = camp.ids_beyond()
    if beyond:
        shown = ", ".join(map(str, beyond[:10])) + (", ..." if len(beyond) > 10 else "")
        click.echo(
            f"warning: --trajectories ids: no full trajectory kept for run ids {shown}: the "
            f"campaign has {result.n} runs (ids 0..{result.n - 1}); extending it to -n "
            f"{beyond[-1] + 1} or more with the same option keeps them",
            err=True,
        )
    if not no_report:
        _report(result.outdir, rule.metric if rule else None)
    if verify_k > 0:
        _mc_verify_dt(result.outdir, result.n, verify_k)


def _report(outdir, until_metric: str | None = None) -> None:
    """Write the campaign report and print its percentile table and files."""
    from posttraj.montecarlo.progress import print_percentiles
    from posttraj.montecarlo.report import write_report

    if until_metric is None:  # a campaign run with --until: plot that metric's convergence
        from posttraj.io.campaign import read_manifest

        until_metric = ((read_manifest(outdir) or {}).get("until") or {}).get("metric")
    rep = write_report(outdir, until_metric=until_metric)
    print_percentiles(rep["percentiles"], title=f"percentiles over {rep['over']}")
    for p in rep["plots"]:
        click.echo(f"wrote {p}")
    if rep["html"]:
        click.echo(f"wrote {rep['html']}")


@main.command()
@click.argument("outdir", type=click.Path(exists=True, file_okay=False))
def report(outdir) -> None:
    """Write OUTDIR/report.html (one self-contained file) and the tables and plots of a
    Monte Carlo campaign folder."""
    import sys
    from pathlib import Path

    if not (Path(outdir) / "samples.parquet").exists() and not (Path(outdir) / "samples").is_dir():
        click.echo(f"error: {outdir} holds no Monte Carlo campaign (no samples.parquet)", err=True)
        sys.exit(1)
    _report(outdir)


def _mc_verify_dt(outdir, n: int, k: int) -> None:
    """Step-size verification of K campaign runs (ids spread evenly over 0..n-1): each is
    replayed (``montecarlo.replay.replay``) and rerun at dt/2 (``posttraj.verify``); the
    worst peak is printed and every run's figures written to OUTDIR/verify_dt.json."""
    import json
    from pathlib import Path

    import numpy as np

    from posttraj.io.results import atomic_write_text
    from posttraj.montecarlo import replay as mcc
    from posttraj.verify import verify_dt

    ids = sorted({int(i) for i in np.linspace(0, n - 1, min(k, n))})
    runs: dict[str, dict] = {}
    for i in ids:
        _, traj, run = mcc.replay(outdir, i)
        if traj is None or run is None or not traj.status.ok:
            runs[str(i)] = {"status": traj.status.name if traj is not None else "NOT_RUN"}
            continue
        runs[str(i)] = verify_dt(run, traj)
    rated = [(i, v["worst"]) for i, v in runs.items() if v.get("worst")]
    out: dict[str, Any] = {"run_ids": ids, "runs": runs}
    if rated:
        worst_id, w = max(rated, key=lambda iv: iv[1]["error_estimate_rel"])
        out["worst"] = {"run_id": int(worst_id), **w}
        click.echo(
            f"verify-dt over {len(ids)} runs: worst {w['name']} of run {worst_id}: "
            f"{w['peak']:.6g} at dt, {w['peak_half_dt']:.6g} at dt/2 "
            f"({100 * w['change_rel']:+.3f} %), error estimate {100 * w['error_estimate_rel']:.3f} %"
        )
    bad = [i for i, v in runs.items() if not v.get("worst")]
    if bad:
        click.echo(f"verify-dt: no comparison for runs {', '.join(bad)} (failed or empty)")
    atomic_write_text(Path(outdir) / "verify_dt.json", json.dumps(out, indent=1))


@main.command()
@click.argument("outdir", type=click.Path())
@click.argument("run_id", type=int)
@click.option(
    "--write-deck",
    "deck_file",
    type=click.Path(dir_okay=False),
    default=None,
    help="Write the run as a deck, its dispersed values filled in.",
)
@click.option(
    "-o",
    "--outdir",
    "out",
    type=click.Path(),
    default=None,
    help="Write the rerun's products (trajectory, events, summary, plots) here.",
)
@click.option(
    "--overwrite",
    is_flag=True,
    help="Replace an -o folder that holds something else than this run's earlier replay.",
)
def replay(outdir, run_id, deck_file, out, overwrite) -> None:
    """Rerun RUN_ID of the campaign in OUTDIR alone and check it equals the campaign's run.

    Exit codes: 0 identical (or nothing stored to compare), 1 different, a stored file
    missing or damaged, or not a campaign folder.
    """
    import sys

    from posttraj.deck.errors import DeckError
    from posttraj.montecarlo import replay as mcr
    from posttraj.montecarlo.campaign import CampaignError

    if not Path(outdir).is_dir():  # exit 1, as any folder that is not a campaign's
        what = "does not exist" if not Path(outdir).exists() else "is not a folder"
        click.echo(f"error: {outdir} {what}: not a Monte Carlo campaign folder", err=True)
        sys.exit(1)
    key = {"campaign": str(Path(outdir).resolve()), "run_id": int(run_id)}
    if out:
        problem = _replay_outdir_problem(Path(out), Path(outdir), key, overwrite)
        if problem:
            click.echo(f"error: {problem}", err=True)
            sys.exit(1)
    try:
        plan = mcr.load_plan(outdir)
        row, traj, run = mcr.replay(outdir, run_id)
    except DeckError as exc:
        click.echo(exc.format(), err=True)
        sys.exit(1)
    except CampaignError as exc:
        click.echo(f"error: {exc}", err=True)
        sys.exit(1)
    click.echo(
        f"run {run_id}: {row['status']}" + (f" ({row['reason']})" if row.get("reason") else "")
    )
    cmp = mcr.compare(outdir, run_id, row, traj, plan)
    if not cmp.has_row:
        click.echo("the campaign has no row for this run yet: nothing to compare")
    for p in cmp.file_problems:
        click.echo(f"stored file problem: {p}", err=True)
    if cmp.differences:
        click.echo("DIFFERS from the campaign:", err=True)
        for p in cmp.differences[:20]:
            click.echo(f"  {p}", err=True)
    if cmp.identical:
        click.echo(f"identical to the campaign's {' and '.join(cmp.matched)} (bit for bit)")
    elif cmp.has_row and not cmp.differences:
        click.echo(
            f"the replay equals the campaign's {' and '.join(cmp.matched)}, but stored files "
            "are missing or damaged: rerun the campaign command to repair them",
            err=True,
        )
    if deck_file and run is not None:
        from posttraj.deck.writer import runspec_to_deck
        from posttraj.io.results import atomic_write_text

        header = (
            f"run {run_id} of the Monte Carlo campaign {outdir} (seed {plan.seed}, n {plan.n});\n"
            "dispersed values filled in:\n"
            + "\n".join(f"  {k[6:]} = {v!r}" for k, v in row.items() if k.startswith("input."))
        )
        atomic_write_text(deck_file, runspec_to_deck(run, header=header))
        click.echo(f"wrote {deck_file}")
    if out and traj is not None:
        from posttraj.batch import staged_folder
        from posttraj.io.results import write_run

        try:
            with staged_folder(Path(out)) as stage:  # replaces the folder as a whole
                write_run(
                    stage,
                    traj,
                    deck_sha256=plan.deck_sha256,
                    seed=plan.seed,
                    extra={"replay_of": key},
                )
        except OSError as exc:
            click.echo(f"error: cannot write {out}: {_not_a_folder(Path(out)) or exc}", err=True)
            sys.exit(1)
        click.echo(f"wrote {out}")
    if cmp.has_row and not cmp.identical:
        sys.exit(1)


def _write_problem(file: str, exc: OSError) -> str:
    """Why writing ``file`` failed: a parent that is a file, or the OS error."""
    return _not_a_folder(Path(file).parent) or exc.strerror or str(exc)


def _not_a_folder(path: Path) -> str | None:
    from posttraj.batch import not_a_folder

    return not_a_folder(path)


def _replay_outdir_problem(out: Path, campaign: Path, key: dict, overwrite: bool) -> str | None:
    """Why ``replay -o out`` must not write there, or None.  The folder is replaced as a
    whole, so it may not be the campaign's folder or hold it (whatever --overwrite says),
    and, like ``posttraj run``, it may hold only this run's earlier replay unless
    --overwrite (it once kept another deck's run beside the replay's files)."""
    import json

    from posttraj.batch import folder_owner, foreign_files, never_replace

    o, c = out.resolve(), campaign.resolve()
    if o == c or c.is_relative_to(o):
        return f"-o {out} is or holds the campaign folder {campaign}: choose another folder"
    if not o.exists():
        return None
    if not o.is_dir():
        return f"{out} exists and is not a folder"
    problem = never_replace(out)
    if problem:
        return problem
    if not any(o.iterdir()):
        return None
    if folder_owner(o) is None:
        return (
            f"{out} holds files that are not a posttraj run ({foreign_files(o)}): a run "
            "folder is replaced as a whole, so posttraj does not write there, --overwrite "
            "or not; choose another folder with -o"
        )
    if overwrite:
        return None
    try:
        summary = json.loads((o / "summary.json").read_text())
    except (OSError, ValueError):
        summary = None
    if isinstance(summary, dict) and summary.get("replay_of") == key:
        return None  # this run's earlier replay: replaced as a whole
    if isinstance(summary, dict) and summary.get("replay_of"):
        rec = summary["replay_of"]
        what = f"the replay of run {rec.get('run_id')} of {rec.get('campaign')}"
    elif isinstance(summary, dict) and summary.get("deck_path"):
        what = f"the results of {summary['deck_path']}"
    else:
        what = "files that are not this run's replay"
    return (
        f"{out} holds {what}; a run folder holds one run: give --overwrite to replace it, "
        "or choose another folder with -o"
    )


if __name__ == "__main__":
    main()
