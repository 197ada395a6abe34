"""Command line: ``posttraj run|check|mc|replay|view|export``.

Heavy libraries are imported inside the commands so that ``posttraj --help`` is fast.
"""

from __future__ import annotations

import click


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="posttraj")
def main() -> None:
    """posttraj: batch multibody parachute trajectories (POST II style)."""


# ----------------------------------------------------------------------------- viewer
# `view` and `export` (issue 5). The viewer package is imported inside the commands.
@main.command()
@click.argument("outdir", type=click.Path(exists=True, file_okay=False))
@click.option("--host", default="127.0.0.1", show_default=True,
              help="Address to bind; 0.0.0.0 exposes the viewer to the network.")
@click.option("--port", default=8080, show_default=True, type=int,
              help="Port; if busy the next free one is used (0: any free port).")
@click.option("--run", "run", default=None,
              help="Monte Carlo run id to show first, or 'worst' (largest peak tension).")
def view(outdir: str, host: str, port: int, run: str | None) -> None:
    """Open a run or Monte Carlo folder in the browser viewer (viser)."""
    import time

    from viewer.source import WORST
    from viewer.viser_app import serve

    choice = WORST if run in (None, "worst") else run
    try:
        app = serve(outdir, host=host, port=port, run=choice)
    except (FileNotFoundError, ValueError) as exc:
        raise click.ClickException(str(exc)) from exc
    except OSError as exc:
        raise click.ClickException(f"cannot listen on {host}:{port}: {exc}") from exc
    if port and app.port != port:
        click.echo(f"port {port} is busy; using {app.port}", err=True)
    click.echo(f"posttraj viewer: {app.url}  (Ctrl-C to stop)")
    try:
        while True:
            time.sleep(0.5)
    except KeyboardInterrupt:
        pass
    finally:
        app.stop()


@main.command()
@click.argument("outdir", type=click.Path(exists=True, file_okay=False))
@click.option("--rrd", "rrd", type=click.Path(dir_okay=False), default=None,
              help="Write a rerun recording (needs rerun-sdk: pip install posttraj[rerun]).")
@click.option("--viser", "viser_file", type=click.Path(dir_okay=False), default=None,
              help="Write a .viser playback (plus the client's index.html next to it).")
@click.option("--run", "run", default=None,
              help="Monte Carlo run id to export, or 'worst' (largest peak tension).")
def export(outdir: str, rrd: str | None, viser_file: str | None, run: str | None) -> None:
    """Export a run for offline viewing: a rerun .rrd and/or a static .viser playback."""
    import sys

    if not rrd and not viser_file:
        raise click.UsageError("give --rrd FILE and/or --viser FILE")
    from viewer.source import WORST

    choice = WORST if run in (None, "worst") else run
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
        click.echo(f"wrote {path}  (open with: rerun {path})")
    if viser_file:
        from viewer.viser_app import export_viser

        try:
            path = export_viser(outdir, viser_file, run=choice)
        except (FileNotFoundError, ValueError) as exc:
            raise click.ClickException(str(exc)) from exc
        click.echo(f"wrote {path}; play it with: python -m http.server -b 127.0.0.1 -d "
                   f"{path.parent} 8000  then open "
                   f"http://127.0.0.1:8000/index.html?playbackPath=/{path.name}")


# ----------------------------------------------------------------------------- check
# `check` (issue 3, deck language): validate decks without running them.
@main.command()
@click.argument("decks", nargs=-1, required=True, type=click.Path())
@click.option("--set", "overrides", multiple=True, metavar="PATH=VALUE",
              help="Override a deck value (SI), e.g. --set parachute.cd=0.5; repeatable.")
@click.option("--allow-path", "allow_paths", multiple=True, type=click.Path(),
              help="Let tables name files under this path outside the deck's folder.")
def check(decks: tuple[str, ...], overrides: tuple[str, ...], allow_paths: tuple[str, ...]) -> None:
    """Validate DECKS (files or folders of *.deck); print problems and exit 1 if any."""
    import sys
    from pathlib import Path

    from posttraj.deck.errors import DeckError
    from posttraj.deck.load import load_deck

    files: list[Path] = []
    for name in decks:
        p = Path(name)
        files.extend(sorted(p.glob("*.deck")) if p.is_dir() else [p])
    failed = 0
    for path in files:
        try:
            deck = load_deck(path, overrides=overrides, allow_outside_paths=allow_paths)
        except DeckError as exc:
            failed += 1
            click.echo(exc.format(), err=True)
            continue
        system = deck.run.system
        count = lambda n, word: f"{n} {word}{'' if n == 1 else 's'}"  # noqa: E731
        parts = [count(len(system.bodies), "body").replace("bodys", "bodies"),
                 count(len(system.lines), "line"), count(len(system.confluences), "confluence"),
                 count(len(deck.run.phases), "phase")]
        if deck.dispersions:
            parts.append(count(len(deck.dispersions), "dispersion"))
        click.echo(f"OK {path}: {', '.join(parts)}; sha256 {deck.sha256[:12]}")
    if failed:
        sys.exit(1)


