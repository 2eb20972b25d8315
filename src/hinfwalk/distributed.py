"""Run a list of independent tasks in-process, on a local Dask cluster or on a running one.

One small layer serves every large job of the project (a gain schedule's grid points,
the chunks of a realization study, the points of the alpha / kappa sweeps):

* **serial** (default): the tasks run one after the other in this process;
* **local cluster** (``workers=N``): :class:`distributed.LocalCluster` with ``N`` worker
  processes of one thread each, bound to ``127.0.0.1``, no dashboard;
* **scheduler** (``scheduler="tcp://HOST:PORT"``): a running ``dask scheduler`` with
  its ``dask worker`` processes. Before any task is sent the connection is checked
  (an unreachable address is a :class:`~hinfwalk.errors.InputError` after
  ``connect_timeout`` seconds), at least one worker must be connected, and every
  worker must import hinfwalk of this process's version.

A task is ``fn(*args)`` with ``fn`` a module-level (picklable) function. Its
:class:`TaskResult` carries the value or the error (an exception raised by ``fn`` is
caught on the worker and returned as text: one failing task never stops the others),
the address of the worker that ran it (``"local"`` without Dask) and its wall time.
A worker lost mid-run (killed, out of memory) is handled by Dask: the scheduler
reschedules its tasks on the other workers (up to Dask's
``distributed.scheduler.allowed-failures``, 3 by default); a task that still cannot
finish comes back as a failed :class:`TaskResult` with ``kind = "execution"``.
Results are yielded in completion order with a progress bar on stderr (tasks done,
failed, rate) where stderr is a terminal and ``--quiet`` is off.

Examples
--------
>>> from hinfwalk.distributed import Executor
>>> with Executor() as ex:                      # serial, in-process
...     res = sorted(ex.map(pow, [(i, (i, 2)) for i in range(3)], progress=None))
>>> [r.value for r in res], res[0].worker
([0, 1, 4], 'local')
"""

from __future__ import annotations

import contextlib
import logging
import re
import sys
import time
import traceback
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

from hinfwalk.errors import HinfwalkError, InputError

__all__ = ["TaskResult", "Executor", "run_tasks", "raise_first_failure", "worker_address",
           "check_address"]

#: Seconds to wait for a running scheduler (and for its first worker) before giving up.
CONNECT_TIMEOUT = 5.0
_ADDRESS = re.compile(r"^(tcp|tls|inproc|ucx|ws|wss)://[^\s/:]+(:\d{1,5})?$")


@dataclass(frozen=True, order=True)
class TaskResult:
    """The outcome of one task.

    Attributes
    ----------
    key
        The caller's key of the task (e.g. the grid index of a schedule point).
    ok : bool
        Whether ``fn`` returned.
    value
        What ``fn`` returned (``None`` when it failed).
    error : str or None
        ``"ExceptionType: message"`` when it failed.
    error_type : str or None
        The exception's class name (``"KilledWorker"`` and the like for ``kind = "execution"``).
    kind : str
        ``"task"`` (``fn`` ran: returned or raised) or ``"execution"`` (the task could not
        be run to its end: worker lost too often, cancelled).
    worker : str
        Address of the Dask worker that ran it, ``"local"`` in-process.
    wall_time_s : float
        Wall time of ``fn`` on the worker.
    """

    key: Any
    ok: bool
    value: Any = None
    error: str | None = None
    error_type: str | None = None
    kind: str = "task"
    worker: str = "local"
    wall_time_s: float = 0.0


def worker_address() -> str:
    """The address of the Dask worker running the caller, ``"local"`` outside Dask."""
    try:
        from distributed import get_worker

        return str(get_worker().address)
    except (ImportError, ValueError):
        return "local"


def _call(fn: Callable[..., Any], key: Any, args: Sequence[Any]) -> TaskResult:
    """Run one task where it lands; never raises for an exception of ``fn``."""
    t0 = time.perf_counter()
    try:
        value = fn(*args)
    except Exception as exc:  # noqa: BLE001 - recorded, the other tasks go on
        msg = str(exc).strip() or traceback.format_exc().strip().splitlines()[-1]
        return TaskResult(key, False, None, f"{type(exc).__name__}: {msg}", type(exc).__name__,
                          "task", worker_address(), time.perf_counter() - t0)
    return TaskResult(key, True, value, None, None, "task", worker_address(),
                      time.perf_counter() - t0)


def _version() -> str:
    import hinfwalk

    return hinfwalk.__version__


