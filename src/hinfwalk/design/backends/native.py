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
"""

# ruff: noqa: B023 - the closures of the iteration loop are called within their iteration
from __future__ import annotations

import contextlib
import math
import os
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg

from hinfwalk.design.problem import Problem

__all__ = ["NativeResult", "compile_problem", "solve"]

#: Target of the relative (or absolute) duality gap.
DEFAULT_TOL = 1e-8
#: Target of the relative primal and dual residuals.
DEFAULT_TOL_FEAS = 1e-7
#: When the iteration stalls before the targets (about 1 random problem in 20: the
#: dual residual stops near 1e-7), the best iterate is still "optimal" if its gap is
#: within ACCEPT_GAP and its residuals within ACCEPT_FEAS (measured agreement with
#: Clarabel then ~1e-7 relative).
ACCEPT_GAP = 1e-7
ACCEPT_FEAS = 1e-6
#: An iterate that stalls within this is reported ``"optimal_inaccurate"``.
REDUCED_TOL = 1e-5
#: Relative size of ``A^*(z)`` against ``-<C0, z>`` at which a dual ray is accepted as a
#: certificate of infeasibility: it excludes every feasible point of norm below 1e4
#: (scaled units; the designs have ||x|| = O(1..100)). Where only the margins of the
#: strict inequalities make a problem infeasible, the ratio stalls near 1e-4..1e-5.
TOL_INFEAS = 1e-4
#: Largest ``N * sum d_j^2`` (scaled-operator entries) solved through QR.
QR_SIZE = 4_000_000
#: Cold start ``x = 0, s_j = I, z_j = z0 I, tau = kappa = 1`` (:func:`cold_scale`):
#: ``z0`` the problem's ``start_scale`` where it has one (problems (14) / (21): 100, see
#: :data:`~hinfwalk.design.problem.BRL_START_SCALE`), else ``Z0_LARGE`` for problems of
#: at least ``Z0_LARGE_N`` coordinates, else 1. In the normalized units of the designs
#: (:class:`~hinfwalk.design.scaling.Scaling`) the optimal multipliers of the LMIs are
#: large (from ``z = I`` the iterates' ``tau`` falls to ~1e-4 on talos-full): ``z0 =
#: 100`` measured 40 -> 27 iterations on talos-full hinf and 47 -> 33 on robust (same
#: optimum to 1e-9). The sampled-loop and observer problems, small, keep ``z0 = 1``.
Z0_LARGE = 100.0
Z0_LARGE_N = 1000
#: From this many coordinates on, the Schur complement is formed by
#: :meth:`Compiled.schur_batched` into one reused buffer (upper triangle only) and
#: factored in place (LAPACK ``potrf``); below, :meth:`Compiled.schur` and
#: ``cho_factor`` (both give M to rounding; the small problems keep the rounding their
#: tests and the compiled kernel of the small-problem path were measured with).
BATCHED_N = 1000
#: Rows of a Schur block computed at once (the ``rows x r c`` intermediate of
#: :func:`_group_block` stays in cache: 64 x 52^2 doubles = 1.4 MB for talos-full).
SCHUR_ROWS = 64
#: Iterations without a better iterate after which the solve stops.
STALL = 4
#: Fraction of the step to the boundary of the cone taken.
STEP = 0.99
#: Steps of iterative refinement of each Newton solve (on the whole system).
REFINE = 1
#: ... applied once the residuals are below this (or while kappa > tau, heading for a
#: certificate of infeasibility).
REFINE_BELOW = 1e-5
#: Large problems (``BATCHED_N`` coordinates and more): up to this many centrality
#: correctors per iteration (Gondzio's multiple centrality correctors; each one a solve
#: with the factored Schur complement, a few percent of its factorization). A corrector
#: aims the trial point ``alpha~ = min(1, CORR_TRIAL alpha + CORR_ADD)`` at eigenvalues
#: in ``[CORR_LO, CORR_HI] sigma mu`` and is kept if it lengthens the step by the factor
#: CORR_GAIN. Measured on talos-full, robust (from 33 iterations without): the band
#: [0.1, 10] 26 iterations, [0.3, 3] 23, [0.5, 2] 22-23, [0.7, 1.5] 21-26; hinf (from
#: 27): 19-20 for each band from [0.5, 2] on; 5 correctors instead of 3: one fewer
#: iteration on robust. The small problems, whose factorization is not the main cost of
#: an iteration, do not use them (their compiled iteration has none).
CORRECTORS = 5
CORR_LO, CORR_HI = 0.5, 2.0
CORR_TRIAL, CORR_ADD = 1.3, 0.1
CORR_GAIN = 1.01

#: Large problems factor the Schur complement in single precision (spotrf: about half
#: the time of dpotrf) while the iterate is far from the optimum, i.e. while its primal
#: or dual residual exceeds MIXED_ABOVE. The residuals, the scaling and the step are
#: still computed in double precision; only the Newton direction comes from the single
#: factor, and the first solve of every such iteration is checked against the double
#: matrix: where its relative residual exceeds MIXED_RTOL (or spotrf fails), the
#: iteration is refactored in double and every later one stays there. Measured on
#: talos-full (robust / hinf): the first 13 / 11 iterations in single precision, the
#: same iteration counts (23 / 19) and objectives to 2e-11 / 2e-9 relative as in
#: double, 0.6 s less each. ``MIXED_ABOVE = 0`` disables it.
MIXED_ABOVE = 1e-3
MIXED_RTOL = 1e-4
#: A single-precision direction whose step is shorter than this is not taken: the
#: iteration is redone in double precision.
MIXED_MIN_STEP = 0.1
#: A step ``a`` along an exact direction lowers the dual residual to
#: ``(1 - a (1 - sigma)) rx``; after a single-precision one at least this fraction of
#: that fall is due, else the later iterations are in double precision (None: no such
#: test). It ends the single-precision phase where the iterate heads for a certificate of
#: infeasibility (the residuals normalized by tau stay large there, and single precision
#: stalls ||A^* z||): on 320 random problems forced through this path, iterations to
#: the same answer were +11..+70 on 18 of them without it, +5 and +17 on two with it.
MIXED_FALL: float | None = 0.5


@dataclass
class _VarInfo:
    name: str
    kind: str
    shape: tuple[int, int]
    off: int
    size: int
    ia: np.ndarray | None = None  # vec index of (i, j), i <= j (symmetric)
    ib: np.ndarray | None = None  # vec index of (j, i)
    dmask: np.ndarray | None = None  # 1 off the diagonal, 0 on it
    perm: np.ndarray | None = None  # vec(X^T) = vec(X)[perm] (full)
    _pos: list | None = None

    def positions(self) -> list[tuple[np.ndarray, np.ndarray, np.ndarray | None]]:
        """Matrix positions ``(rows, cols, weight)`` of the coordinates: one set for a
        full variable, two for a symmetric one ((i, j) and (j, i), the latter weighted
        0 on the diagonal)."""
        if self._pos is None:
            r, c = self.shape
            if self.kind == "symmetric":
                ii, jj = self.ia % r, self.ia // r
                self._pos = [(ii, jj, None), (jj, ii, self.dmask)]
            else:
                i, j = np.meshgrid(np.arange(r), np.arange(c), indexing="ij")
                # column-major coordinates: index i + r j
                self._pos = [(i.T.ravel(), j.T.ravel(), None)]
        return self._pos

    def reduce_rows(self, K: np.ndarray) -> np.ndarray:
        """``D^T K`` (duplication matrix) for a symmetric variable; ``K`` otherwise."""
        if self.kind != "symmetric":
            return K
        return K[self.ia] + self.dmask.reshape((-1,) + (1,) * (K.ndim - 1)) * K[self.ib]

    def reduce_cols(self, K: np.ndarray) -> np.ndarray:
        if self.kind != "symmetric":
            return K
        return K[:, self.ia] + self.dmask[None, :] * K[:, self.ib]

    def to_mat(self, x: np.ndarray) -> np.ndarray:
        r, c = self.shape
        v = x[self.off:self.off + self.size]
        if self.kind == "symmetric":
            X = np.empty(r * r)
            X[self.ia] = v
            X[self.ib] = v
            return X.reshape((r, r), order="F")
        return v.reshape((r, c), order="F")

    def from_mat(self, X: np.ndarray) -> np.ndarray:
        """Coordinates of a matrix (a symmetric one: its upper triangle)."""
        v = np.asarray(X, float).reshape(-1, order="F")
        return v[self.ia] if self.kind == "symmetric" else v


@dataclass
class _Cone:
    name: str
    group: str
    d: int
    C0: np.ndarray
    mats: list[tuple[int, np.ndarray, np.ndarray]]  # (var index, Lf d x r, Rf c x d)
    scals: list[tuple[int, np.ndarray]]  # (var index, G symmetric d x d)
    parts: list[tuple[int, int, int]] = field(default_factory=list)  # (lmi, start, size)


@dataclass
class Compiled:
    """A :class:`Problem` as the solver's data (see :func:`compile_problem`)."""

    problem: Problem
    vars: list[_VarInfo]
    cones: list[_Cone]
    c: np.ndarray
    H: np.ndarray | None
    N: int
    #: diagonal of H when H is diagonal (False: it is not; None: not checked yet)
    _hdiag: Any = field(default=None, repr=False)
    #: H^1/2 of the QR path, once computed
    _hhalf: Any = field(default=None, repr=False)

    def h_diag(self) -> np.ndarray | None:
        """The diagonal of ``H`` if ``H`` is diagonal (the designs' ``beta ||S U T||^2``
        with diagonal scalings), else ``None``."""
        if self._hdiag is None:
            H = self.H
            # (no N x N temporary: count the nonzeros on and off the diagonal)
            diag = H is not None and np.count_nonzero(H) == np.count_nonzero(np.diagonal(H))
            self._hdiag = np.diagonal(H).copy() if diag else False
        return None if self._hdiag is False else self._hdiag

    def hx(self, v: np.ndarray) -> np.ndarray:
        """``H v`` (0 without a quadratic objective)."""
        if self.H is None:
            return np.zeros_like(v)
        h = self.h_diag()
        return self.H @ v if h is None else h * v

    def forward(self, x: np.ndarray, terms: list | None = None) -> list[np.ndarray]:
        """``A_j(x)`` for every cone (``terms``: per cone ``(mats, scals)`` replacing the
        cone's own, e.g. the scaled factors of :meth:`scaled_terms`)."""
        Xs = [v.to_mat(x) if v.kind != "scalar" else x[v.off] for v in self.vars]
        out = []
        for j, cn in enumerate(self.cones):
            mats, scals = (cn.mats, cn.scals) if terms is None else terms[j]
            F = np.zeros((cn.d, cn.d))
            for vi, Lf, Rf in mats:
                T = Lf @ Xs[vi] @ Rf
                F += T + T.T
            for vi, G in scals:
                F += Xs[vi] * G
            out.append(F)
        return out

    def adjoint(self, Zs: list[np.ndarray], terms: list | None = None) -> np.ndarray:
        """``sum_j A_j^*(Z_j)`` (``terms`` as in :meth:`forward`)."""
        g = np.zeros(self.N)
        for j, (cn, Z) in enumerate(zip(self.cones, Zs, strict=True)):
            mats, scals = (cn.mats, cn.scals) if terms is None else terms[j]
            for vi, Lf, Rf in mats:
                v = self.vars[vi]
                G = 2.0 * (Lf.T @ Z @ Rf.T)
                g[v.off:v.off + v.size] += _grad(v, G)
            for vi, G in scals:
                g[self.vars[vi].off] += float(np.sum(G * Z))
        return g

    def scaled_terms(self, rtis: list[np.ndarray]) -> list:
        """Per cone the terms of the scaled operator ``rti^T A_j(x) rti``: ``(rti^T L,
        R rti)`` and ``rti^T G rti`` (with :meth:`forward` / :meth:`adjoint`, the scaled
        operator and its adjoint without a ``d x d`` congruence per call)."""
        out = []
        for cn, T in zip(self.cones, rtis, strict=True):
            out.append(([(vi, T.T @ Lf, Rf @ T) for vi, Lf, Rf in cn.mats],
                        [(vi, T.T @ G @ T) for vi, G in cn.scals]))
        return out

    def split(self, mats: list[np.ndarray]) -> list[np.ndarray]:
        """Per-cone matrices -> one block per LMI of the problem, in its order."""
        out: list[Any] = [None] * len(self.problem.lmis)
        for cn, X in zip(self.cones, mats, strict=True):
            for li, a, sz in cn.parts:
                out[li] = X[a:a + sz, a:a + sz].copy()
        return out

    def join(self, blocks: list[np.ndarray]) -> list[np.ndarray]:
        """Inverse of :meth:`split` (off-diagonal parts of merged cones set to 0)."""
        out = []
        for cn in self.cones:
            X = np.zeros((cn.d, cn.d))
            for li, a, sz in cn.parts:
                X[a:a + sz, a:a + sz] = blocks[li]
            out.append(X)
        return out

    def values(self, x: np.ndarray) -> dict[str, Any]:
        """``{name: value}`` of the variables at ``x``."""
        return {v.name: (float(x[v.off]) if v.kind == "scalar" else v.to_mat(x))
                for v in self.vars}

    def scaled_operator(self, rtis: list[np.ndarray]) -> np.ndarray:
        """``G`` with ``G^T G = sum_j A_j^* (V_j (.) V_j) A_j`` (``V_j = rti_j rti_j^T``).

        Row block j is ``vec(rti_j^T A_j(x) rti_j)``; built term by term from the
        Kronecker structure ``vec(L X R + R^T X^T L^T) = (R^T kron L) vec X +
        (L kron R^T) vec X^T``. Its QR factor is a Cholesky factor of the Schur
        complement computed without squaring the condition number.
        """
        rows = []
        for cn, rti in zip(self.cones, rtis, strict=True):
            G = np.zeros((cn.d * cn.d, self.N))
            for vi, Lf, Rf in cn.mats:
                v = self.vars[vi]
                Lt = rti.T @ Lf
                Rt = Rf @ rti
                K = np.kron(Rt.T, Lt)
                K2 = np.kron(Lt, Rt.T)
                if v.kind == "symmetric":
                    K += K2
                else:
                    K[:, v.perm] += K2
                G[:, v.off:v.off + v.size] += v.reduce_cols(K)
            for vi, Gs in cn.scals:
                G[:, self.vars[vi].off] += (rti.T @ Gs @ rti).reshape(-1, order="F")
            ia, w = _svec_index(cn.d)
            rows.append(G[ia] * w[:, None])  # svec rows: <X, Y> = svec(X) . svec(Y)
        return np.vstack(rows)

    def schur(self, Vs: list[np.ndarray]) -> np.ndarray:
        """``H + sum_j A_j^* (V_j (.) V_j) A_j`` from the Kronecker structure."""
        N = self.N
        M = np.zeros((N, N)) if self.H is None else self.H.copy()
        vs = self.vars
        for cn, V in zip(self.cones, Vs, strict=True):
            VL = [V @ Lf for _, Lf, _ in cn.mats]
            RV = [Rf @ V for _, _, Rf in cn.mats]
            VGV = [V @ G @ V for _, G in cn.scals]
            for k, (vk, Lk, Rk) in enumerate(cn.mats):
                a = vs[vk]
                for l in range(k, len(cn.mats)):
                    vl, Ll, Rl = cn.mats[l]
                    b = vs[vl]
                    A = Lk.T @ VL[l]
                    B = RV[l] @ Rk.T
                    C = Lk.T @ RV[l].T
                    D = Ll.T @ RV[k].T
                    K = _pair_block(a, b, A, B.T, C, D.T)
                    M[a.off:a.off + a.size, b.off:b.off + b.size] += K
                    if l != k:
                        M[b.off:b.off + b.size, a.off:a.off + a.size] += K.T
                for q, (vq, _) in enumerate(cn.scals):
                    col = _grad(a, 2.0 * (Lk.T @ VGV[q] @ Rk.T))
                    j = vs[vq].off
                    M[a.off:a.off + a.size, j] += col
                    M[j, a.off:a.off + a.size] += col
            for q, (vq, _) in enumerate(cn.scals):
                for t in range(q, len(cn.scals)):
                    vt, Gt = cn.scals[t]
                    val = float(np.sum(VGV[q] * Gt))
                    i, j = vs[vq].off, vs[vt].off
                    M[i, j] += val
                    if t != q:
                        M[j, i] += val
        return M

    def schur_batched(self, Vs: list[np.ndarray], out: np.ndarray | None = None, *,
                      full: bool = True) -> np.ndarray:
        """:meth:`schur` for large problems: the same matrix, formed with BLAS.

        The block of two matrix variables ``(X, Y)`` gathers, over every pair of their
        terms in every cone, the entries ``2 (A[i, k] B^T[j, l] + C[i, l] D^T[j, k])``
        (see :func:`_pair_block`) as one batched matrix product per variable pair:
        row ``p`` of the block (the coordinate ``X[i, j]``, or the two positions of a
        symmetric one) is ``vec(sum_t y_t x_t^T)`` with ``x_t, y_t`` rows of the small
        products ``A, D^T`` and ``B^T, C`` (:func:`_group_block`). Cost ``O(N^2 t)`` with
        ``t`` the number of term pairs, through BLAS, no index grid of size ``N^2``.

        Parameters
        ----------
        out
            An ``N x N`` array to fill (reused across iterations; overwritten).
        full
            Fill both triangles (default). ``False`` fills the blocks ``(X, Y)`` with X
            declared before Y and the diagonal blocks only: the upper triangle, all a
            Cholesky factorization of the (C-ordered) matrix reads.
        """
        N = self.N
        vs = self.vars
        M = np.zeros((N, N)) if out is None else out
        groups: dict[tuple[int, int], list] = {}
        adds: list[tuple[int, int, Any]] = []  # (row, column, value) of the scalar terms
        for cn, V in zip(self.cones, Vs, strict=True):
            VL = [V @ Lf for _, Lf, _ in cn.mats]
            VR = [V @ Rf.T for _, _, Rf in cn.mats]
            VGV = [V @ G @ V for _, G in cn.scals]
            for vk, Lk, Rk in cn.mats:
                a = vs[vk]
                for l, (vl, _, _) in enumerate(cn.mats):
                    if vl < vk:  # the block (Y, X) is the transpose of (X, Y)
                        continue
                    # A = L1^T V L2, B^T = R1 V R2^T, C = L1^T V R2^T, D^T = R1 V L2
                    groups.setdefault((vk, vl), []).append(
                        (Lk.T @ VL[l], Rk @ VR[l], Lk.T @ VR[l], Rk @ VL[l]))
                for q, (vq, _) in enumerate(cn.scals):
                    adds.append((vk, vq, _grad(a, 2.0 * (Lk.T @ VGV[q] @ Rk.T))))
            for q, (vq, _) in enumerate(cn.scals):
                for t in range(q, len(cn.scals)):
                    vt, Gt = cn.scals[t]
                    adds.append((vq, vt, float(np.sum(VGV[q] * Gt))))
        # every entry of the upper triangle is assigned once, then the sums added
        mats = [k for k, v in enumerate(vs) if v.kind != "scalar"]
        for ia_, ka in enumerate(mats):
            a = vs[ka]
            for kb in mats[ia_:]:
                b = vs[kb]
                blk = M[a.off:a.off + a.size, b.off:b.off + b.size]
                facs = groups.get((ka, kb))
                if facs is None:
                    blk[...] = 0.0
                else:
                    _group_block(a, b, facs, blk, SCHUR_ROWS)
                if full and ka != kb:
                    M[b.off:b.off + b.size, a.off:a.off + a.size] = blk.T
        sc = np.array([v.off for v in vs if v.kind == "scalar"], dtype=int)
        if sc.size:
            M[:, sc] = 0.0
            M[sc, :] = 0.0
        if full:  # the lower blocks of matrix variables that share no cone
            for ia_, ka in enumerate(mats):
                for kb in mats[ia_ + 1:]:
                    if (ka, kb) not in groups:
                        a, b = vs[ka], vs[kb]
                        M[b.off:b.off + b.size, a.off:a.off + a.size] = 0.0
        if self.H is not None:
            if self.h_diag() is None:
                M += self.H
            else:
                M.reshape(-1)[:: N + 1] += self._hdiag
        for ka, kq, val in adds:
            a, j = vs[ka], vs[kq].off
            if a.kind == "scalar":  # scalar-scalar
                i = a.off
                M[i, j] += val
                if i != j:
                    M[j, i] += val
            else:
                M[a.off:a.off + a.size, j] += val
                M[j, a.off:a.off + a.size] += val
        return M


