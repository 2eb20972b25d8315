"""The controller at its sampling rate: ZOH discretization, the sampled closed loop,
the discrete H-infinity norm, and the delay margin of the continuous design.

One ZOH and one sampled loop serve the whole package: :func:`discretize_zoh` (shift
form ``Ad, Bd``) and :func:`phi1` (the delta form ``(Ad - I)/T = Phi_1(A T) A`` without
the cancellation of ``Ad - I``) are the two faces of the ZOH; :func:`build_sampled_loop`
closes any law ``v = K r`` (with ``d`` samples of delay, a feedback ``K_u`` of the held
input and integral action) around a ZOH-sampled plant, and every stage that needs the
sampled loop (the sampled design, the certificates, the python-control export, the
simulations) takes it from there.

Sampled loop (rate ``f``, period ``h = 1/f``): the plant
``r' = A_r r + B u + A_rho rho`` sees inputs held constant over each period
(zero-order hold, ``rho`` included); the control computed from ``r[k]`` is applied
``d`` samples later (``d = 1`` by default)::

    r[k+1] = Ad r[k] + Bd u_app[k] + Ed rho[k],      u_app[k] = K r[k - d]

With ``d = 1`` the state is augmented with the held input ``v[k] = u_app[k]``::

    [r; v][k+1] = [[Ad, Bd], [K, 0]] [r; v][k] + [Ed; 0] rho[k],   z[k] = [C 0] [r; v][k]

See ``docs/analysis.md`` for the equations of the discrete norm (bilinear map) and
of the delay margin (Chen-Gu-Nett crossing test).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import scipy.linalg as sla

from hinfwalk.errors import InputError
from hinfwalk.lti.norms import (
    NEAR_PEAK,
    as_real_matrix,
    hinf_norm,
    hinf_norm_batch,
    hinf_norm_peak,
    validate_system,
)

__all__ = [
    "build_sampled_loop",
    "discretize_zoh",
    "phi1",
    "sampled_closed_loop",
    "spectral_radius",
    "discrete_hinf_norm",
    "discrete_hinf_norm_peak",
    "discrete_hinf_norm_batch",
    "discrete_hinf_norm_bisection",
    "delay_margin",
    "delay_crossings",
    "sampled_certificate",
]


def _square(A, name: str) -> np.ndarray:
    A = as_real_matrix(A, name, (None, None))
    if A.shape[0] != A.shape[1] or A.shape[0] == 0:
        raise InputError(
            f"argument '{name}' must be a non-empty square matrix (n x n); got {A.shape}"
        )
    return A


def _positive(value: float, name: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"argument '{name}' must be a positive number; got {value!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise InputError(f"argument '{name}' must be a positive finite number; got {value!r}")
    return v


def discretize_zoh(A, B, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretization ``(Ad, Bd) = (e^{A dt}, int_0^dt e^{A s} ds B)``.

    Computed as one matrix exponential of the augmented matrix::

        expm([[A, B], [0, 0]] dt) = [[Ad, Bd], [0, I]]

    Parameters
    ----------
    A : array_like, shape (n, n)
    B : array_like, shape (n, m)
    dt : float
        Sampling period in seconds.

    Returns
    -------
    Ad : ndarray, shape (n, n)
    Bd : ndarray, shape (n, m)
    """
    A = _square(A, "A")
    n = A.shape[0]
    B = as_real_matrix(B, "B", (n, None))
    dt = _positive(dt, "dt")
    m = B.shape[1]
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A * dt
    M[:n, n:] = B * dt
    E = sla.expm(M)
    return E[:n, :n].copy(), E[:n, n:].copy()


