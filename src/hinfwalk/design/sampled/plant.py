"""The sampled plant (D1) and its augmented, delta-form loop (D4)-(D5); the uncertainty (10)
carried through the discretization.

The mirror of the continuous model (9) that :mod:`hinfwalk.design.continuous` reads
as it is. The closed loop under a law is :func:`hinfwalk.lti.sampled.build_sampled_loop`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hinfwalk.design.types import StateSpace
from hinfwalk.errors import InputError
from hinfwalk.lti.sampled import build_sampled_loop, phi1

__all__ = [
    "AugmentedPlant",
    "DeltaChannel",
    "augmented_plant",
    "delta_uncertainty",
    "exact_realization",
    "integral_rows",
    "law_closed_loop",
]

# ----------------------------------------------------------------------------- plant
@dataclass(frozen=True)
class AugmentedPlant:
    """The sampled plant (D1) and its augmented, delta-form loop (D4)-(D5).

    Attributes
    ----------
    T : float
        Sampling period [s].
    Ad, Bd, Ed : ndarray
        ZOH discretization (D1).
    A_delta, B_delta, E_delta : ndarray
        Its delta form ``Phi_1(A_r T) [A_r, B, A_rho]`` (exact, computed without
        subtracting ``I`` from ``Ad``).
    A, B, E, C : ndarray
        Augmented shift-form loop (D4) on ``xi = [r; u; zeta]``.
    Ad_aug, Bd_aug, Ed_aug : ndarray
        Its delta form (D5).
    rows : tuple of int
        Rows of ``r`` integrated (empty without integral action).
    n, m, s : int
        Sizes of ``r``, ``u`` and ``rho``.
    """

    T: float
    Ad: np.ndarray
    Bd: np.ndarray
    Ed: np.ndarray
    A_delta: np.ndarray
    B_delta: np.ndarray
    E_delta: np.ndarray
    A: np.ndarray
    B: np.ndarray
    E: np.ndarray
    C: np.ndarray
    Ad_aug: np.ndarray
    Bd_aug: np.ndarray
    Ed_aug: np.ndarray
    rows: tuple[int, ...]
    n: int
    m: int
    s: int

    @property
    def nx(self) -> int:
        """Size of ``xi = [r; u; zeta]``."""
        return self.n + self.m + len(self.rows)


def augmented_plant(A_r, B, A_rho, C, rate: float, rows: Sequence[int] = ()) -> AugmentedPlant:
    """Sample ``(A_r, B, A_rho)`` with ZOH at ``rate`` Hz and build (D4)-(D5).

    Parameters
    ----------
    A_r, B, A_rho, C : array_like
        The model (9) and its output ``z = C r``.
    rate : float
        Control rate [Hz].
    rows : sequence of int
        Rows of ``r`` whose integral is appended to the state (D3); empty for none.
    """
    A_r = np.asarray(A_r, dtype=float)
    B = np.asarray(B, dtype=float)
    A_rho = np.asarray(A_rho, dtype=float)
    C = np.asarray(C, dtype=float)
    n, m = B.shape
    s = A_rho.shape[1]
    if A_r.shape != (n, n) or A_rho.shape[0] != n or C.shape[1] != n:
        raise InputError(
            f"model shapes do not fit: A_r {A_r.shape}, B {B.shape}, A_rho {A_rho.shape}, "
            f"C {C.shape} (need n x n, n x m, n x s, p x n)"
        )
    try:
        rate = float(rate)
    except (TypeError, ValueError):
        raise InputError(f"rate must be a positive number of Hz, got {rate!r}") from None
    if not (math.isfinite(rate) and rate > 0):
        raise InputError(f"rate must be a positive finite number of Hz, got {rate!r}")
    rows = tuple(int(i) for i in rows)
    if any(i < 0 or i >= n for i in rows) or len(set(rows)) != len(rows):
        raise InputError(f"integral rows must be distinct indices in 0..{n - 1}; got {list(rows)}")
    T = 1.0 / rate
    Ph = phi1(A_r, T)
    A_delta, B_delta, E_delta = Ph @ A_r, Ph @ B, Ph @ A_rho  # (D5), plant part
    Ad = np.eye(n) + T * A_delta
    Bd, Ed = T * B_delta, T * E_delta
    ni = len(rows)
    nx = n + m + ni
    S = np.zeros((ni, n))
    for j, i in enumerate(rows):
        S[j, i] = 1.0
    A = np.zeros((nx, nx))  # (D4)
    A[:n, :n], A[:n, n:n + m] = Ad, Bd
    A[n + m:, :n] = T * S
    A[n + m:, n + m:] = np.eye(ni)
    Baug = np.zeros((nx, m))
    Baug[n:n + m] = np.eye(m)
    E = np.zeros((nx, s))
    E[:n] = Ed
    Caug = np.zeros((C.shape[0], nx))
    Caug[:, :n] = C
    Ad_aug = np.zeros((nx, nx))  # (D5): (A - I)/T, blockwise without cancellation
    Ad_aug[:n, :n], Ad_aug[:n, n:n + m] = A_delta, B_delta
    Ad_aug[n:n + m, n:n + m] = -np.eye(m) / T
    Ad_aug[n + m:, :n] = S
    Bd_aug = Baug / T
    Ed_aug = np.zeros((nx, s))
    Ed_aug[:n] = E_delta
    return AugmentedPlant(T, Ad, Bd, Ed, A_delta, B_delta, E_delta, A, Baug, E, Caug,
                          Ad_aug, Bd_aug, Ed_aug, rows, n, m, s)


def integral_rows(model) -> tuple[int, ...]:
    """The position rows of ``r``: columns of ``N`` that live in the ``q`` half of ``x``.

    ``x - x0 = N r + N_perp rho`` with ``x = [v; q]``; at a standing equilibrium ``N`` is
    block diagonal, so each active state is a velocity or a position.

    Raises
    ------
    InputError
        If the model has no ``N`` or its columns mix velocities and positions.
    """
    if model.N is None:
        raise InputError("integral action needs the model's basis N (to find the position "
                         "rows of r); this model has none")
    N = np.asarray(model.N, dtype=float)
    nv = N.shape[0] // 2
    vel = np.linalg.norm(N[:nv], axis=0)
    pos = np.linalg.norm(N[nv:], axis=0)
    tol = 1e-9 * max(1.0, float(np.max(vel + pos)))
    if np.any((vel > tol) & (pos > tol)):
        raise InputError("the model's basis N mixes velocities and positions in one active "
                         "state; integral action needs a block-diagonal N")
    return tuple(int(i) for i in np.flatnonzero(pos > tol))


def law_closed_loop(plant: AugmentedPlant, Kxi: np.ndarray) -> StateSpace:
    """The sampled loop (D4) under ``v = Kxi xi``: ``(A + B Kxi, E, C_xi, 0)`` (discrete).

    Assembled by :func:`hinfwalk.lti.sampled.build_sampled_loop` from the plant's ZOH
    ``(Ad, Bd, Ed)`` and the law ``[K, K_u, K_i]``.
    """
    Kxi = np.asarray(Kxi, dtype=float)
    if Kxi.shape != (plant.m, plant.nx):
        raise InputError(f"the gain [K, K_u, K_i] must be {plant.m} x {plant.nx}; got "
                         f"{Kxi.shape}")
    n, m = plant.n, plant.m
    K_i = Kxi[:, n + m:] if plant.rows else None
    return StateSpace(*build_sampled_loop(plant.Ad, plant.Bd, plant.Ed, plant.C[:, :n],
                                          Kxi[:, :n], plant.T, delay_samples=1,
                                          K_u=Kxi[:, n:n + m], K_i=K_i, rows=plant.rows))


# ----------------------------------------------------------------------------- uncertainty
@dataclass(frozen=True)
class DeltaChannel:
    """One uncertainty channel of the delta-form loop: ``dA_delta = Em F Hx``,
    ``dE_delta = Em F Hw`` with ``||F|| <= 1`` (``Em`` on the state rows of ``xi``)."""

    Em: np.ndarray
    Hx: np.ndarray
    Hw: np.ndarray


def delta_uncertainty(plant: AugmentedPlant, A_r, B, A_rho, unc) -> list[DeltaChannel]:
    """The uncertainty (10) carried through the discretization (docs/sampled.md).

    With ``G = [A_r, B, A_rho]`` and ``dG = [M1 F1 N1, M2 F2 N2, M3 F3 N3]`` the exact
    delta-form data are ``Phi_1((A_r + dA) T) (G + dG)``. To first order in ``T`` and in
    ``F`` (``Phi_1((A + dA) T) = Phi_1(A T) + (T/2) dA + O(T^2 ||A|| ||dA||)``)::

        d[A_delta, B_delta, E_delta] = Phi M1 F1 [N1, 0, 0] + M1 F1 (T/2) N1 G
                                       + Phi M2 F2 [0, N2, 0] + Phi M3 F3 [0, 0, N3]

    with ``Phi = Phi_1(A_r T)``: three channels, the first with ``diag(F1, F1)``
    (norm <= 1) and ``Em = [Phi M1, M1]``. The remainder is of relative size
    ``O((T ||A_r||)^2)`` and ``O(||dA||)``; the robust certificate checks realizations
    discretized exactly (:func:`exact_realization`).

    Returns
    -------
    list of DeltaChannel
        On ``xi = [r; u; zeta]`` (``Hx``) and ``rho`` (``Hw``).
    """
    n, m, s, nx, T = plant.n, plant.m, plant.s, plant.nx, plant.T
    A_r, B, A_rho = (np.asarray(x, dtype=float) for x in (A_r, B, A_rho))
    Ph = phi1(A_r, T)

    def pad_rows(X):  # n rows -> nx rows (only r is uncertain)
        out = np.zeros((nx, X.shape[1]))
        out[:n] = X
        return out

    def on_xi(Xr, Xu):  # blocks on r and u -> columns of xi
        out = np.zeros((Xr.shape[0], nx))
        out[:, :n], out[:, n:n + m] = Xr, Xu
        return out

    M1, N1, M2, N2, M3, N3 = unc.M1, unc.N1, unc.M2, unc.N2, unc.M3, unc.N3
    k1, k2, k3 = N1.shape[0], N2.shape[0], N3.shape[0]
    ch1 = DeltaChannel(
        Em=pad_rows(np.hstack([Ph @ M1, M1])),
        Hx=np.vstack([on_xi(N1, np.zeros((k1, m))), on_xi(0.5 * T * N1 @ A_r, 0.5 * T * N1 @ B)]),
        Hw=np.vstack([np.zeros((k1, s)), 0.5 * T * N1 @ A_rho]),
    )
    ch2 = DeltaChannel(Em=pad_rows(Ph @ M2), Hx=on_xi(np.zeros((k2, n)), N2),
                       Hw=np.zeros((k2, s)))
    ch3 = DeltaChannel(Em=pad_rows(Ph @ M3), Hx=np.zeros((k3, nx)), Hw=np.asarray(N3, float))
    return [ch1, ch2, ch3]


def exact_realization(A_r, B, A_rho, unc, F1, F2, F3):
    """The uncertain model (10) of one realization ``(F1, F2, F3)`` (to discretize exactly)."""
    return (np.asarray(A_r, float) + unc.M1 @ F1 @ unc.N1,
            np.asarray(B, float) + unc.M2 @ F2 @ unc.N2,
            np.asarray(A_rho, float) + unc.M3 @ F3 @ unc.N3)
