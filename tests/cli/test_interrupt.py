"""Ctrl-C during a run: a KeyboardInterrupt (``posttraj run``: a message and exit 130),
never a segmentation fault. Python ran the SIGINT handler at the first bytecode after
the signal, inside the compiled phase loop's return (numba boxes its result tuple with
Python calls), and the KeyboardInterrupt raised there made the kernel release buffers
it borrows: SIGSEGV, exit -11 (posttraj.executive.interrupt).

The signal is sent by an outside process started after the first compiled call of a
run chunked into about 15 (on_chunk, chunk_s = 2 s of 30 s): it lands while one of the
next calls runs, whatever the machine's load (a kill process taking longer than the
whole remaining run lands in a rerun of the deck: the script runs it until interrupted)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

SCRIPT = r"""
import os, signal, subprocess, sys
from posttraj.deck.load import loads_deck
from posttraj.executive.run import simulate
run = loads_deck(sys.stdin.read()).run
sent = []
def on_chunk(columns, units, meta):
    # after the first compiled call: an outside process sends SIGINT, which lands while
    # one of the next (about 15) compiled calls runs
    if not sent:
        sent.append(subprocess.Popen(["kill", "-INT", str(os.getpid())]))
try:
    for _ in range(20):  # a kill slower than the rest of the run lands in a later run
        simulate(run, on_chunk=on_chunk, chunk_s=2.0)
except KeyboardInterrupt:
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    print("interrupted")
    sys.exit(0)
print("not interrupted")
sys.exit(3)
"""


def test_ctrl_c_during_a_compiled_phase_is_a_keyboard_interrupt_not_a_crash():
    deck = (ROOT / "decks" / "case2_pointmass.deck").read_text()
    deck = deck.replace("t_max = 60.0", "t_max = 30.0").replace("value = 60.0", "value = 30.0")
    proc = subprocess.run(
        [sys.executable, "-c", SCRIPT],
        input=deck,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, (proc.returncode, proc.stdout, proc.stderr[-2000:])
    assert proc.stdout.strip() == "interrupted"


def test_a_sigint_handler_of_the_caller_is_left_alone():
    """A caller's own SIGINT handler (not Python's default) is not replaced."""
    import signal

    from posttraj.deck.load import loads_deck
    from posttraj.executive.run import simulate

    text = (ROOT / "decks" / "case2_equilibrium.deck").read_text()
    run = loads_deck(
        text.replace("t_max = 60.0", "t_max = 0.2").replace("value = 60.0", "value = 0.2")
    ).run
    seen = []

    def mine(signum, frame):
        seen.append(signum)

    previous = signal.signal(signal.SIGINT, mine)
    try:
        simulate(run)
        assert signal.getsignal(signal.SIGINT) is mine
    finally:
        signal.signal(signal.SIGINT, previous)
