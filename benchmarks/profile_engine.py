"""Where the compiled engine spends its time: a function-level profile of ``simulate``.

    python benchmarks/profile_engine.py [DECK] [--seconds 10] [--top 30] [--json]

Runs ``simulate`` of the deck (default: the paper's case 2, decks/case2_equilibrium.deck)
over and over in a child process, samples it with Linux ``perf record`` (4 kHz) and
names each sampled address with ``gdb``, which sees the compiled functions through
LLVM's JIT registration (perf alone sees them as anonymous ``[JIT]`` addresses: numba
writes no perf map).  Prints each function's share of the samples: the functions the
compiler did not inline (``rhs_into``, ``run_phase``, the equilibrium-point solve, ...),
each with the code inlined into it, and the libraries (numpy, libm, Python) apart.

Needs ``perf`` and ``gdb`` (Debian: ``apt-get install linux-perf gdb``) and
``/proc/sys/kernel/perf_event_paranoid`` <= 2 (or root).  Not a timed test: the shares
are what it measures, and they hold on a loaded machine better than times do.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

_CHILD = """
import sys, time
from posttraj.deck.load import load_deck
from posttraj.executive.run import simulate
run = load_deck(sys.argv[1]).run
simulate(run)  # compile or load the cache first
print("READY", flush=True)
t_end = time.time() + float(sys.argv[2])
n = 0
while time.time() < t_end:
    simulate(run)
    n += 1
print("RUNS", n, flush=True)
"""


def _short(symbol: str) -> str:
    """A readable function name from gdb's ``info symbol`` answer."""
    if symbol.startswith("No symbol"):
        return "(unknown)"
    name = re.split(r" \+ \d+ in section| in section", symbol)[0]
    name = re.split(r"\[abi:|\(", name)[0]
    if name.startswith("_ZN"):  # numba's mangled name: _ZN8posttraj4core3rhs8rhs_into...
        parts, rest = [], name[3:]
        while rest and rest[0].isdigit():
            n = int(re.match(r"\d+", rest).group())
            rest = rest[len(str(n)) :]
            parts.append(rest[:n])
            rest = rest[n:]
        name = "::".join(parts) if parts else name
    return name


def profile(deck: str, seconds: float) -> tuple[collections.Counter, int]:
    with tempfile.TemporaryDirectory() as tmp:
        data = os.path.join(tmp, "perf.data")
        child = subprocess.Popen(
            [sys.executable, "-c", _CHILD, deck, str(seconds + 60.0)],
            stdout=subprocess.PIPE,
            text=True,
        )
        try:
            assert child.stdout is not None
            line = child.stdout.readline()  # the compile (minutes on a cold cache) is not sampled
            if not line.startswith("READY"):
                raise SystemExit(f"the child did not start: {line!r}")
            time.sleep(0.5)
            subprocess.run(
                ["perf", "record", "-F", "4000", "-p", str(child.pid), "-o", data, "--",
                 "sleep", str(seconds)],
                check=True, capture_output=True,
            )  # fmt: skip
            ips = subprocess.run(
                ["perf", "script", "-i", data, "-F", "ip"],
                check=True, capture_output=True, text=True,
            ).stdout.split()  # fmt: skip
            counts = collections.Counter(ips)
            cmds = os.path.join(tmp, "gdb.cmd")
            with open(cmds, "w") as fh:
                fh.writelines(f"info symbol 0x{ip}\n" for ip in counts)
            out = subprocess.run(
                ["gdb", "-p", str(child.pid), "-batch", "-x", cmds],
                capture_output=True, text=True, timeout=1200,
            ).stdout  # fmt: skip
        finally:
            child.kill()
            child.wait()
    answers = [ln for ln in out.splitlines() if " in section " in ln or ln.startswith("No symbol")]
    if len(answers) != len(counts):
        raise SystemExit(f"gdb answered {len(answers)} of {len(counts)} addresses")
    by_function: collections.Counter = collections.Counter()
    for n, answer in zip(counts.values(), answers, strict=True):
        by_function[_short(answer)] += n
    return by_function, sum(counts.values())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("deck", nargs="?", default=str(ROOT / "decks" / "case2_equilibrium.deck"))
    ap.add_argument("--seconds", type=float, default=10.0, help="sampling time")
    ap.add_argument("--top", type=int, default=30)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    missing = [tool for tool in ("perf", "gdb") if shutil.which(tool) is None]
    if missing:
        raise SystemExit(f"needs {' and '.join(missing)} (Debian: apt-get install linux-perf gdb)")
    by_function, total = profile(args.deck, args.seconds)
    rows = [(name, n / total) for name, n in by_function.most_common(args.top)]
    if args.json:
        print(json.dumps({"deck": args.deck, "samples": total, "share": dict(rows)}, indent=2))
        return
    print(f"{args.deck}: {total} samples")
    for name, share in rows:
        print(f"{100 * share:6.1f} %  {name}")


if __name__ == "__main__":
    main()
