"""Exact H-infinity norm of a continuous LTI system.

The norm ``||G||_inf = sup_w sigma_max(G(jw))`` of ``G(s) = C (sI - A)^-1 B + D`` is
computed with the quadratically convergent level-set (two-step) iteration of Boyd &
Balakrishnan and Bruinsma & Steinbuch (:func:`hinf_norm_peak`):

1. a lower bound ``gamma_lb`` from ``sigma_max`` at ``w = 0``, ``w = inf`` (``D``) and
   at the frequencies of the poles whose residues rank highest (:func:`_modal_rank`; one
   batched exact evaluation);
2. ``gamma = (1 + 2 rtol) gamma_lb``; the frequencies where ``gamma`` is a singular
   value of ``G(jw)`` are the imaginary-axis eigenvalues of a ``2n`` Hamiltonian
   matrix (:func:`_hamiltonian`); if there are none, ``gamma_lb <= ||G|| <= gamma``
   and we stop; otherwise ``sigma_max`` at the midpoints of consecutive crossing
   frequencies gives the next (strictly larger) ``gamma_lb``.

When ``gamma`` is within a factor ``1 - 1e-3`` of ``sigma_max(D)`` (the peak at or near
``w = inf``), the Hamiltonian's ``(gamma^2 I - D^T D)^-1`` is ill-conditioned and the
crossings come instead from the pencil ``s E - M(gamma)``, which needs no inverse
(``G/gamma = Cs (sI-A)^-1 Bs + Ds``, ``Bs = B/sqrt(gamma)``, ``Cs = C/sqrt(gamma)``,
``Ds = D/gamma``)::

        [ A   0     Bs    0    ]          [ I 0 0 0 ]
    M = [ 0  -A^T   0    -Cs^T ]      E = [ 0 I 0 0 ]
        [ Cs  0     Ds   -I    ]          [ 0 0 0 0 ]
        [ 0   Bs^T -I     Ds^T ]          [ 0 0 0 0 ]

:func:`hinf_norm_bisection` is a slow reference (bisection on the level with the pencil)
kept for the tests.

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
    "NEAR_PEAK",
    "as_real_matrix",
    "balance_states",
    "hinf_norm",
    "hinf_norm_peak",
    "hinf_norm_bisection",
    "hinf_norm_batch",
    "max_real_eig",
    "is_hurwitz",
    "sigma_max_at",
    "validate_system",
    "balance_system",
]

_EPS = np.finfo(float).eps


def as_real_matrix(value, name: str, shape: tuple[int | None, int | None]) -> np.ndarray:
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
    A = as_real_matrix(A, "A", (None, None))
    n = A.shape[0]
    if A.shape[1] != n or n == 0:
        raise InputError(f"argument 'A' must be a non-empty square matrix (n x n); got {A.shape}")
    B = as_real_matrix(B, "B", (n, None))
    C = as_real_matrix(C, "C", (None, n))
    m, p = B.shape[1], C.shape[0]
    if D is None:
        D = np.zeros((p, m))
    else:
        D = as_real_matrix(D, "D", (p, m))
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
    A = as_real_matrix(A, "A", (None, None))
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
    A = as_real_matrix(A, "A", (None, None))
    Ab, _ = sla.matrix_balance(A, permute=True, separate=False)
    return max_real_eig(Ab) < -_stability_threshold(Ab)


def balance_states(A: np.ndarray, B: np.ndarray, C: np.ndarray, iters: int = 40) -> np.ndarray:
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
        {"T": balance_states(A, B, C), "time_scale": s.time_scale, "gain": s.gain},
    )


def _scale(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray) -> _Scaled:
    t = balance_states(A, B, C)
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


def _sigma_stack(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray,
                 idx: np.ndarray, ws: np.ndarray) -> np.ndarray:
    """``sigma_max(G_i(j w))`` of systems ``idx`` of a stack ``A (k, n, n)``, ... at ``ws``.

    One batched solve and one batched Hermitian eigenvalue problem (``G G^H`` or
    ``G^H G``, the smaller; its largest eigenvalue is ``sigma_max^2`` to relative
    accuracy ``eps``). ``w = inf`` gives ``||D_i||``; a singular ``jw I - A_i`` gives ``inf``.
    """
    ws = np.asarray(ws, dtype=float).ravel()
    idx = np.asarray(idx, dtype=int).ravel()
    out = np.empty(ws.size)
    fin = np.isfinite(ws)
    if (~fin).any():
        Dn = D[idx[~fin]]
        out[~fin] = np.linalg.norm(Dn, 2, axis=(1, 2)) if Dn.size else 0.0
    if not fin.any():
        return out
    n = A.shape[1]
    w, ii = ws[fin], idx[fin]
    M = (1j * w)[:, None, None] * np.eye(n) - A[ii]
    p, m = C.shape[1], B.shape[2]
    try:
        X = np.linalg.solve(M, B[ii].astype(complex))
    except np.linalg.LinAlgError:  # a pole on the axis: one by one
        X = np.empty((w.size, n, m), dtype=complex)
        bad = np.zeros(w.size, dtype=bool)
        for j in range(w.size):
            try:
                X[j] = np.linalg.solve(M[j], B[ii[j]])
            except np.linalg.LinAlgError:
                X[j], bad[j] = 0.0, True
    else:
        bad = None
    G = C[ii] @ X + D[ii]
    Gh = np.conj(np.swapaxes(G, 1, 2))
    gram = G @ Gh if p <= m else Gh @ G
    vals = np.sqrt(np.maximum(np.linalg.eigvalsh(gram)[:, -1], 0.0))
    if bad is not None:
        vals[bad] = math.inf
    out[fin] = vals
    return out


def _sigma_many(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray,
                ws: np.ndarray) -> np.ndarray:
    """``sigma_max(G(j w))`` of one system for an array of frequencies."""
    ws = np.asarray(ws, dtype=float).ravel()
    return _sigma_stack(A[None], B[None], C[None], D[None], np.zeros(ws.size, dtype=int), ws)


def _sigma_max(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, w: float) -> float:
    """``sigma_max(G(j w))`` at one frequency (``inf`` at a pole on the axis)."""
    return float(_sigma_many(A, B, C, D, np.array([w]))[0])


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
    vals = _sigma_many(A, B, C, D, w.ravel())
    return float(vals[0]) if w.ndim == 0 else vals.reshape(w.shape)


#: Below this ``1 - ||D/gamma||^2`` the Hamiltonian matrix's ``(I - Ds^T Ds)^-1`` is
#: ill-conditioned (its norm > 1e3) and the crossing test uses the pencil (QZ) instead.
_HAMILTONIAN_MIN_GAP = 1e-3


def _axis_frequencies(lam: np.ndarray, tol: float) -> np.ndarray:
    """Sorted, de-duplicated ``|Im l|`` of the (finite) eigenvalues ``l`` on the axis."""
    lam = lam[np.isfinite(lam)]
    on_axis = np.abs(lam.real) <= tol * np.maximum(np.abs(lam), 1e-6)
    w = np.sort(np.abs(lam[on_axis].imag))
    if w.size < 2:
        return w
    keep = np.concatenate([[True], np.diff(w) > 1e-12 * np.maximum(w[1:], 1e-300)])
    return w[keep]


def _hamiltonians(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray,
                  gamma: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Hamiltonian matrices of a stack of systems at the levels ``gamma`` (batched).

    For ``G/gamma = Cs (sI-A)^-1 Bs + Ds`` (``Bs = B/sqrt(gamma)``, ``Cs = C/sqrt(gamma)``,
    ``Ds = D/gamma``), ``R = I - Ds^T Ds``, ``S = I - Ds Ds^T``, ``F = A + Bs R^-1 Ds^T Cs``::

        H = [[ F,              Bs R^-1 Bs^T ],
             [ -Cs^T S^-1 Cs,  -F^T         ]]

    ``j w`` is an eigenvalue of ``H`` iff ``gamma`` is a singular value of ``G(j w)``.
    Returns ``(H, ok)``; ``ok[i]`` is false where ``1 - ||Ds||^2 < _HAMILTONIAN_MIN_GAP``
    (there ``H[i]`` is not formed; use the pencil).
    """
    k, n = A.shape[0], A.shape[1]
    r = np.sqrt(gamma)[:, None, None]
    Bs, Cs = B / r, C / r
    H = np.empty((k, 2 * n, 2 * n))
    ok = np.ones(k, dtype=bool)
    if not D.any():
        H[:, :n, :n] = A
        H[:, :n, n:] = Bs @ np.swapaxes(Bs, 1, 2)
        H[:, n:, :n] = -(np.swapaxes(Cs, 1, 2) @ Cs)
        H[:, n:, n:] = -np.swapaxes(A, 1, 2)
        return H, ok
    Ds = D / gamma[:, None, None]
    dn = np.linalg.norm(Ds, 2, axis=(1, 2)) if Ds.size else np.zeros(k)
    ok = 1.0 - dn * dn >= _HAMILTONIAN_MIN_GAP
    if not ok.any():
        return H, ok
    Bs, Cs, Ds, Ak = Bs[ok], Cs[ok], Ds[ok], A[ok]
    m, p = Ds.shape[2], Ds.shape[1]
    Dt = np.swapaxes(Ds, 1, 2)
    R = np.eye(m) - Dt @ Ds
    S = np.eye(p) - Ds @ Dt
    RiBt = np.linalg.solve(R, np.swapaxes(Bs, 1, 2))  # R^-1 Bs^T (k, m, n)
    F = Ak + np.swapaxes(RiBt, 1, 2) @ (Dt @ Cs)  # R symmetric: Bs R^-1 = (R^-1 Bs^T)^T
    H[ok, :n, :n] = F
    H[ok, :n, n:] = Bs @ RiBt
    H[ok, n:, :n] = -(np.swapaxes(Cs, 1, 2) @ np.linalg.solve(S, Cs))
    H[ok, n:, n:] = -np.swapaxes(F, 1, 2)
    return H, ok


