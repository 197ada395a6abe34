"""Suite-wide settings: property tests draw the same examples on every run.

Hypothesis otherwise draws fresh random examples each run (and a clean CI clone has no
example database), so a rare falsifying example could pass locally and fail CI, or the
reverse: a test must not depend on that luck.  ``HYPOTHESIS_PROFILE=explore`` draws
fresh examples for a search by hand (``pytest --hypothesis-seed`` picks a seed).

Ctrl-C: a suite started in the background by a non-interactive shell (``cmd &``, CI
scripts) inherits SIGINT *ignored* (POSIX, for asynchronous commands), and so would every
process it starts, so the Ctrl-C tests would fail on how they were launched (a campaign
deaf to the SIGINT it is sent; the scheduler, by design, not taking over an ignored
SIGINT).  The suite restores Python's default handler; the processes it starts then begin
with SIGINT at its default, as from a terminal.

Parallel workers (``pytest -n 2``, pytest-xdist): each worker, and every process its tests
start, compiles into a numba cache of its own (``cachedir.cache_base()``/pytest-<worker>).
numba's cache is safe for processes compiling the same signatures, but two processes
saving *different* signatures of one function at once can both pick the same data file
name, leaving an index entry that points at the other's code.  Separate caches cost a
compile per worker, made at the same time on the two cores.
"""

from __future__ import annotations

import os
import signal

from hypothesis import settings

from posttraj.cachedir import cache_base  # no numba import

_WORKER = os.environ.get("PYTEST_XDIST_WORKER")
if _WORKER:  # before posttraj's kernels are imported (they read the variable at import)
    os.environ["POSTTRAJ_CACHE_DIR"] = os.path.join(cache_base(), f"pytest-{_WORKER}")

settings.register_profile("ci", derandomize=True, database=None, print_blob=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)
