"""Run the report's independent stages on the machine's other cores.

``hinfwalk reproduce`` runs its stages in one order (:func:`hinfwalk.experiments.paper.run_all`).
The expensive ones that depend only on the model and the designs (the realization
studies, the robot section, the spatial quadruped, the URDF robots, the walking section)
are handed to a :class:`Lanes` pool of local worker processes as soon as their inputs
exist, and the run goes on with the cheap stages; each stage's result is collected where
the serial run would have computed it, so the report holds the same keys in the same
order and the same numbers (each stage is the same function of the same inputs, in a
forked copy of this process, with the same BLAS threads: one BLAS thread per worker
changed the rounding of the ill-conditioned sampled design with integral action enough
to change its gain and its robot runs, checked on ``reproduce --quick --seed 0``).

A task's progress lines are collected in the worker and printed when its result is
collected (a worker draws no bar); its time in the report's timings table is its own
compute time in the worker, as in the serial run.

A worker ended by SIGTERM (``kill`` of one of the run's processes, which share the run's
command line) stops the whole run: the signal is passed on to this process
(:func:`pass_on_stop`), whose handler ends the run as if it had been sent there, instead
of the stages of the broken pool being recorded as failures and the run going on.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from multiprocessing.connection import wait
from typing import Any

__all__ = ["Lanes", "collect", "default_jobs", "pass_on_stop", "release_term", "run_each",
           "term_held"]

#: At most this many worker processes by default (the stages handed out are few).
MAX_DEFAULT_JOBS = 4


def default_jobs() -> int:
    """Worker processes of a run: the cores this process may use, at most
    :data:`MAX_DEFAULT_JOBS`; 1 (no pool: every stage in this process) on one core."""
    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cores = os.cpu_count() or 1
    return max(1, min(MAX_DEFAULT_JOBS, cores))


def _worker_init() -> None:
    """A worker ends on SIGTERM and leaves Ctrl-C to the main process (a forked worker
    would otherwise inherit the main process's handlers, e.g. reproduce's SIGTERM ->
    SystemExit, which a pool worker catches and outlives)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    release_term()


@contextlib.contextmanager
def term_held() -> Iterator[None]:
    """SIGTERM held back (blocked) in this thread inside: a process forked here starts
    with it held and takes it once it has its own disposition (:func:`release_term`).

    Without it a SIGTERM that reaches a child between the fork and its own
    ``signal.signal`` meets the handler inherited from this process (reproduce's
    SystemExit) inside the fork's callbacks, where the exception is printed and dropped
    ("Exception ignored in: _after_fork") and the child goes on. A SIGTERM for this process
    that comes inside waits until the end of the block."""
    if not hasattr(signal, "pthread_sigmask"):  # (not on Windows: no fork there either)
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGTERM})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def release_term() -> None:
    """In a forked process: SIGTERM ends it (the default action), then taken if held
    (:func:`term_held`), so that one sent since the fork ends it now."""
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGTERM})


def pass_on_stop(exitcode: int | None) -> bool:
    """Send this process's main thread the stop signal that ended a worker, if one did.

    ``exitcode`` is the worker's (:attr:`multiprocessing.Process.exitcode`): ``-SIGTERM``
    when the signal ended it, ``128 + SIGTERM`` when it ended through a ``SystemExit``
    handler like reproduce's (a worker signalled before its initializer ran). The main
    thread gets the signal itself, so that a blocking wait there is interrupted and its
    handler runs at once. Only where this process handles SIGTERM with a function (as
    reproduce does: SystemExit, its clean-up, its workers ended): under the default action
    it would end at once and leave its other workers running, so nothing is sent and the
    broken pool's error stands.

    Returns
    -------
    bool
        Whether the signal was sent.
    """
    if exitcode not in (-signal.SIGTERM, 128 + signal.SIGTERM):
        return False
    if not callable(signal.getsignal(signal.SIGTERM)):
        return False
    signal.pthread_kill(threading.main_thread().ident, signal.SIGTERM)
    return True


def _stop_with_workers(pool: ProcessPoolExecutor) -> Callable[[Future], None]:
    """A done-callback for the futures of ``pool``: when the pool broke because a stop
    signal ended one of its workers, that signal goes on to this process, once.

    It runs in the pool's manager thread as the broken pool fails its futures, before the
    pool terminates its other workers, so only the worker that died first has an exit
    code (the ones the pool or :meth:`Lanes.__exit__` ends later do not count)."""
    sent: list[int] = []

    def check(fut: Future) -> None:
        if sent or fut.cancelled() or not isinstance(fut.exception(), BrokenProcessPool):
            return
        procs = list((getattr(pool, "_processes", None) or {}).values())
        ended = set(wait([p.sentinel for p in procs], timeout=0))
        for proc in procs:
            if proc.sentinel in ended:
                # (its end is under way, its exit status not yet there: its files are
                # closed before the kernel reports the exit)
                proc.join(1.0)
                if pass_on_stop(proc.exitcode):
                    sent.append(proc.pid)
                    return

    return check


