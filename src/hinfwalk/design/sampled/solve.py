"""Synthesis for the loop the robot runs: sampled at rate ``f``, one sample late.

The plant (9) is sampled with a zero-order hold at ``T = 1/f`` (``rho`` held as well)::

    r[k+1] = Ad r[k] + Bd u[k] + Ed rho[k]                                     (D1)

``u[k]`` is the torque held on ``[t_k, t_{k+1})``. The controller measures ``r[k]`` at
``t_k`` and, knowing its own last command, computes the torque of the next period::

    u[k+1] = K r[k] + K_u u[k] (+ K_i zeta[k])                                 (D2)
    zeta[k+1] = zeta[k] + T S r[k]            (integral action, optional)      (D3)

``S`` selects the position rows of ``r``. With ``xi = [r; u; zeta]`` and the
controller's output ``v[k] = u[k+1]`` this is state feedback on the augmented loop::

    xi[k+1] = A xi[k] + B v[k] + E rho[k],   z[k] = C_xi xi[k],   v = Kxi xi    (D4)

    A = [[Ad, Bd, 0], [0, 0, 0], [T S, 0, I]],  B = [0; I; 0],  E = [Ed; 0; 0],
    C_xi = [C, 0, 0],  Kxi = [K, K_u, K_i].

The LMIs are stated in the delta operator ``delta = (q - 1)/T`` (Middleton & Goodwin):
``A_d = (A - I)/T``, ``B_d = B/T``, ``E_d = E/T`` (D5), whose plant part
``[A_delta, B_delta, E_delta] = Phi_1(A_r T) [A_r, B, A_rho]`` with
``Phi_1(X) = sum_k X^k/(k+1)!`` tends to the continuous data as ``T -> 0``. The
Bounded-Real LMI (D6, :func:`lmi_delta`) is an exact congruence of the shift form
``[[P_s, A P_s + B Y_s, E, 0], [., P_s, 0, P_s C^T], [., ., gamma I, 0], [., ., ., gamma I]] > 0``
with ``P_s = T P``, ``Y_s = T Y`` (``docs/sampled.md`` gives the congruence); it tends to
(13) as ``T -> 0`` and its margins stay O(1) at high rates, where the shift form's
shrink like ``T``. The robust LMI (D7, :func:`lmi_delta_robust`) adds the uncertainty
carried through the discretization (:func:`delta_uncertainty`) with Young's relation,
as (15) does. Each LMI is stated once as data (the ``*_spec`` functions, a
:class:`~hinfwalk.design.problem.Lmi`); :func:`sampled_problem` assembles the SDP that
the native solver and CVXPY both solve, and the numeric builders (:func:`lmi_delta`, ...)
evaluate the same description with numbers or CVXPY expressions, like
:mod:`hinfwalk.design.lmi`.

The certificate is computed on the returned gain and the exactly discretized loop:
Schur stability, the exact discrete H-infinity norm rho -> z
(:func:`hinfwalk.lti.sampled.discrete_hinf_norm`) and the LMI's margin; for the
robust design also realizations of the uncertainty discretized exactly.
"""

from __future__ import annotations

import dataclasses
import math
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hinfwalk.design.problem import Lmi, Problem, torque_bound_specs
from hinfwalk.design.scaling import Scaling
from hinfwalk.design.sdp import SdpOutcome, solve_problem
from hinfwalk.design.spec import DEFAULT_RATE, Bounds, DesignSpec, Weights
from hinfwalk.design.types import Certificate, Controller, SolverInfo, StateSpace
from hinfwalk.errors import CertificateError, DesignError, InputError
from hinfwalk.lti.sampled import build_sampled_loop, discrete_hinf_norm, phi1, spectral_radius

__all__ = [
    "DEFAULT_RATE",
    "DISCRETE_SOLVERS",
    "AugmentedPlant",
    "DeltaChannel",
    "augmented_plant",
    "delta_uncertainty",
    "design_discrete",
    "discrete_certificate",
    "exact_realization",
    "gain_bound_delta_specs",
    "gain_bound_lmis_delta",
    "integral_rows",
    "law_closed_loop",
    "lmi_decay",
    "lmi_decay_spec",
    "lmi_delta",
    "lmi_delta_robust",
    "lmi_delta_robust_spec",
    "lmi_delta_spec",
    "phi1",
    "sampled_problem",
    "solve_discrete",
]

#: Solver order of the sampled-loop SDPs when none is given (docs/sampled.md, "Solvers"):
#: every one reads the same :func:`sampled_problem`. Clarabel solves the flat quadruped's
#: problems (the native solver stalls on the nominal ones at a relative gap ~3e-5); the
#: native solver is the first fallback, CVXOPT the last.
DISCRETE_SOLVERS = ("CLARABEL", "NATIVE", "CVXOPT")
#: Decay rate [1/s] asked of the loop with integral action when none is given (D8).
DEFAULT_INTEGRAL_DECAY = 0.5
#: Relative tightening of the gain / torque / conditioning bounds (as in the continuous design).
BOUND_SAFETY = 1e-5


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


