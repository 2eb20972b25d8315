"""The uncertain closed loop as a linear fractional transformation in
``F = diag(F_1, F_2, F_3)`` (continuous or discrete), its realizations and their norms."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hinfwalk.errors import InputError
from hinfwalk.lti.norms import as_real_matrix, hinf_norm_peak
from hinfwalk.lti.sampled import discrete_hinf_norm_peak
from hinfwalk.lti.sampled_law import SampledLaw, law_lft

# ----------------------------------------------------------------------------------------
# The uncertain closed loop as an LFT
# ----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class UncertainLoop:
    """A closed loop with norm-bounded blocks ``w_i = F_i q_i`` (an LFT in ``F``).

    ::

        x+ = A x + Bw w + Bp rho          (x+ = dx/dt, or x[k+1] when dt is given)
        q  = Cq x + Dqw w + Dqp rho
        z  = Cz x + Dzw w + Dzp rho,      w = diag(F_1, ..., F_k) q,  ||F_i||_2 <= kappa

    ``w_sizes[i]`` and ``q_sizes[i]`` are the rows and columns of ``F_i``.
    For the model (10) with ``u = K r`` (:func:`uncertain_loop`): ``A = A_r + B K``,
    ``Bw = [M1 M2 M3]``, ``Bp = A_rho``, ``Cq = [N1; N2 K; 0]``, ``Dqp = [0; 0; N3]``,
    ``Cz = C`` and the other ``D`` blocks zero.
    """

    A: np.ndarray
    Bw: np.ndarray
    Bp: np.ndarray
    Cq: np.ndarray
    Cz: np.ndarray
    Dqw: np.ndarray
    Dqp: np.ndarray
    Dzw: np.ndarray
    Dzp: np.ndarray
    w_sizes: tuple[int, ...]
    q_sizes: tuple[int, ...]
    dt: float | None = None

    @property
    def discrete(self) -> bool:
        return self.dt is not None

    def blocks(self) -> list[tuple[slice, slice]]:
        """``(w slice, q slice)`` of each block."""
        out, wo, qo = [], 0, 0
        for a, b in zip(self.w_sizes, self.q_sizes, strict=True):
            out.append((slice(wo, wo + a), slice(qo, qo + b)))
            wo, qo = wo + a, qo + b
        return out


def check_loop(L: UncertainLoop) -> UncertainLoop:
    """``L`` with its matrices' shapes checked against its block sizes (InputError)."""
    n = L.A.shape[0]
    nw, nq = sum(L.w_sizes), sum(L.q_sizes)
    np_, nz = L.Bp.shape[1], L.Cz.shape[0]
    want = {"A": (n, n), "Bw": (n, nw), "Bp": (n, np_), "Cq": (nq, n), "Cz": (nz, n),
            "Dqw": (nq, nw), "Dqp": (nq, np_), "Dzw": (nz, nw), "Dzp": (nz, np_)}
    for name, shape in want.items():
        got = getattr(L, name).shape
        if got != shape:
            raise InputError(f"UncertainLoop.{name} has shape {got}, expected {shape}")
    if len(L.w_sizes) != len(L.q_sizes) or not L.w_sizes:
        raise InputError("UncertainLoop: w_sizes and q_sizes must be non-empty, of equal length")
    if L.dt is not None and not (math.isfinite(L.dt) and L.dt > 0):
        raise InputError(f"UncertainLoop.dt must be a positive sampling period; got {L.dt}")
    return L


def uncertain_loop(model, K) -> UncertainLoop:
    """The LFT of model (10) closed by ``u = K r`` (continuous time).

    Raises
    ------
    InputError
        If the model has no uncertainty blocks or ``K`` has the wrong shape.
    """
    unc = getattr(model, "uncertainty", None)
    if unc is None:
        raise InputError("the model has no uncertainty blocks (M1..N3): nothing to analyse; "
                         "give a model.json with an 'uncertainty' entry")
    K = as_real_matrix(K, "K", (model.n_input, model.n_active))
    n, s = model.n_active, model.A_rho.shape[1]
    k1, k2, k3 = unc.N1.shape[0], unc.N2.shape[0], unc.N3.shape[0]
    Cq = np.vstack([unc.N1, unc.N2 @ K, np.zeros((k3, n))])
    Dqp = np.vstack([np.zeros((k1 + k2, s)), unc.N3])
    nw = unc.M1.shape[1] + unc.M2.shape[1] + unc.M3.shape[1]
    p = model.C.shape[0]
    return check_loop(UncertainLoop(
        A=model.A_r + model.B @ K,
        Bw=np.hstack([unc.M1, unc.M2, unc.M3]),
        Bp=np.array(model.A_rho, dtype=float),
        Cq=Cq, Cz=np.array(model.C, dtype=float),
        Dqw=np.zeros((k1 + k2 + k3, nw)), Dqp=Dqp,
        Dzw=np.zeros((p, nw)), Dzp=np.zeros((p, s)),
        w_sizes=(unc.M1.shape[1], unc.M2.shape[1], unc.M3.shape[1]),
        q_sizes=(k1, k2, k3),
    ))