def _run_task(fn: Callable[..., Any], args: tuple, kwargs: dict,
              wants_progress: bool) -> tuple[Any, float, list[str]]:
    """In the worker: ``fn(*args, **kwargs)``, its compute time and its progress lines."""
    from hinfwalk import _progress

    _progress.set_quiet(True)  # no bar of a worker across the main process's lines
    lines: list[str] = []
    if wants_progress:
        kwargs = {**kwargs, "progress": lines.append}
    t0 = time.perf_counter()
    value = fn(*args, **kwargs)
    return value, time.perf_counter() - t0, lines


class _Later:
    """A stage kept for this process (no pool): run where it is collected, its progress
    lines said as they come (as in a run without lanes)."""

    def __init__(self, fn: Callable[..., Any], args: tuple, kwargs: dict,
                 wants_progress: bool) -> None:
        self.fn, self.args, self.kwargs, self.wants_progress = fn, args, kwargs, wants_progress

    def run(self, say: Callable[[str], None] | None) -> tuple[Any, float]:
        kwargs = dict(self.kwargs)
        if self.wants_progress:
            kwargs["progress"] = say
        t0 = time.perf_counter()
        value = self.fn(*self.args, **kwargs)
        return value, time.perf_counter() - t0


class Lanes:
    """A pool of ``jobs`` local worker processes for whole stages (``jobs = 1``: none;
    :meth:`submit` then runs the stage at once, in this process).

    Use as a context manager. The workers are forked from this process where the
    platform allows it (no import cost; the models and designs already built are
    shared), spawned elsewhere.
    """

    def __init__(self, jobs: int | None = None) -> None:
        self.jobs = default_jobs() if jobs is None else max(1, int(jobs))
        self._pool: ProcessPoolExecutor | None = None
        self._watch: Callable[[Future], None] | None = None
        self.submitted: list[str] = []

    def __enter__(self) -> Lanes:
        if self.jobs > 1:
            methods = multiprocessing.get_all_start_methods()
            ctx = multiprocessing.get_context("fork" if "fork" in methods else "spawn")
            self._pool = ProcessPoolExecutor(max_workers=self.jobs, mp_context=ctx,
                                             initializer=_worker_init)
            self._watch = _stop_with_workers(self._pool)
        return self

    def __exit__(self, exc_type: object, *exc: object) -> None:
        if self._pool is None:
            return
        if exc_type is not None:  # interrupted or failed: the running stages are not awaited
            for proc in list((getattr(self._pool, "_processes", None) or {}).values()):
                proc.kill()
        self._pool.shutdown(wait=exc_type is None, cancel_futures=True)
        self._pool = None

    @property
    def parallel(self) -> bool:
        """Whether stages run in worker processes."""
        return self._pool is not None

    def submit(self, name: str, fn: Callable[..., Any], *args: Any,
               progress: bool = False, **kwargs: Any) -> Future | _Later:
        """Start stage ``name`` = ``fn(*args, **kwargs)`` in a worker (``progress``: ``fn``
        takes a ``progress`` callback, whose lines come back with the result); without a
        pool the stage runs when :func:`collect` asks for it. A worker ended by SIGTERM
        passes the signal on to this process (:func:`pass_on_stop`)."""
        self.submitted.append(name)
        if self._pool is None:
            return _Later(fn, args, kwargs, progress)
        with term_held():  # (the first submit forks the workers)
            fut = self._pool.submit(_run_task, fn, args, kwargs, progress)
        if self._watch is not None:
            fut.add_done_callback(self._watch)
        return fut


def collect(task: Future | _Later, say: Callable[[str], None] | None = None
            ) -> tuple[Any, float]:
    """The value and compute time of a submitted stage; its progress lines said.

    Raises what the stage raised."""
    if isinstance(task, _Later):
        return task.run(say)
    value, seconds, lines = task.result()
    for line in lines:
        if say is not None:
            say(line)
    return value, seconds


#: The calls of the running :func:`run_each`, read by its forked workers (not pickled).
_EACH: list[tuple[Callable[..., Any], tuple, dict]] | None = None


def _call(i: int) -> Any:
    fn, args, kwargs = _EACH[i]  # type: ignore[index]
    return fn(*args, **kwargs)


def run_each(calls: list[tuple[Callable[..., Any], tuple, dict]], workers: int) -> list[Any]:
    """``[fn(*args, **kwargs) for fn, args, kwargs in calls]``, on ``workers`` local
    processes where the platform forks (the calls' arguments are not pickled: the forked
    workers read them from this process's memory; only the values come back), else here,
    one after the other. The values are the same either way, in the same order.

    Raises what a call raised."""
    global _EACH
    if workers <= 1 or len(calls) <= 1 or "fork" not in multiprocessing.get_all_start_methods():
        return [fn(*args, **kwargs) for fn, args, kwargs in calls]
    _EACH = calls
    try:
        ctx = multiprocessing.get_context("fork")
        with ProcessPoolExecutor(max_workers=min(int(workers), len(calls)), mp_context=ctx,
                                 initializer=_worker_init) as ex:
            return list(ex.map(_call, range(len(calls))))
    finally:
        _EACH = None
