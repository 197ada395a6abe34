"""Run decks in batch: load, simulate, write products.  Used by ``posttraj run``.

A run folder holds one run. It is assembled in a temporary sibling folder and swapped
in at the end, so a folder never mixes the products of two runs and a killed run
leaves the previous results intact. The folder holds the *effective* deck (the deck
with every ``--set`` override applied, which reproduces the run bit for bit) and the
table files the deck reads, at the relative paths the deck names them by.
"""

from __future__ import annotations

import dataclasses
import glob
import hashlib
import os
import shutil
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from posttraj.executive.result import Trajectory


class OutputFolderError(Exception):
    """The output folder cannot take this run (it holds another deck's results)."""


@dataclass(frozen=True)
class DeckRun:
    deck: Path
    outdir: Path
    summary: dict
    trajectory: Trajectory
    wall_s: float
    dispersions: int = 0  # the deck's $dispersion groups (posttraj run runs the nominal)


def safe_stem(deck_path) -> str:
    """A folder name for a deck: its file stem, or ``deck`` when the stem is empty or
    names a folder (``...deck`` has the stem ``..``)."""
    stem = Path(deck_path).stem
    return stem if stem.strip(".") and os.sep not in stem else "deck"


def default_outdir(deck_path, root="outputs") -> Path:
    return Path(root) / safe_stem(deck_path)


def run_outdirs(files, outdir) -> list[Path | None]:
    """The output folder of each deck of one ``posttraj run``: ``outdir`` for one deck,
    ``outdir/<stem>`` for several (``outdir/<parent>-<stem>`` where stems collide), or
    None (the default ``outputs/<stem>``). Raises ``OutputFolderError`` when two decks
    would still share a folder."""
    files = [Path(f) for f in files]
    if len(files) == 1:
        return [Path(outdir) if outdir else None]
    root = Path(outdir) if outdir else Path("outputs")
    stems = [safe_stem(f) for f in files]
    names = [
        f"{safe_stem(f.resolve().parent) if f.resolve().parent.name else 'root'}-{s}"
        if stems.count(s) > 1
        else s
        for f, s in zip(files, stems, strict=True)
    ]
    seen: dict[str, Path] = {}
    for f, name in zip(files, names, strict=True):
        if name in seen and seen[name].resolve() != f.resolve():
            raise OutputFolderError(
                f"{seen[name]} and {f} would both write {root / name}; run them separately"
            )
        seen[name] = f
    return [root / n for n in names]


def run_deck(
    deck_path,
    outdir=None,
    overrides=(),
    allow_outside_paths=(),
    plots=True,
    on_chunk=None,
    overwrite=False,
    strict=False,
    verify_dt=False,
) -> DeckRun:
    """Load and run one deck; write its products; return what happened.

    Raises ``DeckError`` for a bad deck and ``OutputFolderError`` when ``outdir`` holds
    another deck's results (or files posttraj did not write) and ``overwrite`` is false;
    a run that fails physically is written (marked partial) and reported in
    ``summary['status']``.  ``on_chunk`` is passed to ``simulate`` (live viewers get each
    block of rows as it is computed).  ``verify_dt`` (or the deck's ``$run verify_dt``)
    reruns the deck at half its steps and adds each peak's change and Richardson error
    estimate to the summary (``summary['verify_dt']``, see ``posttraj.verify``).
    """
    from posttraj.deck.load import load_deck
    from posttraj.executive.run import simulate

    t0 = time.perf_counter()
    deck = load_deck(deck_path, overrides=overrides, allow_outside_paths=allow_outside_paths)
    outdir = Path(outdir) if outdir else default_outdir(deck_path)
    check_outdir(outdir, deck_path, overwrite, keep=[path for _, path in deck.tables])
    run = dataclasses.replace(deck.run, strict=True) if strict else deck.run
    traj = simulate(run, on_chunk=on_chunk)
    if deck.warnings:  # implausible deck values (check's warnings): not a clean OK either
        said = tuple(f"{w.file}:{w.line}:{w.col}: {w.message}" for w in deck.warnings)
        traj = dataclasses.replace(traj, warnings=(*said, *traj.warnings))
    extra = {}
    if verify_dt or deck.run.verify_dt:
        from posttraj.verify import verify_dt as _verify

        extra["verify_dt"] = _verify(run, traj, simulate)
        from posttraj.verify import unresolved_warning

        unresolved = unresolved_warning(extra["verify_dt"])
        if unresolved:  # a peak the step does not resolve: WARN, not a clean OK
            traj = dataclasses.replace(traj, warnings=(*traj.warnings, unresolved))
    try:
        with staged_folder(outdir) as stage:
            summary = write_products(stage, deck, deck_path, overrides, traj, plots, t0, extra)
    except OSError as exc:  # a parent that is a file, a read-only or full disk, ...
        raise OutputFolderError(
            f"cannot write the results to {outdir}: {_why(exc, outdir)}"
        ) from exc
    return DeckRun(
        Path(deck_path), outdir, summary, traj, time.perf_counter() - t0, len(deck.dispersions)
    )