def _pencil_crossings(s: _Scaled, gamma: float, tol: float) -> np.ndarray:
    """The crossing frequencies from the pencil ``s E - M(gamma)`` (QZ; no inverse)."""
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
    # the finite eigenvalues are those of a Hamiltonian matrix: pairs (l, -conj(l))
    return _axis_frequencies(lam, tol)


#: Relative distance from the imaginary axis below which an eigenvalue counts as a
#: crossing (scaled units). Generous on purpose: a spurious crossing only costs one
#: evaluation of sigma_max, a missed one would stop the iteration early.
_AXIS_TOL = 1e-6


def _prepare(A, B, C, D) -> tuple[_Scaled | None, float, float, np.ndarray]:
    """Validate, test stability and scale.

    Returns ``(scaled, norm, omega, poles)``: when ``scaled`` is ``None`` the answer
    ``(norm, omega)`` is already known (unstable system, or ``B = 0`` / ``C = 0``);
    ``poles`` are the eigenvalues of the scaled ``A``.
    """
    A, B, C, D = validate_system(A, B, C, D)
    # one eigen-decomposition for the stability test and the poles
    Ab, _ = sla.matrix_balance(A, permute=True, separate=False)
    lam = np.linalg.eigvals(Ab)
    if not float(np.max(lam.real)) < -_stability_threshold(Ab):
        return None, math.inf, math.nan, lam
    if not np.any(B) or not np.any(C):
        return None, (float(np.linalg.norm(D, 2)) if D.size else 0.0), math.inf, lam
    s = _scale(A, B, C, D)
    return s, math.nan, math.nan, lam / s.time_scale