# ----------------------------------------------------------------------------- LMIs
# Each LMI is stated once, as data (:class:`hinfwalk.design.problem.Lmi`), by the
# ``*_spec`` functions; :func:`sampled_problem` assembles them into the SDP that both
# backends solve, and the numeric builders below evaluate the same description.
def lmi_delta_spec(Ad, Bd, Ed, C, T: float, *, margin: float = 0.0) -> Lmi:
    """The delta-form Bounded-Real LMI (D6) in ``P``, ``Y``, ``gamma`` (``< margin``).

    Blocks ``[nx, nx, s, p]``; see :func:`lmi_delta`.
    """
    nx, s, p = Ed.shape[0], Ed.shape[1], C.shape[0]
    rt = math.sqrt(T)
    I = np.eye(nx)
    lm = Lmi("LMI (D6)", [nx, nx, s, p], "<<", margin, "brl")
    lm.mat(0, 0, "P", Ad, I, he=True).mat(0, 0, "Y", Bd, I, he=True)  # He(X), X = Ad P + Bd Y
    lm.mat(0, 1, "P", rt * Ad, I).mat(0, 1, "Y", rt * Bd, I)  # sqrt(T) X
    lm.const(0, 2, Ed)  # Ed
    lm.mat(3, 0, "P", C, I)  # C P  (and P C^T)
    lm.mat(1, 1, "P", -0.5 * I, I, he=True)  # -P
    lm.mat(3, 1, "P", rt * C, I)  # sqrt(T) C P
    lm.scalar(2, 2, "gamma", -np.eye(s))  # -gamma I
    lm.scalar(3, 3, "gamma", -np.eye(p))
    return lm


def lmi_delta_robust_spec(Ad, Bd, Ed, C, T: float, channels: Sequence[DeltaChannel], *,
                          margin: float = 0.0) -> Lmi:
    """Theorem 1's Young relaxation of (D6): LMI (D7) in ``P, Y, gamma, eps1..epsk``.

    Blocks ``[nx, nx, s, p, k_1, ..., k_k]``; see :func:`lmi_delta_robust`.
    """
    nx = Ed.shape[0]
    rt = math.sqrt(T)
    I = np.eye(nx)
    base = lmi_delta_spec(Ad, Bd, Ed, C, T, margin=margin)
    ks = [ch.Hx.shape[0] for ch in channels]
    lm = Lmi("LMI (D7)", list(base.sizes) + ks, "<<", margin, "brl", list(base.terms))
    for i, ch in enumerate(channels):
        e, r = f"eps{i + 1}", 4 + i
        lm.scalar(0, 0, e, ch.Em @ ch.Em.T)  # + eps_i e_i e_i^T
        if np.any(ch.Hx):  # g_i = [Hx_i P, sqrt(T) Hx_i P, Hw_i, 0]
            lm.mat(r, 0, "P", ch.Hx, I).mat(r, 1, "P", rt * ch.Hx, I)
        if np.any(ch.Hw):
            lm.const(r, 2, ch.Hw)
        lm.scalar(r, r, e, -np.eye(ks[i]))  # -eps_i I
    return lm


def lmi_decay_spec(Ad, Bd, T: float, sigma: float) -> Lmi:
    """The decay-rate LMI (D8) in ``P``, ``Y`` (``<= 0``); see :func:`lmi_decay`."""
    nx = Ad.shape[0]
    rt = math.sqrt(T)
    I = np.eye(nx)
    w = 2.0 * sigma - sigma**2 * T
    return (Lmi("LMI (D8)", [nx, nx], "<<", 0.0, "min_decay")
            .mat(0, 0, "P", Ad, I, he=True).mat(0, 0, "Y", Bd, I, he=True)  # He(M)
            .mat(0, 0, "P", 0.5 * w * I, I, he=True)  # + (2 sigma - sigma^2 T) P
            .mat(0, 1, "P", rt * Ad, I).mat(0, 1, "Y", rt * Bd, I)  # sqrt(T) M
            .mat(1, 1, "P", -0.5 * I, I, he=True))  # -P


def gain_bound_delta_specs(Ly, k_max: float, Er) -> list[Lmi]:
    """The two LMIs of the gain bound (B1') in ``Y``, ``P``, ``e`` (variable ``gain_ball``).

    ``P - e Er Er^T >= 0`` and ``[[e I, Ly Y / k_max], [., P]] >= 0`` (``Ly`` the constant
    left factor of ``Y``: identity in original coordinates); see :func:`gain_bound_lmis_delta`.
    """
    m, nx = Ly.shape[0], Er.shape[0]
    I = np.eye(nx)
    return [
        Lmi("gain bound: P >= e Er Er^T", [nx], ">>", 0.0, "max_gain")
        .mat(0, 0, "P", 0.5 * I, I, he=True).scalar(0, 0, "gain_ball", -(Er @ Er.T)),
        Lmi("gain bound: ||Y|| <= k_max sqrt(e)", [m, nx], ">>", 0.0, "max_gain")
        .scalar(0, 0, "gain_ball", np.eye(m)).mat(0, 1, "Y", Ly / float(k_max), I)
        .mat(1, 1, "P", 0.5 * I, I, he=True),
    ]


def _vals(P, Y, gamma=None, eps=(), **more) -> dict[str, Any]:
    out: dict[str, Any] = {"P": P, "Y": Y, **more}
    if gamma is not None:
        out["gamma"] = gamma
    out.update({f"eps{i + 1}": e for i, e in enumerate(eps)})
    return out