def check_address(address: str) -> str:
    """Validate a scheduler address ``tcp://HOST:PORT``; return it stripped.

    Raises
    ------
    InputError
        If it is not of the form ``PROTOCOL://HOST[:PORT]``.
    """
    addr = str(address).strip()
    if "://" not in addr and re.match(r"^[^\s/:]+:\d{1,5}$", addr):
        addr = "tcp://" + addr
    if not _ADDRESS.match(addr):
        raise InputError(
            f"--scheduler {address!r}: expected an address like tcp://127.0.0.1:8786 (the one "
            "'dask scheduler' prints as 'Scheduler at:')"
        )
    return addr


class _Progress:
    """tqdm on stderr: tasks done, failed, rate; ``None`` label, ``--quiet`` or a stderr
    that is not a terminal: silent (:func:`hinfwalk._progress.bar_enabled`)."""

    def __init__(self, total: int, label: str | None) -> None:
        from hinfwalk._progress import bar_enabled

        self.failed = 0
        self.bar = None
        if label is not None and total > 0 and bar_enabled(sys.stderr):
            import shutil

            from tqdm import tqdm

            # the terminal's size, or 80 x 24 where it reports none (a pty without a size,
            # where tqdm would draw a zero-width bar)
            size = shutil.get_terminal_size((80, 24))
            self.bar = tqdm(total=total, desc=label, unit="task", file=sys.stderr,
                            ncols=size.columns or 80, nrows=size.lines or 24,
                            mininterval=0.5, smoothing=0.1, postfix={"failed": 0})

    def update(self, res: TaskResult) -> None:
        if not res.ok:
            self.failed += 1
        if self.bar is not None:
            if not res.ok:
                self.bar.set_postfix(failed=self.failed, refresh=False)
            self.bar.update(1)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


