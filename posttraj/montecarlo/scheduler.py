"""Send batches of run ids to an executor, retry what a dead worker lost, hand back results.

``Scheduler(runner, executor=None, workers=2).run(plan, batches, on_results)`` keeps at
most ``max_inflight`` tasks in flight and calls ``on_results(results)`` in the calling
thread for every finished task, so the caller stays the single writer.

``runner(plan, ids) -> batch dict`` is the task (default
``posttraj.montecarlo.worker.run_batch``, whose docstring gives the dict); tests inject their own (a runner that kills
its worker at a given id, or that blocks until released) instead of hooks in this code.
The plan is pickled once per ``run`` and sent as bytes (``worker.run_packed``).

Faults
    A task that fails as a whole (a worker process died: ``BrokenProcessPool``, dask
    ``KilledWorker``) is retried, each of its runs alone: first as one-run tasks in a
    fresh pool, and a run whose retry fails again is run once more with nothing else in
    flight.  Only a run whose worker died while it was the only task in flight is
    recorded as ``worker_died`` (so runs that merely shared a pool with a crashing one
    are not blamed).
"""

from __future__ import annotations

import os
import signal
import threading
from collections import deque
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import FIRST_COMPLETED, wait
from concurrent.futures.process import BrokenProcessPool

from posttraj.montecarlo.worker import init_worker, ready, run_batch, run_packed

Runner = Callable[..., dict]


def worker_died_result(run_id: int, seed: int, exc: BaseException) -> dict:
    """The batch dict recording that ``run_id`` kills its worker."""
    reason = (
        "the worker process died while running only this run, after a retry "
        f"({type(exc).__name__}: {exc})"
    )
    run = {
        "run_id": int(run_id),
        "row": {
            "run_id": int(run_id),
            "seed": int(seed),
            "status": "worker_died",
            "reason": reason,
        },
        "timing": {"wall_time_s": float("nan"), "engine_time_s": float("nan"), "worker": ""},
        "files": {},
    }
    return {"first_id": int(run_id), "runs": [run], "trajectories": None}


class _DeferredInterrupt:
    """Ctrl-C (SIGINT) while tasks are in flight, raised at a safe point.

    A KeyboardInterrupt raised wherever the main thread happens to be can land inside
    ``concurrent.futures`` between a lock's acquire and its ``with`` block, and the kill
    path then waits on that lock forever (a campaign hung after Ctrl-C, printing nothing,
    once in a full test-suite run).  The handler only records the signal; ``check`` raises
    KeyboardInterrupt in the scheduler's own loop.  A second Ctrl-C raises at once.  Only in
    the main thread, and not where SIGINT is ignored.
    """

    def __init__(self) -> None:
        self.hit = False
        self.previous = None

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
                self.previous = signal.signal(signal.SIGINT, self._handler)
        return self

    def _handler(self, signum, frame) -> None:
        if self.hit:
            raise KeyboardInterrupt
        self.hit = True

    def check(self) -> None:
        if self.hit:
            raise KeyboardInterrupt

    def __exit__(self, exc_type, exc, tb):
        if self.previous is not None:
            signal.signal(signal.SIGINT, self.previous)
            self.previous = None
        if exc_type is None:
            self.check()  # a Ctrl-C just as the last task finished is not lost
        return False


class _OwnPool:
    """A spawn ProcessPoolExecutor we own: renewed when broken, its workers killable."""

    def __init__(self, workers: int, warm_plan=None):
        self.workers = workers
        self.warm_plan = warm_plan
        self.pool = None
        self.started = 0

    def get(self):
        if self.pool is None:
            import multiprocessing
            from concurrent.futures import ProcessPoolExecutor

            self.pool = ProcessPoolExecutor(
                max_workers=self.workers,
                mp_context=multiprocessing.get_context("spawn"),
                initializer=init_worker,
                initargs=(os.getpid(), self.warm_plan),
            )
            self.started += 1
        return self.pool

    def broken(self) -> None:
        if self.pool is not None:
            self.pool.shutdown(wait=False, cancel_futures=True)
            self.pool = None

    def kill(self) -> None:
        """Stop now (Ctrl-C): SIGKILL the worker processes, drop the pool."""
        if self.pool is None:
            return
        # ProcessPoolExecutor has no public way to stop busy workers before Python 3.14
        # (terminate_workers); its _processes map is the only handle.
        procs = list(getattr(self.pool, "_processes", {}).values())
        self.pool.shutdown(wait=False, cancel_futures=True)
        for p in procs:
            try:
                p.kill()
            except (OSError, AttributeError, ValueError):
                pass
        for p in procs:
            try:
                p.join(5)
            except (OSError, AttributeError, ValueError, AssertionError):
                pass
        self.pool = None

    def close(self) -> None:
        if self.pool is not None:
            self.pool.shutdown(wait=True)
            self.pool = None