def _group_block(a: _VarInfo, b: _VarInfo, facs: list, out: np.ndarray,
                 rows: int = 64) -> np.ndarray:
    """``out[...] =`` the sum of the reduced Schur blocks :func:`_pair_block` of the term
    pairs ``facs`` (each ``(A, B^T, C, D^T)``) between variables ``a`` (rows) and ``b``
    (columns).

    Row ``p`` of the block (coordinate ``X[i, j]`` at positions ``(i, j)`` and, for a
    symmetric X, ``(j, i)`` with weight 0 on the diagonal) is, over the positions
    ``(k, l)`` of Y, ``sum_t x_t[k] y_t[l]`` with ``x_t, y_t`` the rows
    ``(A[i], B^T[j])`` and ``(D^T[j], C[i])`` of each pair: one batched product
    ``Y_p^T X_p`` of ``(T x c_b)^T (T x r_b)`` per row, then (symmetric Y) the sum of
    the two positions of each coordinate; by chunks of ``rows`` rows, so that the
    ``rows x r_b c_b`` intermediate stays in cache and the result is written once.
    """
    pos = a.positions()
    T = 2 * len(pos) * len(facs)
    X = np.empty((a.size, T, b.shape[0]))  # rows x_t
    Y = np.empty((a.size, T, b.shape[1]))  # rows y_t
    t = 0
    for I, J, w in pos:
        for A, Bt, C, Dt in facs:
            np.take(A, I, axis=0, out=X[:, t])
            np.take(Dt, J, axis=0, out=X[:, t + 1])
            if w is not None:
                X[:, t:t + 2] *= w[:, None, None]
            np.take(Bt, J, axis=0, out=Y[:, t])
            np.take(C, I, axis=0, out=Y[:, t + 1])
            t += 2
    X *= 2.0
    Yt = Y.transpose(0, 2, 1)
    for p0 in range(0, a.size, rows):
        p1 = min(a.size, p0 + rows)
        # column e r_b + c: position Y[c, e]
        G = np.matmul(Yt[p0:p1], X[p0:p1]).reshape(p1 - p0, -1)
        if b.kind == "symmetric":
            o = np.take(G, b.ia, axis=1)
            o += b.dmask * np.take(G, b.ib, axis=1)
            G = o
        out[p0:p1] = G
    return out