def discrete_uncertain_loop(A, Bw, Bp, Cq, Cz, w_sizes: Sequence[int], q_sizes: Sequence[int],
                            dt: float, *, Dqw=None, Dqp=None, Dzw=None, Dzp=None) -> UncertainLoop:
    """A discrete-time uncertain closed loop (``x[k+1] = A x[k] + ...``, period ``dt``).

    The hook for sampled-data controllers: give the discrete closed loop with its
    uncertainty channels (for instance the ZOH discretization of the plant with the
    ``w`` channels held like the inputs, an approximation to first order in ``dt``);
    every analysis of this module then runs on the unit circle.
    """
    A = as_real_matrix(A, "A", (None, None))
    n = A.shape[0]
    Bw = as_real_matrix(Bw, "Bw", (n, None))
    Bp = as_real_matrix(Bp, "Bp", (n, None))
    Cq = as_real_matrix(Cq, "Cq", (None, n))
    Cz = as_real_matrix(Cz, "Cz", (None, n))
    nw, np_, nq, nz = Bw.shape[1], Bp.shape[1], Cq.shape[0], Cz.shape[0]

    def z(X, r, c, name):
        return np.zeros((r, c)) if X is None else as_real_matrix(X, name, (r, c))

    return check_loop(UncertainLoop(
        A, Bw, Bp, Cq, Cz, z(Dqw, nq, nw, "Dqw"), z(Dqp, nq, np_, "Dqp"),
        z(Dzw, nz, nw, "Dzw"), z(Dzp, nz, np_, "Dzp"),
        tuple(int(x) for x in w_sizes), tuple(int(x) for x in q_sizes), float(dt)))


def sampled_uncertain_loop(model, law: SampledLaw) -> UncertainLoop:
    """The sampled loop (D4) of ``law`` on the model (10) as a discrete LFT in ``F``.

    The data of :func:`hinfwalk.lti.sampled_law.law_lft`: the uncertainty enters the ZOH
    plant to first order in ``T`` (with its ``(T/2)`` terms), so a realization of this
    LFT differs from the exact ZOH of the perturbed plant
    (:func:`hinfwalk.lti.sampled_law.law_loop_realization`) at ``O(T^3 ||dA||)`` and
    ``O(||dG||^2)``.

    Raises
    ------
    InputError
        If the model has no uncertainty blocks or the law does not fit it.
    """
    unc = getattr(model, "uncertainty", None)
    if unc is None:
        raise InputError("the model has no uncertainty blocks (M1..N3): nothing to analyse; "
                         "give a model.json with an 'uncertainty' entry")
    lf = law_lft(model.A_r, model.B, model.A_rho, model.C, law, unc)
    return discrete_uncertain_loop(lf.A, lf.Bw, lf.Bp, lf.Cq, lf.Cz, lf.w_sizes, lf.q_sizes,
                                   lf.dt, Dqp=lf.Dqp)


def delta_matrix(L: UncertainLoop, Fs: Sequence[np.ndarray]) -> np.ndarray:
    """``F = diag(F_1, F_2, F_3)`` of the blocks ``Fs`` (from ``q`` to ``w``)."""
    D = np.zeros((sum(L.w_sizes), sum(L.q_sizes)))
    for (ws, qs), F in zip(L.blocks(), Fs, strict=True):
        D[ws, qs] = F
    return D


def split_blocks(L: UncertainLoop, D: np.ndarray) -> list[np.ndarray]:
    """The diagonal blocks ``F_i`` of ``D`` (inverse of :func:`delta_matrix`)."""
    return [np.array(D[ws, qs]) for ws, qs in L.blocks()]