#: Pole candidates per system whose ``sigma_max`` is evaluated exactly after the modal
#: ranking (besides ``w = 0`` and ``w = inf``).
_EXACT_CANDIDATES = 3


def _modal_rank(A: np.ndarray, B: np.ndarray, C: np.ndarray, ws: np.ndarray,
                new: np.ndarray) -> np.ndarray | None:
    """Ranking scores of the pole candidates ``ws[:, 1:]`` of a stack (``w = 0`` first).

    From one eigendecomposition ``A_i = V diag(l) V^-1`` per system, the residue of pole
    ``l_j`` at the frequency ``|l_j|`` is the rank-one term ``(C v_j)(w_j^T B) / (j|l_j| -
    l_j)``; its norm ``||C v_j|| ||w_j^T B|| / |j|l_j| - l_j|`` ranks the candidates
    (largest first; a complex pair adds its two terms). ``O(n (p + m))`` per pole, no solve
    per frequency: it only ranks (the chosen candidates are evaluated exactly), so its
    error (which grows with ``cond(V)``) cannot change a result, only the number of
    level-set steps. ``None`` where the decomposition fails."""
    try:
        lam, V = np.linalg.eig(A)
        WB = np.linalg.solve(V, B.astype(complex))  # rows w_j^T B
    except np.linalg.LinAlgError:
        return None
    res = np.linalg.norm(C @ V, axis=1) * np.linalg.norm(WB, axis=2)  # (k, n)
    with np.errstate(divide="ignore", invalid="ignore"):
        mag = np.abs(lam)
        score = res / np.abs(1j * mag - lam)
    score = np.where(np.isfinite(score), score, math.inf)
    # the same candidate frequencies as ws[:, 1:] (sorted |l|): sum the terms of a pair
    order = np.argsort(mag, axis=1, kind="stable")
    sc = np.take_along_axis(score, order, axis=1)
    out = np.empty(ws.shape)
    out[:, 0] = math.inf  # w = 0 is always evaluated exactly
    out[:, 1:] = sc
    out[:, 1:-1] += np.where(~new[:, 2:], sc[:, 1:], 0.0)  # a pair: the next one's term
    return out