def lmi_delta(Ad, Bd, Ed, C, T: float, P, Y, gamma) -> Any:
    """Left-hand side of the delta-form Bounded-Real LMI (D6) (must be ``< 0``).

    With ``X = Ad P + Bd Y`` (``Ad, Bd, Ed`` the delta-form data (D5), ``K = Y P^-1``)::

        [[He(X),      sqrt(T) X,    Ed,        P C^T       ],
         [sqrt(T) X^T, -P,          0,         sqrt(T) P C^T],
         [Ed^T,       0,           -gamma I,  0           ],
         [C P,        sqrt(T) C P, 0,         -gamma I    ]]  < 0            (D6)

    is congruent to the shift-form BRL of ``||C (zI - A - B K)^-1 E||_inf < gamma``
    (docs/sampled.md) and reduces to (13) (plus ``-P``) at ``T = 0``:
    :func:`lmi_delta_spec` evaluated at ``(P, Y, gamma)`` (numbers or CVXPY expressions).
    """
    return lmi_delta_spec(Ad, Bd, Ed, C, T).value(_vals(P, Y, gamma))


def gain_bound_lmis_delta(Y, P, e, k_max: float, Er) -> list[Any]:
    """The gain bound ``||K||_2 <= k_max`` on the columns of ``r`` of ``Kxi = Y P^-1`` (B1').

    ``P >= e Er Er^T`` puts the ball ``{[r; 0; 0]: ||r||^2 <= e}`` inside the ellipsoid
    ``xi^T P^-1 xi <= 1``; ``[[e I, Y / k_max], [Y^T / k_max, P]] >= 0`` gives
    ``Y P^-1 Y^T <= k_max^2 e I``, i.e. ``||Kxi xi|| <= k_max sqrt(e)`` on the ellipsoid.
    Together ``||K r|| <= k_max ||r||``: both are linear in ``(Y, P, e)``::

        P - e Er Er^T >= 0,   [[e I, Y / k_max], [Y^T / k_max, P]] >= 0          (B1')

    :func:`gain_bound_delta_specs` evaluated at ``(Y, P, e)``.
    """
    specs = gain_bound_delta_specs(np.eye(Y.shape[0]), k_max, Er)
    return [lm.value(_vals(P, Y, gain_ball=e)) for lm in specs]


def lmi_decay(Ad, Bd, T: float, P, Y, sigma: float) -> Any:
    """Left-hand side of the decay-rate LMI (D8) (must be ``<= 0``).

    Every eigenvalue of the shift loop has ``|z| <= 1 - sigma T`` (continuous
    equivalent: real part ``<= -sigma``, approximately) if ``(I + T M P^-1) P (.)^T <=
    (1 - sigma T)^2 P`` with ``M = Ad P + Bd Y``; divided by ``T`` and by a Schur
    complement::

        [[He(M) + (2 sigma - sigma^2 T) P,  sqrt(T) M],
         [sqrt(T) M^T,                      -P       ]]  <= 0                    (D8)

    :func:`lmi_decay_spec` evaluated at ``(P, Y)``.
    """
    return lmi_decay_spec(Ad, Bd, T, sigma).value(_vals(P, Y))


def lmi_delta_robust(Ad, Bd, Ed, C, T: float, channels: Sequence[DeltaChannel], P, Y, gamma,
                     eps: Sequence[Any]) -> Any:
    """Left-hand side of the robust delta-form LMI (D7) (must be ``< 0``).

    The uncertain (D6) is ``L0 + sum_i He(e_i F_i g_i)`` with ``e_i = [Em_i; 0; 0; 0]``,
    ``g_i = [Hx_i P, sqrt(T) Hx_i P, Hw_i, 0]``. Young's relation
    ``He(e F g) <= eps e e^T + g^T g / eps`` and a Schur complement give, as (15) does::

        [[L0 + sum_i eps_i e_i e_i^T, g_1^T, ..., g_k^T],
         [g_1, -eps_1 I, ...], ..., [g_k, ..., -eps_k I]]  < 0                  (D7)

    :func:`lmi_delta_robust_spec` evaluated at the variables.
    """
    return lmi_delta_robust_spec(Ad, Bd, Ed, C, T, channels).value(_vals(P, Y, gamma, eps))


# ----------------------------------------------------------------------------- solving
@dataclass
class DiscreteSolution:
    """Solution of the sampled-loop SDP in original coordinates (``Kxi = Y P^-1``)."""

    Kxi: np.ndarray
    P: np.ndarray
    Y: np.ndarray
    gamma: float
    eta: float
    eps: list[float] | None
    lmi_margin_scaled: float
    cond_P_scaled: float
    outcome: SdpOutcome
    bounds: dict[str, Any] = field(default_factory=dict)
    scaling: dict[str, Any] = field(default_factory=dict)