def realization(L: UncertainLoop, Fs: Sequence[np.ndarray]):
    """``(A_F, B_F, C_F, D_F)`` of the loop closed by ``w = F q`` (rho -> z)."""
    Fs = [as_real_matrix(F, f"F{i + 1}", (a, b))
          for i, (F, a, b) in enumerate(zip(Fs, L.w_sizes, L.q_sizes, strict=True))]
    Dl = delta_matrix(L, Fs)
    Lf = np.linalg.solve(np.eye(Dl.shape[0]) - Dl @ L.Dqw, Dl)  # (I - F Dqw)^-1 F
    return (L.A + L.Bw @ Lf @ L.Cq, L.Bp + L.Bw @ Lf @ L.Dqp,
            L.Cz + L.Dzw @ Lf @ L.Cq, L.Dzp + L.Dzw @ Lf @ L.Dqp)


def spectral_abscissa(L: UncertainLoop, A: np.ndarray) -> float:
    """Stability measure: max Re eig (continuous) or spectral radius - 1 (discrete)."""
    lam = np.linalg.eigvals(A)
    return float(np.max(np.abs(lam)) - 1.0) if L.discrete else float(np.max(lam.real))


def realization_norm(L: UncertainLoop, Fs: Sequence[np.ndarray]) -> tuple[float, float]:
    """Exact H-infinity norm of realization ``F`` and its peak frequency (rad/s)."""
    A, B, C, D = realization(L, Fs)
    if L.discrete:
        nrm, theta = discrete_hinf_norm_peak(A, B, C, D)
        return nrm, theta / L.dt
    return hinf_norm_peak(A, B, C, D)


def loop_response(L: UncertainLoop, w: float) -> np.ndarray:
    """``M(jw)`` (or ``M(e^{jw dt})``): ``[q; z] = M [w; rho]``."""
    n = L.A.shape[0]
    s = np.exp(1j * w * L.dt) if L.discrete else 1j * w
    X = np.linalg.solve(s * np.eye(n) - L.A, np.hstack([L.Bw, L.Bp]))
    return np.vstack([L.Cq, L.Cz]) @ X + np.block([[L.Dqw, L.Dqp], [L.Dzw, L.Dzp]])


def state_scaling(L: UncertainLoop) -> np.ndarray:
    """A state similarity ``T`` making the nominal loop's Lyapunov/BRL variable ~ I."""
    from hinfwalk.lti.norms import balance_states

    t = balance_states(L.A, np.hstack([L.Bw, L.Bp]), np.vstack([L.Cq, L.Cz]))
    return np.diag(t)


def equalize_channels(L: UncertainLoop, Bw: np.ndarray, Cq: np.ndarray, Dqp: np.ndarray,
                      Dqw: np.ndarray, Dzw: np.ndarray) -> None:
    """Scale each uncertainty block's two channels to equal size, in place.

    Per block, ``w_i -> c w_i`` and ``q_i -> q_i / c`` (``Bw_i c F_i Cq_i / c``: every
    realization is the same loop), with ``c`` making ``||Bw_i||`` and
    ``||[Cq_i, Dqp_i]||`` equal. The arrays are those of ``L`` (or of a scaled copy).
    """
    for ws, qs in L.blocks():
        nb = float(np.linalg.norm(Bw[:, ws])) if ws.stop > ws.start else 0.0
        nc = float(np.linalg.norm(np.hstack([Cq[qs], Dqp[qs]]))) if qs.stop > qs.start else 0.0
        if nb > 0 and nc > 0:
            c = math.sqrt(nc / nb)
            Bw[:, ws] *= c
            Dzw[:, ws] *= c
            Cq[qs] /= c
            Dqp[qs] /= c
            Dqw[qs] /= c
            Dqw[:, ws] *= c


def scaled_loop(L: UncertainLoop) -> tuple[UncertainLoop, float]:
    """Diagonal state balancing and a unit time scale (``A / a``, ``B / a``; the bounds are
    unchanged: ``G_a(s) = G(a s)`` has the same norm)."""
    T = state_scaling(L)
    Ti = np.diag(1.0 / np.diag(T))
    A = Ti @ L.A @ T
    a = float(np.linalg.norm(A, 2)) or 1.0
    Bw, Cq, Dqp, Dqw, Dzw = Ti @ L.Bw / a, L.Cq @ T, L.Dqp.copy(), L.Dqw.copy(), L.Dzw.copy()
    equalize_channels(L, Bw, Cq, Dqp, Dqw, Dzw)
    return UncertainLoop(A / a, Bw, Ti @ L.Bp / a, Cq, L.Cz @ T, Dqw, Dqp,
                         Dzw, L.Dzp, L.w_sizes, L.q_sizes, L.dt), a