def _outside_tables(deck) -> list[str]:
    """Table names of ``deck`` that leave its folder (``../x.csv``, absolute; read with
    ``--allow-path``): a run folder cannot hold them at those names."""
    return [n for n, _ in deck.tables if Path(n).is_absolute() or ".." in Path(n).parts]


def effective_deck_text(deck, overrides) -> str:
    """The deck as run: its own text when there are no overrides and every table it reads
    lies in its folder, else a deck written from the validated model (every value SI,
    tables inline) headed by the overrides and the tables written inline. A table from
    outside the folder (``--allow-path``) is not copied, so the deck's own text would not
    run from the run folder (it named '../x.csv' relative to the wrong place)."""
    outside = _outside_tables(deck)
    if not overrides and not outside:
        return deck.text
    from posttraj.deck.writer import runspec_to_deck

    header = f"effective deck of {Path(deck.source).name} (sha256 {deck.sha256})"
    if overrides:
        header += "\nwith overrides: " + ", ".join(overrides)
    if outside:
        header += "\ntables from outside the deck's folder, written inline: " + ", ".join(outside)
    return runspec_to_deck(deck.run, deck.dispersions, deck.montecarlo, header=header)


def copy_tables(deck, folder: Path) -> list[str]:
    """Copy the table files ``deck`` read into ``folder`` at the relative names the deck
    uses; names that leave the folder (``../x.csv``, absolute) are skipped. Returns the
    names copied."""
    from posttraj.io.atomic import write_bytes

    copied = []
    outside = set(_outside_tables(deck))
    for name, resolved in deck.tables:
        if name in outside:  # written inline in the effective deck instead
            continue
        rel = Path(name)
        write_bytes(folder / rel, Path(resolved).read_bytes())
        copied.append(name)
    return copied


def write_products(folder: Path, deck, deck_path, overrides, traj, plots, t0, extra=None) -> dict:
    """Every product of a run into ``folder``; returns the summary (``extra`` merged in)."""
    from posttraj.io.results import write_run

    text = effective_deck_text(deck, overrides)
    digest = hashlib.sha256(text.encode("utf-8")).hexdigest()
    tables = copy_tables(deck, folder)
    trace = {
        "deck_path": str(Path(deck_path).resolve()),
        "source_deck_sha256": deck.sha256,
        "overrides": list(overrides),
        "tables": tables,
    }
    return write_run(
        folder,
        traj,
        deck_text=text,
        deck_name=Path(deck_path).name if safe_stem(deck_path) != "deck" else "deck.deck",
        deck_sha256=digest,
        seed=deck.seed,
        plots=plots,
        extra={**(extra or {}), "wall_time_load_and_run_s": time.perf_counter() - t0},
        trace=trace,
    )


def never_replace(outdir: Path, keep=()) -> str | None:
    """Why ``outdir`` must not be replaced as a whole, ``--overwrite`` or not: it is, or
    holds, the working folder, or it holds a file of ``keep`` (the deck being run, the
    tables it reads). ``posttraj run deck -o . --overwrite`` deleted the working folder,
    the deck and the user's files in it included."""
    target = Path(outdir).resolve()
    cwd = Path.cwd().resolve()
    if target == cwd or target in cwd.parents:
        return (
            f"{outdir} is or holds the working folder {cwd}: a run folder is replaced as a "
            "whole, so it must be a folder of its own; choose one with -o"
        )
    for f in keep:
        if target in Path(f).resolve().parents:
            return f"{outdir} holds {f}, which this run reads: choose another folder with -o"
    return None


def folder_owner(outdir: Path) -> dict | None:
    """The summary.json of a posttraj run (or replay) folder, or None for any other
    folder (files posttraj did not write)."""
    import json

    try:
        summary = json.loads((Path(outdir) / "summary.json").read_text())
    except (OSError, ValueError):
        return None
    if isinstance(summary, dict) and (summary.get("deck_path") or summary.get("replay_of")):
        return summary
    return None