class Executor:
    """Where the tasks run: in-process, a :class:`~distributed.LocalCluster`, or a scheduler.

    Use as a context manager (the cluster and the client are closed on exit).

    Parameters
    ----------
    workers : int, optional
        Start a local cluster of this many single-threaded worker processes on
        127.0.0.1. ``None`` (and no ``scheduler``): serial in-process.
    scheduler : str, optional
        Address of a running ``dask scheduler`` (``tcp://HOST:PORT``).
    connect_timeout : float
        Seconds to wait for the scheduler and for its first worker.

    Raises
    ------
    InputError
        Both ``workers`` and ``scheduler``, ``workers < 1``, a malformed or unreachable
        address, no worker connected, or workers with another hinfwalk version (all on
        ``__enter__``, before any task is sent).
    """

    def __init__(self, workers: int | None = None, scheduler: str | None = None, *,
                 connect_timeout: float = CONNECT_TIMEOUT) -> None:
        if workers is not None and scheduler is not None:
            raise InputError("give either --workers N (a local cluster) or --scheduler ADDRESS")
        if workers is not None and (int(workers) != workers or workers < 1):
            raise InputError(f"--workers must be a positive integer, got {workers!r}")
        self.workers = None if workers is None else int(workers)
        self.scheduler = None if scheduler is None else check_address(scheduler)
        self.connect_timeout = float(connect_timeout)
        self.client = None
        self._cluster = None

    # ------------------------------------------------------------------ lifecycle
    @property
    def mode(self) -> str:
        """``"serial"``, ``"local-cluster"`` or ``"scheduler"``."""
        if self.scheduler is not None:
            return "scheduler"
        return "serial" if self.workers is None else "local-cluster"

    def __enter__(self) -> Executor:
        if self.mode == "serial":
            return self
        try:
            from distributed import Client, LocalCluster
        except ImportError as exc:  # pragma: no cover - a dependency of the package
            raise InputError(f"--workers / --scheduler need dask.distributed ({exc})") from None
        if self.mode == "local-cluster":
            self._cluster = LocalCluster(
                n_workers=self.workers, threads_per_worker=1, processes=True,
                host="127.0.0.1", dashboard_address=None, silence_logs=logging.ERROR,
            )
            self.client = Client(self._cluster)
            return self
        try:
            self.client = Client(self.scheduler, timeout=self.connect_timeout)
        except (OSError, TimeoutError) as exc:
            raise InputError(
                f"cannot reach the Dask scheduler at {self.scheduler} within "
                f"{self.connect_timeout:g} s ({type(exc).__name__}); start one with "
                "'dask scheduler' and its workers with 'dask worker ADDRESS', or check the "
                "address and the firewall"
            ) from None
        try:
            self._check_workers()
        except BaseException:
            self.close()
            raise
        return self

    def _check_workers(self) -> None:
        try:
            self.client.wait_for_workers(1, timeout=self.connect_timeout)
        except (TimeoutError, OSError):
            raise InputError(
                f"the Dask scheduler at {self.scheduler} has no worker (waited "
                f"{self.connect_timeout:g} s): start one with 'dask worker {self.scheduler}'"
            ) from None
        import hinfwalk

        mine = hinfwalk.__version__  # this process's; the workers answer with theirs
        try:
            versions = self.client.run(_version)
        except Exception as exc:  # noqa: BLE001 - a worker that cannot import us
            raise InputError(
                f"the workers of {self.scheduler} cannot import hinfwalk ({type(exc).__name__}: "
                f"{exc}): install hinfwalk {mine} where the workers run"
            ) from None
        bad = {w: v for w, v in versions.items() if v != mine}
        if bad:
            raise InputError(
                f"the workers of {self.scheduler} run another hinfwalk version than this one "
                f"({mine}): " + ", ".join(f"{w} has {v}" for w, v in sorted(bad.items()))
            )

    def close(self) -> None:
        """Close the client and the local cluster (if any)."""
        with contextlib.suppress(Exception):
            if self.client is not None:
                self.client.close()
        with contextlib.suppress(Exception):
            if self._cluster is not None:
                self._cluster.close()
        self.client = self._cluster = None

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ running
    def describe(self) -> dict[str, Any]:
        """Mode, scheduler address and the workers (address -> threads) for the records."""
        out: dict[str, Any] = {"mode": self.mode}
        if self.client is not None:
            info = self.client.scheduler_info()
            out["scheduler"] = info.get("address")
            out["workers"] = {w: d.get("nthreads") for w, d in info.get("workers", {}).items()}
        else:
            out["workers"] = {"local": 1}
        return out

    def map(self, fn: Callable[..., Any], tasks: Iterable[tuple[Any, Sequence[Any]]], *,
            progress: str | None = "tasks", retries: int = 2) -> Iterator[TaskResult]:
        """Run ``fn(*args)`` for each ``(key, args)``; yield :class:`TaskResult` as they finish.

        Parameters
        ----------
        fn : callable
            A module-level function (it is pickled to the workers).
        tasks : iterable of (key, args)
        progress : str or None
            Label of the progress bar on stderr; ``None``: no bar.
        retries : int
            Extra attempts Dask makes of a task whose run raised past :func:`_call`
            (a lost worker is rescheduled by the scheduler on its own).
        """
        tasks = list(tasks)
        bar = _Progress(len(tasks), progress)
        try:
            if self.client is None:
                for key, args in tasks:
                    res = _call(fn, key, args)
                    bar.update(res)
                    yield res
                return
            yield from self._map_dask(fn, tasks, bar, retries)
        finally:
            bar.close()

    def _map_dask(self, fn, tasks, bar: _Progress, retries: int) -> Iterator[TaskResult]:
        from distributed import as_completed

        futures = {}
        for key, args in tasks:
            fut = self.client.submit(_call, fn, key, tuple(args), pure=False, retries=retries)
            futures[fut] = key
        try:
            for fut in as_completed(futures):
                try:
                    res = fut.result()
                except Exception as exc:  # noqa: BLE001 - lost worker, cancelled, ...
                    res = TaskResult(futures[fut], False, None, f"{type(exc).__name__}: {exc}",
                                     type(exc).__name__, "execution", "unknown", 0.0)
                bar.update(res)
                yield res
        finally:
            for fut in futures:
                fut.release()


def run_tasks(fn: Callable[..., Any], tasks: Iterable[tuple[Any, Sequence[Any]]], *,
              workers: int | None = None, scheduler: str | None = None,
              progress: str | None = "tasks") -> list[TaskResult]:
    """:meth:`Executor.map` in one call; results sorted back into the order of ``tasks``."""
    tasks = list(tasks)
    order = {repr(k): i for i, (k, _) in enumerate(tasks)}
    with Executor(workers, scheduler) as ex:
        out = list(ex.map(fn, tasks, progress=progress))
    return sorted(out, key=lambda r: order[repr(r.key)])


def raise_first_failure(results: Sequence[TaskResult], what: str) -> None:
    """Raise a :class:`~hinfwalk.errors.HinfwalkError` naming the first failed task, if any."""
    bad = [r for r in results if not r.ok]
    if bad:
        raise HinfwalkError(f"{len(bad)} of {len(results)} {what} failed; first "
                            f"({bad[0].key!r} on {bad[0].worker}): {bad[0].error}")
