"""What the Monte Carlo tests share besides fixtures (a module of its own: ``from conftest
import`` finds whichever conftest pytest loaded last, which depends on the paths given)."""

from __future__ import annotations

import hashlib
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
MC_DECK = ROOT / "decks" / "case3_montecarlo.deck"
# 0.6 s of flight: the first snatch load (single riser taut at ~0.2 s) is inside.
SHORT = ("phase.descent.value=0.6", "run.t_max=1.0")
POSTTRAJ = str(Path(sys.executable).with_name("posttraj"))  # the console script of this venv


def sha(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()
