"""A seeded mutation fuzzer for decks (issue 9): used by tests/deck/test_fuzz.py and
benchmarks/fuzz_decks.py.  Imported as a plain module (tests/ is not a package).

Each mutant is one of the shipped decks with 1-3 edits: a character deleted, inserted
(including control characters, quotes, non-ASCII digits) or replaced, a number replaced
by an extreme one, a key replaced by another (unit suffixes, element indices), a line
deleted, duplicated or swapped, a name changed.  ``check`` is ``loads_deck`` in process;
accepted decks are run for at most ``RUN_SPAN`` s of simulated time.
"""

from __future__ import annotations

import dataclasses
import random
import re
import signal
import traceback
from dataclasses import dataclass, field
from pathlib import Path

from posttraj.deck.errors import DeckError
from posttraj.deck.load import loads_deck
from posttraj.executive.result import RunStatus
from posttraj.executive.run import simulate

DECKS = Path(__file__).resolve().parents[2] / "decks"
RUN_SPAN = 0.05  # s of simulated time per accepted deck
HANG_S = 60  # one check or run this long is a hang (a guard, not a speed test)

_NUMBERS = [
    "0",
    "0.0",
    "-0.0",
    "-1.0",
    "1e300",
    "-1e300",
    "1e-300",
    "5e-324",
    "1e15",
    "1d3",
    "100000*0.5",
    "3*",
    "1_000.0",
    "\u0661\u0662",
    ".5",
    "1.e3",
    "-60.0",
    "2",
    "1e-9",
    "99999999999999999999",
]
_KEYS = [
    "mass_kg",
    "altitude_m",
    "altitude_furlong",
    "altitude_deg",
    "k_N_per_m",
    "velocity_enu(3)",
    "velocity_enu(4)",
    "cp(1)",
    "inertia(2)",
    "set",
    "value_km",
    "t_start",
    "dt",
    "output_dt",
    "fill",
    "release",
    "end",
    "model",
    "omega",
    "j2",
    "scale",
]
_CHARS = list("$&/=,*'\"!().0123456789eEdD+-_ \n\t\rabcxyz") + [
    "\x00",
    "\x1b",
    "\x07",
    "\u202e",
    "\u00e9",
    "\u0663",
    "\ufeff",
]
_NUM_RE = re.compile(r"(?<![A-Za-z_])[+-]?(?:\d+\.?\d*|\.\d+)(?:[eEdD][+-]?\d+)?")
_KEY_RE = re.compile(r"\b([a-z_][a-z0-9_]*)\s*=")
_STR_RE = re.compile(r"'([^'\n]*)'")


def corpus() -> dict[str, str]:
    return {p.name: p.read_text() for p in sorted(DECKS.glob("*.deck"))}


def mutate(text: str, rng: random.Random) -> str:
    for _ in range(rng.choice((1, 1, 2, 3))):
        text = _one(text, rng)
    return text


def _one(text: str, rng: random.Random) -> str:
    op = rng.randrange(9)
    lines = text.split("\n")
    if op == 0 and text:  # delete a character
        i = rng.randrange(len(text))
        return text[:i] + text[i + 1 :]
    if op == 1:  # insert a character
        i = rng.randrange(len(text) + 1)
        return text[:i] + rng.choice(_CHARS) + text[i:]
    if op == 2:  # a number -> an extreme one
        nums = list(_NUM_RE.finditer(text))
        if nums:
            m = rng.choice(nums)
            return text[: m.start()] + rng.choice(_NUMBERS) + text[m.end() :]
    if op == 3:  # a key -> another
        keys = list(_KEY_RE.finditer(text))
        if keys:
            m = rng.choice(keys)
            return text[: m.start(1)] + rng.choice(_KEYS) + text[m.end(1) :]
    if op == 4 and len(lines) > 1:  # delete a line
        del lines[rng.randrange(len(lines))]
        return "\n".join(lines)
    if op == 5:  # duplicate a line
        i = rng.randrange(len(lines))
        lines.insert(i, lines[i])
        return "\n".join(lines)
    if op == 6 and len(lines) > 1:  # swap two lines
        i, j = rng.randrange(len(lines)), rng.randrange(len(lines))
        lines[i], lines[j] = lines[j], lines[i]
        return "\n".join(lines)
    if op == 7:  # a quoted name -> another (or a typo of it)
        strs = list(_STR_RE.finditer(text))
        if strs:
            m = rng.choice(strs)
            other = rng.choice(strs).group(1)
            new = other if rng.random() < 0.5 else other[:-1] + "x"
            return text[: m.start(1)] + new + text[m.end(1) :]
    # replace a number with a nearby value (keeps many decks valid: they reach run)
    nums = list(_NUM_RE.finditer(text))
    if not nums:
        return text
    m = rng.choice(nums)
    try:
        v = float(m.group().replace("d", "e").replace("D", "e"))
    except ValueError:
        return text
    return text[: m.start()] + repr(v * rng.choice((0.5, 0.9, 1.1, 2.0, -1.0))) + text[m.end() :]


