"""Keep freed memory in the process heap between runs (glibc ``mallopt``).

A 60 s run at 0.01 s output makes a few arrays of 1-4 MB (the loop's row buffer, its
transposed copy, the aerodynamic columns).  glibc serves allocations above its mmap
threshold (128 kB, raised dynamically up to the largest freed block) from fresh
``mmap`` memory and gives the top of the heap back to the kernel when more than twice
that is free, so a loop over runs can touch fresh pages every run, each a page fault
that zeroes a page.  Measured: paper case 2 in a loop that drops each trajectory before
the next, ~2700 faults (11 MB) and 8-12 ms of a ~55 ms run; case-3 runs in batches of 8
(as campaign workers run them), 1600 -> 410 faults and 69 -> 64 ms CPU a run; in
``benchmarks/confluence.py``'s own loop (the previous trajectory still alive) little
(it prints both).  :func:`keep_freed_memory` fixes both thresholds, so repeated runs
reuse the same heap pages.

It is called where one process runs many simulations (campaign workers,
``montecarlo.worker.run_batch``; the benchmarks), never on import: it changes the
process's allocator for good (freed memory up to ``trim_threshold`` stays in the
process's resident set).
"""

from __future__ import annotations

import ctypes
import sys

M_TRIM_THRESHOLD = -1  # glibc <malloc.h>
M_MMAP_THRESHOLD = -3

_done: bool | None = None


def keep_freed_memory(mmap_threshold: int = 32 * 2**20, trim_threshold: int = 128 * 2**20) -> bool:
    """Serve allocations up to ``mmap_threshold`` bytes from the heap and keep up to
    ``trim_threshold`` bytes of free heap (glibc's maximum mmap threshold is 32 MiB on
    64-bit).  Idempotent; True if glibc took the settings (False elsewhere: macOS,
    Windows, musl)."""
    global _done
    if _done is not None:
        return _done
    _done = False
    if sys.platform.startswith("linux"):
        try:
            mallopt = ctypes.CDLL(None).mallopt
        except (OSError, AttributeError):
            return False
        mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
        _done = bool(mallopt(M_MMAP_THRESHOLD, mmap_threshold)) and bool(
            mallopt(M_TRIM_THRESHOLD, trim_threshold)
        )
    return _done
