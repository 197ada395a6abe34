"""Progress display on stderr (a rich bar on a terminal, plain lines otherwise) and the
percentile table on stdout, for ``posttraj mc``."""

from __future__ import annotations

import sys
import time


class Progress:
    """``with Progress(label) as p: run_campaign(..., progress=p)``."""

    def __init__(self, label: str, stream=None, min_interval_s: float = 5.0):
        self.label = label
        self.stream = stream or sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.min_interval = min_interval_s
        self._bar = None
        self._task = None
        self._last = (-1.0, -1)
        self._t0 = time.perf_counter()

    def __enter__(self):
        if self.tty:
            from rich.console import Console
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                TextColumn,
                TimeElapsedColumn,
                TimeRemainingColumn,
            )
            from rich.progress import Progress as RProgress

            self._bar = RProgress(
                TextColumn("{task.description}"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("{task.fields[status]}"),
                TimeElapsedColumn(),
                TimeRemainingColumn(),
                console=Console(file=self.stream),
                transient=False,
            )
            self._bar.__enter__()
            self._task = self._bar.add_task(self.label, total=None, status="")
        return self

    def __call__(self, done: int, total: int, counts: dict) -> None:
        status = " ".join(f"{k}={v}" for k, v in sorted(counts.items()))
        if self._bar is not None:
            self._bar.update(self._task, completed=done, total=total, status=status)
            return
        now = time.perf_counter()
        last_t, last_done = self._last
        if (
            done in (0, total)
            or now - last_t >= self.min_interval
            or done - last_done >= max(1, total // 10)
        ):
            if done == last_done:
                return
            self._last = (now, done)
            print(
                f"{self.label}: {done}/{total} runs ({status or '-'}) {now - self._t0:.1f} s",
                file=self.stream,
                flush=True,
            )

    def __exit__(self, *exc):
        if self._bar is not None:
            self._bar.__exit__(*exc)
        return False


def _fmt(x) -> str:
    if x != x:  # NaN
        return "-"
    ax = abs(x)
    if ax != 0 and (ax >= 1e6 or ax < 1e-3):
        return f"{x:.4g}"
    return f"{x:.4f}" if ax < 10 else f"{x:.2f}"


def print_percentiles(rows: list[dict], stream=None, title: str = "") -> None:
    """The percentile table (rich when available; it degrades to plain text off a TTY)."""
    from rich.console import Console
    from rich.table import Table

    console = Console(file=stream or sys.stdout, width=140)
    table = Table(title=title or None)
    for name, just in (
        ("metric", "left"),
        ("unit", "left"),
        ("n", "right"),
        ("p1", "right"),
        ("p50", "right"),
        ("p99", "right"),
        ("max", "right"),
    ):
        table.add_column(name, justify=just)  # type: ignore[arg-type]  # 'left'/'right'
    for r in rows:
        if r["count"] == 0:
            continue
        table.add_row(
            r["metric"],
            r["unit"],
            str(r["count"]),
            _fmt(r["p1"]),
            _fmt(r["p50"]),
            _fmt(r["p99"]),
            _fmt(r["max"]),
        )
    console.print(table)