def _pair_block(a: _VarInfo, b: _VarInfo, A, Bt, C, Dt) -> np.ndarray:
    """Reduced Schur block ``2 D_a^T (kron(B^T, A) + kron(D^T, C) Pi) D_b``.

    Entry ``(X[i, j], Y[k, l])`` of ``<He(L1 X R1), V He(L2 Y R2) V>`` is
    ``2 (A[i, k] B^T[j, l] + C[i, l] D^T[j, k])``; gathered directly in the variables'
    coordinates (a symmetric coordinate (i, j) sums its two positions), without the
    ``n^2 x n^2`` Kronecker products.
    """
    out = None
    for Ig, Jg, Kg, Lg, w in _pair_index(a, b):
        T = A[Ig, Kg] * Bt[Jg, Lg] + C[Ig, Lg] * Dt[Jg, Kg]
        if w is not None:
            T *= w
        out = T if out is None else out + T
    return 2.0 * out


_PAIRS: dict[tuple[int, int], list] = {}


def _pair_index(a: _VarInfo, b: _VarInfo) -> list:
    """Broadcast index grids (rows of a, columns of b) of :func:`_pair_block`, cached."""
    key = (id(a), id(b))
    hit = _PAIRS.get(key)
    if hit is not None and hit[0] is a and hit[1] is b:
        return hit[2]
    out = []
    for I, J, wa in a.positions():
        for K_, L, wb in b.positions():
            w = None
            if wa is not None or wb is not None:
                w = (np.ones(I.size) if wa is None else wa)[:, None] * (
                    np.ones(K_.size) if wb is None else wb)[None, :]
            out.append((I[:, None], J[:, None], K_[None, :], L[None, :], w))
    if len(_PAIRS) > 64:
        _PAIRS.clear()
    _PAIRS[key] = (a, b, out)
    return out


_SVEC: dict[int, tuple[np.ndarray, np.ndarray]] = {}


def _svec_index(d: int) -> tuple[np.ndarray, np.ndarray]:
    """Column-major indices of the lower triangle of a d x d matrix and the svec weights
    (1 on the diagonal, sqrt 2 off it)."""
    if d not in _SVEC:
        i, j = np.tril_indices(d)
        _SVEC[d] = (i + d * j, np.where(i == j, 1.0, math.sqrt(2.0)))
    return _SVEC[d]


def _svec(X: np.ndarray) -> np.ndarray:
    ia, w = _svec_index(X.shape[0])
    return X.reshape(-1, order="F")[ia] * w


def _smat(y: np.ndarray, d: int) -> np.ndarray:
    ia, w = _svec_index(d)
    X = np.zeros(d * d)
    X[ia] = y / w
    X = X.reshape((d, d), order="F")
    return X + np.tril(X, -1).T


def _grad(v: _VarInfo, G: np.ndarray) -> np.ndarray:
    """Gradient in v's coordinates of ``<G, X>`` (``G`` the full matrix gradient)."""
    g = G.reshape(-1, order="F")
    if v.kind == "symmetric":
        return g[v.ia] + v.dmask * g[v.ib]
    if v.kind == "scalar":
        return np.array([float(np.sum(G))])
    return g


def _merge_scalar_cones(cones: list[_Cone]) -> list[_Cone]:
    """Every 1 x 1 cone (a scalar inequality) into one diagonal cone (fewer, larger
    dense operations; the iterates stay diagonal on it in exact arithmetic)."""
    small = [cn for cn in cones if cn.d == 1]
    if len(small) < 2:
        return cones
    q = len(small)
    C0 = np.zeros((q, q))
    mats, scal, parts = [], {}, []
    for i, cn in enumerate(small):
        C0[i, i] = cn.C0[0, 0]
        for vi, Lf, Rf in cn.mats:
            L2 = np.zeros((q, Lf.shape[1]))
            L2[i] = Lf[0]
            R2 = np.zeros((Rf.shape[0], q))
            R2[:, i] = Rf[:, 0]
            mats.append((vi, L2, R2))
        for vi, G in cn.scals:
            G2 = scal.get(vi, np.zeros((q, q)))
            G2[i, i] += G[0, 0]
            scal[vi] = G2
        parts.append((cn.parts[0][0], i, 1))
    big = [cn for cn in cones if cn.d > 1]
    return big + [_Cone("scalar inequalities", "brl", q, C0, mats, list(scal.items()), parts)]


