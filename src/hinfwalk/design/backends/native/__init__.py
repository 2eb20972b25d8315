"""A primal-dual interior-point solver for the block LMIs of :mod:`hinfwalk.design.problem`.

The problem ``min 1/2 x^T H x + c^T x  s.t.  s_j = C0_j + A_j(x) >= 0`` (one positive
semidefinite cone per LMI; ``x`` stacks every variable's coordinates, a symmetric
matrix by its upper triangle) is solved with

* the **homogeneous embedding** with a quadratic objective (as in Clarabel, Goulart &
  Chen 2024): unknowns ``(x, s, z, tau, kappa)``; ``tau -> 0`` with ``kappa > 0`` gives
  a certificate of infeasibility (``z >= 0``, ``A^*(z) = 0``, ``<C0, z> < 0``), so
  "infeasible" is an answer, not a failure;
* **Nesterov-Todd scaling** ``W z W = s`` with the scaled point ``lambda = r^T z r =
  r^-1 s r^-T`` diagonal (the factorization of CVXOPT's ``coneqp``);
* **Mehrotra's predictor-corrector** (affine direction, centring ``sigma = (1 -
  alpha_a)^3``, second-order correction);
* the **Schur complement** ``M = H + sum_j A_j^* (W_j^-1 (.) W_j^-1) A_j`` formed from
  the terms' structure: every term is ``He(L X R)`` (``A P``, ``B U``, ``C P``, ``N P``,
  ``N U`` embedded in their block) or ``x G``, so the block of M between two terms is
  ``2 (kron(B^T, A) + kron(D^T, C) Pi)`` with ``A = L1^T V L2``, ``B = R2 V R1^T``,
  ``C = L1^T V R2^T``, ``D = L2^T V R1^T``, ``V = W^-1`` (Pi: the transposition of the
  second variable; absent for a symmetric one), reduced to the upper-triangle
  coordinates by index sums. No svec^2 scaling matrix is ever formed. From
  ``BATCHED_N`` coordinates on the same blocks come from batched BLAS products into one
  reused buffer (upper triangle), factored in place (:meth:`Compiled.schur_batched`).
  Terms of the same variable with the same right factor are merged first (``A P`` and
  ``C P`` of (13) are one term ``[A; 0; C] P [I 0 0]``).
* on large problems, **centrality correctors** (Gondzio) that reuse the factored Schur
  complement to lengthen the step (:data:`CORRECTORS`), and the BLAS threads spent on
  the factorization only (:class:`_BlasThreads`);
* the quadratic ``beta ||L U R||_F^2`` directly as the Hessian ``H`` in the Newton
  system (it only adds a Kronecker block to M; no epigraph cone, no extra variable).

Warm start: :func:`solve` accepts an earlier :class:`NativeResult` (``warm=``).

The package's modules: :mod:`.settings` (tolerances, limits, switches, and the validated
:class:`~hinfwalk.design.backends.native.settings.Settings` of one solve), :mod:`.cones`
(the compiled problem and its operators), :mod:`.linalg` (scaling, factorizations, step
lengths), :mod:`.threads` (BLAS threads), :mod:`.result` (start and result of an
iteration), :mod:`.loop` (the numpy iteration), :mod:`.driver` (:func:`solve`) and
:mod:`.kernel` (the same iteration compiled with numba; imported on first use, not here).

Every name of those modules is also a name of this package, and one namespace: setting
one here (``monkeypatch.setattr(native, "BATCHED_N", 0)`` in a test, or a study that
switches off a path) sets it in every module that reads it.
"""

# ruff: noqa: F401 - the modules' names re-exported, the private ones for the tests that read them
from __future__ import annotations

import sys
import types

from hinfwalk.design.backends.native import (
    cones,
    driver,
    linalg,
    loop,
    result,
    settings,
    threads,
)
from hinfwalk.design.backends.native.cones import (
    Compiled,
    _Cone,
    _grad,
    _group_block,
    _merge_scalar_cones,
    _pair_block,
    _pair_index,
    _smat,
    _svec,
    _svec_index,
    _VarInfo,
    compile_problem,
)
from hinfwalk.design.backends.native.driver import (
    _VERDICTS,
    _solve_compiled,
    _solve_from,
    solve,
    warm_up,
)
from hinfwalk.design.backends.native.linalg import (
    _SYEVR,
    _TRSV,
    _add_dir,
    _centrality_rhs,
    _chol_solve,
    _dsymv,
    _h_half,
    _max_step,
    _min_eig,
    _nt,
    _pd_at,
    _potrf,
    _spotrf,
    _upper_residual,
    _upper_to_single,
)
from hinfwalk.design.backends.native.loop import _solve_loop
from hinfwalk.design.backends.native.result import NativeResult, _result, _start, cold_scale
from hinfwalk.design.backends.native.settings import *  # noqa: F403
from hinfwalk.design.backends.native.threads import (
    _PROBE,
    PROBE_GAIN,
    PROBE_N,
    _blas_libs,
    _BlasThreads,
    _probe_factor_times,
    _set_blas_threads,
    one_blas_thread,
)

__all__ = ["Compiled", "NativeResult", "cold_scale", "compile_problem",
           "one_blas_thread", "solve", "warm_up"]

#: The modules whose names this package shares (see the module's docstring).
_PARTS = (settings, cones, linalg, threads, result, loop, driver)


class _Namespace(types.ModuleType):
    """The package's module type: a name set on the package is set in each of its
    modules that has it too, where the solver reads it."""

    def __setattr__(self, name: str, value: object) -> None:
        if not name.startswith("__"):
            for part in _PARTS:
                if name in vars(part):
                    setattr(part, name, value)
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Namespace
