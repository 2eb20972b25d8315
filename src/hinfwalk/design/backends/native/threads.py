"""The BLAS threads of a solve: one thread for the small products, the configured
number for the factorization of a large Schur complement where a probe shows they
pay."""

from __future__ import annotations

import contextlib
import math
import sys
import time

import numpy as np

from hinfwalk.design.backends.native.linalg import _potrf

#: Order of the factorization timed at the start of each large solve, with one thread
#: and with the configured ones (:class:`_BlasThreads`): large enough that the threads'
#: start-up does not decide, small enough to cost little.
PROBE_N = 1200
#: The configured threads factor the Schur complement only where they took at most this
#: fraction of one thread's time on the probe: on a loaded machine OpenBLAS's threads
#: wait on each other.
PROBE_GAIN = 0.85


def _blas_libs() -> list:
    """threadpoolctl's controllers of the loaded BLAS libraries (empty without
    threadpoolctl).

    Found again whenever modules were imported since the last search: an extension
    module may bring its own BLAS (slycot and scs each load another OpenBLAS), which a
    list found before it would leave at its threads. The search reads the process's
    memory map (milliseconds, against a compiled solve's few), so the list is kept while
    ``sys.modules`` keeps its size."""
    key = len(sys.modules)
    if _BlasThreads._libs is None or _BlasThreads._libs_key != key:
        try:
            from threadpoolctl import ThreadpoolController

            _BlasThreads._libs = [lib for lib in ThreadpoolController().lib_controllers
                                  if lib.user_api == "blas"]
        except Exception:  # noqa: BLE001 - no control: the BLAS as configured
            _BlasThreads._libs = []
        _BlasThreads._libs_key = len(sys.modules)  # (after threadpoolctl's own import)
    return _BlasThreads._libs


@contextlib.contextmanager
def one_blas_thread():
    """One BLAS thread inside, the configured numbers restored after (the small
    problems' products and factorizations lose to the threads' start-up; docs/solver.md,
    "The compiled iteration")."""
    libs = _blas_libs()
    configured = [lib.num_threads for lib in libs]
    try:
        _set_blas_threads(libs, configured, 1)
        yield
    finally:
        _set_blas_threads(libs, configured, None)


def _set_blas_threads(libs: list, configured: list[int], n: int | None) -> None:
    """``n`` threads in each library (at most its configured number; None: that
    number); a library configured with one thread is left alone."""
    for lib, k in zip(libs, configured, strict=True):
        if k > 1:
            lib.set_num_threads(min(k, n) if n is not None else k)


class _BlasThreads:
    """The BLAS threads of a large solve: one for the many small products of an
    iteration (the threads' start-up costs more than they save there); for the
    factorization of the Schur
    complement the number configured at entry (the environment's ``OMP_NUM_THREADS`` /
    ``OPENBLAS_NUM_THREADS``, else one per core) where a probe factorization
    (:data:`PROBE_N`) shows they pay now (:data:`PROBE_GAIN`), else one. Without
    threadpoolctl nothing is changed. :meth:`restore` sets the configured numbers back."""

    _libs: list | None = None
    _libs_key: int = -1  # len(sys.modules) when _libs was found

    def __init__(self) -> None:
        self.libs = _blas_libs()
        self.configured = [lib.num_threads for lib in self.libs]
        self.big = max(self.configured, default=1)
        #: (seconds with one thread, with the configured ones) of the probe, or None
        self.probe: tuple[float, float] | None = None
        self.factor_threads = 1
        if self.big > 1:
            try:
                for _ in range(2):  # (a second probe where the first says no: a
                    # timing is noisy)
                    self.probe = _probe_factor_times(self)
                    if self.probe[1] <= PROBE_GAIN * self.probe[0]:
                        self.factor_threads = self.big
                        break
            except BaseException:
                self.restore()
                raise

    def set(self, n: int | None) -> None:
        """``n`` threads (at most the configured ones; None: the configured ones)."""
        _set_blas_threads(self.libs, self.configured, n)

    def few(self) -> None:
        """One thread."""
        self.set(1)

    def many(self) -> None:
        """The factorization's threads (the configured ones where they pay, else one)."""
        self.set(self.factor_threads)

    def restore(self) -> None:
        """The configured threads."""
        self.set(None)


_PROBE: dict[int, np.ndarray] = {}  # the probe's matrix, made once per process


def _probe_factor_times(blas: _BlasThreads) -> tuple[float, float]:
    """Best of three timings of a ``PROBE_N`` Cholesky factorization with one BLAS
    thread and of three with ``blas.big`` threads (leaves one thread set)."""
    A = _PROBE.get(PROBE_N)
    if A is None:
        # any dense positive definite matrix (Cholesky's work does not depend on the
        # values); made in O(n^2), not as G G^T (~0.12 s at 1200)
        A = np.full((PROBE_N, PROBE_N), 0.5, order="F")
        A.reshape(-1, order="F")[:: PROBE_N + 1] += PROBE_N
        _PROBE[PROBE_N] = A
    best = {1: math.inf, blas.big: math.inf}
    W = np.empty_like(A, order="F")  # (one buffer: a fresh one per try pays page faults)
    for k in (1, blas.big):
        blas.set(k)
        for _ in range(3):  # (the first call after a change of threads wakes them)
            np.copyto(W, A)
            t0 = time.perf_counter()
            _potrf(W, lower=1, overwrite_a=1, clean=0)
            best[k] = min(best[k], time.perf_counter() - t0)
    blas.set(1)
    return best[1], best[blas.big]

