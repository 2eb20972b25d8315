"""Exact H-infinity norm of a continuous LTI system.

The norm ``||G||_inf = sup_w sigma_max(G(jw))`` of ``G(s) = C (sI - A)^-1 B + D`` is
computed with the quadratically convergent two-step iteration of Boyd, Balakrishnan
and Bruinsma-Steinbuch:

1. a lower bound ``gamma_lb`` from ``sigma_max`` at ``w = 0``, ``w = inf`` (``D``),
   at the frequencies of the poles and on a short logarithmic sweep;
2. ``gamma = (1 + 2 rtol) gamma_lb``; the frequencies where ``gamma`` is a singular
   value of ``G(jw)`` are the imaginary-axis eigenvalues of the pencil
   ``s E - M(gamma)`` below; if there are none, ``gamma_lb <= ||G|| <= gamma``
   and we stop; otherwise ``sigma_max`` at the midpoints of consecutive crossing
   frequencies gives the next (strictly larger) ``gamma_lb``.

The pencil (no inverse of ``gamma^2 I - D^T D`` is formed, so ``gamma`` close to
``sigma_max(D)`` is harmless), for ``G/gamma = Cs (sI-A)^-1 Bs + Ds`` with
``Bs = B/sqrt(gamma)``, ``Cs = C/sqrt(gamma)``, ``Ds = D/gamma``::

        [ A   0     Bs    0    ]          [ I 0 0 0 ]
    M = [ 0  -A^T   0    -Cs^T ]      E = [ 0 I 0 0 ]
        [ Cs  0     Ds   -I    ]          [ 0 0 0 0 ]
        [ 0   Bs^T -I     Ds^T ]          [ 0 0 0 0 ]

Before anything, the realization is scaled (which leaves the norm unchanged or
changes it by a known factor): a diagonal state similarity balancing the system
matrix ``[[A, B], [C, 0]]`` (as SLICOT TB01ID), a time scaling making
``||A|| = 1``, and scalar input/output scalings making ``||B|| = ||C|| = 1``.
This is what keeps closed loops with gains of 1e5..1e9 well behaved.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from hinfwalk.errors import InputError

__all__ = [
    "hinf_norm",
    "hinf_norm_peak",
    "max_real_eig",
    "is_hurwitz",
    "sigma_max_at",
    "validate_system",
    "balance_system",
]

_EPS = np.finfo(float).eps


def _as_real_matrix(value, name: str, shape: tuple[int | None, int | None]) -> np.ndarray:
    """Convert to a finite 2-D float array of the given shape or raise InputError."""
    want = "(" + " x ".join("any" if s is None else str(s) for s in shape) + ")"
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"argument '{name}' must be a real numeric matrix {want}: {exc}") from None
    if arr.ndim == 0 and shape == (1, 1):
        arr = arr.reshape(1, 1)
    if arr.ndim == 1:
        # a vector: accept it as a column (or row) when the expected shape says so
        if shape[1] == 1 and (shape[0] is None or shape[0] == arr.size):
            arr = arr.reshape(-1, 1)
        elif shape[0] == 1 and (shape[1] is None or shape[1] == arr.size):
            arr = arr.reshape(1, -1)
    if arr.ndim != 2:
        raise InputError(
            f"argument '{name}' must be a 2-D matrix of shape {want}; got an array of shape "
            f"{arr.shape}"
        )
    for axis, (got, exp) in enumerate(zip(arr.shape, shape, strict=True)):
        if exp is not None and got != exp:
            what = "rows" if axis == 0 else "columns"
            raise InputError(
                f"argument '{name}' has shape {arr.shape}, expected {want} (wrong number of {what})"
            )
    if not np.all(np.isfinite(arr)):
        bad = tuple(int(i) for i in np.argwhere(~np.isfinite(arr))[0])
        raise InputError(f"argument '{name}' contains NaN or Inf (first at index {bad})")
    return arr


def validate_system(A, B, C, D=None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Check and convert a state-space quadruple.

    Parameters
    ----------
    A : array_like, shape (n, n)
    B : array_like, shape (n, m)
    C : array_like, shape (p, n)
    D : array_like, shape (p, m), optional
        Zero when omitted.

    Returns
    -------
    A, B, C, D : ndarray
        Float copies.

    Raises
    ------
    InputError
        Naming the argument and the expected shape, or a NaN/Inf entry.
    """
    A = _as_real_matrix(A, "A", (None, None))
    n = A.shape[0]
    if A.shape[1] != n or n == 0:
        raise InputError(f"argument 'A' must be a non-empty square matrix (n x n); got {A.shape}")
    B = _as_real_matrix(B, "B", (n, None))
    C = _as_real_matrix(C, "C", (None, n))
    m, p = B.shape[1], C.shape[0]
    if D is None:
        D = np.zeros((p, m))
    else:
        D = _as_real_matrix(D, "D", (p, m))
    return A, B, C, D