def compile_problem(pb: Problem) -> Compiled:
    """Turn a :class:`Problem` into the solver's data (full-size factors, merged terms)."""
    vars_: list[_VarInfo] = []
    index: dict[str, int] = {}
    off = 0
    for v in pb.variables:
        r, c = v.shape
        vi = _VarInfo(v.name, v.kind, (r, c), off, v.size)
        if v.kind == "symmetric":
            ii, jj = np.triu_indices(r)  # coordinates (i, j), i <= j
            vi.ia = ii + r * jj
            vi.ib = jj + r * ii
            vi.dmask = (ii != jj).astype(float)
        elif v.kind == "full":
            i, j = np.meshgrid(np.arange(r), np.arange(c), indexing="ij")
            # vec(X^T)[j + c i] = vec(X)[i + r j]
            perm = np.empty(r * c, dtype=int)
            perm[(j + c * i).ravel()] = (i + r * j).ravel()
            vi.perm = perm
        index[v.name] = len(vars_)
        vars_.append(vi)
        off += v.size
    N = off
    cones = []
    for lm in pb.lmis:
        d = lm.dim
        o = lm.offsets()
        sg = -1.0 if lm.sense == "<<" else 1.0
        C0 = -lm.margin * np.eye(d)
        mats: list[tuple[int, np.ndarray, np.ndarray]] = []
        scal: dict[int, np.ndarray] = {}
        for t in lm.terms:
            i0, i1 = o[t.row], o[t.row + 1]
            j0, j1 = o[t.col], o[t.col + 1]
            if t.var is None or pb.variable(t.var).kind == "scalar":
                G = np.zeros((d, d))
                G[i0:i1, j0:j1] = sg * t.G
                G = G + G.T if t.row != t.col else (G + G.T) / 2
                if t.var is None:
                    C0 = C0 + G
                else:
                    k = index[t.var]
                    scal[k] = scal.get(k, 0) + G
                continue
            k = index[t.var]
            r, c = t.L.shape[1], t.R.shape[0]
            Lf = np.zeros((d, r))
            Lf[i0:i1] = sg * t.L * (1.0 if (t.row != t.col or t.he) else 0.5)
            Rf = np.zeros((c, d))
            Rf[:, j0:j1] = t.R
            for q, (kq, Lq, Rq) in enumerate(mats):  # merge terms sharing X and R
                if kq == k and Rq.shape == Rf.shape and np.array_equal(Rq, Rf):
                    mats[q] = (kq, Lq + Lf, Rq)
                    break
            else:
                mats.append((k, Lf, Rf))
        cones.append(_Cone(lm.name, lm.group, d, C0, mats, list(scal.items()),
                           [(len(cones), 0, d)]))
    cones = _merge_scalar_cones(cones)
    c = np.zeros(N)
    for name, Cm in pb.linear.items():
        v = vars_[index[name]]
        if v.kind == "scalar":
            c[v.off] += float(Cm)
        else:
            c[v.off:v.off + v.size] += _grad(v, np.asarray(Cm, float))
    H = None
    if pb.quadratic:
        H = np.zeros((N, N))
        for name, beta, L, R in pb.quadratic:
            v = vars_[index[name]]
            K = 2.0 * beta * np.kron(R @ R.T, L.T @ L)
            if v.kind == "symmetric":
                K = v.reduce_cols(v.reduce_rows(K))
            H[v.off:v.off + v.size, v.off:v.off + v.size] += K
    return Compiled(pb, vars_, cones, c, H, N)


@dataclass
class NativeResult:
    """What :func:`solve` found.

    Attributes
    ----------
    status : str
        ``"optimal"``, ``"infeasible"`` (a certificate ``z`` was found),
        ``"unbounded"``, ``"optimal_inaccurate"``, ``"infeasible_inaccurate"`` (the
        iteration headed for a certificate without reaching it) or ``"failed"``.
    x, s, z
        Primal coordinates, cone slacks ``s_j = C0_j + A_j(x)`` and dual matrices.
    values : dict
        Variable values (``x`` unpacked).
    objective : float
        Primal objective ``1/2 x^T H x + c^T x`` (plus the problem's constant).
    iterations : int
    residuals : dict
        ``primal``, ``dual`` (relative), ``gap`` (absolute ``<s, z>``), ``gap_rel``.
    infeasible_groups : list of str
        For ``"infeasible"``: the groups of the LMIs on which the certificate ``z``
        puts weight (the bounds that cannot be met together).
    engine : str
        ``"compiled"`` or ``"python"``: the iteration that produced it (see ``engine``
        of :func:`solve`).
    single_iterations : int
        Iterations whose direction came from a single-precision factorization of the
        Schur complement (large problems, :data:`MIXED_ABOVE`).
    schur_time_s, factor_time_s : float
        Seconds spent forming (with its equilibration, or the equilibrated
        single-precision copy of large problems) and factoring the Schur complement
        (the numpy loop; 0 from the compiled one).
    """

    status: str
    x: np.ndarray
    s: list[np.ndarray]
    z: list[np.ndarray]
    values: dict[str, Any]
    objective: float
    iterations: int
    solve_time_s: float
    residuals: dict[str, float] = field(default_factory=dict)
    infeasible_groups: list[str] = field(default_factory=list)
    message: str = ""
    engine: str = "python"
    #: iterations whose Newton direction came from a single-precision factorization
    #: of the Schur complement (large problems, see :data:`MIXED_ABOVE`)
    single_iterations: int = 0
    #: seconds spent forming (with its equilibration, or the equilibrated
    #: single-precision copy of large problems) and factoring the Schur complement
    #: (the numpy loop; 0 from the compiled one)
    schur_time_s: float = 0.0
    factor_time_s: float = 0.0


def _nt(s: np.ndarray, z: np.ndarray):
    """NT scaling ``r`` (``W = r r^T``, ``W z W = s``), ``rti = r^-T``, and ``lambda``."""
    Ls = np.linalg.cholesky(s)
    Lz = np.linalg.cholesky(z)
    Uu, lam, Vt = np.linalg.svd(Lz.T @ Ls)
    isq = 1.0 / np.sqrt(lam)
    r = (Ls @ Vt.T) * isq[None, :]
    rti = (Lz @ Uu) * isq[None, :]
    return r, rti, lam


def _upper_to_single(M: np.ndarray, dinv: np.ndarray, out: np.ndarray,
                     rows: int = 128) -> None:
    """``out <- diag(dinv) M diag(dinv)`` in single precision, on the upper triangle
    (and diagonal) of the C-ordered ``M`` only (all that ``potrf`` reads of it): one pass
    over half of ``M``, by blocks of ``rows`` rows scaled in double precision."""
    N = M.shape[0]
    for r0 in range(0, N, rows):
        r1 = min(N, r0 + rows)
        blk = M[r0:r1, r0:] * dinv[r0:r1, None]
        blk *= dinv[None, r0:]
        out[r0:r1, r0:] = blk


_potrf = scipy.linalg.lapack.get_lapack_funcs("potrf", dtype=np.float64)
_spotrf = scipy.linalg.lapack.get_lapack_funcs("potrf", dtype=np.float32)
_dsymv = scipy.linalg.blas.get_blas_funcs("symv", dtype=np.float64)
_TRSV = {np.dtype(np.float64): scipy.linalg.blas.get_blas_funcs("trsv", dtype=np.float64),
         np.dtype(np.float32): scipy.linalg.blas.get_blas_funcs("trsv", dtype=np.float32)}