def _scaled(plant: AugmentedPlant, A_r, B, A_rho, C, unc, robust: bool, u_scale: float = 1.0,
            tau_factor: float = 1.0, balance: np.ndarray | None = None):
    """Scaled delta data (exact change of coordinates, see docs/sampled.md).

    ``xi = D xi~`` with ``D = [T, u_scale S, tau T_rows]`` (``T, S, tau`` of
    :class:`~hinfwalk.design.lmi.Scaling`), ``v = S v~``, ``rho = a rho~``, ``z = c z~``, time
    ``t = tau t~``. ``u_scale`` balances the held torque's block of ``P`` against r's;
    ``tau_factor`` (a power of two) multiplies the time scale of :class:`Scaling`;
    ``balance`` (powers of two, one per coordinate of ``xi``) multiplies ``D``.
    """
    sc = Scaling.for_model(A_r, B, A_rho, C, unc if robust else None)
    sc = dataclasses.replace(sc, tau=sc.tau * float(tau_factor))
    D = np.concatenate([sc.T, u_scale * sc.S, sc.tau * sc.T[list(plant.rows)]])
    if balance is not None:
        D = D * np.asarray(balance, dtype=float)
    Di = 1.0 / D
    tau, a, c = sc.tau, sc.a, sc.c
    Ads = tau * Di[:, None] * plant.Ad_aug * D[None, :]
    Sv = u_scale * sc.S  # v = u[k+1]: scaled like the held torque
    Bds = tau * Di[:, None] * plant.Bd_aug * Sv[None, :]
    Eds = tau * a * Di[:, None] * plant.Ed_aug
    Cs = plant.C * D[None, :] / c
    Ts = plant.T / tau
    chans = []
    if robust:
        for ch in delta_uncertainty(plant, A_r, B, A_rho, unc):
            Em = tau * Di[:, None] * ch.Em
            Hx = ch.Hx * D[None, :]
            Hw = a * ch.Hw
            nE, nH = np.linalg.norm(Em, 2), np.linalg.norm(np.hstack([Hx, Hw]), 2)
            mi = math.sqrt(nH / nE) if nE > 0 and nH > 0 else 1.0
            mi = float(2.0 ** np.round(np.log2(mi)))
            chans.append(DeltaChannel(Em * mi, Hx / mi, Hw / mi))
    return sc, D, Sv, Ads, Bds, Eds, Cs, Ts, chans


def sampled_problem(plant: AugmentedPlant, sc: Scaling, D, Sv, Ads, Bds, Eds, Cs, Ts: float,
                    chans: Sequence[DeltaChannel], *, spec: DesignSpec | None = None,
                    **options: Any) -> tuple[Problem, dict[str, Any]]:
    """The sampled-loop SDP as a :class:`~hinfwalk.design.problem.Problem` (any backend).

    The data are those of :func:`_scaled`; the variables are the scaled ``P~`` (``P``),
    ``Y~`` (``Y``), ``gamma~``, ``eta~``, ``eps~_i`` and the gain ball ``e~``, with
    ``P = kappa D P~ D``, ``Y = kappa S_v Y~ D``, ``gamma = (c / a) gamma~``,
    ``eta = kappa eta~``. The first LMI is (D6) or (D7). Returns the problem and the
    bounds it states (for the controller's options). The options are ``spec``
    (:class:`~hinfwalk.design.spec.DesignSpec`) or keywords by field name (``robust``,
    ``alpha``, ``beta``, ``objective``, ``max_gain``, ``max_torque``, ``max_cond``,
    ``min_decay``, ``margin``).
    """
    spec = DesignSpec.of(spec, options, sampled=True)
    robust, bd, margin = spec.robust, spec.bounds, spec.solve.margin
    alpha, beta, objective = spec.weights.alpha, spec.weights.beta, spec.weights.objective
    max_gain, max_torque = bd.max_gain, bd.max_torque
    max_cond, min_decay = bd.max_cond, bd.min_decay
    nx, m, n = plant.nx, plant.m, plant.n
    kap = sc.kappa
    D = np.asarray(D, dtype=float)
    Sm, Dm = np.diag(Sv), np.diag(D)
    pb = Problem("the robust sampled-loop design (LMI (D7))" if robust
                 else "the sampled-loop H-infinity design (LMI (D6))")
    pb.var("P", (nx, nx), "symmetric")
    pb.var("Y", (m, nx), "full")
    pb.var("gamma")
    pb.var("eta")
    if robust:
        for i in range(len(chans)):
            pb.var(f"eps{i + 1}")
        pb.add(lmi_delta_robust_spec(Ads, Bds, Eds, Cs, Ts, chans, margin=margin))  # (D7) < 0
    else:
        pb.add(lmi_delta_spec(Ads, Bds, Eds, Cs, Ts, margin=margin))  # (D6) < 0
    # P_r > eta I on the block of r (P = kappa D P~ D, eta = kappa eta~): the paper's eta,
    # in the units of r (the held torque's block has other units)
    Er = np.zeros((nx, n))
    Er[:n] = np.eye(n)
    pb.add(Lmi("P_r > eta I", [n], ">>", 0.0, "brl")
           .mat(0, 0, "P", 0.5 * Er.T, Er, he=True)
           .scalar(0, 0, "eta", -np.diag(1.0 / D[:n] ** 2)))
    pb.scalar_ge({"eta": 1.0}, margin, name="eta > 0")
    pb.scalar_ge({"gamma": 1.0}, margin, name="gamma > 0")
    if robust:
        for i in range(len(chans)):
            pb.scalar_ge({f"eps{i + 1}": 1.0}, margin, name=f"eps{i + 1} > 0")
    bounds: dict[str, Any] = {}
    if max_gain is not None:
        bounds["max_gain"] = float(max_gain)
        # (B1') in scaled coordinates: P = kappa D P~ D, Y = kappa S_v Y~ D, e = kappa e~
        pb.var("gain_ball")
        for lm in gain_bound_delta_specs(Sm, float(max_gain) * (1 - BOUND_SAFETY),
                                         np.diag(1.0 / D) @ Er):  # D^-1 Er
            pb.add(lm)
        pb.scalar_ge({"gain_ball": 1.0}, margin, name="gain ball > 0", group="max_gain")
    if max_torque is not None:
        ut = np.broadcast_to(np.asarray(max_torque, dtype=float), (m,))
        bounds["max_torque"] = ut.tolist()
        for lm in torque_bound_specs(Sm, ut * (1 - BOUND_SAFETY) / math.sqrt(kap), nx,
                                     var="Y"):  # (B2) on Y = kappa S_v Y~ D
            pb.add(lm)
    if max_cond is not None:
        bounds["max_cond"] = float(max_cond)
        # D_r P~_r D_r <= max_cond eta~ I  (cond(P_r) <= max_cond with P_r >= eta I)
        TE = Er @ np.diag(D[:n])
        pb.add(Lmi("P_r <= max_cond eta I", [n], ">>", 0.0, "max_cond")
               .scalar(0, 0, "eta", float(max_cond) * (1 - BOUND_SAFETY) * np.eye(n))
               .mat(0, 0, "P", -0.5 * TE.T, TE, he=True))
    if min_decay is not None:
        bounds["min_decay"] = float(min_decay)
        pb.add(lmi_decay_spec(Ads, Bds, Ts, float(min_decay) * sc.tau))  # (D8), sigma~ = tau sigma
    if objective == "paper":
        # the paper's alpha gamma + beta tr(U^T U) - eta with U = Y_r (the columns of r):
        # U / kappa = S_v Y~ D Er in original coordinates
        pb.linear = {"gamma": alpha * sc.c / sc.a, "eta": -kap}
        if beta:
            pb.quadratic = [("Y", float(beta) * kap**2, Sm, Dm @ Er)]
    elif objective == "gamma":
        pb.linear = {"gamma": 1.0}
    else:  # pragma: no cover - Weights admits no other objective
        raise InputError(f"objective must be 'paper' or 'gamma', got {objective!r}")
    return pb, bounds