def phi1(A: np.ndarray, T: float) -> np.ndarray:
    """``Phi_1(A T) = sum_k (A T)^k / (k+1)!``, so that ``e^{A T} = I + T Phi_1(A T) A``.

    It is the ZOH of the input matrix ``I`` (:func:`discretize_zoh`, the one ZOH
    computation): ``expm([[A, I], [0, 0]] T) = [[e^{AT}, T Phi_1(AT)], [0, I]]``. The
    delta form of the ZOH, ``(Ad - I)/T = Phi_1 A`` and ``Bd / T = Phi_1 B``, is then
    exact without subtracting ``I`` from ``Ad`` (the sampled design's (D5)).

    Parameters
    ----------
    A : ndarray, shape (n, n)
    T : float
        Sampling period in seconds (positive).

    Returns
    -------
    ndarray, shape (n, n)
    """
    A = _square(A, "A")
    return discretize_zoh(A, np.eye(A.shape[0]), T)[1] / T


def build_sampled_loop(
    Ad, Bu, Ed, C, K, period: float, *, delay_samples: int = 1, K_u=None, K_i=None,
    rows=(),
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The discrete closed loop of a ZOH-sampled plant under a sampled law.

    The plant ``r[k+1] = Ad r[k] + Bu v_1[k] + Ed rho[k]``, ``z = C r`` (already
    discretized, in shift form) and the law, with ``d = delay_samples``::

        v_i[k+1] = v_{i+1}[k]                                (i < d)
        v_d[k+1] = K r[k] + K_u v_d[k] + K_i q[k]            (K_u, K_i: only with d = 1)
        q[k+1]   = q[k] + T r[k][rows]                        (integral action)

    on the state ``[r; v_1; ...; v_d; q]`` (``v_1`` the input applied now); with
    ``d = 0`` the loop is ``Ad + Bu K``. This is the loop (D4) of ``docs/sampled.md``
    under ``[K, K_u, K_i]``.

    Parameters
    ----------
    Ad, Bu, Ed : ndarray, shapes (n, n), (n, m), (n, s)
    C : ndarray, shape (p, n)
    K : ndarray, shape (m, n)
    period : float
        Sampling period ``T`` [s] (enters only the integrator).
    delay_samples : int
        Whole samples between measuring ``r[k]`` and applying ``K r[k]``.
    K_u : ndarray, shape (m, m), optional
        Feedback of the held input (one sample of delay only).
    K_i : ndarray, shape (m, len(rows)), optional
        Integral gain on ``q`` (one sample of delay only).
    rows : sequence of int
        Rows of ``r`` integrated into ``q``.

    Returns
    -------
    Acl, Bcl, Ccl, Dcl : ndarray
        Input ``rho``, output ``z = C r``.

    Raises
    ------
    InputError
        ``K_u`` or integral action with a delay other than one sample.
    """
    n, m = Bu.shape
    s, p = Ed.shape[1], C.shape[0]
    d = int(delay_samples)
    rows = [int(i) for i in rows]
    ni = len(rows)
    if (K_u is not None or ni) and d != 1:
        raise InputError(
            f"delay_samples = {d}: a law with K_u or integral action is defined for one "
            "sample of delay (u[k+1] = K r[k] + K_u u[k] + ...)"
        )
    if d == 0:
        return Ad + Bu @ K, Ed, C.copy(), np.zeros((p, s))
    N = n + d * m + ni
    Acl = np.zeros((N, N))
    Acl[:n, :n] = Ad
    Acl[:n, n:n + m] = Bu  # r[k+1] = Ad r + Bu v_1 + Ed rho
    for i in range(d - 1):  # v_i[k+1] = v_{i+1}[k]
        Acl[n + i * m:n + (i + 1) * m, n + (i + 1) * m:n + (i + 2) * m] = np.eye(m)
    last = slice(n + (d - 1) * m, n + d * m)
    Acl[last, :n] = K  # v_d[k+1] = K r[k] + ...
    if K_u is not None:
        Acl[last, last] = K_u  # ... + K_u v_d[k]
    if ni:
        N0 = n + d * m
        Acl[last, N0:] = K_i  # ... + K_i q[k]
        Acl[N0:, N0:] = np.eye(ni)  # q[k+1] = q[k] + T r[k][rows]
        Acl[N0 + np.arange(ni), rows] = period
    Bcl = np.zeros((N, s))
    Bcl[:n] = Ed
    Ccl = np.zeros((p, N))
    Ccl[:, :n] = C
    return Acl, Bcl, Ccl, np.zeros((p, s))


def sampled_closed_loop(
    A_r, B, A_rho, C, K, rate: float = 1000.0, delay_samples: int = 1, *, K_u=None, K_i=None,
    rows=(),
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Discrete closed loop of a gain sampled at ``rate`` Hz with ZOH and a delay.

    The plant and ``rho`` are discretized with :func:`discretize_zoh`; the loop is
    :func:`build_sampled_loop`.

    Parameters
    ----------
    A_r : array_like, shape (n, n)
    B : array_like, shape (n, m)
    A_rho : array_like, shape (n, s)
        The static states enter as an input held by the ZOH.
    C : array_like, shape (p, n)
    K : array_like, shape (m, n)
        ``u = K r``.
    rate : float
        Sampling rate in Hz (period ``1/rate``).
    delay_samples : int
        Whole samples between measuring ``r[k]`` and applying ``K r[k]``
        (``0``: instantaneous; ``1``: the control computed at ``k`` acts from ``k+1``).
    K_u, K_i, rows : optional
        Feedback of the held input and integral action (one sample of delay), as in
        :func:`build_sampled_loop`.

    Returns
    -------
    Ad, Bd, Cd, Dd : ndarray
        State ``[r; v_1; ...; v_d (; q)]`` (``v_1`` the input now applied), input
        ``rho``, output ``z = C r``.
    """
    A_r = _square(A_r, "A_r")
    n = A_r.shape[0]
    B = as_real_matrix(B, "B", (n, None))
    A_rho = as_real_matrix(A_rho, "A_rho", (n, None))
    C = as_real_matrix(C, "C", (None, n))
    m = B.shape[1]
    K = as_real_matrix(K, "K", (m, n))
    rate = _positive(rate, "rate")
    if int(delay_samples) != delay_samples or delay_samples < 0:
        raise InputError(f"argument 'delay_samples' must be an integer >= 0; got {delay_samples}")
    d = int(delay_samples)
    Ad, G = discretize_zoh(A_r, np.hstack([B, A_rho]), 1.0 / rate)
    Bu, Ed = G[:, :m], G[:, m:]
    return build_sampled_loop(Ad, Bu, Ed, C, K, 1.0 / rate, delay_samples=d, K_u=K_u, K_i=K_i,
                              rows=rows)


def spectral_radius(A) -> float:
    """Largest eigenvalue modulus of ``A``."""
    A = _square(A, "A")
    return float(np.max(np.abs(np.linalg.eigvals(A))))


def discrete_hinf_norm_peak(Ad, Bd, Cd, Dd=None, *, rtol: float = 1e-8) -> tuple[float, float]:
    """H-infinity norm of a discrete system and the angle ``theta`` of its peak.

    ``sup_{theta in [0, pi]} sigma_max(Cd (e^{j theta} I - Ad)^-1 Bd + Dd)``, computed
    exactly through the bilinear map ``z = (1 + s)/(1 - s)``, which sends the unit
    circle onto the imaginary axis (``theta = 2 arctan w``). The continuous
    equivalent, with ``W = (I + Ad)^-1``::

        Ac = W (Ad - I),   Bc = sqrt(2) W Bd,   Cc = sqrt(2) Cd W,   Dc = Dd - Cd W Bd

    has the same norm; it is computed by :func:`hinf_norm_peak` (the quadratically
    convergent level-set iteration). This route was chosen over the level-set iteration
    on the symplectic pencil because it reuses the one tested continuous iteration and its
    scaling: at high sampling rates the poles crowd near ``z = 1`` and the crossings sit
    at small angles ``theta ~ w h``; the map sends them to ``A_c ~ A h / 2``, whose time
    scaling restores unit-size frequencies, so the axis test stays relative, while a
    unit-circle test ``||z| - 1| <= tol`` on the pencil measures them against 1. The
    symplectic pencil is kept as the independent bisection oracle
    (:func:`discrete_hinf_norm_bisection`). When ``Ad`` has an
    eigenvalue near ``-1`` the realization ``(-Ad, -Bd, Cd, Dd)`` of ``G(-z)`` (same norm)
    is used instead.

    Returns
    -------
    norm : float
        ``inf`` if the spectral radius of ``Ad`` is ``>= 1 - tiny``.
    theta : float
        Angle (rad/sample) of the peak; the physical frequency is ``theta / dt``.
    """
    Ad, Bd, Cd, Dd = validate_system(Ad, Bd, Cd, Dd)
    n = Ad.shape[0]
    if spectral_radius(Ad) >= 1.0 - 1e-13:
        return math.inf, math.nan
    I = np.eye(n)
    flip = False
    if np.linalg.cond(I + Ad) > 1e4 and np.linalg.cond(I - Ad) < np.linalg.cond(I + Ad):
        Ad, Bd, flip = -Ad, -Bd, True
    W = np.linalg.inv(I + Ad)
    Ac = W @ (Ad - I)
    r2 = math.sqrt(2.0)
    Bc = r2 * (W @ Bd)
    Cc = r2 * (Cd @ W)
    Dc = Dd - Cd @ W @ Bd
    norm, w = hinf_norm_peak(Ac, Bc, Cc, Dc, rtol=rtol)
    theta = math.pi if math.isinf(w) else 2.0 * math.atan(w)
    if flip:
        theta = math.pi - theta
    return norm, theta


def discrete_hinf_norm(Ad, Bd, Cd, Dd=None, *, rtol: float = 1e-8) -> float:
    """H-infinity norm of the discrete system ``(Ad, Bd, Cd, Dd)`` (see
    :func:`discrete_hinf_norm_peak`); ``inf`` if it is not Schur stable."""
    return discrete_hinf_norm_peak(Ad, Bd, Cd, Dd, rtol=rtol)[0]


def _stack(X, name: str, shape: tuple[int | None, ...]) -> np.ndarray:
    """A finite float stack ``(k, a, b)`` of the given shape (``None``: any) or InputError."""
    X = np.array(X, dtype=float)
    if X.ndim != 3 or any(e is not None and g != e for g, e in zip(X.shape, shape, strict=True)):
        want = "(" + ", ".join("any" if e is None else str(e) for e in shape) + ")"
        raise InputError(f"argument '{name}' must be a stack of shape {want}; got {X.shape}")
    if not np.all(np.isfinite(X)):
        raise InputError(f"argument '{name}' contains NaN or Inf")
    return X


def discrete_hinf_norm_batch(Ad, Bd, Cd, Dd=None, *, rtol: float = 1e-8,
                             max_iter: int = 60) -> tuple[np.ndarray, np.ndarray]:
    """Exact H-infinity norms of a stack of discrete systems of equal shapes (vectorized).

    The route of :func:`discrete_hinf_norm_peak` (the bilinear map to a continuous
    equivalent, the ``G(-z)`` realization where ``I + Ad_i`` is ill-conditioned) on all
    systems at once: one batched eigenvalue call for the Schur test, one batched inverse
    for the map and :func:`hinfwalk.lti.norms.hinf_norm_batch` (the level-set iteration,
    one batched Hamiltonian eigenvalue call per step) for each of the two groups (mapped
    directly and through ``G(-z)``). Meant for many perturbations of one loop (the
    exactly discretized realizations of the uncertainty (10)), where it replaces a loop
    of single norms.

    Parameters
    ----------
    Ad : array_like, shape (k, n, n)
    Bd : array_like, shape (k, n, m)
    Cd : array_like, shape (k, p, n)
    Dd : array_like, shape (k, p, m), optional
        Zero when omitted.
    rtol : float
        Relative accuracy, as in :func:`discrete_hinf_norm_peak`.
    max_iter : int
        Level-set steps.

    Returns
    -------
    norms : ndarray, shape (k,)
        ``inf`` where the spectral radius of ``Ad_i`` is ``>= 1 - 1e-13``.
    thetas : ndarray, shape (k,)
        Angles (rad/sample) of the peaks (``nan`` where the norm is infinite).

    Raises
    ------
    InputError
        On stacks of inconsistent shapes or NaN/Inf entries.
    """
    if not rtol > 0:
        raise InputError(f"argument 'rtol' must be positive; got {rtol}")
    Ad = _stack(Ad, "Ad", (None, None, None))
    k, n = Ad.shape[0], Ad.shape[1]
    if Ad.shape[2] != n or n == 0:
        raise InputError(f"argument 'Ad' must be a stack of square matrices (k, n, n); got "
                         f"shape {Ad.shape}")
    Bd = _stack(Bd, "Bd", (k, n, None))
    Cd = _stack(Cd, "Cd", (k, None, n))
    m, p = Bd.shape[2], Cd.shape[1]
    Dd = np.zeros((k, p, m)) if Dd is None else _stack(Dd, "Dd", (k, p, m))
    norms = np.full(k, math.inf)
    thetas = np.full(k, math.nan)
    if k == 0:
        return norms, thetas
    stable = np.abs(np.linalg.eigvals(Ad)).max(axis=1) < 1.0 - 1e-13
    I = np.eye(n)
    cp = np.linalg.cond(I + Ad)
    cm = np.linalg.cond(I - Ad)
    flip = (cp > 1e4) & (cm < cp)  # the test of discrete_hinf_norm_peak, per system
    r2 = math.sqrt(2.0)
    for group, sign in ((stable & ~flip, 1.0), (stable & flip, -1.0)):
        ids = np.flatnonzero(group)
        if ids.size == 0:
            continue
        A, B, C, D = sign * Ad[ids], sign * Bd[ids], Cd[ids], Dd[ids]
        W = np.linalg.inv(I + A)
        CW = C @ W
        g, w = hinf_norm_batch(W @ (A - I), r2 * (W @ B), r2 * CW, D - CW @ B,
                               rtol=rtol, max_iter=max_iter)
        th = np.where(np.isinf(w), math.pi, 2.0 * np.arctan(w))
        norms[ids] = g
        thetas[ids] = np.where(np.isfinite(g), math.pi - th if sign < 0 else th, math.nan)
    return norms, thetas


def _discrete_sigma(Ad, Bd, Cd, Dd, theta: float) -> float:
    n = Ad.shape[0]
    G = Cd @ np.linalg.solve(np.exp(1j * theta) * np.eye(n) - Ad, Bd) + Dd
    return float(np.linalg.norm(G, 2))


def _unit_circle_crossings(Ad, Bd, Cd, Dd, gamma: float, tol: float = 1e-4) -> bool:
    """Whether ``gamma`` is a singular value of ``G(e^{j theta})`` for some ``theta``.

    The symplectic pencil ``M - z E`` of level ``gamma`` (``Bs = Bd/sqrt(gamma)``,
    ``Cs = Cd/sqrt(gamma)``, ``Ds = Dd/gamma``; state ``x``, costate ``p``, input ``u``,
    output ``v``: ``z x = A x + Bs u``, ``p = z (A^T p + Cs^T v)``, ``v = Cs x + Ds u``,
    ``u = Bs^T p + Ds^T v``)::

        M = [[A, 0, Bs, 0], [0, I, 0, 0], [Cs, 0, Ds, -I], [0, Bs^T, -I, Ds^T]]
        E = [[I, 0, 0, 0], [0, A^T, 0, Cs^T], [0, 0, 0, 0], [0, 0, 0, 0]]

    has an eigenvalue on the unit circle (within ``tol``) iff so; one counts only if
    ``sigma_max`` at its angle reaches ``gamma (1 - 1e-9)``. QZ, no inverse.
    """
    n, m, p = Ad.shape[0], Bd.shape[1], Cd.shape[0]
    r = math.sqrt(gamma)
    Bs, Cs, Ds = Bd / r, Cd / r, Dd / gamma
    N = 2 * n + m + p
    M = np.zeros((N, N))
    E = np.zeros((N, N))
    x, q, u, v = slice(0, n), slice(n, 2 * n), slice(2 * n, 2 * n + m), slice(2 * n + m, N)
    M[x, x], M[x, u] = Ad, Bs
    M[q, q] = np.eye(n)
    M[v, x], M[v, u], M[v, v] = Cs, Ds, -np.eye(p)
    M[u, q], M[u, u], M[u, v] = Bs.T, -np.eye(m), Ds.T
    E[x, x] = np.eye(n)
    E[q, q], E[q, v] = Ad.T, Cs.T
    z = sla.eigvals(M, E)
    z = z[np.isfinite(z)]
    on = z[np.abs(np.abs(z) - 1.0) <= tol]
    if on.size == 0:
        return False
    # genuine only if sigma_max there reaches the level (near-tangent pairs just above a
    # sharp peak sit within the tolerance of the circle)
    # (evaluated a little around each angle: on the flank of a sharp peak sigma_max moves
    # by ~1e-8 relative for the error of the eigenvalue; it never exceeds the peak)
    th = (np.angle(on)[:, None] * (1.0 + NEAR_PEAK[None, :])).ravel()
    n = Ad.shape[0]
    Z = np.exp(1j * th)[:, None, None] * np.eye(n) - Ad
    G = Cd @ np.linalg.solve(Z, np.broadcast_to(Bd.astype(complex), (th.size,) + Bd.shape)) + Dd
    best = float(np.max(np.linalg.svd(G, compute_uv=False)[:, 0]))
    return bool(best >= gamma * (1.0 - 1e-9))


def discrete_hinf_norm_bisection(Ad, Bd, Cd, Dd=None, *, rtol: float = 1e-8,
                                 max_iter: int = 200) -> float:
    """Reference discrete H-infinity norm by bisection on the level (slow; a test oracle).

    Independent of :func:`discrete_hinf_norm_peak` (no bilinear map): the level
    ``gamma`` is below the norm iff the symplectic pencil of
    :func:`_unit_circle_crossings` has a unimodular eigenvalue. Starting from the largest
    ``sigma_max`` at ``theta = 0``, ``pi`` and the poles' angles and an upper level found
    by doubling, the interval is halved until ``hi <= lo (1 + 2 rtol)``; ``lo`` is
    returned (``inf`` if ``Ad`` is not Schur stable).
    """
    Ad, Bd, Cd, Dd = validate_system(Ad, Bd, Cd, Dd)
    if spectral_radius(Ad) >= 1.0 - 1e-13:
        return math.inf
    thetas = [0.0, math.pi] + [abs(float(np.angle(z))) for z in np.linalg.eigvals(Ad)]
    lo = max(_discrete_sigma(Ad, Bd, Cd, Dd, t) for t in thetas)
    if lo <= 0.0:
        return 0.0
    hi = 2.0 * lo
    for _ in range(max_iter):
        if not _unit_circle_crossings(Ad, Bd, Cd, Dd, hi):
            break
        lo, hi = hi, 2.0 * hi
    for _ in range(max_iter):
        if hi <= lo * (1.0 + 2.0 * rtol):
            break
        mid = 0.5 * (lo + hi)
        if _unit_circle_crossings(Ad, Bd, Cd, Dd, mid):
            lo = mid
        else:
            hi = mid
    return float(lo)


def delay_crossings(A0, A1, *, tol: float = 1e-6) -> list[tuple[float, float]]:
    """Frequencies and delays where ``x' = A0 x + A1 x(t - tau)`` has a root ``j w``.

    A root ``s = j w`` (``w > 0``) with ``z = e^{-j w tau}`` solves
    ``det(j w I - A0 - z A1) = 0``; with its conjugate equation
    ``det(-j w I - A0 - z^-1 A1) = 0`` this gives (Chen, Gu & Nett 1995) the
    quadratic eigenvalue problem, with ``(+)`` the Kronecker sum::

        (A1 (x) I) z^2 + (A0 (+) A0) z + (I (x) A1) = 0

    whose unimodular eigenvalues ``z`` are the only candidates. For each, the
    imaginary eigenvalues ``j w`` of ``A0 + z A1`` give ``tau = (-arg z mod 2 pi) / w``,
    the smallest non-negative delay of that crossing.

    Returns
    -------
    list of (omega, tau)
        Sorted by ``tau``.
    """
    A0 = _square(A0, "A0")
    n = A0.shape[0]
    A1 = as_real_matrix(A1, "A1", (n, n))
    I = np.eye(n)
    Q2 = np.kron(A1, I)
    Q1 = np.kron(A0, I) + np.kron(I, A0)
    Q0 = np.kron(I, A1)
    N = n * n
    # companion linearization: [[0, I], [-Q0, -Q1]] v = z [[I, 0], [0, Q2]] v
    L = np.zeros((2 * N, 2 * N))
    L[:N, N:] = np.eye(N)
    L[N:, :N] = -Q0
    L[N:, N:] = -Q1
    R = np.eye(2 * N)
    R[N:, N:] = Q2
    zs = sla.eigvals(L, R)
    zs = zs[np.isfinite(zs)]
    scale = float(np.linalg.norm(A0, 2) + np.linalg.norm(A1, 2)) or 1.0
    out: list[tuple[float, float]] = []
    for z in zs:
        if abs(abs(z) - 1.0) > tol:
            continue
        z = z / abs(z)
        lam = np.linalg.eigvals(A0 + z * A1)
        for s in lam:
            if abs(s.real) > tol * scale or abs(s.imag) <= tol * scale:
                continue
            w = float(s.imag)
            zz = z
            if w < 0:  # the conjugate crossing: s* = -j|w| belongs to z*
                w, zz = -w, np.conj(z)
            tau = float(np.mod(-np.angle(zz), 2 * math.pi)) / w
            out.append((w, tau))
    out.sort(key=lambda t: t[1])
    # merge duplicates
    merged: list[tuple[float, float]] = []
    for w, tau in out:
        if merged and abs(merged[-1][1] - tau) <= 1e-9 * max(1.0, tau) and abs(
            merged[-1][0] - w
        ) <= 1e-6 * max(1.0, w):
            continue
        merged.append((w, tau))
    return merged


def delay_margin(A_r, B, K) -> float:
    """Largest input delay (seconds) the continuous loop ``u = K r`` tolerates.

    The loop ``r' = A_r r + B K r(t - tau)`` is stable for every ``tau`` in
    ``[0, delay_margin)``: the first delay at which a characteristic root reaches
    the imaginary axis (:func:`delay_crossings` with ``A0 = A_r``, ``A1 = B K``).

    Returns
    -------
    float
        ``0.0`` if ``A_r + B K`` is not Hurwitz; ``inf`` if no root ever crosses
        (delay-independent stability).
    """
    A_r = _square(A_r, "A_r")
    n = A_r.shape[0]
    B = as_real_matrix(B, "B", (n, None))
    K = as_real_matrix(K, "K", (B.shape[1], n))
    A1 = B @ K
    if np.max(np.linalg.eigvals(A_r + A1).real) >= 0:
        return 0.0
    cr = delay_crossings(A_r, A1)
    return cr[0][1] if cr else math.inf


#: Largest number of active states for which :func:`sampled_certificate` computes the
#: exact delay margin: :func:`delay_crossings` solves a generalized eigenvalue problem of
#: size ``2 n^2``, whose time grows steeply with ``n`` (timings in ``docs/analysis.md``).
DELAY_MARGIN_MAX_STATES = 24


def sampled_certificate(
    A_r, B, A_rho, C, K, rate: float = 1000.0, delay_samples: int = 1, *,
    delay_margin_max_states: int | None = DELAY_MARGIN_MAX_STATES,
) -> dict[str, Any]:
    """Does the continuous design survive its control rate?

    Parameters
    ----------
    A_r, B, A_rho, C, K
        The model (9) and the gain ``u = K r``.
    rate : float
        Sampling rate in Hz.
    delay_samples : int
        Samples of computation delay (default 1).
    delay_margin_max_states : int or None
        Above this many active states the delay margin is not computed (its eigenvalue
        problem has size ``2 n^2``, :data:`DELAY_MARGIN_MAX_STATES`); ``None``: always.

    Returns
    -------
    dict
        ``rate_hz``, ``dt_s``, ``delay_samples``, ``stable`` (spectral radius ``< 1``),
        ``spectral_radius``, ``hinf_norm_discrete`` (rho -> z, ``inf`` if unstable),
        ``peak_frequency_hz``, ``hinf_norm_continuous``, ``delay_margin_s``,
        ``effective_delay_s`` (``(delay_samples + 1/2) dt``: the delay plus the ZOH's
        half sample) and ``delay_margin_ok`` (margin > effective delay). Where the
        delay margin is not computed, ``delay_margin_s`` and ``delay_margin_ok`` are
        ``None`` and ``delay_margin_note`` says why (the spectral radius still decides
        stability with the sampled delay).
    """
    rate = _positive(rate, "rate")
    Ad, Bd, Cd, Dd = sampled_closed_loop(A_r, B, A_rho, C, K, rate, delay_samples)
    rho = spectral_radius(Ad)
    stable = bool(rho < 1.0)
    if stable:
        norm, theta = discrete_hinf_norm_peak(Ad, Bd, Cd, Dd)
        peak_hz = theta * rate / (2 * math.pi)
    else:
        norm, peak_hz = math.inf, math.nan
    A_r = np.asarray(A_r, dtype=float)
    B = np.asarray(B, dtype=float)
    K = np.asarray(K, dtype=float)
    cont = hinf_norm(A_r + B @ K, A_rho, C)
    eff = (int(delay_samples) + 0.5) / rate
    n = A_r.shape[0]
    extra: dict[str, Any] = {}
    if delay_margin_max_states is not None and n > delay_margin_max_states:
        dm_out, dm_ok = None, None
        extra["delay_margin_note"] = (
            f"not computed: the exact delay margin solves a generalized eigenvalue problem "
            f"of size 2 n^2 = {2 * n * n} (n = {n} active states, above "
            f"{delay_margin_max_states}); the spectral radius of the sampled loop, which "
            f"includes the delay of {int(delay_samples)} sample(s), decides stability")
    else:
        dm = delay_margin(A_r, B, K)
        dm_out, dm_ok = float(dm), bool(dm > eff)
    return {
        "rate_hz": rate,
        "dt_s": 1.0 / rate,
        "delay_samples": int(delay_samples),
        "stable": stable,
        "spectral_radius": rho,
        "hinf_norm_discrete": float(norm),
        "peak_frequency_hz": float(peak_hz),
        "hinf_norm_continuous": float(cont),
        "delay_margin_s": dm_out,
        "effective_delay_s": eff,
        "delay_margin_ok": dm_ok,
        **extra,
    }