# ----------------------------------------------------------------------------- run
@main.command()
@click.argument("decks", nargs=-1, required=True, type=click.Path())
@click.option("-o", "--outdir", type=click.Path(file_okay=False), default=None,
              help="Output folder (default outputs/<deck name>/); with several decks, "
                   "each goes to OUTDIR/<deck name>/.")
@click.option("--set", "overrides", multiple=True, metavar="PATH=VALUE",
              help="Override a deck value (SI), e.g. --set parachute.cd=0.5; repeatable.")
@click.option("--allow-path", "allow_paths", multiple=True, type=click.Path(),
              help="Let tables name files under this path outside the deck's folder.")
@click.option("--no-plots", is_flag=True, help="Skip the PNG plots.")
@click.option("--rerun", "to_rerun", is_flag=True,
              help="Also stream the run to a rerun viewer (needs posttraj[rerun]).")
def run(decks, outdir, overrides, allow_paths, no_plots, to_rerun) -> None:
    """Run DECKS (files or folders of *.deck) and write their results."""
    import sys
    from pathlib import Path

    from posttraj.batch import run_deck
    from posttraj.deck.errors import DeckError

    files: list[Path] = []
    for name in decks:
        p = Path(name)
        files.extend(sorted(p.glob("*.deck")) if p.is_dir() else [p])
    on_traj = None
    if to_rerun:
        try:
            import rerun  # noqa: F401
        except ImportError:
            click.echo("rerun-sdk is not installed: pip install posttraj[rerun]", err=True)
            sys.exit(1)
        from viewer.rerun_app import stream_trajectory

        on_traj = stream_trajectory
    bad_deck = failed = 0
    for path in files:
        out = None
        if outdir:
            out = Path(outdir) / path.stem if len(files) > 1 else Path(outdir)
        try:
            res = run_deck(path, out, overrides, allow_paths, plots=not no_plots, on_trajectory=on_traj)
        except DeckError as exc:
            bad_deck += 1
            click.echo(exc.format(), err=True)
            continue
        s = res.summary
        ok = s["status"] == "COMPLETED"
        failed += not ok
        peak = max(s["lines"].items(), key=lambda kv: kv[1]["peak_tension"], default=None)
        bodies = s["bodies"]
        last = list(bodies)[-1] if bodies else None
        parts = [f"{'OK  ' if ok else 'FAIL'} {path.name}", f"t={s['t_final']:.3f} s"]
        if peak:
            parts.append(f"peak {peak[0]} {peak[1]['peak_tension']:.1f} N at {peak[1]['peak_tension_time']:.3f} s")
        if last:
            parts.append(f"{last} h={bodies[last]['final_altitude']:.1f} m V={bodies[last]['final_speed']:.2f} m/s")
        parts.append(f"{s['solver']['steps']} steps, {s['solver']['wall_time_s']:.3f} s")
        click.echo("  ".join(parts))
        if len(files) == 1:
            _print_run_table(s)
        if not ok:
            click.echo(f"     {s['status']}: {s['reason']} (partial results written)", err=True)
        click.echo(f"     results: {res.outdir}/")
    if bad_deck:
        sys.exit(1)
    if failed:
        sys.exit(2)


def _print_run_table(s: dict) -> None:
    """Per-line table: peak tension, its time, final tension; and event times."""
    click.echo(f"     {'line':16s} {'peak [N]':>12s} {'at [s]':>9s} {'final [N]':>11s}")
    for name, rec in s["lines"].items():
        click.echo(f"     {name:16s} {rec['peak_tension']:12.1f} {rec['peak_tension_time']:9.3f} {rec['final_tension']:11.1f}")
    firsts = ", ".join(f"{k} {v:.4f} s" for k, v in s["first_event_times"].items() if k != "run_end")
    if firsts:
        click.echo(f"     first events: {firsts}")
