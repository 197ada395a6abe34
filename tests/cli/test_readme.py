"""The README's Python example runs as written (a model from plain objects, no files)."""

from __future__ import annotations

import re
from pathlib import Path

README = Path(__file__).resolve().parents[2] / "README.md"


def test_readme_python_example_runs(capsys):
    block = re.search(r"```python\n(.*?)```", README.read_text(), re.S).group(1)
    exec(compile(block, "README.md", "exec"), {})  # the README's own code, not a deck
    out = capsys.readouterr().out.split()
    assert out[0] == "COMPLETED"
    assert 20.0 < float(out[1]) < 100.0  # reached 5 km
    assert float(out[2]) > 1000.0  # the riser carries the lander
