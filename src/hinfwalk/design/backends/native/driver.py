"""The entry of the native solver: :func:`solve` (the engine's choice, the cold start's
second try), the compiled kernel's call and :func:`warm_up`."""

from __future__ import annotations

import os
import time
from typing import Any

import numpy as np

from hinfwalk.design.backends.native.cones import Compiled, compile_problem
from hinfwalk.design.backends.native.loop import _solve_loop
from hinfwalk.design.backends.native.result import (
    NativeResult,
    _result,
    _start,
    centering_factor,
    cold_scale,
    corrector_count,
)
from hinfwalk.design.backends.native.settings import (
    BATCHED_N,
    CORR_ADD,
    CORR_GAIN,
    CORR_HI,
    CORR_LO,
    CORR_TRIAL,
    DEFAULT_MAX_ITER,
    DEFAULT_TOL,
    DEFAULT_TOL_FEAS,
    ENGINES,
    QR_SIZE,
    REFINE,
    REFINE_BELOW,
    STALL,
    STEP,
    TOL_INFEAS,
    Z0_LARGE_N,
    Settings,
)
from hinfwalk.design.backends.native.threads import _BlasThreads, one_blas_thread
from hinfwalk.design.problem import Problem

#: The statuses that answer the problem (a cold start ending otherwise may be repeated).
_VERDICTS = ("optimal", "infeasible", "unbounded")


def solve(pb: Problem | Compiled, *, tol: float = DEFAULT_TOL,
          tol_feas: float = DEFAULT_TOL_FEAS, max_iter: int = DEFAULT_MAX_ITER,
          warm: NativeResult | None = None, verbose: bool = False,
          qr_size: int | None = None, engine: str | None = None,
          settings: Settings | None = None) -> NativeResult:
    """Solve a :class:`~hinfwalk.design.problem.Problem` (or its compiled form).

    Parameters
    ----------
    pb
        The problem, or its :func:`compile_problem` (compiled once, solved many times).
    tol
        Relative (or absolute) gap at which to stop.
    tol_feas
        Relative primal and dual residuals at which to stop.
    max_iter
        Iteration limit (then, as on a stall, the best iterate is returned with status
        ``"optimal_inaccurate"`` if its residuals are within :data:`REDUCED_TOL`, else
        ``"failed"``).
    qr_size
        Where the Cholesky factorization of the Schur complement fails, the Newton
        system is solved through a QR factorization of the scaled operator (which does
        not square the condition number) if ``N * sum d_j^2`` is at most this (default
        :data:`QR_SIZE`; 0 disables it).
    warm
        A result of an earlier solve of a problem with the same variables and LMIs
        (e.g. other weights or data): its ``x, s, z`` pushed into the interior start
        the iteration.
    engine
        ``"compiled"``: the same iteration compiled with numba
        (:mod:`~hinfwalk.design.backends.native.kernel`; same iterates to rounding);
        ``"python"``: this function's numpy loop; ``"auto"`` (default, or the
        environment variable ``HINFWALK_NATIVE_ENGINE``): the compiled one where numba
        is importable and the problem is within its size rule, unless ``verbose``.
    verbose
        Print one line per iteration (the numpy iteration).
    settings
        The options above as one :class:`~hinfwalk.design.backends.native.settings.Settings`
        (instead of the keywords, which must then keep their defaults).

    Returns
    -------
    NativeResult
        The answer, its status and its residuals.

    Raises
    ------
    ValueError
        An option out of its range (:class:`Settings` names it), or options given both
        as keywords and as ``settings``.
    """
    t0 = time.perf_counter()
    given = Settings(tol=tol, tol_feas=tol_feas, max_iter=max_iter, qr_size=qr_size,
                     engine=engine, verbose=verbose)
    if settings is None:
        settings = given
    elif given != Settings():
        raise ValueError("pass the solve's options either as keywords or as settings, not both")
    tol, tol_feas, max_iter = settings.tol, settings.tol_feas, settings.max_iter
    qr_size, verbose = settings.qr_size, settings.verbose
    cp_ = pb if isinstance(pb, Compiled) else compile_problem(pb)
    engine = settings.engine or os.environ.get("HINFWALK_NATIVE_ENGINE", "auto")
    if engine not in ENGINES:
        raise ValueError(f"engine must be 'auto', 'python' or 'compiled', got {engine!r}")
    z0 = cold_scale(cp_)
    n_corr = corrector_count(cp_) if settings.correctors is None else settings.correctors
    kw = dict(tol=tol, tol_feas=tol_feas, max_iter=max_iter, warm=warm, verbose=verbose,
              qr_size=qr_size, engine=engine, t0=t0, correctors=n_corr)
    res = _solve_from(cp_, z0=z0, **kw)
    if warm is None and z0 != 1.0 and cp_.N < Z0_LARGE_N and res.status not in _VERDICTS:
        # a cold start from the problem's larger multiplier scale that ended without a
        # verdict: once more from z = I (on random problems the two starts fail on
        # different instances, docs/solver.md "The cold start's multiplier scale"; a
        # small problem's second solve costs milliseconds)
        again = _solve_from(cp_, z0=1.0, **kw)
        if again.status in _VERDICTS:
            again.iterations += res.iterations
            again.message = (f"{again.message}; " if again.message else "") + (
                f"solved again from z0 = 1 after the cold start from z0 = {z0:g} ended "
                f"{res.status} ({res.iterations} iterations, counted)")
            return again
    return res