def _solve_once(
    plant: AugmentedPlant,
    A_r, B, A_rho, C,
    unc,
    spec: DesignSpec,
    *,
    u_scale: float = 1.0,
    tau_factor: float = 1.0,
    balance: np.ndarray | None = None,
) -> DiscreteSolution:
    """One solve of the sampled-loop SDP in one set of scaled coordinates."""
    robust, so = spec.robust, spec.solve
    sc, D, Sv, Ads, Bds, Eds, Cs, Ts, chans = _scaled(plant, A_r, B, A_rho, C, unc, robust,
                                                      u_scale, tau_factor, balance)
    kap = sc.kappa
    pb, bounds = sampled_problem(plant, sc, D, Sv, Ads, Bds, Eds, Cs, Ts, chans, spec=spec)
    what = ("the robust sampled-loop design (LMI (D7))" if robust
            else "the sampled-loop H-infinity design (LMI (D6))")
    outcome, vals = solve_problem(pb, list(DISCRETE_SOLVERS) if so.solver is None else so.solver,
                                  tol=so.tol, what=what, default_tol={"CLARABEL": 1e-8})
    Pv = np.asarray(vals["P"], dtype=float)
    Pv = (Pv + Pv.T) / 2
    Yv = np.asarray(vals["Y"], dtype=float)
    Ks = np.linalg.solve(Pv, Yv.T).T
    Kxi = Sv[:, None] * Ks / D[None, :]  # Kxi = S_v K~ D^-1
    Dm, Sm = np.diag(D), np.diag(Sv)
    P = kap * (Dm @ Pv @ Dm)
    Y = kap * (Sm @ Yv @ Dm)
    gs = float(vals["gamma"])
    gamma = float(sc.c / sc.a * gs)
    ev = [float(vals[f"eps{i + 1}"]) for i in range(len(chans))] if robust else None
    # the LMI margin: the very description the solver solved, evaluated with numbers
    Ls = np.asarray(pb.lmis[0].value(vals), dtype=float)
    lm = float(np.max(np.linalg.eigvalsh((Ls + Ls.T) / 2)))
    return DiscreteSolution(
        Kxi=Kxi, P=(P + P.T) / 2, Y=Y, gamma=gamma, eta=float(kap * float(vals["eta"])), eps=ev,
        lmi_margin_scaled=lm, cond_P_scaled=float(np.linalg.cond(Pv)), outcome=outcome,
        bounds=bounds, scaling={**sc.to_dict(), "D": D.tolist(), "T_scaled": Ts,
                                "u_scale": u_scale, "tau_factor": tau_factor,
                                "balance": (None if balance is None
                                            else [float(b) for b in balance])},
    )


#: Time-scale factors tried in turn (each an exact change of coordinates); the first is
#: the one that solved the most of the flat quadruped's problems (docs/sampled.md).
TAU_FACTORS = (8.0, 4.0, 16.0, 1.0)