def max_real_eig(A) -> float:
    """Largest real part of the eigenvalues of ``A`` (the spectral abscissa).

    Parameters
    ----------
    A : array_like, shape (n, n)

    Returns
    -------
    float
    """
    A = _as_real_matrix(A, "A", (None, None))
    if A.shape[0] != A.shape[1] or A.shape[0] == 0:
        raise InputError(f"argument 'A' must be a non-empty square matrix (n x n); got {A.shape}")
    # balancing improves the accuracy of the eigenvalues of badly scaled matrices
    Ab, _ = sla.matrix_balance(A, permute=True, separate=False)
    return float(np.max(np.linalg.eigvals(Ab).real))


def _stability_threshold(A: np.ndarray) -> float:
    """The ``tiny`` below which an eigenvalue counts as stable (``Re < -tiny``)."""
    # eigenvalues of a balanced matrix are accurate to about eps ||A|| (normal case)
    return 100.0 * _EPS * max(1.0, float(np.linalg.norm(A, 1)))


def is_hurwitz(A) -> bool:
    """Whether every eigenvalue of ``A`` has real part ``< -tiny``.

    ``tiny = 100 eps max(1, ||A||_1)`` (about ``2.2e-14 ||A||_1``, computed after balancing).
    """
    A = _as_real_matrix(A, "A", (None, None))
    Ab, _ = sla.matrix_balance(A, permute=True, separate=False)
    return max_real_eig(Ab) < -_stability_threshold(Ab)


def _balance_states(A: np.ndarray, B: np.ndarray, C: np.ndarray, iters: int = 40) -> np.ndarray:
    """Diagonal state scaling ``t`` (powers of 2) balancing ``[[A, B], [C, 0]]``.

    With ``T = diag(t)`` the balanced realization is ``(T^-1 A T, T^-1 B, C T)``:
    row ``i`` of ``[A B]`` and column ``i`` of ``[A; C]`` (off-diagonal parts) get
    comparable 1-norms, as SLICOT TB01ID does.
    """
    n = A.shape[0]
    t = np.ones(n)
    Ab = np.abs(A)
    np.fill_diagonal(Ab, 0.0)
    rb = np.abs(B).sum(axis=1)
    cc = np.abs(C).sum(axis=0)
    for _ in range(iters):
        changed = False
        for i in range(n):
            # current scaled magnitudes: A_ij t_j / t_i
            row = float(Ab[i] @ t) / t[i] + rb[i] / t[i]
            col = float(Ab[:, i] @ (1.0 / t)) * t[i] + cc[i] * t[i]
            if row == 0.0 or col == 0.0:
                continue
            # f = 2^k closest to sqrt(row/col): new row = row/f, new col = col*f
            f = 2.0 ** round(0.5 * math.log2(row / col))
            if f != 1.0 and (row / f + col * f) < 0.95 * (row + col):
                t[i] *= f
                changed = True
        if not changed:
            break
    return t


@dataclass(frozen=True)
class _Scaled:
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    time_scale: float  # frequencies of the scaled system are w / time_scale
    gain: float  # ||G|| = gain * ||G_scaled||