def _chol_solve(L: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``(L L^T)^-1 v`` for a lower Cholesky factor ``L`` (float64 or float32, Fortran
    order), column by column with two triangular solves (trsv).

    LAPACK's potrs goes through trsm, which OpenBLAS runs slowly on one or two
    right-hand sides: measured at order 3047, 8.2 ms per solve against 2.8 ms for the
    two trsv (1.1 ms in single precision).
    """
    trsv = _TRSV[L.dtype]

    def one(b):
        return trsv(L, trsv(L, b.astype(L.dtype), lower=1), lower=1, trans=1)

    if v.ndim == 1:
        return one(v)
    return np.column_stack([one(v[:, j]) for j in range(v.shape[1])])


def _upper_residual(Mu: np.ndarray, y: np.ndarray, b: np.ndarray,
                    w: np.ndarray | None = None) -> float:
    """``max_j ||w (M y_j - b_j)|| / ||w b_j||`` with ``M`` given by the upper triangle of
    the C-ordered ``Mu`` (the lower one of its Fortran-ordered transpose) and ``w`` a
    positive weight per row (default 1). With ``w = 1 / sqrt(diag M)`` it is the residual
    of the Jacobi-equilibrated system ``(W M W) (y / w) = w b``."""
    worst = 0.0
    for j in range(y.shape[1]):
        r = _dsymv(1.0, Mu.T, y[:, j], lower=1) - b[:, j]
        bj = b[:, j]
        if w is not None:
            r, bj = r * w, bj * w
        nb = float(np.linalg.norm(bj))
        nr = float(np.linalg.norm(r))
        worst = max(worst, nr / nb if nb > 0 else nr)
    return worst


#: Order of the factorization timed at the start of each large solve, with one thread
#: and with the configured ones (:class:`_BlasThreads`; ~50 ms in all). Measured on the
#: idle 2-core machine, two threads against one: 1.58x the time at order 800 (their
#: start-up dominates), 0.69x at 1200, 0.64x at 1600, 0.74x at 3044 (talos-full).
PROBE_N = 1200
#: The configured threads factor the Schur complement only where they took at most this
#: fraction of one thread's time on the probe: on a loaded machine OpenBLAS's threads
#: wait on each other (talos-full hinf measured 64.9 s with two threads instead of
#: 6.2 s with one while another job held the second core).
PROBE_GAIN = 0.85


def _blas_libs() -> list:
    """threadpoolctl's controllers of the loaded BLAS libraries (found once; empty
    without threadpoolctl)."""
    if _BlasThreads._libs is None:
        try:
            from threadpoolctl import ThreadpoolController

            _BlasThreads._libs = [lib for lib in ThreadpoolController().lib_controllers
                                  if lib.user_api == "blas"]
        except Exception:  # noqa: BLE001 - no control: the BLAS as configured
            _BlasThreads._libs = []
    return _BlasThreads._libs


@contextlib.contextmanager
def one_blas_thread():
    """One BLAS thread inside, the configured numbers restored after. The small
    problems' products and factorizations lose to the threads' start-up: measured on
    the idle 2-core machine with the default two threads against one, go2 robust
    176 / 81 ms and the go2 observer design 4.32 / 2.71 s (the compiled iteration)."""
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
    iteration (the threads' start-up costs more than they save there: talos-full ran
    7 % slower with two threads everywhere); for the factorization of the Schur
    complement the number configured at entry (the environment's ``OMP_NUM_THREADS`` /
    ``OPENBLAS_NUM_THREADS``, else one per core) where a probe factorization
    (:data:`PROBE_N`) shows they pay now (:data:`PROBE_GAIN`), else one. Without
    threadpoolctl nothing is changed. :meth:`restore` sets the configured numbers back."""

    _libs: list | None = None

    def __init__(self) -> None:
        self.libs = _blas_libs()
        self.configured = [lib.num_threads for lib in self.libs]
        self.big = max(self.configured, default=1)
        #: (seconds with one thread, with the configured ones) of the probe, or None
        self.probe: tuple[float, float] | None = None
        self.factor_threads = 1
        if self.big > 1:
            try:
                for _ in range(2):  # (a second probe where the first says no: measured
                    # one false "no" in six on the idle machine)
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


def _h_half(cp_: Compiled) -> np.ndarray | None:
    """``H^1/2`` (rows spanning the range of H) for the QR path, or None."""
    if cp_.H is None:
        return None
    if cp_._hhalf is None:
        lamH, QH = np.linalg.eigh(cp_.H)
        keep = lamH > 1e-14 * max(1.0, float(lamH.max()))
        cp_._hhalf = np.sqrt(lamH[keep])[:, None] * QH[:, keep].T
    return cp_._hhalf


def _add_dir(d, c_):
    """The sum of two directions ``(dx, ds~, dz~, dtau, dkap)``."""
    return (d[0] + c_[0], [X + Y for X, Y in zip(d[1], c_[1], strict=True)],
            [X + Y for X, Y in zip(d[2], c_[2], strict=True)], d[3] + c_[3], d[4] + c_[4])


def _pd_at(lam: np.ndarray, dtil: np.ndarray, a: float) -> bool:
    """Whether ``diag(lam) + a dtil`` is positive definite (a Cholesky factorization)."""
    T = a * dtil
    T[np.diag_indices_from(T)] += lam
    try:
        np.linalg.cholesky(T)
    except np.linalg.LinAlgError:
        return False
    return True


def _centrality_rhs(lam: np.ndarray, dst: np.ndarray, dzt: np.ndarray, a: float,
                    lo: float, hi: float) -> np.ndarray:
    """Right-hand side of a centrality corrector (Gondzio, 1996; for the cone of
    positive semidefinite matrices in the NT-scaled space): the Jordan product ``v`` of
    the trial point ``(diag(lam) + a ds~, diag(lam) + a dz~)`` has its eigenvalues
    moved into ``[lo, hi]`` (a neighbourhood of ``sigma mu``), the upward moves of the
    large ones capped at ``hi``; returns that move ``Q (t - e) Q^T``."""
    Sh = a * dst
    Zh = a * dzt
    Sh[np.diag_indices_from(Sh)] += lam
    Zh[np.diag_indices_from(Zh)] += lam
    e, Q = np.linalg.eigh((Sh @ Zh + Zh @ Sh) / 2)
    t = np.maximum(np.clip(e, lo, hi) - e, -hi)
    return (Q * t) @ Q.T


_SYEVR = scipy.linalg.lapack.get_lapack_funcs("syevr", dtype=np.float64)


def _min_eig(X: np.ndarray) -> float:
    """Smallest eigenvalue of the symmetric ``X`` (its lower triangle, as ``eigvalsh``
    reads it), by LAPACK ``syevr`` for that one eigenvalue: measured 1.7 against 2.7 ms
    for all of them at order 211, 0.12 against 0.19 ms at 52."""
    w, _, _, _, info = _SYEVR(X.T, compute_v=0, range="I", il=1, iu=1, lower=0)
    if info != 0:  # (not seen; the full decomposition as the fallback)
        return float(np.linalg.eigvalsh(X)[0])
    return float(w[0])


def _max_step(lam: np.ndarray, dtil: np.ndarray, one: bool = False) -> float:
    """Largest ``a`` with ``diag(lam) + a dtil >= 0`` (``one``: from the smallest
    eigenvalue alone, :func:`_min_eig`, as the large problems do; else from ``eigvalsh``,
    the rounding the small problems' tests and compiled kernel were measured with)."""
    isq = 1.0 / np.sqrt(lam)
    X = isq[:, None] * dtil * isq[None, :]
    e = _min_eig(X) if one else float(np.linalg.eigvalsh(X)[0])
    return math.inf if e >= 0 else -1.0 / e


#: The statuses that answer the problem (a cold start ending otherwise may be repeated).
_VERDICTS = ("optimal", "infeasible", "unbounded")


def solve(pb: Problem | Compiled, *, tol: float = DEFAULT_TOL,
          tol_feas: float = DEFAULT_TOL_FEAS, max_iter: int = 100,
          warm: NativeResult | None = None, verbose: bool = False,
          qr_size: int | None = None, engine: str | None = None) -> NativeResult:
    """Solve a :class:`~hinfwalk.design.problem.Problem` (or its compiled form).

    Parameters
    ----------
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
        (:mod:`~hinfwalk.design.backends.native_jit`; same iterates to rounding);
        ``"python"``: this function's numpy loop; ``"auto"`` (default, or the
        environment variable ``HINFWALK_NATIVE_ENGINE``): the compiled one where numba
        is importable and the problem is within its size rule, unless ``verbose``.
    """
    t0 = time.perf_counter()
    cp_ = pb if isinstance(pb, Compiled) else compile_problem(pb)
    engine = engine or os.environ.get("HINFWALK_NATIVE_ENGINE", "auto")
    if engine not in ("auto", "python", "compiled"):
        raise ValueError(f"engine must be 'auto', 'python' or 'compiled', got {engine!r}")
    z0 = cold_scale(cp_)
    kw = dict(tol=tol, tol_feas=tol_feas, max_iter=max_iter, warm=warm, verbose=verbose,
              qr_size=qr_size, engine=engine, t0=t0)
    res = _solve_from(cp_, z0=z0, **kw)
    if warm is None and z0 != 1.0 and cp_.N < Z0_LARGE_N and res.status not in _VERDICTS:
        # a cold start from the problem's larger multiplier scale that ended without a
        # verdict: once more from z = I. Measured on 1600 random problems (14) / (21)
        # with bounds, 200 per family, where Clarabel has an answer: z0 = 100 alone
        # ended inaccurate on 19, z = I alone on 13, the two in turn on 11 (a small
        # problem's second solve costs milliseconds)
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
                engine: str, t0: float) -> NativeResult:
    """One solve of :func:`solve` (its engine choice), cold starts from ``z0``."""
    # (the compiled kernel's size rule stays below BATCHED_N: a large problem on "auto"
    # does not import numba, ~0.25 s)
    # "auto" runs the compiled kernel only where it is loaded or cached on disk: where it
    # is not (first use after an install), the numpy loop answers and the kernel is
    # compiled by a background process (native_jit.ready), so no solve waits for numba
    if engine == "compiled" or (engine == "auto" and not verbose and cp_.N < BATCHED_N):
        from hinfwalk.design.backends import native_jit

        if engine == "compiled" or (native_jit.prefer(cp_) and native_jit.ready()):
            return _solve_compiled(cp_, tol=tol, tol_feas=tol_feas, max_iter=max_iter,
                                   warm=warm, qr_size=QR_SIZE if qr_size is None else qr_size,
                                   t0=t0, z0=z0)
    blas = _BlasThreads() if cp_.N >= BATCHED_N else None
    if blas is not None:
        blas.few()
    try:
        return _solve_loop(cp_, tol=tol, tol_feas=tol_feas, max_iter=max_iter, warm=warm,
                           verbose=verbose, qr_size=qr_size, t0=t0, blas=blas, z0=z0)
    finally:
        if blas is not None:
            blas.restore()


