"""The constrained LQR baseline: LQR on the active-state model ``(A_r, B)``, and DLQR on
the sampled loop (:func:`design_dlqr`).

``X`` solves the continuous algebraic Riccati equation
``A_r^T X + X A_r - X B R^-1 B^T X + Q = 0`` (:func:`scipy.linalg.solve_continuous_are`)
and ``u = K r`` with ``K = -R^-1 B^T X`` (python-control's ``lqr`` returns
``-K``: it uses ``u = -K r``). Defaults: ``Q = 2000 I_n``, ``R = 0.5 I_m``.

CLQR has no H-infinity bound of its own: the controller's ``gamma`` is set to the
exact H-infinity norm rho -> z of its closed loop (so the check ``norm <= gamma`` is
trivially met and the certificate reduces to stability). ``lmi_margin`` is NaN (no
LMI); the relative Riccati residual is in ``certificate.extra["riccati_residual"]``
and ``cond_P`` is ``cond(X)``.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.linalg

from hinfwalk.design import certificate as cert_mod
from hinfwalk.design.types import Controller, SolverInfo, StateSpace
from hinfwalk.errors import InputError, SolverError

__all__ = [
    "clqr_gain",
    "design_clqr",
    "design_dlqr",
    "dlqr_gain",
    "DEFAULT_Q_WEIGHT",
    "DEFAULT_R_WEIGHT",
]

DEFAULT_Q_WEIGHT = 2000.0
DEFAULT_R_WEIGHT = 0.5


def _weight(W, k: int, default: float, name: str) -> np.ndarray:
    if W is None:
        return default * np.eye(k)
    W = np.asarray(W, dtype=float)
    if W.ndim == 0:
        W = float(W) * np.eye(k)
    elif W.ndim == 1:
        W = np.diag(W)
    if W.shape != (k, k):
        raise InputError(f"{name} must be {k} x {k} (or a scalar / a vector of {k}); got {W.shape}")
    if not np.all(np.isfinite(W)):
        raise InputError(f"{name} contains NaN or Inf")
    if not np.allclose(W, W.T, atol=1e-12 * max(1.0, np.abs(W).max())):
        raise InputError(f"{name} must be symmetric")
    ev = np.linalg.eigvalsh(W)
    if name == "R" and ev.min() <= 0:
        raise InputError(f"R must be positive definite (smallest eigenvalue {ev.min():.3g})")
    if name == "Q" and ev.min() < -1e-12 * max(1.0, ev.max()):
        raise InputError(f"Q must be positive semidefinite (smallest eigenvalue {ev.min():.3g})")
    return W


def clqr_gain(A_r, B, Q=None, R=None) -> tuple[np.ndarray, np.ndarray, float]:
    """``(K, X, solve_time)``: LQR gain with ``u = K r``, ``K = -R^-1 B^T X``."""
    n, m = np.shape(B)
    Qm = _weight(Q, n, DEFAULT_Q_WEIGHT, "Q")
    Rm = _weight(R, m, DEFAULT_R_WEIGHT, "R")
    t0 = time.perf_counter()
    try:
        X = scipy.linalg.solve_continuous_are(A_r, B, Qm, Rm)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise SolverError(
            f"clqr: the Riccati equation has no stabilizing solution ({exc}); check that "
            "(A_r, B) is stabilizable and (A_r, Q) detectable (use a positive definite Q)"
        ) from None
    dt = time.perf_counter() - t0
    X = (X + X.T) / 2
    K = -np.linalg.solve(Rm, B.T @ X)
    return K, X, dt


def design_clqr(model, *, Q=None, R=None, rtol: float = cert_mod.DEFAULT_RTOL) -> Controller:
    """CLQR design. See :func:`hinfwalk.design.design`."""
    t0 = time.perf_counter()
    A_r, B, A_rho, C = model.A_r, model.B, model.A_rho, model.C
    n, m = B.shape
    Qm = _weight(Q, n, DEFAULT_Q_WEIGHT, "Q")
    Rm = _weight(R, m, DEFAULT_R_WEIGHT, "R")
    K, X, dt = clqr_gain(A_r, B, Qm, Rm)
    res = A_r.T @ X + X @ A_r - X @ B @ np.linalg.solve(Rm, B.T @ X) + Qm
    resid = float(np.linalg.norm(res) / max(np.linalg.norm(Qm), 1e-300))
    D = np.zeros((C.shape[0], A_rho.shape[1]))
    cl = StateSpace(A_r + B @ K, np.array(A_rho), np.array(C), D)
    mre = cert_mod.max_real_eig(cl.A)
    norm = cert_mod.hinf_norm(cl.A, cl.B, cl.C, cl.D) if mre < 0 else float("inf")
    extra = cert_mod.gain_checks(K, np.linalg.inv(X))
    extra["riccati_residual"] = resid
    extra["gamma_is_exact_norm"] = True
    cert = cert_mod.certify(cl, norm, P=X, rtol=rtol, extra=extra, norm=norm)
    cert_mod.require_valid(cert, "clqr", hint="The Riccati solution did not stabilize the loop.")
    info = SolverInfo(
        name="scipy.solve_continuous_are", status="optimal", solve_time_s=dt,
        wall_time_s=time.perf_counter() - t0, iterations=None, n_variables=0,
        tried=["scipy.solve_continuous_are"],
    )
    return Controller(
        method="clqr", K=K, gamma=norm, alpha=None, beta=None, closed_loop=cl,
        certificate=cert, solver=info, model_name=model.name,
        options={"Q": Qm, "R": Rm}, extra={"X": X, "riccati_unknowns": n * (n + 1) // 2},
    )


def dlqr_gain(A, B, Q, R) -> tuple[np.ndarray, np.ndarray, float]:
    """``(K, X, solve_time)`` of the discrete LQR ``x[k+1] = A x + B v``, ``v = K x``.

    ``X`` solves ``A^T X A - X - A^T X B (R + B^T X B)^-1 B^T X A + Q = 0``
    (:func:`scipy.linalg.solve_discrete_are`) and ``K = -(R + B^T X B)^-1 B^T X A``.
    """
    t0 = time.perf_counter()
    try:
        X = scipy.linalg.solve_discrete_are(A, B, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise SolverError(
            f"dlqr: the discrete Riccati equation has no stabilizing solution ({exc}); check "
            "that the sampled loop is stabilizable and (A, Q) detectable"
        ) from None
    dt = time.perf_counter() - t0
    X = (X + X.T) / 2
    K = -np.linalg.solve(R + B.T @ X @ B, B.T @ X @ A)
    return K, X, dt


def design_dlqr(model, *, rate: float, Q=None, R=None, integral: bool = False,
                q_integral: float | None = None, rtol: float = cert_mod.DEFAULT_RTOL) -> Controller:
    """DLQR on the sampled loop (``--method clqr --discrete``).

    The plant is sampled at ``rate`` with ZOH and one sample of delay (state
    ``xi = [r; u (; zeta)]``, :func:`hinfwalk.design.discrete.augmented_plant`); the
    discrete Riccati equation is solved on that augmented loop with the same weights as
    CLQR: ``Q`` on ``r`` (default ``2000 I``), nothing on the held torque ``u``, ``R`` on
    the next torque ``u[k+1]`` (default ``0.5 I``); with ``integral`` the integral state
    gets ``q_integral I`` (default: ``Q``'s largest entry). The law is
    ``u[k+1] = K r[k] + K_u u[k] (+ K_i zeta[k])``; the certificate is that of the
    sampled designs (spectral radius, exact discrete norm; no LMI: ``lmi_margin`` NaN).
    """
    from hinfwalk.design.sampled.certificate import law_certificate
    from hinfwalk.design.sampled.design import sampling_dict
    from hinfwalk.design.sampled.plant import augmented_plant, integral_rows

    t0 = time.perf_counter()
    n, m = model.B.shape
    Qm = _weight(Q, n, DEFAULT_Q_WEIGHT, "Q")
    Rm = _weight(R, m, DEFAULT_R_WEIGHT, "R")
    rows = integral_rows(model) if integral else ()
    plant = augmented_plant(model.A_r, model.B, model.A_rho, model.C, rate, rows)
    Qa = np.zeros((plant.nx, plant.nx))
    Qa[:n, :n] = Qm
    if rows:
        qi = float(np.max(np.diag(Qm))) if q_integral is None else float(q_integral)
        Qa[n + m:, n + m:] = qi * np.eye(len(rows))
    Kxi, X, dt = dlqr_gain(plant.A, plant.B, Qa, Rm)
    A, Bv = plant.A, plant.B
    res = A.T @ X @ A - X - A.T @ X @ Bv @ np.linalg.solve(Rm + Bv.T @ X @ Bv, Bv.T @ X @ A) + Qa
    extra = cert_mod.gain_checks(Kxi[:, :n])
    extra["riccati_residual"] = float(np.linalg.norm(res) / max(np.linalg.norm(Qa), 1e-300))
    extra["gamma_is_exact_norm"] = True
    cl, cert0 = law_certificate(plant, Kxi, np.inf, P=X, rtol=rtol, extra=dict(extra))
    norm = cert0.hinf_norm
    cl, cert = law_certificate(plant, Kxi, norm, P=X, rtol=rtol, extra=extra)
    cert_mod.require_valid(cert, "dlqr", hint="The discrete Riccati solution did not stabilize "
                           "the sampled loop.")
    info = SolverInfo(
        name="scipy.solve_discrete_are", status="optimal", solve_time_s=dt,
        wall_time_s=time.perf_counter() - t0, iterations=None, n_variables=0,
        tried=["scipy.solve_discrete_are"],
    )
    return Controller(
        method="clqr", K=Kxi[:, :n].copy(), gamma=norm, alpha=None, beta=None, closed_loop=cl,
        certificate=cert, solver=info, model_name=model.name,
        options={"Q": Qm, "R": Rm, "discrete": True, "rate": float(rate),
                 "integral": bool(integral)},
        extra={"X": X, "riccati_unknowns": plant.nx * (plant.nx + 1) // 2},
        sampling=sampling_dict(plant, Kxi),
    )