def _initial_lower_bound(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray,
                         poles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Starting levels of a stack: ``max sigma_max`` over ``w = 0``, ``w = inf`` and the
    poles' ``|l|``. Bruinsma & Steinbuch take ``0``, ``inf`` and the most resonant pole;
    here the poles are ranked by the norm of their residue at ``|l|`` (:func:`_modal_rank`)
    and the best :data:`_EXACT_CANDIDATES` of each system are evaluated exactly with
    ``w = 0`` (one batched solve): the starting level is always an exactly evaluated,
    attained ``sigma_max``, whatever the accuracy of the ranking."""
    k, n = poles.shape
    mags = np.sort(np.abs(poles), axis=1)
    ws = np.concatenate([np.zeros((k, 1)), mags], axis=1)  # (k, n + 1)
    # a complex pair has one |l|: each distinct frequency is evaluated once
    new = np.ones((k, n + 1), dtype=bool)
    new[:, 2:] = mags[:, 1:] != mags[:, :-1]
    rank = _modal_rank(A, B, C, ws, new) if n + 1 > _EXACT_CANDIDATES + 1 else None
    if rank is None:  # evaluate every candidate exactly
        pick = new
    else:
        rank = np.where(new, rank, -math.inf)
        top = np.argsort(-rank, axis=1, kind="stable")[:, :_EXACT_CANDIDATES + 1]
        pick = np.zeros((k, n + 1), dtype=bool)
        np.put_along_axis(pick, top, True, axis=1)
        pick &= new
    idx = np.repeat(np.arange(k), n + 1).reshape(k, n + 1)[pick]
    vals = np.full((k, n + 1), -math.inf)
    vals[pick] = _sigma_stack(A, B, C, D, idx, ws[pick])
    j = np.argmax(vals, axis=1)
    best = vals[np.arange(k), j]
    wbest = ws[np.arange(k), j]
    dn = np.linalg.norm(D, 2, axis=(1, 2)) if D.size else np.zeros(k)
    at_inf = dn > best
    return np.where(at_inf, dn, best), np.where(at_inf, math.inf, wbest)


def _level_set(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, poles: np.ndarray,
               rtol: float, max_iter: int) -> tuple[np.ndarray, np.ndarray]:
    """The level-set iteration on a stack of scaled, stable systems (batched).

    Returns the attained lower bounds ``gamma_lb`` (the norms to ``rtol``) and the
    frequencies (scaled units) where they are attained.
    """
    gamma, best_w = _initial_lower_bound(A, B, C, D, poles)
    active = np.isfinite(gamma) & (gamma > 0.0)
    for _ in range(max_iter):
        ids = np.flatnonzero(active)
        if ids.size == 0:
            break
        levels = (1.0 + 2.0 * rtol) * gamma[ids]
        H, ok = _hamiltonians(A[ids], B[ids], C[ids], D[ids], levels)
        lam = np.linalg.eigvals(H[ok]) if ok.any() else None
        pt_sys: list[np.ndarray] = []
        pt_w: list[np.ndarray] = []
        row = 0
        for j, i in enumerate(ids):
            if ok[j]:
                ws = _axis_frequencies(lam[row], _AXIS_TOL)
                row += 1
            else:
                ws = _pencil_crossings(_Scaled(A[i], B[i], C[i], D[i], 1.0, 1.0), levels[j],
                                       _AXIS_TOL)
            if ws.size == 0:  # no crossing above gamma_lb: converged
                active[i] = False
                continue
            if ws.size == 1:  # a single crossing (a tangency, or at w = 0)
                mids = ws
            else:
                lo, hi = ws[:-1], ws[1:]
                # between consecutive crossings sigma_max - gamma has one sign: the
                # arithmetic midpoint (Bruinsma-Steinbuch), the geometric one for wide ones
                mids = np.concatenate([0.5 * (lo + hi), np.sqrt(lo[lo > 0] * hi[lo > 0])])
            pt_sys.append(np.full(mids.size, i))
            pt_w.append(mids)
        if not pt_sys:
            break
        sys_idx = np.concatenate(pt_sys)
        w_all = np.concatenate(pt_w)
        vals = _sigma_stack(A, B, C, D, sys_idx, w_all)
        start = 0
        for ii, ww in zip(pt_sys, pt_w, strict=True):
            i = int(ii[0])
            v = vals[start:start + ww.size]
            start += ww.size
            j = int(np.argmax(v))
            if v[j] > gamma[i] * (1.0 + 0.5 * rtol):
                gamma[i], best_w[i] = float(v[j]), float(ww[j])
            else:  # no progress: spurious crossings, or gamma within rtol
                active[i] = False
    return gamma, best_w


def hinf_norm_peak(
    A, B, C, D=None, *, rtol: float = 1e-8, max_iter: int = 60
) -> tuple[float, float]:
    """Exact H-infinity norm and the frequency of its peak (level-set iteration).

    The two-step iteration of Boyd & Balakrishnan (1990) and Bruinsma & Steinbuch
    (1990), which converges quadratically:

    1. a lower bound ``gamma_lb = sigma_max(G(j w0))`` at the best of a few candidate
       frequencies (``0``, ``inf``, the poles);
    2. at the level ``gamma = (1 + 2 rtol) gamma_lb``, the frequencies where ``gamma`` is
       a singular value of ``G(jw)`` are the imaginary eigenvalues ``j w_1 < ... < j w_k``
       of a ``2n`` Hamiltonian matrix; if there are none, ``||G|| <= gamma`` and we stop;
       else ``sigma_max`` at the midpoints of consecutive crossings (one batched
       evaluation) gives the next, larger ``gamma_lb``.

    Parameters
    ----------
    A : array_like, shape (n, n)
    B : array_like, shape (n, m)
    C : array_like, shape (p, n)
    D : array_like, shape (p, m), optional
    rtol : float
        Relative accuracy: the true norm lies in ``[norm, norm (1 + 2 rtol)]``.
    max_iter : int
        Level-set steps (it converges quadratically; 1-4 are typical).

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

    See Also
    --------
    hinf_norm_bisection : the slow reference (bisection on the level), for tests.

    Examples
    --------
    >>> round(hinf_norm_peak([[-2.0]], [[1.0]], [[1.0]])[0], 9)
    0.5
    """
    if not rtol > 0:
        raise InputError(f"argument 'rtol' must be positive; got {rtol}")
    s, norm, omega, poles = _prepare(A, B, C, D)
    if s is None:
        return norm, omega
    g, w = _level_set(s.A[None], s.B[None], s.C[None], s.D[None], poles[None], rtol, max_iter)
    gamma_lb, best_w = float(g[0]), float(w[0])
    if not math.isfinite(gamma_lb):  # a pole on the axis despite the Hurwitz test
        return math.inf, best_w * s.time_scale
    if gamma_lb <= 0.0:
        return 0.0, 0.0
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


#: Relative offsets around a candidate crossing where the oracles verify it.
NEAR_PEAK = np.concatenate(
    [[0.0], np.geomspace(1e-12, 1e-6, 7), -np.geomspace(1e-12, 1e-6, 7)]
)


def hinf_norm_bisection(A, B, C, D=None, *, rtol: float = 1e-8, max_iter: int = 200) -> float:
    """Reference H-infinity norm by bisection on the level (slow; a test oracle).

    The classic bisection of Boyd, Balakrishnan & Kabamba (1989): ``gamma`` is below the
    norm iff some singular value of ``G(jw)`` equals ``gamma`` at some ``w`` (then the
    pencil ``s E - M(gamma)`` has an eigenvalue on the imaginary axis, found by QZ, and
    ``sigma_max`` at that frequency reaches ``gamma``); above it (and above ``||D||``)
    there is none. Starting from ``lo = max(sigma_max(G(0)),
    ||D||, sigma_max at the poles)`` and an ``hi`` found by doubling, the interval is halved until
    ``hi <= lo (1 + 2 rtol)``; ``lo`` is returned. About ``log2(hi/lo / rtol)`` QZ
    factorizations of size ``2n + m + p``: it shares with :func:`hinf_norm_peak` only the
    scaling of the realization, not the Hamiltonian matrix nor the frequency refinement.

    Returns
    -------
    float
        The norm (``inf`` if ``A`` is not Hurwitz), within ``[value, value (1 + 2 rtol)]``.
    """
    if not rtol > 0:
        raise InputError(f"argument 'rtol' must be positive; got {rtol}")
    s, norm, _, poles = _prepare(A, B, C, D)
    if s is None:
        return norm
    g0, _ = _initial_lower_bound(s.A[None], s.B[None], s.C[None], s.D[None], poles[None])
    lo = float(g0[0])  # attained at a frequency: a lower bound
    if not math.isfinite(lo):
        return math.inf
    if lo <= 0.0:
        return 0.0

    def below_norm(level: float) -> bool:
        # a crossing counts only if sigma_max there reaches the level: near-tangent
        # eigenvalue pairs just above a sharp peak (damping 1e-4) sit within the axis
        # tolerance and would otherwise be taken for crossings (errors of ~5e-5)
        # (the level is then a lower bound to 1e-9 whatever the tolerance). sigma_max is
        # evaluated a little around each candidate: on the flank of a sharp peak it moves
        # by ~1e-8 relative for the error of the eigenvalue (it can never exceed the peak).
        ws = _pencil_crossings(s, level, 1e-4)  # generous: every candidate is verified
        if ws.size == 0:
            return False
        pts = (ws[:, None] * (1.0 + NEAR_PEAK[None, :])).ravel()
        return bool(np.max(_sigma_many(s.A, s.B, s.C, s.D, pts)) >= level * (1.0 - 1e-9))

    hi = 2.0 * lo
    for _ in range(max_iter):
        if not below_norm(hi):
            break
        lo, hi = hi, 2.0 * hi
    for _ in range(max_iter):
        if hi <= lo * (1.0 + 2.0 * rtol):
            break
        mid = 0.5 * (lo + hi)
        if below_norm(mid):
            lo = mid
        else:
            hi = mid
    return float(lo * s.gain)


def hinf_norm_batch(A, B, C, D=None, *, rtol: float = 1e-8,
                    max_iter: int = 60) -> tuple[np.ndarray, np.ndarray]:
    """Exact H-infinity norms of a stack of systems of equal shapes (vectorized).

    The level-set iteration of :func:`hinf_norm_peak` run on all systems at once:
    one batched eigenvalue call per step for all Hamiltonian matrices and one batched
    solve for all frequencies. Meant for many perturbations of one system (the
    realizations of the uncertainty (10)): the diagonal state balancing is computed
    once, from the entrywise largest magnitudes over the stack; the time and gain
    scalings are per system.

    Parameters
    ----------
    A : array_like, shape (k, n, n)
    B : array_like, shape (k, n, m)
    C : array_like, shape (k, p, n)
    D : array_like, shape (k, p, m), optional
        Zero when omitted.
    rtol : float
        Relative accuracy, as in :func:`hinf_norm_peak`.
    max_iter : int
        Level-set steps.

    Returns
    -------
    norms : ndarray, shape (k,)
        ``inf`` where ``A_i`` is not Hurwitz (``max Re eig < -100 eps max(1, ||A_i||_1)``
        after the balancing).
    omegas : ndarray, shape (k,)
        Peak frequencies (rad/s; ``inf`` at infinity, ``nan`` where the norm is infinite).

    Raises
    ------
    InputError
        On stacks of inconsistent shapes or NaN/Inf entries.
    """
    if not rtol > 0:
        raise InputError(f"argument 'rtol' must be positive; got {rtol}")
    A = np.array(A, dtype=float)
    B = np.array(B, dtype=float)
    C = np.array(C, dtype=float)
    if A.ndim != 3 or A.shape[1] != A.shape[2] or A.shape[1] == 0:
        raise InputError(f"argument 'A' must be a stack of square matrices (k, n, n); got "
                         f"shape {A.shape}")
    k, n = A.shape[0], A.shape[1]
    if B.ndim != 3 or B.shape[:2] != (k, n):
        raise InputError(f"argument 'B' must have shape ({k}, {n}, m); got {B.shape}")
    if C.ndim != 3 or C.shape[0] != k or C.shape[2] != n:
        raise InputError(f"argument 'C' must have shape ({k}, p, {n}); got {C.shape}")
    m, p = B.shape[2], C.shape[1]
    D = np.zeros((k, p, m)) if D is None else np.array(D, dtype=float)
    if D.shape != (k, p, m):
        raise InputError(f"argument 'D' must have shape ({k}, {p}, {m}); got {D.shape}")
    for name, X in (("A", A), ("B", B), ("C", C), ("D", D)):
        if not np.all(np.isfinite(X)):
            raise InputError(f"argument '{name}' contains NaN or Inf")
    norms = np.full(k, math.inf)
    omegas = np.full(k, math.nan)
    if k == 0:
        return norms, omegas
    # one diagonal state balancing for the stack (a similarity: exact for each system)
    t = balance_states(np.abs(A).max(axis=0), np.abs(B).max(axis=0), np.abs(C).max(axis=0))
    Ab = A * (t[None, :] / t[:, None])
    Bb = B / t[:, None]
    Cb = C * t[None, :]
    lam = np.linalg.eigvals(Ab)
    thr = 100.0 * _EPS * np.maximum(1.0, np.abs(Ab).sum(axis=1).max(axis=1))
    stable = lam.real.max(axis=1) < -thr
    dn = np.linalg.norm(D, 2, axis=(1, 2)) if D.size else np.zeros(k)
    trivial = stable & ~(np.any(Bb, axis=(1, 2)) & np.any(Cb, axis=(1, 2)))
    norms[trivial], omegas[trivial] = dn[trivial], math.inf
    go = np.flatnonzero(stable & ~trivial)
    if go.size == 0:
        return norms, omegas
    a = np.linalg.norm(Ab[go], 2, axis=(1, 2))
    a[a == 0.0] = 1.0
    As = Ab[go] / a[:, None, None]
    Bs = Bb[go] / a[:, None, None]
    Cs = Cb[go]
    b = np.linalg.norm(Bs, 2, axis=(1, 2))
    c = np.linalg.norm(Cs, 2, axis=(1, 2))
    b[b == 0.0] = 1.0
    c[c == 0.0] = 1.0
    Bs = Bs / b[:, None, None]
    Cs = Cs / c[:, None, None]
    Ds = D[go] / (b * c)[:, None, None]
    g, w = _level_set(As, Bs, Cs, Ds, lam[go] / a[:, None], rtol, max_iter)
    norms[go] = np.where(g > 0.0, g * b * c, 0.0)
    omegas[go] = np.where(np.isfinite(w), w * a, math.inf)
    return norms, omegas