def _solve_from(cp_: Compiled, *, z0: float, tol: float, tol_feas: float, max_iter: int,
                warm: NativeResult | None, verbose: bool, qr_size: int | None,
                engine: str, t0: float, correctors: int | None = None) -> NativeResult:
    """One solve of :func:`solve` (its engine choice), cold starts from ``z0``, at most
    ``correctors`` centrality correctors per iteration (default :func:`corrector_count`)."""
    # (the compiled kernel's size rule stays below BATCHED_N: a large problem on "auto"
    # does not import numba, ~0.25 s)
    # "auto" runs the compiled kernel only where it is loaded or cached on disk: where it
    # is not (first use after an install), the numpy loop answers and the kernel is
    # compiled by a background process (kernel.ready), so no solve waits for numba
    if engine == "compiled" or (engine == "auto" and not verbose and cp_.N < BATCHED_N):
        from hinfwalk.design.backends.native import kernel

        if engine == "compiled" or (kernel.prefer(cp_) and kernel.ready()):
            return _solve_compiled(cp_, tol=tol, tol_feas=tol_feas, max_iter=max_iter,
                                   warm=warm, qr_size=QR_SIZE if qr_size is None else qr_size,
                                   t0=t0, z0=z0, correctors=correctors)
    blas = _BlasThreads() if cp_.N >= BATCHED_N else None
    if blas is not None:
        blas.few()
    try:
        return _solve_loop(cp_, tol=tol, tol_feas=tol_feas, max_iter=max_iter, warm=warm,
                           verbose=verbose, qr_size=qr_size, t0=t0, blas=blas, z0=z0,
                           correctors=correctors)
    finally:
        if blas is not None:
            blas.restore()


def _solve_compiled(cp_: Compiled, *, tol: float, tol_feas: float, max_iter: int,
                    warm: NativeResult | None, qr_size: int, t0: float,
                    z0: float | None = None, correctors: int | None = None) -> NativeResult:
    """One solve through the compiled kernel (:mod:`~hinfwalk.design.backends.native.kernel`;
    same arguments and result as the numpy loop; ``z0`` the cold start's multiplier
    scale, default :func:`cold_scale`; ``correctors`` the most centrality correctors
    per iteration, default :func:`corrector_count`).

    Where the kernel reaches the point at which the numpy loop factors the scaled
    operator by QR, the problem is solved again from the start by the numpy loop.
    """
    from hinfwalk.design.backends.native import kernel

    P = kernel.pack(cp_)
    x, s, z, tau, kap = _start(cp_, warm, z0)
    fits = cp_.N * sum(cn.d**2 for cn in cp_.cones) <= qr_size
    n_corr = corrector_count(cp_) if correctors is None else correctors
    prm = np.array([tol, tol_feas, float(max_iter), TOL_INFEAS, float(STALL), STEP,
                    float(REFINE), REFINE_BELOW, 1.0 if fits else 0.0, float(n_corr),
                    CORR_LO, CORR_HI, CORR_TRIAL, CORR_ADD, CORR_GAIN,
                    centering_factor(cp_)])
    with one_blas_thread():  # (LAPACK on these sizes: threads cost more than they save)
        out = kernel.run(P, np.array(x, float), kernel.flat(s), kernel.flat(z),
                             float(tau), float(kap), prm)
    (code, it, x, s, z, tau, kap, res, bscore, bx, bs, bz, bres, bit) = out
    if code == kernel.QR_CODE:
        return _solve_from(cp_, z0=cold_scale(cp_) if z0 is None else z0, tol=tol,
                           tol_feas=tol_feas, max_iter=max_iter, warm=warm, verbose=False,
                           qr_size=qr_size, engine="python", t0=t0, correctors=n_corr)
    names = ("primal", "dual", "gap", "gap_rel", "pobj", "dobj")
    best = (bscore, bx, kernel.unflat(bs, cp_), kernel.unflat(bz, cp_),
            dict(zip(names, map(float, bres), strict=True)), int(bit))
    resd: dict[str, Any] = dict(zip(names, map(float, res), strict=True))
    result = _result(cp_, kernel.STATUS.get(int(code), "failed"),
                     kernel.message(int(code), STALL), int(it), x,
                     kernel.unflat(s, cp_), kernel.unflat(z, cp_), float(tau),
                     float(kap), best, resd, time.perf_counter() - t0)
    result.engine = "compiled"
    return result


def warm_up() -> float:
    """Load the compiled kernel now (from the on-disk cache, or compile it), so that a
    solve that is timed afterwards does not pay for it; returns the seconds it took (0
    without numba, or when this process has already loaded it). ``hinfwalk warmup`` and
    the background compile (:func:`~hinfwalk.design.backends.native.kernel.ready`) call it.

    A 2 x 2 LMI and a scalar bound: the same argument types as every problem, so the
    kernel it loads is the one every later solve runs.
    """
    from hinfwalk.design.backends.native import kernel

    if not kernel.AVAILABLE or kernel._kernel.signatures:
        return 0.0
    from hinfwalk.design.problem import Lmi

    t0 = time.perf_counter()
    pb = Problem("warm-up")
    pb.var("g")
    pb.var("P", (2, 2), "symmetric")
    pb.add(Lmi("P >= I", [2], ">>").mat(0, 0, "P", np.eye(2), np.eye(2))
           .const(0, 0, -np.eye(2)))
    pb.scalar_ge({"g": 1.0}, 1.0, name="g >= 1")
    pb.linear = {"g": 1.0, "P": np.eye(2)}
    solve(pb, engine="compiled")
    return time.perf_counter() - t0

