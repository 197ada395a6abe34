"""Ctrl-C while compiled kernels run: a KeyboardInterrupt, never a segmentation fault.

Python runs a signal's handler at the next bytecode boundary, and the boundary after a
SIGINT sent during a long numba call is inside that call's return: numba boxes the
result tuple by calling Python code, the default handler raises KeyboardInterrupt
there, and the kernel's unwinding releases references it never took (the buffers it
borrows, ``core._jit.borrowed``): ``posttraj run`` died with SIGSEGV (exit -11) at
Ctrl-C, its earlier results kept only because the output folder is swapped in whole.

:func:`deferred_interrupts` wraps ``simulate``: while it runs, SIGINT only notes that it
came (main thread, default handler only; any other handler is left alone), and
:func:`check` raises the KeyboardInterrupt from plain Python right after each kernel
call returns, as soon as the default handler would have had a chance to.
"""

from __future__ import annotations

import functools
import signal
import threading

_pending = False
_depth = 0  # nested simulate calls (verify_dt, a campaign's nominal run ...)


def _note(signum, frame) -> None:
    global _pending
    _pending = True


def check() -> None:
    """Raise KeyboardInterrupt if a SIGINT came since the last check."""
    global _pending
    if _pending:
        _pending = False
        raise KeyboardInterrupt


def deferred_interrupts(func):
    """Decorator: SIGINT during ``func`` is raised by :func:`check` (or when ``func``
    returns), never from inside a compiled call."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        global _depth
        if threading.current_thread() is not threading.main_thread() or (
            _depth == 0 and signal.getsignal(signal.SIGINT) is not signal.default_int_handler
        ):
            return func(*args, **kwargs)
        global _pending
        outer = _depth == 0
        previous = signal.signal(signal.SIGINT, _note) if outer else None
        _depth += 1
        came = False
        try:
            result = func(*args, **kwargs)
        finally:
            _depth -= 1
            if outer:
                signal.signal(signal.SIGINT, previous)
                came, _pending = _pending, False
        if came:
            raise KeyboardInterrupt
        return result

    return wrapper