def solve_discrete(
    plant: AugmentedPlant,
    A_r, B, A_rho, C,
    unc=None,
    *,
    spec: DesignSpec | None = None,
    **options: Any,
) -> DiscreteSolution:
    """Solve the sampled-loop design: minimise ``alpha gamma + beta tr(Y_r^T Y_r) - eta``
    subject to (D6) (or (D7) with ``robust``), ``P_r > eta I`` and the bounds.

    The SDP is solved in scaled coordinates (:func:`_scaled`): the held torque's block is
    balanced against r's from a first solve of the nominal problem without bounds, and
    the time scale is tried from :data:`TAU_FACTORS` until a solver answers ``optimal``;
    where every solver fails at a time scale, the problem is solved once more with each
    coordinate of ``xi`` rescaled so that the failed native iterate's ``diag(P~)`` becomes
    O(1) (each is an exact change of coordinates; the certificate is computed on the
    returned gain in the original ones).

    Parameters
    ----------
    plant
        :func:`augmented_plant` of the model.
    A_r, B, A_rho, C, unc
        The continuous model and its uncertainty (the robust design needs ``unc``).
    spec
        The options as a :class:`~hinfwalk.design.spec.DesignSpec` (its ``sampling``
        part); the keywords below (``**options``, by field name) build one or change it.
    robust
        (D7) instead of (D6).
    alpha, beta
        The paper's weights; ``Y_r`` (the columns of ``r`` of ``Y = Kxi P``) plays ``U``
        and ``eta`` bounds the block of ``r`` of ``P`` from below.
    max_gain
        ``||K||_2 <= max_gain`` on the gain of ``r`` (B1', :func:`gain_bound_lmis_delta`).
    max_torque
        Per joint ``|u_i[k+1]| <= max_torque_i`` over ``xi^T P^-1 xi <= 1``.
    max_cond
        ``cond(P_r) <= max_cond`` on the block of ``r`` of ``P``.
    objective
        ``"paper"`` or ``"gamma"`` (minimise gamma alone).
    min_decay
        Decay rate ``sigma`` [1/s]: every pole of the sampled loop in ``|z| <= 1 - sigma T``
        (D8, same ``P``); the integral action needs it (nothing else makes the integrator
        converge: z = C r does not see it).

    Raises
    ------
    SolverError, InaccurateSolutionError, InfeasibleError
        When every time scale fails (the last failure).
    """
    spec = DesignSpec.of(spec, options, sampled=True)
    if spec.robust and unc is None:
        raise InputError("the robust sampled design needs the model's uncertainty blocks")
    msgs: list[str] = []
    # the nominal problem without bounds, the paper's objective, the same weights and solve
    pre_spec = DesignSpec(weights=Weights(spec.weights.alpha, spec.weights.beta, "paper"),
                          bounds=Bounds(), solve=spec.solve, sampling=spec.sampling)
    u_scale = 1.0
    for tf in TAU_FACTORS:  # balance the torque block from the unbounded nominal problem
        try:
            pre = _solve_once(plant, A_r, B, A_rho, C, None, pre_spec, tau_factor=tf)
        except DesignError:
            continue
        Dp = np.asarray(pre.scaling["D"])
        Pt = pre.P / np.outer(Dp, Dp)
        n, m = plant.n, plant.m
        ratio = np.linalg.eigvalsh(Pt[n:n + m, n:n + m]).max() / max(
            np.linalg.eigvalsh(Pt[:n, :n]).max(), 1e-300)
        u_scale = float(2.0 ** np.round(np.log2(math.sqrt(ratio))))
        break
    last: Exception | None = None
    for tf in TAU_FACTORS:
        try:
            sol = _solve_once(plant, A_r, B, A_rho, C, unc, spec, u_scale=u_scale,
                              tau_factor=tf)
        except DesignError as exc:
            if type(exc) is DesignError:  # unbounded: no rescaling helps
                raise
            msgs.append(f"time scale x{tf:g}: {exc}")
            last = exc
            bal = _balance_from(getattr(exc, "native", None))
            if bal is None:
                continue
            # re-solve with each coordinate of xi rescaled so that the failed iterate's
            # diag(P~) becomes O(1) (an exact change of coordinates, docs/sampled.md)
            try:
                sol = _solve_once(plant, A_r, B, A_rho, C, unc, spec, u_scale=u_scale,
                                  tau_factor=tf, balance=bal)
            except DesignError as exc2:
                if type(exc2) is DesignError:
                    raise
                msgs.append(f"time scale x{tf:g}, balanced on diag(P~): {exc2}")
                last = exc2
                continue
            msgs.append(f"time scale x{tf:g}: re-solved with xi balanced on diag(P~) of the "
                        "failed iterate")
        sol.outcome.messages = msgs + sol.outcome.messages
        return sol
    assert last is not None
    raise type(last)(f"{last} (tried the time scales x{', x'.join(f'{t:g}' for t in TAU_FACTORS)}"
                     " of the scaled coordinates)") from None