def foreign_files(outdir: Path, limit: int = 3) -> str:
    names = sorted(p.name for p in Path(outdir).iterdir())
    return ", ".join(names[:limit]) + (", ..." if len(names) > limit else "")


def check_outdir(outdir: Path, deck_path, overwrite: bool, keep=()) -> None:
    """Refuse an output folder that holds something other than this deck's earlier run:
    another deck's run unless ``overwrite``; files posttraj did not write, the working
    folder, or the deck and tables being run (``keep``) whatever ``overwrite`` says."""
    if not outdir.exists():
        return
    if not outdir.is_dir():
        raise OutputFolderError(f"{outdir} exists and is not a folder")
    problem = never_replace(outdir, (deck_path, *keep))
    if problem:
        raise OutputFolderError(problem)
    if not any(outdir.iterdir()):
        return
    summary = folder_owner(outdir)
    if summary is None:
        raise OutputFolderError(
            f"{outdir} holds files that are not a posttraj run ({foreign_files(outdir)}): "
            "a run folder is replaced as a whole, so posttraj does not write there, "
            "--overwrite or not; choose another folder with -o"
        )
    owner = summary.get("deck_path")
    if overwrite or owner == str(Path(deck_path).resolve()):
        return  # the same deck's earlier run (or --overwrite): replaced as a whole
    what = f"the results of {owner}" if owner else "the replay of a Monte Carlo run"
    raise OutputFolderError(
        f"{outdir} holds {what}; a run folder holds one run: give --overwrite to replace "
        "it, or choose another folder with -o"
    )


class staged_folder:
    """Context manager: a temporary folder beside ``target`` that replaces ``target`` as
    a whole on success (and is removed on failure).

    The hidden folders are named ``.<target>.<pid>.*`` (the stage) and
    ``.<target>.old.<pid>.*`` (the replaced run, for the instant of the swap).  A process
    killed by a signal that cannot be caught (SIGKILL) leaves them: the next stage for the
    same target removes those of processes no longer alive, and puts back a replaced run
    whose new one never arrived."""

    def __init__(self, target: Path):
        self.target = Path(target)

    def __enter__(self) -> Path:
        parent = self.target.resolve().parent
        parent.mkdir(parents=True, exist_ok=True)
        _clean_stale_stages(self.target.resolve())
        pid = os.getpid()
        self.stage = Path(tempfile.mkdtemp(prefix=f".{self.target.name}.{pid}.", dir=parent))
        os.chmod(self.stage, 0o777 & ~_umask())
        return self.stage

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:
            shutil.rmtree(self.stage, ignore_errors=True)
            return
        target = self.target.resolve()
        old = None
        if target.exists():
            prefix = f".{target.name}.old.{os.getpid()}."
            old = Path(tempfile.mkdtemp(prefix=prefix, dir=target.parent))
            os.replace(target, old / "run")
        os.replace(self.stage, target)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)


def _alive(pid: int) -> bool:
    """True if process ``pid`` exists (this user's or another's)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _clean_stale_stages(target: Path) -> None:
    """Remove the hidden stage folders of ``target`` (absolute) left by dead processes
    (:class:`staged_folder`); a replaced run among them goes back to ``target`` if
    ``target`` is missing (the process died between the two renames of the swap)."""
    head = f".{target.name}."
    for folder in sorted(target.parent.glob(f"{glob.escape(head)}*")):
        rest = folder.name[len(head) :].split(".")
        is_old = rest[0] == "old"
        if is_old:
            rest = rest[1:]
        if len(rest) != 2 or not rest[0].isdigit() or not folder.is_dir():
            continue  # not a stage of this naming (or another target's whose name has dots)
        if int(rest[0]) == os.getpid() or _alive(int(rest[0])):
            continue
        if is_old and (folder / "run").is_dir() and not target.exists():
            os.replace(folder / "run", target)
        shutil.rmtree(folder, ignore_errors=True)


def not_a_folder(path: Path) -> str | None:
    """Why ``path`` cannot be an output folder (it, or a parent, is a file), or None."""
    for up in (Path(path), *Path(path).parents):
        if up.exists() or up.is_symlink():
            return None if up.is_dir() else f"{up} is a file, not a folder"
    return None


def _why(exc: OSError, outdir: Path) -> str:
    """What stopped a write under ``outdir``: a file where a folder must be, or the error."""
    where = f" ({exc.filename})" if exc.filename else ""
    return not_a_folder(outdir) or f"{exc.strerror or exc}{where}"


def _umask() -> int:
    from posttraj.io.atomic import file_mode

    return 0o666 & ~file_mode()