def _solve_compiled(cp_: Compiled, *, tol: float, tol_feas: float, max_iter: int,
                    warm: NativeResult | None, qr_size: int, t0: float,
                    z0: float | None = None) -> NativeResult:
    """One solve through the compiled kernel (:mod:`~hinfwalk.design.backends.native_jit`;
    same arguments and result as the numpy loop; ``z0`` the cold start's multiplier
    scale, default :func:`cold_scale`).

    Where the kernel reaches the point at which the numpy loop factors the scaled
    operator by QR, the problem is solved again from the start by the numpy loop.
    """
    from hinfwalk.design.backends import native_jit

    P = native_jit.pack(cp_)
    x, s, z, tau, kap = _start(cp_, warm, z0)
    fits = cp_.N * sum(cn.d**2 for cn in cp_.cones) <= qr_size
    prm = np.array([tol, tol_feas, float(max_iter), TOL_INFEAS, float(STALL), STEP,
                    float(REFINE), REFINE_BELOW, 1.0 if fits else 0.0])
    with one_blas_thread():  # (LAPACK on these sizes: threads cost more than they save)
        out = native_jit.run(P, np.array(x, float), native_jit.flat(s), native_jit.flat(z),
                             float(tau), float(kap), prm)
    (code, it, x, s, z, tau, kap, res, bscore, bx, bs, bz, bres, bit) = out
    if code == native_jit.QR_CODE:
        return _solve_from(cp_, z0=cold_scale(cp_) if z0 is None else z0, tol=tol,
                           tol_feas=tol_feas, max_iter=max_iter, warm=warm, verbose=False,
                           qr_size=qr_size, engine="python", t0=t0)
    names = ("primal", "dual", "gap", "gap_rel", "pobj", "dobj")
    best = (bscore, bx, native_jit.unflat(bs, cp_), native_jit.unflat(bz, cp_),
            dict(zip(names, map(float, bres), strict=True)), int(bit))
    resd: dict[str, Any] = dict(zip(names, map(float, res), strict=True))
    result = _result(cp_, native_jit.STATUS.get(int(code), "failed"),
                     native_jit.message(int(code), STALL), int(it), x,
                     native_jit.unflat(s, cp_), native_jit.unflat(z, cp_), float(tau),
                     float(kap), best, resd, time.perf_counter() - t0)
    result.engine = "compiled"
    return result


def warm_up() -> float:
    """Load the compiled kernel now (from the on-disk cache, or compile it), so that a
    solve that is timed afterwards does not pay for it; returns the seconds it took (0
    without numba, or when this process has already loaded it). ``hinfwalk warmup`` and
    the background compile (:func:`~hinfwalk.design.backends.native_jit.ready`) call it.

    A 2 x 2 LMI and a scalar bound: the same argument types as every problem, so the
    kernel it loads is the one every later solve runs.
    """
    from hinfwalk.design.backends import native_jit

    if not native_jit.AVAILABLE or native_jit._kernel.signatures:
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


