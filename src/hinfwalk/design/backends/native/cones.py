"""A :class:`~hinfwalk.design.problem.Problem` compiled into cones: the variables'
coordinates, the terms of each cone, the operator ``A``, its adjoint and the Schur
complement from the terms' Kronecker structure."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hinfwalk.design.backends.native.settings import SCHUR_ROWS
from hinfwalk.design.problem import Problem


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