def _balance_from(res) -> np.ndarray | None:
    """Powers of two ``b`` with ``diag(P~) / b^2 = O(1)`` from a failed native iterate
    (``None`` when there is none, it is not positive, or it is balanced already)."""
    if res is None or res.values is None or "P" not in res.values:
        return None
    d = np.diag(np.asarray(res.values["P"], dtype=float))
    if not (np.all(np.isfinite(d)) and np.all(d > 0)):
        return None
    b = 2.0 ** np.round(np.log2(np.sqrt(d)))
    return None if np.all(b == 1.0) else b


# ----------------------------------------------------------------------------- certificate
def _spectral_radius(A: np.ndarray) -> float:
    return spectral_radius(A)


def _dnorm(cl: StateSpace) -> float:
    return float(discrete_hinf_norm(cl.A, cl.B, cl.C, cl.D))


def _draw_F(rng, k: int, l: int, i: int, kappa: float = 1.0) -> np.ndarray:
    F = rng.normal(size=(k, 1)) @ rng.normal(size=(1, l)) if i % 2 == 0 else rng.normal(size=(k, l))
    nF = np.linalg.norm(F, 2)
    return kappa * F / nF if nF > 0 else F


def robust_discrete_samples(model, Kxi, gamma: float, rate: float, rows=(), *, n: int = 16,
                            seed: int = 0, kappa: float = 1.0) -> dict[str, Any]:
    """Realizations ``||F_i|| = kappa`` of (10), each discretized exactly at ``rate``:
    Schur stability and exact discrete norms of the sampled loop under ``Kxi``."""
    rng = np.random.default_rng(seed)
    unc = model.uncertainty
    norms, radii = [], []
    for i in range(n):
        F1 = _draw_F(rng, unc.M1.shape[1], unc.N1.shape[0], i, kappa)
        F2 = _draw_F(rng, unc.M2.shape[1], unc.N2.shape[0], i, kappa)
        F3 = _draw_F(rng, unc.M3.shape[1], unc.N3.shape[0], i, kappa)
        Ai, Bi, Ri = exact_realization(model.A_r, model.B, model.A_rho, unc, F1, F2, F3)
        cl = law_closed_loop(augmented_plant(Ai, Bi, Ri, model.C, rate, rows), Kxi)
        rad = _spectral_radius(cl.A)
        radii.append(rad)
        norms.append(_dnorm(cl) if rad < 1 else math.inf)
    return {"n": n, "kappa": kappa, "all_stable": bool(max(radii) < 1),
            "max_spectral_radius": float(max(radii)), "max_hinf_norm": float(max(norms)),
            "min_hinf_norm": float(min(norms)), "discretized": "exactly (ZOH of each realization)"}


def discrete_certificate(plant: AugmentedPlant, Kxi, gamma: float, *, lmi_margin: float = math.nan,
                         P=None, rtol: float = 1e-5, extra: dict | None = None
                         ) -> tuple[StateSpace, Certificate]:
    """Certificate of a sampled law on the exactly discretized loop.

    ``max_real_eig`` is ``ln(spectral radius) / T`` (the real part of the equivalent
    continuous eigenvalue: ``< 0`` iff the loop is Schur stable), ``hinf_norm`` the exact
    discrete H-infinity norm rho -> z, ``lmi_margin`` the largest eigenvalue of (D6)/(D7)
    at the returned variables in scaled coordinates. ``extra["discrete"]`` holds
    ``spectral_radius``, ``hinf_norm`` and ``lmi_margin``.
    """
    cl = law_closed_loop(plant, Kxi)
    rad = _spectral_radius(cl.A)
    stable = rad < 1.0
    norm = _dnorm(cl) if stable else math.inf
    ex = dict(extra or {})
    failed = list(ex.get("checks_failed", []))
    if not stable:
        failed.append(f"sampled loop not Schur stable (spectral radius {rad:.6g} >= 1)")
    elif not norm <= gamma * (1 + rtol):
        failed.append(f"exact discrete H-infinity norm {norm:.6g} exceeds gamma = {gamma:.6g}")
    ex["checks_failed"] = failed
    ex["rtol"] = rtol
    ex["discrete"] = {"spectral_radius": rad, "hinf_norm": norm, "lmi_margin": lmi_margin,
                      "rate_hz": 1.0 / plant.T, "delay_samples": 1}
    mre = math.log(rad) / plant.T if rad > 0 else -math.inf
    condP = float(np.linalg.cond(P)) if P is not None else math.nan
    return cl, Certificate(max_real_eig=mre, hinf_norm=norm, lmi_margin=lmi_margin, cond_P=condP,
                           gamma=float(gamma), valid=not failed, extra=ex)


def sampling_dict(plant: AugmentedPlant, Kxi: np.ndarray) -> dict[str, Any]:
    """The ``"sampling"`` entry of controller.json for the law (D2)-(D3)."""
    n, m = plant.n, plant.m
    Kxi = np.asarray(Kxi, dtype=float)
    integ = None
    if plant.rows:
        integ = {"K_i": Kxi[:, n + m:].tolist(), "rows": list(plant.rows)}
    return {"rate_hz": 1.0 / plant.T, "delay_samples": 1, "K_u": Kxi[:, n:n + m].tolist(),
            "integral": integ,
            "law": "u[k+1] = K r[k] + K_u u[k] + K_i zeta[k], zeta[k+1] = zeta[k] + T r[k][rows]"}