def _solve_loop(cp_: Compiled, *, tol: float, tol_feas: float, max_iter: int,
                warm: NativeResult | None, verbose: bool, qr_size: int | None, t0: float,
                blas: _BlasThreads | None, z0: float | None = None) -> NativeResult:
    """The iteration of :func:`solve` (numpy); ``blas`` (large problems) switches the
    BLAS threads around the factorization; ``z0``: the cold start's multiplier scale
    (default :func:`cold_scale`)."""
    cones = cp_.cones
    nu = sum(cn.d for cn in cones)
    c, N = cp_.c, cp_.N
    C0 = [cn.C0 for cn in cones]
    nC0 = math.sqrt(sum(float(np.sum(X * X)) for X in C0))
    nc = float(np.linalg.norm(c))
    Hx = cp_.hx
    qr_size = QR_SIZE if qr_size is None else qr_size
    Mbuf = None  # the Schur complement, formed and factored in place every iteration
    M32 = None  # its single-precision copy (factored while ``single`` holds)
    single = MIXED_ABOVE > 0  # single-precision factorizations still allowed (monotone)
    n_single = 0
    t_schur = t_factor = 0.0  # seconds forming / factoring the Schur complement
    rx_due = None  # after a single-precision step: the dual residual it had to reach

    x, s, z, tau, kap = _start(cp_, warm, z0)

    status, msg = "failed", "iteration limit"
    it = 0
    res: dict[str, float] = {}
    best = None
    for it in range(max_iter + 1):
        Ax = cp_.forward(x)
        Atz = cp_.adjoint(z)
        hx = Hx(x)
        xHx = float(x @ hx)
        rx = hx - Atz + c * tau
        rz = [S - F - Cc * tau for S, F, Cc in zip(s, Ax, C0, strict=True)]
        nrx = float(np.linalg.norm(rx))
        if rx_due is not None and nrx > rx_due:
            single = False  # the single factor's direction did not reduce it (MIXED_ABOVE)
        rx_due = None
        C0z = sum(float(np.sum(Cc * Z)) for Cc, Z in zip(C0, z, strict=True))
        cx = float(c @ x)
        rt = kap + cx + C0z + xHx / tau
        sz = sum(float(np.sum(S * Z)) for S, Z in zip(s, z, strict=True))
        mu = (sz + tau * kap) / (nu + 1)
        # -- termination on the normalized iterate
        pres = math.sqrt(sum(float(np.sum(R * R)) for R in rz)) / tau / (1.0 + nC0)
        # dual residual relative to the size of its terms (the multipliers of the LMIs
        # are O(100) on the designs, so 1 + ||c|| alone would ask more than double
        # precision gives through the normal equations)
        dres = float(np.linalg.norm(rx)) / tau / (
            1.0 + max(nc, float(np.linalg.norm(Atz)) / tau, float(np.linalg.norm(hx)) / tau))
        pobj = 0.5 * xHx / tau**2 + cx / tau
        dobj = -0.5 * xHx / tau**2 - C0z / tau
        gap = sz / tau**2
        gap_rel = abs(pobj - dobj) / max(1.0, min(abs(pobj), abs(dobj)))
        res = {"primal": pres, "dual": dres, "gap": gap, "gap_rel": gap_rel,
               "pobj": pobj, "dobj": dobj}
        if verbose:
            print(f"{it:3d} pobj {pobj:+.8e} dobj {dobj:+.8e} pres {pres:.1e} dres {dres:.1e} "
                  f"gap {gap:.1e} tau {tau:.1e} kap {kap:.1e} <C0,z> {C0z:.1e} "
                  f"|A*z| {np.linalg.norm(Atz):.1e} |x| {np.linalg.norm(x):.1e}")
        score = max(pres, dres, min(gap, gap_rel))
        if best is None or score < best[0]:
            best = (score, x / tau, [S / tau for S in s], [Z / tau for Z in z], dict(res), it)
        if pres <= tol_feas and dres <= tol_feas and (gap <= tol or gap_rel <= tol):
            status, msg = "optimal", ""
            break
        if best[0] <= 1e-4 and best[0] < score and it - best[5] >= STALL and kap < tau:
            # (no stall while kappa > tau: the iterate heads for a certificate)
            msg = f"no progress in {STALL} iterations"
            break
        # infeasibility certificates (unnormalized iterate)
        # z >= 0 with ||A^*(z)|| <= t (-<C0, z>) proves <z, C0 + A(x)> < 0, i.e. no
        # feasible x, for every ||x|| < 1 / t (scaled units, where designs have
        # ||x|| = O(1..100))
        if C0z < 0 and float(np.linalg.norm(Atz)) <= TOL_INFEAS * -C0z:
            status, msg = "infeasible", "primal infeasible (dual certificate)"
            break
        if cx < 0:
            As_ = math.sqrt(sum(float(np.sum((S - F) ** 2)) for S, F in zip(s, Ax, strict=True)))
            if As_ <= tol * -cx and float(np.linalg.norm(hx)) <= tol * -cx:
                status, msg = "unbounded", "dual infeasible (primal ray)"
                break
        if it == max_iter:
            break
        if tau < 1e-60 * max(1.0, kap):
            msg = "tau vanished without a certificate within TOL_INFEAS"
            break
        # -- scaling and Schur complement
        try:
            nts = [_nt(S, Z) for S, Z in zip(s, z, strict=True)]
        except np.linalg.LinAlgError:
            msg = "lost positive definiteness"
            break
        Vs = [rti @ rti.T for _, rti, _ in nts]  # W^-1
        # Cholesky of the Schur complement; should it fail (not positive definite in
        # floating point), a QR factorization of the scaled operator, if it fits qr_size
        fits = qr_size is not None and cp_.N * sum(cn.d**2 for cn in cones) <= qr_size
        use_qr = False  # QR only where the Cholesky factorization fails
        fac = None
        batched = N >= BATCHED_N
        t_in = time.perf_counter()
        if not batched:
            M = cp_.schur(Vs)
            dM = np.diag(M)
            dg = np.sqrt(np.maximum(dM, 1e-30 * max(1.0, float(np.max(dM)))))
            Ms = M / dg[:, None] / dg[None, :]  # Jacobi equilibration before Cholesky
            t_fac0 = time.perf_counter()
            t_schur += t_fac0 - t_in
            for shift in (0.0, 1e-13, 1e-10):
                try:
                    Ms[np.diag_indices_from(Ms)] += shift
                    fac = scipy.linalg.cho_factor(Ms, lower=True, check_finite=False)
                    break
                except np.linalg.LinAlgError:
                    continue
            t_factor += time.perf_counter() - t_fac0
        else:
            # large: M formed into one reused buffer (upper triangle), factored in place
            # (in single precision far from the optimum, see MIXED_ABOVE). Only the
            # single-precision copy is equilibrated (its range; scaled while it is
            # made): Cholesky in double is unaffected by a diagonal scaling (its
            # rounding errors scale with it, van der Sluis), and the pass over M cost
            # ~9 ms an iteration at order 3047.
            single = single and max(pres, dres) > MIXED_ABOVE
            shift = 0.0
            for step in (0.0, 1e-13, 1e-10):
                # (re)formed on each try: the factorization overwrites it
                Mbuf = cp_.schur_batched(Vs, out=Mbuf, full=False)
                dM = Mbuf.diagonal().copy()
                dg = np.sqrt(np.maximum(dM, 1e-30 * max(1.0, float(np.max(dM)))))
                shift += step
                if shift:  # relative to the diagonal: + shift I after equilibration
                    Mbuf.reshape(-1)[:: N + 1] += shift * dg * dg
                # the upper triangle of the C-ordered M is the lower one of M^T
                info = 1
                if single:
                    if M32 is None:
                        M32 = np.empty((N, N), dtype=np.float32)
                    # (Mbuf kept: the check, or double if need be)
                    _upper_to_single(Mbuf, 1.0 / dg, M32)
                    t_fac0 = time.perf_counter()
                    t_schur += t_fac0 - t_in
                    if blas is not None:
                        blas.many()
                    Lc, info = _spotrf(M32.T, lower=1, overwrite_a=1, clean=0)
                    single = info == 0
                else:
                    t_fac0 = time.perf_counter()
                    t_schur += t_fac0 - t_in
                    if blas is not None:
                        blas.many()
                if info != 0:
                    Lc, info = _potrf(Mbuf.T, lower=1, overwrite_a=1, clean=0)
                if blas is not None:
                    blas.few()
                t_in = time.perf_counter()
                t_factor += t_in - t_fac0
                if info == 0:
                    fac = (Lc, True)
                    break
        if fac is None:
            if not fits:
                msg = "Schur complement not positive definite"
                break
            use_qr = True
        if use_qr:
            # R of a QR factorization of [H^1/2; G]: R^T R = M without forming M
            Gm = cp_.scaled_operator([rti for _, rti, _ in nts])
            Hhalf = _h_half(cp_)
            if Hhalf is not None:
                Gm = np.vstack([Hhalf, Gm])
            Rq = scipy.linalg.qr(Gm, mode="r", check_finite=False)[0][: cp_.N]
            fac = None

        def sol(v):
            if fac is None:
                w = scipy.linalg.solve_triangular(Rq, v, trans="T", check_finite=False)
                return scipy.linalg.solve_triangular(Rq, w, check_finite=False)
            if batched:
                if fac[0].dtype == np.float64:  # (factor of M itself)
                    return _chol_solve(fac[0], v)
                dgv = dg if v.ndim == 1 else dg[:, None]  # (of the equilibrated M)
                return _chol_solve(fac[0], v / dgv) / dgv
            return scipy.linalg.cho_solve(fac, v / dg, check_finite=False) / dg

        ncn = len(cones)
        rtis = [rti for _, rti, _ in nts]
        # the whole solve in the scaled space (X~ = rti^T X rti), where the data are
        # O(lambda): no product with W^-1 (entries up to 1/mu) is ever formed
        if use_qr:
            sizes = [cn.d * (cn.d + 1) // 2 for cn in cones]
            Gc = Gm[Gm.shape[0] - sum(sizes):]
            cuts = np.cumsum([0] + sizes)

            def Gap(v):
                y = Gc @ v
                return [_smat(y[cuts[k]:cuts[k + 1]], cones[k].d) for k in range(ncn)]

            def GTap(Xs):
                return Gc.T @ np.concatenate([_svec((X + X.T) / 2) for X in Xs])
        elif batched:
            # large cones: the scaled factors once, no congruence per application
            st = cp_.scaled_terms(rtis)

            def Gap(v):
                return cp_.forward(v, st)

            def GTap(Xs):
                return cp_.adjoint(Xs, st)
        else:
            def Gap(v):
                return [rtis[k].T @ F @ rtis[k] for k, F in enumerate(cp_.forward(v))]

            def GTap(Xs):
                return cp_.adjoint([rtis[k] @ X @ rtis[k].T for k, X in enumerate(Xs)])

        def ys_of(rcs):
            # Y_k = rc_k <> lambda_k (inverse of the Jordan product with diag(lambda))
            return [2.0 * rcs[k] / (nts[k][2][:, None] + nts[k][2][None, :])
                    for k in range(ncn)]

        # Every direction is computed and carried in the scaled space: ds~ = rti^T ds rti,
        # dz~ = r^T dz r (so that ds~ + dz~ = Y and rti^T A(dx) rti = G dx); ds and dz
        # themselves are formed once, for the step taken.
        C0t = [rtis[k].T @ C0[k] @ rtis[k] for k in range(ncn)]
        rzt = [rtis[k].T @ rz[k] @ rtis[k] for k in range(ncn)]
        rc_a = [-np.diag(lam**2) for _, _, lam in nts]  # the predictor's complementarity
        if batched:
            # dx2 and the predictor's first solve in one call (two right-hand sides)
            rhs = np.column_stack(
                [c + GTap(C0t), -rx + GTap([Y + R for Y, R in zip(ys_of(rc_a), rzt, strict=True)])])
            both = sol(rhs)
            if fac is not None and fac[0].dtype == np.float32:
                # the single factor's solve checked on the double (equilibrated) matrix
                if _upper_residual(Mbuf, both, rhs, 1.0 / dg) > MIXED_RTOL:
                    single = False
                    t_fac0 = time.perf_counter()
                    if blas is not None:
                        blas.many()
                    Lc, info = _potrf(Mbuf.T, lower=1, overwrite_a=1, clean=0)
                    if blas is not None:
                        blas.few()
                    t_factor += time.perf_counter() - t_fac0
                    if info != 0:
                        msg = "Schur complement not positive definite"
                        break
                    fac = (Lc, True)
                    both = sol(rhs)
                else:
                    n_single += 1
            dx2, dx1_a = -both[:, 0], both[:, 1]
        else:
            dx2, dx1_a = -sol(c + GTap(C0t)), None
        Gdx2 = Gap(dx2)
        dz2t = [-C0t[k] - Gdx2[k] for k in range(ncn)]
        cHx = c + 2.0 * hx / tau
        den0 = -kap / tau + float(cHx @ dx2) + sum(
            float(np.sum(C0t[k] * dz2t[k])) for k in range(ncn)) - xHx / tau**2

        def solve_full(r1, r2t, r3, Ys, r5, dx1=None):
            # the Newton system   H dx - A^* dz + c dtau = r1,  ds - A dx - C0 dtau = r2,
            # dkap + (c + 2 H x / tau)^T dx + <C0, dz> - (x^T H x / tau^2) dtau = r3,
            # ds + W dz W = r Y r^T,  kap dtau + tau dkap = r5,  through the Schur
            # complement, in the scaled space (r2t = rti^T r2 rti, None for 0; Ys: the
            # scaled right-hand sides Y of the complementarity rows; dx1: M^-1 (r1 +
            # G^T bt) where already solved); returns (dx, ds~, dz~, dtau, dkap)
            bt = Ys if r2t is None else [Ys[k] - r2t[k] for k in range(ncn)]
            if dx1 is None:
                dx1 = sol(r1 + GTap(bt))
            Gdx1 = Gap(dx1)
            dz1t = [bt[k] - Gdx1[k] for k in range(ncn)]
            num = r3 - r5 / tau - float(cHx @ dx1) - sum(
                float(np.sum(C0t[k] * dz1t[k])) for k in range(ncn))
            dtau = num / den0
            dx = dx1 + dtau * dx2
            dzt = [dz1t[k] + dtau * dz2t[k] for k in range(ncn)]
            dst = [Ys[k] - dzt[k] for k in range(ncn)]  # (ds~ + dz~ = Y)
            dkap = (r5 - kap * dtau) / tau
            return dx, dst, dzt, dtau, dkap

        def direction(eta, rcs, rkap, refine=True, dx1=None):
            Ys = ys_of(rcs)
            r1, r3 = -eta * rx, -eta * rt
            r2t = None if eta == 0.0 else [-eta * R for R in rzt]
            d = solve_full(r1, r2t, r3, Ys, rkap, dx1)
            for _ in range(REFINE if refine and (score < REFINE_BELOW or kap > tau) else 0):
                # iterative refinement on the whole Newton system (near the optimum)
                dx, dst, dzt, dtau, dkap = d
                Gdx = Gap(dx)
                e1 = r1 - (Hx(dx) - GTap(dzt) + c * dtau)
                e2t = [(0.0 if r2t is None else r2t[k])
                       - (dst[k] - Gdx[k] - C0t[k] * dtau) for k in range(ncn)]
                e3 = r3 - (dkap + float(cHx @ dx) + sum(
                    float(np.sum(C0t[k] * dzt[k])) for k in range(ncn)) - xHx / tau**2 * dtau)
                e4 = [Ys[k] - (dst[k] + dzt[k]) for k in range(ncn)]
                e5 = rkap - (kap * dtau + tau * dkap)
                c_ = solve_full(e1, e2t, e3, e4, e5)
                d = _add_dir(d, c_)
            return d

        def step_len(dst, dzt, dtau, dkap, cap=None):
            # (cap: only min(cap, step) is wanted; a cone with diag(lam) + a d~
            # positive definite at the current a cannot lower it: no eigenvalues)
            a = math.inf if cap is None else cap
            for k in range(ncn):
                lam = nts[k][2]
                for dt in (dst[k], dzt[k]):
                    if cap is None or not _pd_at(lam, dt, a):
                        a = min(a, _max_step(lam, dt, batched))
            if dtau < 0:
                a = min(a, -tau / dtau)
            if dkap < 0:
                a = min(a, -kap / dkap)
            return a

        # predictor (affine scaling)
        dxa, dsa, dza, dta, dka = direction(1.0, rc_a, -tau * kap, dx1=dx1_a)
        aa = min(1.0, step_len(dsa, dza, dta, dka, 1.0 if batched else None))
        sigma = (1.0 - aa) ** 3
        # corrector: sigma mu I - lambda o lambda - (ds~ o dz~)
        rcs = []
        for k in range(ncn):
            lam = nts[k][2]
            J = (dsa[k] @ dza[k] + dza[k] @ dsa[k]) / 2
            rcs.append(sigma * mu * np.eye(len(lam)) - np.diag(lam**2) - J)
        d = direction(1.0 - sigma, rcs, sigma * mu - tau * kap - dta * dka)
        if not batched:
            a = min(1.0, STEP * step_len(*d[1:]))
        else:
            # large problems: the factorization of M is most of an iteration, a solve
            # with it a few percent; centrality correctors (Gondzio) reuse it to lengthen
            # the step (talos-full: 33 -> 22 iterations, robust; 27 -> 19, hinf)
            cap = 1.0 / STEP  # (a step beyond this is cut to 1 anyway)
            al = step_len(*d[1:], cap)
            n_corr = 0
            while n_corr < CORRECTORS and al < cap:
                at = min(1.0, CORR_TRIAL * al + CORR_ADD)
                lo, hi = CORR_LO * sigma * mu, CORR_HI * sigma * mu
                rcc = [_centrality_rhs(nts[k][2], d[1][k], d[2][k], at, lo, hi)
                       for k in range(ncn)]
                vk = (tau + at * d[3]) * (kap + at * d[4])
                rk = max(min(max(vk, lo), hi) - vk, -hi)
                # refined only while kappa > tau (where the main directions are, heading
                # for a certificate); near the optimum a correction is small against the
                # refined direction (measured on talos-full: the same iterations)
                nd = _add_dir(d, direction(0.0, rcc, rk, refine=kap > tau))
                al_c = step_len(*nd[1:], cap)
                if al_c < CORR_GAIN * al:
                    break
                d, al = nd, al_c
                n_corr += 1
            a = min(1.0, STEP * al)
            if fac is not None and fac[0].dtype == np.float32:
                if a < MIXED_MIN_STEP:
                    # a short step along a single-precision direction: the iteration is
                    # redone in double precision (from the same point)
                    single = False
                    n_single -= 1
                    continue
                # the step lowers rx to (1 - a (1 - sigma)) rx with an exact direction:
                # at least half of that fall is due (else double from then on)
                if MIXED_FALL is not None:
                    rx_due = (1.0 - MIXED_FALL * a * (1.0 - sigma)) * nrx
        # the step's ds from the primal equation ds - A dx - C0 dtau = -(1 - sigma) rz
        # (every corrector's r2 is 0; the primal residual then falls by the step to
        # rounding), dz = rti dz~ rti^T
        dx, _, dzt, dtau, dkap = d
        Adx = cp_.forward(dx)
        ds = [Adx[k] + C0[k] * dtau - (1.0 - sigma) * rz[k] for k in range(ncn)]
        dz = [rtis[k] @ dzt[k] @ rtis[k].T for k in range(ncn)]
        for _ in range(20):  # back off where rounding leaves the cone (Cholesky fails)
            s_new = [(S + a * D + (S + a * D).T) / 2 for S, D in zip(s, ds, strict=True)]
            z_new = [(Z + a * D + (Z + a * D).T) / 2 for Z, D in zip(z, dz, strict=True)]
            try:
                for X in s_new + z_new:
                    np.linalg.cholesky(X)
                break
            except np.linalg.LinAlgError:
                a *= 0.7
        x = x + a * dx
        s, z = s_new, z_new
        tau = tau + a * dtau
        kap = kap + a * dkap
        if a < 1e-10:
            msg = "step too short"
            break
    out = _result(cp_, status, msg, it, x, s, z, tau, kap, best, res,
                  time.perf_counter() - t0)
    out.single_iterations = n_single
    out.schur_time_s, out.factor_time_s = t_schur, t_factor
    return out


def cold_scale(cp_: Compiled) -> float:
    """The multiplier scale ``z0`` of a cold start: the problem's
    :attr:`~hinfwalk.design.problem.Problem.start_scale`, else ``Z0_LARGE`` from
    ``Z0_LARGE_N`` coordinates on, else 1."""
    hint = getattr(cp_.problem, "start_scale", None)
    if hint is not None:
        return float(hint)
    return Z0_LARGE if cp_.N >= Z0_LARGE_N else 1.0


def _start(cp_: Compiled, warm: NativeResult | None, z0: float | None = None):
    """Initial ``(x, s, z, tau, kappa)``: the identities (``z`` times ``z0``, default
    :func:`cold_scale`), or ``warm``'s solution pushed into the interior."""
    cones, N = cp_.cones, cp_.N
    if warm is not None and warm.status == "optimal" and len(warm.s) == len(cp_.problem.lmis) \
            and warm.x.shape == (N,) and all(
                S.shape[0] == lm.dim for S, lm in zip(warm.s, cp_.problem.lmis, strict=True)):
        x = warm.x.copy()
        sx = [cn.C0 + F for cn, F in zip(cones, cp_.forward(x), strict=True)]
        # push into the interior by a multiple of the identity sized on the earlier gap
        th = 1e-3
        s = [S + max(th, 2 * max(0.0, -np.linalg.eigvalsh(S)[0])) * np.eye(S.shape[0])
             for S in sx]
        z = [Z + th * np.eye(Z.shape[0]) for Z in cp_.join(warm.z)]
        tau, kap = 1.0, th
    else:
        x = np.zeros(N)
        s = [np.eye(cn.d) for cn in cones]
        z0 = cold_scale(cp_) if z0 is None else z0
        z = [z0 * np.eye(cn.d) for cn in cones]
        tau, kap = 1.0, 1.0
    return x, s, z, tau, kap


def _result(cp_: Compiled, status: str, msg: str, it: int, x, s, z, tau: float, kap: float,
            best, res: dict[str, float], solve_time: float) -> NativeResult:
    """The :class:`NativeResult` of the final iterate (or, where the iteration ended
    without a verdict, of the best one: ``best = (score, x, s, z, res, it)``)."""
    groups: list[str] = []
    if status == "optimal":
        xs, ss, zs = x / tau, [S / tau for S in s], [Z / tau for Z in z]
    elif status == "infeasible":
        xs, ss, zs = x, s, z
        zl = cp_.split(z)
        w = [float(np.trace(Z)) for Z in zl]
        tot = sum(w)
        groups = sorted({lm.group for lm, wi in zip(cp_.problem.lmis, w, strict=True)
                         if wi > 1e-6 * tot})
    else:
        _, xs, ss, zs, res, _ = best
        if kap > tau:
            # heading for a certificate that did not reach TOL_INFEAS: most likely
            # infeasible, but not proved
            status = "infeasible_inaccurate"
            msg = f"{msg}; kappa > tau (likely infeasible, no certificate within TOL_INFEAS)"
        elif max(res["primal"], res["dual"]) <= ACCEPT_FEAS and min(
                res["gap"], res["gap_rel"]) <= ACCEPT_GAP:
            status = "optimal"
            msg = f"{msg}; best iterate within the acceptance tolerances"
        elif max(res["primal"], res["dual"], min(res["gap"], res["gap_rel"])) <= REDUCED_TOL:
            status = "optimal_inaccurate"
    obj = float(0.5 * xs @ cp_.hx(xs) + cp_.c @ xs) + cp_.problem.constant
    return NativeResult(status, xs, cp_.split(ss), cp_.split(zs), cp_.values(xs), obj, it,
                        solve_time, res, groups, msg)