class Scheduler:
    """Runs batches of ids on an executor (see the module docstring).

    Parameters
    ----------
    runner : callable, optional
        ``runner(plan, ids) -> batch dict`` (picklable; default ``run_batch``).
    executor : concurrent.futures.Executor, optional
        The caller's executor (e.g. ``dask.distributed.Client.get_executor(pure=False)``);
        default a spawn ``ProcessPoolExecutor`` of ``workers`` processes that this object
        owns, whose workers ignore SIGINT, die with the parent and load the engine first.
    workers : int
        Worker count (for a caller's executor: its thread count), sets the tasks in flight.
    """

    def __init__(
        self,
        runner: Runner | None = None,
        executor=None,
        workers: int | None = None,
        max_inflight: int | None = None,
    ):
        self.runner = runner or run_batch
        self.user = executor
        self.workers = int(workers or os.cpu_count() or 1)
        self.limit = int(max_inflight or 2 * self.workers)
        self.own: _OwnPool | None = None
        self.retried: list[int] = []

    @property
    def pools_started(self) -> int:
        return self.own.started if self.own is not None else 0

    @property
    def description(self) -> str:
        return type(self.user).__name__ if self.user is not None else "ProcessPoolExecutor(spawn)"

    def prestart(self, plan) -> bool:
        """Start our own pool's workers now (each loads the engine in its initializer), so
        they get ready while the parent does something else (the nominal run).  Only when
        the compile cache is warm: cold, the parent compiles first and the workers then
        load its cache, instead of three processes compiling at once.  A caller's
        executor is left alone.  Returns True if workers were started."""
        from posttraj.core._jit import cache_is_warm

        if self.user is not None or not cache_is_warm():
            return False
        ex = self._executor(plan)
        for _ in range(self.workers):  # a spawn pool starts a process per waiting task
            ex.submit(ready)
        return True

    def _executor(self, plan):
        if self.user is not None:
            return self.user
        if self.own is None:
            self.own = _OwnPool(self.workers, plan)
        return self.own.get()

    def _broken(self) -> None:
        from concurrent.futures import ProcessPoolExecutor

        if isinstance(self.user, ProcessPoolExecutor):  # a caller's broken pool: use ours
            self.user = None
        if self.own is not None:
            self.own.broken()

    def run(
        self,
        plan,
        batches: Iterable[Sequence[int]],
        on_results: Callable[[dict], None],
    ) -> None:
        """Run every batch; ``on_results`` gets each finished task's batch dict (any order).

        On KeyboardInterrupt the scheduler's own workers are killed at once and the
        interrupt propagates (what ``on_results`` saw is all that finished).
        """
        import pickle

        queue: deque = deque(("batch", [int(i) for i in ids]) for ids in batches if len(ids))
        inflight: dict = {}
        packed = pickle.dumps(plan, protocol=pickle.HIGHEST_PROTOCOL)  # once (run_packed)

        def failed(mode, ids, exc):
            if mode == "batch":
                self.retried.extend(ids)
            if mode == "batch" or (mode == "single" and len(ids) > 1):
                for i in reversed(ids):
                    queue.appendleft(("single", [i]))
            elif mode == "single":
                queue.appendleft(("alone", ids))
            else:
                on_results(worker_died_result(ids[0], plan.seed, exc))

        interrupt = _DeferredInterrupt()
        try:
            with interrupt:
                self._loop(plan, packed, queue, inflight, failed, on_results, interrupt)
        except BaseException:
            for fut in inflight:
                fut.cancel()
            self.kill()
            raise

    def _loop(self, plan, packed, queue, inflight, failed, on_results, interrupt) -> None:
        """The body of :meth:`run`: submit, wait (a Ctrl-C is raised between waits)."""
        while queue or inflight:
            interrupt.check()
            while queue and len(inflight) < self.limit:
                mode, ids = queue[0]
                if any(m == "alone" for m, _ in inflight.values()) or (
                    mode == "alone" and inflight
                ):
                    break
                try:
                    fut = self._executor(plan).submit(run_packed, self.runner, packed, ids)
                except BrokenProcessPool:
                    self._broken()
                    continue
                queue.popleft()
                inflight[fut] = (mode, ids)
                if mode == "alone":
                    break
            if not inflight:
                continue
            finished, _ = wait(list(inflight), timeout=0.2, return_when=FIRST_COMPLETED)
            interrupt.check()
            broken = False
            for fut in finished:
                mode, ids = inflight.pop(fut)
                try:
                    results = fut.result()
                except Exception as exc:  # noqa: BLE001 - a task failed as a whole
                    broken |= isinstance(exc, BrokenProcessPool)
                    failed(mode, ids, exc)
                    continue
                on_results(results)
            if broken:  # every other task of that pool fails too: collect, renew the pool
                for fut in list(inflight):
                    mode, ids = inflight.pop(fut)
                    try:
                        results = fut.result()
                    except Exception as exc:  # noqa: BLE001
                        failed(mode, ids, exc)
                        continue
                    on_results(results)
                self._broken()

    def kill(self) -> None:
        if self.own is not None:
            self.own.kill()

    def close(self) -> None:
        if self.own is not None:
            self.own.close()

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is not None and issubclass(exc_type, KeyboardInterrupt):
            self.kill()  # e.g. Ctrl-C during the nominal run, prestarted workers still loading
        else:
            self.close()
        return False