# ----------------------------------------------------------------------------- design
def design_discrete(model, method: str, spec: DesignSpec | None = None,
                    **options: Any) -> Controller:
    """Sampled-loop ``hinf`` / ``robust`` design (D6) / (D7), certified on the returned law.

    ``spec`` (:class:`~hinfwalk.design.spec.DesignSpec` with a ``sampling`` part) or the
    options by field name: see :func:`hinfwalk.design.design` (``discrete=True``).
    """
    spec = DesignSpec.of(spec, options, sampled=True)
    if method not in ("hinf", "robust"):
        raise InputError(f"design_discrete handles 'hinf' and 'robust', not {method!r}")
    t0 = time.perf_counter()
    robust = method == "robust"
    if robust and model.uncertainty is None:
        raise InputError("method 'robust' needs the model's uncertainty blocks (M1..N3)")
    spec = dataclasses.replace(spec, robust=robust)
    rate, integral = spec.sampling.rate, spec.sampling.integral
    if integral and spec.bounds.min_decay is None:
        spec = spec.replace(min_decay=DEFAULT_INTEGRAL_DECAY)
    max_gain, max_torque = spec.bounds.max_gain, spec.bounds.max_torque
    rtol, robust_samples = spec.certificate.rtol, spec.certificate.robust_samples
    rows = integral_rows(model) if integral else ()
    plant = augmented_plant(model.A_r, model.B, model.A_rho, model.C, rate, rows)
    unc = model.uncertainty if robust else None
    sol = solve_discrete(plant, model.A_r, model.B, model.A_rho, model.C, unc, spec=spec)
    from hinfwalk.design import certificate as cert_mod

    n = plant.n
    extra: dict[str, Any] = cert_mod.gain_checks(sol.Kxi, sol.P, max_torque)
    extra["gain_norm_2"] = float(np.linalg.norm(sol.Kxi[:, :n], 2))  # ||K|| of the r part
    extra["gain_norm_fro"] = float(np.linalg.norm(sol.Kxi[:, :n], "fro"))
    extra["law_gain_norm_2"] = float(np.linalg.norm(sol.Kxi, 2))
    failed: list[str] = []
    btol = 1e-6
    if max_gain is not None:
        extra["max_gain"] = float(max_gain)
        if extra["gain_norm_2"] > max_gain * (1 + btol):
            failed.append(f"||K||_2 = {extra['gain_norm_2']:.6g} exceeds max_gain = {max_gain:.6g}")
    if max_torque is not None:
        for i, (w, u) in enumerate(zip(extra["worst_torque"], extra["torque_bound"], strict=True)):
            if w > u * (1 + btol):
                failed.append(f"worst torque of joint {i} over the ellipsoid {w:.6g} > {u:.6g}")
    extra["lmi_margin_scaled"] = sol.lmi_margin_scaled
    extra["cond_P_scaled"] = sol.cond_P_scaled
    extra["eta"] = sol.eta
    if sol.eps is not None:
        extra["eps"] = sol.eps
    if robust and robust_samples > 0:
        rs = robust_discrete_samples(model, sol.Kxi, sol.gamma, rate, rows, n=robust_samples)
        extra["robust_samples"] = rs
        if not rs["all_stable"]:
            failed.append("an uncertain realization (||F_i|| = 1, discretized exactly) is not "
                          "Schur stable")
        elif rs["max_hinf_norm"] > sol.gamma * (1 + rtol):
            failed.append(f"an uncertain realization has norm {rs['max_hinf_norm']:.6g} > gamma")
    extra["checks_failed"] = failed
    cl, cert = discrete_certificate(plant, sol.Kxi, sol.gamma, lmi_margin=sol.lmi_margin_scaled,
                                    P=sol.P, rtol=rtol, extra=extra)
    if not cert.valid:
        raise CertificateError(
            f"sampled {method} design at {rate:g} Hz: the returned law fails its certificate ("
            + "; ".join(cert.extra["checks_failed"])
            + f"; lmi_margin {sol.lmi_margin_scaled:.3e}). Try another solver (CVXOPT), a "
            "conditioning bound (max_cond) or a lower rate"
        )
    o = sol.outcome
    info = SolverInfo(name=o.name, status=o.status, solve_time_s=o.solve_time_s,
                      wall_time_s=time.perf_counter() - t0, iterations=o.iterations,
                      n_variables=o.n_variables, tried=o.tried, messages=o.messages)
    options = {"discrete": True, "rate": float(rate), "integral": bool(integral),
               "objective": spec.weights.objective, "margin": spec.solve.margin,
               "tol": spec.solve.tol, **sol.bounds}
    ex = {"P": sol.P, "Y": sol.Y, "eta": sol.eta, "scaling": sol.scaling,
          "objective_value": o.value,
          "lmi": "delta-form BRL (D6)" + (" with Young's relation (D7)" if robust else "")}
    if cert.cond_P > 1e12:
        warnings.warn(f"sampled {method} design: cond(P) = {cert.cond_P:.2e}", stacklevel=3)
    return Controller(method=method, K=sol.Kxi[:, :n].copy(), gamma=sol.gamma,
                      alpha=float(spec.weights.alpha), beta=float(spec.weights.beta),
                      closed_loop=cl, certificate=cert, solver=info,
                      model_name=model.name, options=options, extra=ex,
                      sampling=sampling_dict(plant, sol.Kxi))
