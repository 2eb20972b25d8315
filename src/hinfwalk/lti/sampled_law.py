"""The sampled closed loop of a sampled controller: its law, the nominal loop, the loop of
one realization of the uncertainty (10), and the loop as an LFT in that uncertainty.

A sampled controller (``controller.json``'s ``sampling`` entry, the law (D2)-(D3) of
``docs/sampled.md``) is a :class:`SampledLaw`: the gain ``K`` on ``r``, the feedback
``K_u`` of the held input, the integral gain ``K_i`` on ``q`` (the rows ``rows`` of
``r`` integrated) and the one sample of computation delay. Every loop below is
assembled by :func:`hinfwalk.lti.sampled.build_sampled_loop` (the loop (D4)), on the
plant sampled with zero-order hold by :func:`zoh_plant`:

* :func:`law_loop`: the nominal loop ``rho -> z``;
* :func:`law_loop_realization`: the loop of one realization ``(F1, F2, F3)`` of (10),
  its perturbed plant ``(A_r + M1 F1 N1, B + M2 F2 N2, A_rho + M3 F3 N3)`` discretized
  exactly (its own ZOH);
* :func:`law_lft`: the loop with the uncertainty entering to first order in ``T``, as
  an LFT ``w = diag(F1, F2, F3) q`` (the data of
  :class:`hinfwalk.analysis.lft.UncertainLoop`, which the worst-case bracket reads);
* :func:`observer_sampled_loop`: the loop of a dynamic controller (the observer-based
  design run at the rate), the other kind of sampled controller the engines run.

Nothing here knows a robot model or a controller object: the functions take matrices
(and an uncertainty with the attributes ``M1, N1, M2, N2, M3, N3``).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from hinfwalk.errors import InputError
from hinfwalk.lti.norms import as_real_matrix
from hinfwalk.lti.sampled import build_sampled_loop, phi1

__all__ = [
    "LawLft",
    "SampledLaw",
    "law_lft",
    "law_loop",
    "law_loop_realization",
    "observer_sampled_loop",
    "perturbed_plant",
    "zoh_plant",
]


@dataclass(frozen=True)
class SampledLaw:
    """The law of a sampled controller (D2)-(D3), with ``d = delay_samples``::

        u_app[k] = v_1[k],   v_d[k+1] = K r[k] + K_u v_d[k] + K_i q[k],
        q[k+1] = q[k] + T r[k][rows]

    (``K_u`` and integral action only with ``d = 1``; ``d = 0``: ``u_app[k] = K r[k]``).

    Attributes
    ----------
    K : ndarray, shape (m, n)
    rate : float
        Control rate [Hz] (period ``T = 1 / rate``).
    delay_samples : int
        Whole samples between measuring ``r[k]`` and applying the torque computed from it.
    K_u : ndarray, shape (m, m), or None
    K_i : ndarray, shape (m, len(rows)), or None
    rows : tuple of int
        Rows of ``r`` integrated into ``q`` (empty without integral action).
    """

    K: np.ndarray
    rate: float
    delay_samples: int = 1
    K_u: np.ndarray | None = None
    K_i: np.ndarray | None = None
    rows: tuple[int, ...] = ()

    @property
    def period(self) -> float:
        """``T = 1 / rate`` [s]."""
        return 1.0 / self.rate

    @classmethod
    def from_sampling(cls, K, sampling: Mapping) -> SampledLaw:
        """The law of ``controller.json``'s ``sampling`` entry, every entry checked.

        Parameters
        ----------
        K : array_like, shape (m, n)
            The controller's gain on ``r``.
        sampling : mapping
            ``rate_hz`` (required), ``delay_samples`` (default 1), ``K_u`` (m x m, default
            0), ``integral`` (``None`` or ``{"K_i": (m x len(rows)), "rows": [...]}``).

        Raises
        ------
        InputError
            A missing or malformed entry (named), or ``K_u`` / integral action with a delay
            other than one sample.
        """
        if "rate_hz" not in sampling:
            raise InputError("the 'sampling' entry needs 'rate_hz' (the control rate in Hz)")
        try:
            rate = float(sampling["rate_hz"])
        except (TypeError, ValueError):
            rate = math.nan
        if not (math.isfinite(rate) and rate > 0):
            raise InputError(
                f"sampling.rate_hz must be a positive number; got {sampling['rate_hz']}")
        d = sampling.get("delay_samples", 1)
        if isinstance(d, bool) or not isinstance(d, numbers.Real) or int(d) != d or d < 0:
            raise InputError(f"sampling.delay_samples must be an integer >= 0; got {d!r}")
        d = int(d)
        K = np.asarray(K, dtype=float)
        if K.ndim != 2:
            raise InputError(f"K must be a matrix (inputs x states); got shape {K.shape}")
        m, n = K.shape
        K_u = sampling.get("K_u")
        K_u = np.zeros((m, m)) if K_u is None else np.asarray(K_u, dtype=float)
        if K_u.shape != (m, m):
            raise InputError(f"sampling.K_u has shape {K_u.shape}; expected ({m}, {m})")
        integral = sampling.get("integral")
        if not np.any(K_u) and not integral:
            return cls(K, rate, d)
        if d != 1:
            raise InputError(
                f"sampling.delay_samples = {d}: a law with K_u or integral action is defined "
                "for one sample of delay (u[k+1] = K r[k] + K_u u[k] + ...)"
            )
        rows: tuple[int, ...] = ()
        K_i = None
        if integral:
            if not isinstance(integral, Mapping) or "K_i" not in integral or "rows" not in integral:
                raise InputError("sampling.integral must be null or an object with 'K_i' and "
                                 "'rows'")
            rows = tuple(int(i) for i in integral["rows"])
            if any(not 0 <= i < n for i in rows):
                raise InputError(f"sampling.integral.rows must index r (0..{n - 1}); got "
                                 f"{list(rows)}")
            K_i = np.asarray(integral["K_i"], dtype=float)
            if K_i.shape != (m, len(rows)):
                raise InputError(f"sampling.integral.K_i has shape {K_i.shape}; expected "
                                 f"({m}, {len(rows)})")
        return cls(K, rate, 1, K_u, K_i, rows)

    @classmethod
    def from_xi(cls, Kxi, rate: float, rows: Sequence[int] = ()) -> SampledLaw:
        """The law ``[K, K_u, K_i]`` on ``xi = [r; u; zeta]`` of the sampled design (one
        sample of delay); ``n`` follows from ``Kxi``'s ``m + n + len(rows)`` columns."""
        Kxi = np.asarray(Kxi, dtype=float)
        m, ni = Kxi.shape[0], len(rows)
        n = Kxi.shape[1] - m - ni
        return cls(Kxi[:, :n], float(rate), 1, Kxi[:, n:n + m],
                   Kxi[:, n + m:] if ni else None, tuple(int(i) for i in rows))

    def applied_input(self, n_state: int) -> np.ndarray:
        """The map ``U`` (m x ``n_state``) from the loop's state to the torque applied now:
        the held input ``v_1`` (``d >= 1``), or ``K r`` (``d = 0``)."""
        m, n = self.K.shape
        U = np.zeros((m, n_state))
        if self.delay_samples == 0:
            U[:, :n] = self.K
        else:
            U[:, n:n + m] = np.eye(m)
        return U