def balance_system(A, B, C, D=None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
    """Scale a realization for numerics.

    Returns ``(As, Bs, Cs, Ds, info)`` with ``As = T^-1 A T / a``, ``Bs = T^-1 B / (a b)``,
    ``Cs = C T / c``, ``Ds = D / (b c)`` where ``T`` is diagonal (state balancing),
    ``a = ||T^-1 A T||`` (time scaling), and ``b, c`` normalize ``Bs`` and ``Cs`` to
    unit 2-norm. Then ``G(j w) = b c Gs(j w / a)``. ``info`` holds ``T`` (as a vector),
    ``time_scale = a`` and ``gain = b c``.
    """
    A, B, C, D = validate_system(A, B, C, D)
    s = _scale(A, B, C, D)
    return (
        s.A,
        s.B,
        s.C,
        s.D,
        {"T": _balance_states(A, B, C), "time_scale": s.time_scale, "gain": s.gain},
    )


def _scale(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray) -> _Scaled:
    t = _balance_states(A, B, C)
    A1 = A * (t[None, :] / t[:, None])
    B1 = B / t[:, None]
    C1 = C * t[None, :]
    a = float(np.linalg.norm(A1, 2))
    if a == 0.0:
        a = 1.0
    A1 = A1 / a
    B1 = B1 / a
    b = float(np.linalg.norm(B1, 2)) or 1.0
    c = float(np.linalg.norm(C1, 2)) or 1.0
    return _Scaled(A1, B1 / b, C1 / c, D / (b * c), a, b * c)


def _sigma_max(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, w: float) -> float:
    n = A.shape[0]
    if not math.isfinite(w):
        return float(np.linalg.norm(D, 2)) if D.size else 0.0
    try:
        X = np.linalg.solve(1j * w * np.eye(n) - A, B)
    except np.linalg.LinAlgError:
        return math.inf
    G = C @ X + D
    return float(np.linalg.norm(G, 2))


def sigma_max_at(A, B, C, D=None, omega=0.0) -> np.ndarray | float:
    """``sigma_max(C (j w I - A)^-1 B + D)`` at one frequency or an array of them.

    Parameters
    ----------
    A, B, C, D : array_like
        The system (``D`` zero when omitted).
    omega : float or array_like
        Frequencies in rad/s (``inf`` gives ``||D||``).
    """
    A, B, C, D = validate_system(A, B, C, D)
    w = np.asarray(omega, dtype=float)
    vals = np.array([_sigma_max(A, B, C, D, float(x)) for x in w.ravel()])
    return float(vals[0]) if w.ndim == 0 else vals.reshape(w.shape)


def _crossings(s: _Scaled, gamma: float, tol: float) -> np.ndarray:
    """Non-negative frequencies w (scaled units) where gamma is a singular value of G(jw)."""
    A, B, C, D = s.A, s.B, s.C, s.D
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    r = math.sqrt(gamma)
    Bs, Cs, Ds = B / r, C / r, D / gamma
    N = 2 * n + m + p
    M = np.zeros((N, N))
    M[:n, :n] = A
    M[:n, 2 * n : 2 * n + m] = Bs
    M[n : 2 * n, n : 2 * n] = -A.T
    M[n : 2 * n, 2 * n + m :] = -Cs.T
    M[2 * n + m :, :n] = Cs  # rows of y-equation: Cs x + Ds u - y = 0
    M[2 * n + m :, 2 * n : 2 * n + m] = Ds
    M[2 * n + m :, 2 * n + m :] = -np.eye(p)
    M[2 * n : 2 * n + m, n : 2 * n] = Bs.T  # rows of u-equation: Bs^T p + Ds^T y - u = 0
    M[2 * n : 2 * n + m, 2 * n : 2 * n + m] = -np.eye(m)
    M[2 * n : 2 * n + m, 2 * n + m :] = Ds.T
    E = np.zeros((N, N))
    E[: 2 * n, : 2 * n] = np.eye(2 * n)
    lam = sla.eigvals(M, E, overwrite_a=True, check_finite=False)
    lam = lam[np.isfinite(lam)]
    # the finite eigenvalues are those of a Hamiltonian matrix: pairs (l, -conj(l))
    on_axis = np.abs(lam.real) <= tol * np.maximum(np.abs(lam), 1e-6)
    w = np.sort(np.abs(lam[on_axis].imag))
    if w.size < 2:
        return w
    keep = np.concatenate([[True], np.diff(w) > 1e-12 * np.maximum(w[1:], 1e-300)])
    return w[keep]


def hinf_norm_peak(
    A, B, C, D=None, *, rtol: float = 1e-8, max_iter: int = 60
) -> tuple[float, float]:
    """Exact H-infinity norm and the frequency of its peak.

    Parameters
    ----------
    A : array_like, shape (n, n)
    B : array_like, shape (n, m)
    C : array_like, shape (p, n)
    D : array_like, shape (p, m), optional
    rtol : float
        Relative accuracy: the true norm lies in ``[norm, norm (1 + 2 rtol)]``.
    max_iter : int
        Iterations of the two-step algorithm (it converges quadratically; ~5 are typical).

    Returns
    -------
    norm : float
        ``sup_w sigma_max(G(jw))``; ``inf`` if ``A`` is not Hurwitz.
    omega_peak : float
        A frequency (rad/s) where the sup is attained (``inf`` if at infinity,
        ``nan`` if the norm is infinite).

    Raises
    ------
    InputError
        On a wrong shape or a NaN/Inf entry.

    Examples
    --------
    >>> round(hinf_norm_peak([[-2.0]], [[1.0]], [[1.0]])[0], 9)
    0.5
    """
    A, B, C, D = validate_system(A, B, C, D)
    if not rtol > 0:
        raise InputError(f"argument 'rtol' must be positive; got {rtol}")
    if not is_hurwitz(A):
        return math.inf, math.nan
    if not np.any(B) or not np.any(C):
        return float(np.linalg.norm(D, 2)), math.inf
    s = _scale(A, B, C, D)
    # --- step 1: lower bound ----------------------------------------------------
    poles = np.linalg.eigvals(s.A)
    cand = [0.0, math.inf]
    cand += [abs(p.imag) for p in poles]
    cand += [abs(p) for p in poles]
    mags = np.abs(poles)
    lo = max(float(mags.min()) * 0.1, 1e-12)
    hi = float(mags.max()) * 10.0
    cand += list(np.geomspace(lo, hi, 40))
    best_w, best = 0.0, -1.0
    for w in cand:
        v = _sigma_max(s.A, s.B, s.C, s.D, w)
        if v > best:
            best, best_w = v, w
    if not math.isfinite(best):  # a pole on the axis despite the Hurwitz test
        return math.inf, best_w * s.time_scale
    gamma_lb = best
    # the axis tolerance: generous (a spurious crossing only costs an evaluation,
    # a missed one would stop the iteration early)
    tol = 1e-6
    if gamma_lb <= 0.0:
        return 0.0, 0.0
    # --- step 2: two-step iteration ----------------------------------------------
    for _ in range(max_iter):
        gamma = (1.0 + 2.0 * rtol) * gamma_lb
        ws = _crossings(s, gamma, tol)
        if ws.size == 0:
            break
        pts = list(ws)
        mids = []
        for w1, w2 in zip(pts[:-1], pts[1:], strict=True):
            mids.append(0.5 * (w1 + w2))
            if w1 > 0:
                mids.append(math.sqrt(w1 * w2))
        if len(pts) == 1:  # a single crossing (e.g. at w = 0 or a double root)
            mids.append(pts[0])
        new_best, new_w = gamma_lb, best_w
        for w in mids:
            v = _sigma_max(s.A, s.B, s.C, s.D, w)
            if v > new_best:
                new_best, new_w = v, w
        if new_best <= gamma_lb * (1.0 + 0.5 * rtol):
            # no progress: the crossings found are spurious or gamma is within rtol
            break
        gamma_lb, best_w = new_best, new_w
    omega = best_w * s.time_scale if math.isfinite(best_w) else math.inf
    return float(gamma_lb * s.gain), float(omega)


def hinf_norm(A, B, C, D=None, *, rtol: float = 1e-8) -> float:
    """Exact H-infinity norm of ``G(s) = C (sI - A)^-1 B + D`` (continuous time).

    Parameters
    ----------
    A : array_like, shape (n, n)
    B : array_like, shape (n, m)
    C : array_like, shape (p, n)
    D : array_like, shape (p, m), optional
        Zero when omitted.
    rtol : float
        Relative accuracy of the result (see :func:`hinf_norm_peak`).

    Returns
    -------
    float
        The norm; ``inf`` if ``A`` is not Hurwitz (``max Re eig(A) >= -tiny``,
        ``tiny = 100 eps max(1, ||A||_1)`` after balancing).

    Raises
    ------
    InputError
        On a wrong shape or a NaN/Inf entry.

    Examples
    --------
    >>> round(hinf_norm([[-4.0]], [[1.0]], [[2.0]]), 9)
    0.5
    """
    return hinf_norm_peak(A, B, C, D, rtol=rtol)[0]
