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


def same_table(a, b) -> bool:
    """Two pyarrow Tables with the same schema and the same bits in every column
    (``Table.equals`` calls NaN != NaN: a flow angle at zero air speed is NaN)."""
    import numpy as np

    if not a.schema.equals(b.schema) or a.num_rows != b.num_rows:
        return False
    for name in a.column_names:
        x = a[name].to_numpy(zero_copy_only=False)
        y = b[name].to_numpy(zero_copy_only=False)
        if x.dtype.kind in "fc":
            x, y = x.view(f"u{x.dtype.itemsize}"), y.view(f"u{y.dtype.itemsize}")
        if not np.array_equal(x, y):
            return False
    return True
