"""The dense linear algebra of one iteration: NT scaling, LAPACK and BLAS kernels
(Cholesky in double and single precision, triangular solves, residuals), step lengths
to the cone's boundary and the centrality correctors' right-hand sides."""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg

from hinfwalk.design.backends.native.cones import Compiled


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
    right-hand sides (docs/solver.md, "Large problems").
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
    reads it), by LAPACK ``syevr`` for that one eigenvalue (cheaper than the whole
    spectrum)."""
    w, _, _, _, info = _SYEVR(X.T, compute_v=0, range="I", il=1, iu=1, lower=0)
    if info != 0:  # (not seen; the full decomposition as the fallback)
        return float(np.linalg.eigvalsh(X)[0])
    return float(w[0])


def _max_step(lam: np.ndarray, dtil: np.ndarray, one: bool = False) -> float:
    """Largest ``a`` with ``diag(lam) + a dtil >= 0`` (``one``: from the smallest
    eigenvalue alone, :func:`_min_eig`, as the large problems do; else from ``eigvalsh``,
    the rounding of the small problems' tests and of the compiled kernel)."""
    isq = 1.0 / np.sqrt(lam)
    X = isq[:, None] * dtil * isq[None, :]
    e = _min_eig(X) if one else float(np.linalg.eigvalsh(X)[0])
    return math.inf if e >= 0 else -1.0 / e