def zoh_plant(A_r, B, A_rho, T: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The plant (D1) sampled with zero-order hold: ``Ad = I + T Phi_1 A_r``,
    ``Bd = T Phi_1 B``, ``Ed = T Phi_1 A_rho`` (``Phi_1 = Phi_1(A_r T)``,
    :func:`hinfwalk.lti.sampled.phi1`; the computation of the sampled design's plant,
    :func:`hinfwalk.design.sampled.plant.augmented_plant`, to the last bit)."""
    A_r = np.asarray(A_r, dtype=float)
    Ph = phi1(A_r, T)
    Ad = np.eye(A_r.shape[0]) + T * (Ph @ A_r)
    return Ad, T * (Ph @ np.asarray(B, dtype=float)), T * (Ph @ np.asarray(A_rho, dtype=float))


def _checked(A_r, B, A_rho, C, law: SampledLaw):
    A_r = as_real_matrix(A_r, "A_r", (None, None))
    n = A_r.shape[0]
    B = as_real_matrix(B, "B", (n, None))
    A_rho = as_real_matrix(A_rho, "A_rho", (n, None))
    C = as_real_matrix(C, "C", (None, n))
    if np.shape(law.K) != (B.shape[1], n):
        raise InputError(f"the law's K has shape {np.shape(law.K)}; the plant needs "
                         f"({B.shape[1]}, {n}) (inputs x states)")
    return A_r, B, A_rho, C


def law_loop(A_r, B, A_rho, C, law: SampledLaw
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The sampled loop (D4) of ``law`` on the plant ``(A_r, B, A_rho)``, ``z = C r``.

    Returns
    -------
    A, E, Cz, D : ndarray
        ``x[k+1] = A x[k] + E rho``, ``z = Cz x`` on ``x = [r; v_1; ...; v_d (; q)]``
        (:func:`hinfwalk.lti.sampled.build_sampled_loop`), ``D = 0``.
    """
    A_r, B, A_rho, C = _checked(A_r, B, A_rho, C, law)
    Ad, Bd, Ed = zoh_plant(A_r, B, A_rho, law.period)
    return build_sampled_loop(Ad, Bd, Ed, C, np.asarray(law.K, dtype=float), law.period,
                              delay_samples=law.delay_samples, K_u=law.K_u, K_i=law.K_i,
                              rows=law.rows)


def perturbed_plant(A_r, B, A_rho, unc, Fs: Sequence[np.ndarray]):
    """The model (10) of one realization ``Fs = (F1, F2, F3)``:
    ``(A_r + M1 F1 N1, B + M2 F2 N2, A_rho + M3 F3 N3)``."""
    F1, F2, F3 = (np.asarray(F, dtype=float) for F in Fs)
    return (np.asarray(A_r, float) + unc.M1 @ F1 @ unc.N1,
            np.asarray(B, float) + unc.M2 @ F2 @ unc.N2,
            np.asarray(A_rho, float) + unc.M3 @ F3 @ unc.N3)


def law_loop_realization(A_r, B, A_rho, C, law: SampledLaw, unc, Fs: Sequence[np.ndarray]
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`law_loop` on the realization ``Fs`` of (10), its perturbed plant
    (:func:`perturbed_plant`) discretized exactly: no approximation in ``T`` or ``F``."""
    return law_loop(*perturbed_plant(A_r, B, A_rho, unc, Fs), C, law)


@dataclass(frozen=True)
class LawLft:
    """The sampled loop with the uncertainty (10) as an LFT (:func:`law_lft`)::

        x[k+1] = A x + Bw w + Bp rho,   q = Cq x + Dqp rho,   z = Cz x,
        w = diag(F1, F2, F3) q

    ``w_sizes`` / ``q_sizes``: the rows / columns of each ``F_i``; ``dt`` the period;
    ``u_rows`` the state rows of the applied torque (``d >= 1``; ``None`` for ``d = 0``).
    """

    A: np.ndarray
    Bw: np.ndarray
    Bp: np.ndarray
    Cq: np.ndarray
    Dqp: np.ndarray
    Cz: np.ndarray
    w_sizes: tuple[int, int, int]
    q_sizes: tuple[int, int, int]
    dt: float
    u_rows: slice | None


def law_lft(A_r, B, A_rho, C, law: SampledLaw, unc) -> LawLft:
    """The sampled loop of ``law`` with the uncertainty (10) entering to first order in
    ``T`` and in ``F`` (the channels of :func:`hinfwalk.design.sampled.plant.delta_uncertainty`).

    With ``dG = [M1 F1 N1, M2 F2 N2, M3 F3 N3]`` the exact ZOH of a realization is
    ``(Ad, Bd, Ed) + T Phi_1 dG + M1 F1 (T^2 / 2) N1 [A_r, B, A_rho]`` up to
    ``O(T^3 ||A_r||^2 ||dA||)`` and ``O(||dG||^2)``; here the term of ``F1`` is written
    as one block, ``T Phi_1 M1 F1 N1 [I + (T/2) A_r, (T/2) B, (T/2) A_rho]`` (it differs
    from the sum above at order ``T^3``), so that each ``F_i`` stays one full block::

        r[k+1] = Ad r + Bd u + Ed rho + T Phi_1 (M1 w1 + M2 w2 + M3 w3)
        q1 = N1 ((I + (T/2) A_r) r + (T/2) B u + (T/2) A_rho rho),  q2 = N2 u,  q3 = N3 rho

    (``u`` the applied torque). Against the exact ZOH of a realization
    (:func:`law_loop_realization`) the loop's matrices differ at ``O(T^3 ||dA||)`` and
    ``O(||dG||^2)``; without the ``(T/2)`` terms at ``O(T^2 ||dA||)``.
    """
    A_r, B, A_rho, C = _checked(A_r, B, A_rho, C, law)
    A, E, Cz, _ = law_loop(A_r, B, A_rho, C, law)
    n, N = A_r.shape[0], A.shape[0]
    T = law.period
    M1, N1, M2, N2, M3, N3 = (np.asarray(getattr(unc, k), dtype=float)
                              for k in ("M1", "N1", "M2", "N2", "M3", "N3"))
    w_sizes = (M1.shape[1], M2.shape[1], M3.shape[1])
    k1, k2, k3 = N1.shape[0], N2.shape[0], N3.shape[0]
    Bw = np.zeros((N, sum(w_sizes)))
    Bw[:n] = T * phi1(A_r, T) @ np.hstack([M1, M2, M3])
    U = law.applied_input(N)
    Cq = np.zeros((k1 + k2 + k3, N))
    Cq[:k1, :n] = N1 + 0.5 * T * (N1 @ A_r)
    Cq[:k1] += 0.5 * T * (N1 @ B) @ U
    Cq[k1:k1 + k2] = N2 @ U
    Dqp = np.zeros((k1 + k2 + k3, E.shape[1]))
    Dqp[:k1] = 0.5 * T * (N1 @ A_rho)
    Dqp[k1 + k2:] = N3
    m = B.shape[1]
    u_rows = slice(n, n + m) if law.delay_samples >= 1 else None
    return LawLft(A, Bw, E, Cq, Dqp, Cz, w_sizes, (k1, k2, k3), T, u_rows)


def observer_sampled_loop(Ad, Bu, Ed, C, Kr, Kc, Ac, Bcy, Bcu, *, delay_samples: int = 1
                          ) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """The sampled loop of a dynamic controller on the ZOH plant ``(Ad, Bu, Ed)``.

    The controller, with state ``c``, computes ``u_c[k] = Kr r[k] + Kc c[k]`` and updates
    ``c[k+1] = Ac c[k] + Bcy r[k] + Bcu u_c[k]`` (the computed torque, as the observer of
    the observer-based design is run); the plant receives ``u_c[k]`` at once
    (``delay_samples = 0``) or one sample later, held (``delay_samples = 1``)::

        [r; c; v][k+1] = [[Ad, 0, Bu], [Bcy + Bcu Kr, Ac + Bcu Kc, 0], [Kr, Kc, 0]] [r; c; v][k]

    Returns
    -------
    A, E, Cz : ndarray
        Input ``rho`` (into ``r`` only), output ``z = C r``.
    u_start : int
        The first state row of the applied torque (``-1`` with no delay: it is not a state).
    """
    Ad, Bu, Ed, C = (np.asarray(X, dtype=float) for X in (Ad, Bu, Ed, C))
    Kr, Kc, Ac, Bcy, Bcu = (np.asarray(X, dtype=float) for X in (Kr, Kc, Ac, Bcy, Bcu))
    n, m = Bu.shape
    nc = Ac.shape[0]
    obs_r, obs_c = Bcy + Bcu @ Kr, Ac + Bcu @ Kc
    if int(delay_samples) == 0:
        A = np.block([[Ad + Bu @ Kr, Bu @ Kc], [obs_r, obs_c]])
        u_start = -1
    elif int(delay_samples) == 1:
        A = np.block([
            [Ad, np.zeros((n, nc)), Bu],
            [obs_r, obs_c, np.zeros((nc, m))],
            [Kr, Kc, np.zeros((m, m))],
        ])
        u_start = n + nc
    else:
        raise InputError(f"delay_samples must be 0 or 1 for a dynamic controller; got "
                         f"{delay_samples}")
    E = np.zeros((A.shape[0], Ed.shape[1]))
    E[:n] = Ed
    Cz = np.zeros((C.shape[0], A.shape[0]))
    Cz[:, :n] = C
    return A, E, Cz, u_start
