"""Where posttraj keeps numba's compile cache (no numba import: the test suite reads it
before posttraj's kernels are imported, to give each parallel worker a cache of its own)."""

from __future__ import annotations

import os


def cache_base() -> str:
    """``POSTTRAJ_CACHE_DIR``, else ``$XDG_CACHE_HOME/posttraj/numba`` (``~/.cache`` when
    XDG_CACHE_HOME is unset); ``core._jit`` adds a folder per version of the core sources."""
    base = os.environ.get("POSTTRAJ_CACHE_DIR")
    if base is not None:
        return base
    xdg = os.environ.get("XDG_CACHE_HOME", os.path.join(os.path.expanduser("~"), ".cache"))
    return os.path.join(xdg, "posttraj", "numba")