class Hang(Exception):
    pass


def _alarm(signum, frame):
    raise Hang()


@dataclass
class Figures:
    tried: int = 0
    accepted: int = 0
    rejected: int = 0
    located: int = 0
    tracebacks: list[str] = field(default_factory=list)
    hangs: int = 0
    runs: int = 0
    runs_ok: int = 0
    runs_not_ok_explained: int = 0
    statuses: dict[str, int] = field(default_factory=dict)
    bad: list[str] = field(default_factory=list)  # unlocated rejections, unexplained runs

    def as_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["tracebacks"] = len(self.tracebacks)
        d["bad"] = len(self.bad)
        return d


def _located(p, source: str, text: str) -> bool:
    if not (p.file and p.line >= 1 and p.col >= 1 and p.message):
        return False
    if p.file == source and p.line > text.count("\n") + 1:
        return False
    shown = p.format()
    return all(c.isprintable() or c == "\n" for c in shown)


def _warm_up(decks: dict[str, str]) -> None:
    """Run each unmutated deck briefly, before any hang guard is armed: the first run of a
    process compiles the numba kernels (a minute or more on a loaded machine with a cold
    cache), and that compile time is not a hang of the deck being fuzzed."""
    for name, text in decks.items():
        try:
            run = loads_deck(text, source=name, base_dir=DECKS).run
            simulate(
                dataclasses.replace(run, t_max=min(run.t_max, run.initial.time + RUN_SPAN)),
                max_steps=200_000,
            )
        except Exception:  # noqa: BLE001 - a bundled deck's own failure is another test's
            pass


def fuzz(n: int, seed: int = 9, min_runs: int = 0, max_runs: int | None = None) -> Figures:
    """Check ``n`` mutants; run accepted ones (at least ``min_runs`` more mutants are
    drawn until that many ran, at most ``max_runs``)."""
    rng = random.Random(seed)
    decks = corpus()
    _warm_up(decks)
    names = sorted(decks)
    fig = Figures()
    old = signal.signal(signal.SIGALRM, _alarm) if hasattr(signal, "SIGALRM") else None
    try:
        while fig.tried < n or (fig.runs < min_runs and fig.tried < 20 * n):
            name = rng.choice(names)
            text = mutate(decks[name], rng)
            fig.tried += 1
            source = f"fuzz/{name}"
            _guard(HANG_S)
            try:
                deck = loads_deck(text, source=source, base_dir=DECKS)
            except DeckError as exc:
                fig.rejected += 1
                if exc.problems and all(_located(p, source, text) for p in exc.problems):
                    fig.located += 1
                else:
                    fig.bad.append(f"unlocated: {exc.problems[:1]}\n{text}")
                continue
            except Hang:
                fig.hangs += 1
                fig.bad.append(f"hang in check:\n{text}")
                continue
            except Exception:  # noqa: BLE001 - a traceback is what the fuzz looks for
                fig.tracebacks.append(f"check: {traceback.format_exc()}\n{text}")
                continue
            finally:
                _guard(0)
            fig.accepted += 1
            if max_runs is not None and fig.runs >= max_runs:
                continue
            run = dataclasses.replace(
                deck.run, t_max=min(deck.run.t_max, deck.run.initial.time + RUN_SPAN)
            )
            fig.runs += 1
            _guard(HANG_S)
            try:
                traj = simulate(run, max_steps=200_000)
            except Hang:
                fig.hangs += 1
                fig.bad.append(f"hang in run:\n{text}")
                continue
            except Exception:  # noqa: BLE001
                fig.tracebacks.append(f"run: {traceback.format_exc()}\n{text}")
                continue
            finally:
                _guard(0)
            fig.statuses[traj.status.name] = fig.statuses.get(traj.status.name, 0) + 1
            if traj.status.ok:
                fig.runs_ok += 1
            elif isinstance(traj.status, RunStatus) and traj.reason:
                fig.runs_not_ok_explained += 1
            else:
                fig.bad.append(f"run {traj.status!r} without a reason:\n{text}")
    finally:
        if old is not None:
            signal.signal(signal.SIGALRM, old)
    return fig


def _guard(seconds: int) -> None:
    if hasattr(signal, "alarm"):
        signal.alarm(seconds)
