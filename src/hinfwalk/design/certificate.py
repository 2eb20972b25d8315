"""A-posteriori certificates computed on the returned gain.

A design never returns a gain it has not checked: :func:`certify` evaluates, on the
closed loop built from the returned K,

* ``max_real_eig``: the largest real part of its eigenvalues (must be < 0);
* ``hinf_norm``: its exact H-infinity norm rho -> z (the quadratically convergent
  level-set iteration of :mod:`hinfwalk.lti.norms`);
* ``lmi_margin``: the largest eigenvalue of the synthesis LMI at the returned
  variables (informative: < 0 up to the solver's tolerance);
* ``cond_P``: the condition number of the Lyapunov matrix;

and the certificate is *valid* iff the loop is stable and
``hinf_norm <= gamma (1 + rtol)``. :func:`require_valid` raises
:class:`~hinfwalk.errors.CertificateError` otherwise.

These helpers are public so that every method (the observer baseline too) uses the
same checks.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from hinfwalk.design.types import Certificate, StateSpace
from hinfwalk.errors import CertificateError

__all__ = [
    "DEFAULT_RTOL",
    "certify",
    "bound_failures",
    "gain_checks",
    "hinf_norm",
    "max_real_eig",
    "require_valid",
    "robust_samples",
    "sampled_check",
]

#: Relative tolerance of the check ``hinf_norm <= gamma (1 + rtol)``.
DEFAULT_RTOL = 1e-5


def max_real_eig(A: np.ndarray) -> float:
    """Largest real part of the eigenvalues of ``A`` (:func:`hinfwalk.lti.norms.max_real_eig`)."""
    from hinfwalk.lti.norms import max_real_eig as _mre

    return float(_mre(A))


def hinf_norm(A, B, C, D=None, *, rtol: float = 1e-8) -> float:
    """Exact H-infinity norm of ``(A, B, C, D)``; ``inf`` when ``A`` is not Hurwitz.

    Uses :func:`hinfwalk.lti.norms.hinf_norm` (level-set iteration of Boyd &
    Balakrishnan / Bruinsma & Steinbuch).
    """
    from hinfwalk.lti.norms import hinf_norm as _hn

    return float(_hn(A, B, C, D, rtol=rtol))


def certify(
    closed_loop: StateSpace,
    gamma: float,
    *,
    lmi_value: np.ndarray | None = None,
    P: np.ndarray | None = None,
    rtol: float = DEFAULT_RTOL,
    extra: dict[str, Any] | None = None,
    norm: float | None = None,
) -> Certificate:
    """Certificate of a closed loop ``(A, B, C, D)`` (rho -> z) against the bound ``gamma``.

    Parameters
    ----------
    closed_loop
        The closed loop from rho to z (for observer designs: including the observer).
    gamma
        The design's bound.
    lmi_value
        The synthesis LMI's left-hand side evaluated at the returned variables
        (numbers); ``lmi_margin`` is its largest eigenvalue. ``None`` gives NaN.
    P
        The Lyapunov matrix, for ``cond_P`` (NaN when ``None``).
    rtol
        Relative tolerance of ``hinf_norm <= gamma (1 + rtol)``.
    extra
        Further checks, stored in ``Certificate.extra``. A key ``"checks_failed"``
        (list of str) there makes the certificate invalid.
    norm
        A precomputed exact norm (skips the computation).

    Returns
    -------
    Certificate
    """
    A, B, C, D = (np.asarray(x, dtype=float) for x in (closed_loop.A, closed_loop.B,
                                                      closed_loop.C, closed_loop.D))
    mre = max_real_eig(A)
    stable = mre < 0
    hn = (hinf_norm(A, B, C, D) if stable else math.inf) if norm is None else float(norm)
    margin = math.nan
    if lmi_value is not None:
        L = np.asarray(lmi_value, dtype=float)
        margin = float(np.max(np.linalg.eigvalsh((L + L.T) / 2)))
    condP = math.nan
    if P is not None:
        condP = float(np.linalg.cond(np.asarray(P, dtype=float)))
    ex = dict(extra or {})
    failed = list(ex.get("checks_failed", []))
    if not stable:
        failed.append(f"closed loop unstable (max real eigenvalue {mre:.3e} >= 0)")
    elif not hn <= gamma * (1 + rtol):
        failed.append(f"exact H-infinity norm {hn:.6g} exceeds the bound gamma = {gamma:.6g}")
    ex["checks_failed"] = failed
    ex.setdefault("rtol", rtol)
    return Certificate(
        max_real_eig=mre,
        hinf_norm=hn,
        lmi_margin=margin,
        cond_P=condP,
        gamma=float(gamma),
        valid=not failed,
        extra=ex,
    )


def require_valid(cert: Certificate, method: str, hint: str = "") -> Certificate:
    """Return ``cert`` if valid, else raise :class:`CertificateError` naming what failed."""
    if cert.valid:
        return cert
    msg = "; ".join(cert.extra.get("checks_failed", [])) or "certificate invalid"
    raise CertificateError(
        f"{method} design: the returned gain fails its certificate ({msg}; lmi_margin "
        f"{cert.lmi_margin:.3e}, cond(P) {cert.cond_P:.3e}). "
        + (hint or "Try another solver, a tighter tol, or bound the gain (max_gain) / P's "
           "conditioning (max_cond).")
    )


def bound_failures(extra: dict[str, Any], max_gain: float | None, max_torque: Any,
                   btol: float = 1e-6) -> list[str]:
    """The gain and torque bounds checked on :func:`gain_checks`' figures.

    Records ``max_gain`` in ``extra`` and returns one message per violated bound:
    ``||K||_2 > max_gain (1 + btol)``, or a joint's worst torque over the ellipsoid above
    its bound by more than ``btol`` (relative; the SDPs state the bounds tightened, so a
    met bound passes with room).
    """
    failed: list[str] = []
    if max_gain is not None:
        extra["max_gain"] = max_gain
        if extra["gain_norm_2"] > max_gain * (1 + btol):
            failed.append(f"||K||_2 = {extra['gain_norm_2']:.6g} exceeds max_gain = {max_gain:.6g}")
    if max_torque is not None:
        for i, (w, u) in enumerate(zip(extra["worst_torque"], extra["torque_bound"], strict=True)):
            if w > u * (1 + btol):
                failed.append(f"worst torque of joint {i} over the ellipsoid {w:.6g} > {u:.6g}")
    return failed


def gain_checks(K: np.ndarray, P: np.ndarray | None = None, u_max=None) -> dict[str, Any]:
    """Achieved gain norms and the worst torque over the ellipsoid ``r^T P^-1 r <= 1``.

    Returns
    -------
    dict
        ``gain_norm_2`` (``||K||_2``), ``gain_norm_fro``, and with ``P``:
        ``worst_torque`` (list, ``sqrt(K_i P K_i^T)`` per joint, the largest ``|(K r)_i|``
        over the ellipsoid), plus ``torque_bound`` when ``u_max`` is given.
    """
    K = np.asarray(K, dtype=float)
    out: dict[str, Any] = {
        "gain_norm_2": float(np.linalg.norm(K, 2)),
        "gain_norm_fro": float(np.linalg.norm(K, "fro")),
    }
    if P is not None:
        P = np.asarray(P, dtype=float)
        wt = np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", K, P, K), 0.0))
        out["worst_torque"] = wt.tolist()
    if u_max is not None:
        ub = np.broadcast_to(np.asarray(u_max, dtype=float), (K.shape[0],))
        out["torque_bound"] = ub.tolist()
    return out


def _draw_F(rng: np.random.Generator, n: int, k: int, l: int, kappa: float) -> np.ndarray:
    """``n`` matrices ``F`` (k x l) with ``||F||_2 = kappa``: even indices rank one
    ``u v^T`` (extreme points of the ball), odd indices Gaussian, each scaled."""
    if k == 0 or l == 0:
        return np.zeros((n, k, l))
    u = rng.normal(size=(n, k, 1))
    v = rng.normal(size=(n, 1, l))
    G = rng.normal(size=(n, k, l))
    F = np.where((np.arange(n) % 2 == 0)[:, None, None], u * v, G)
    nF = np.linalg.norm(F, 2, axis=(1, 2))
    nF[nF == 0.0] = 1.0
    return kappa * F / nF[:, None, None]


def robust_samples(
    A_r, B, A_rho, C, unc, K, gamma: float, *, n: int = 16, seed: int = 0, kappa: float = 1.0
) -> dict[str, Any]:
    """Exact norms of ``n`` uncertain closed loops with ``||F_i||_2 = kappa`` (random).

    Half the samples use rank-one ``F_i = kappa u v^T / ||u v^T||`` (extreme points of the
    ball), half scaled Gaussian matrices. Vectorized: the draws, the closed loops
    ``A_r + M1 F1 N1 + (B + M2 F2 N2) K`` and ``A_rho + M3 F3 N3`` are stacks, and their
    norms come from one :func:`hinfwalk.lti.norms.hinf_norm_batch` call.

    Returns
    -------
    dict
        ``n``, ``kappa``, ``all_stable``, ``max_hinf_norm``, ``min_hinf_norm``
        (``inf`` when a sample is unstable; NaN for ``n = 0``).
    """
    from hinfwalk.lti.norms import hinf_norm_batch

    A_r, B, A_rho, C, K = (np.asarray(x, dtype=float) for x in (A_r, B, A_rho, C, K))
    if n <= 0:
        return {"n": 0, "kappa": kappa, "all_stable": True, "max_hinf_norm": math.nan,
                "min_hinf_norm": math.nan}
    rng = np.random.default_rng(seed)
    F1 = _draw_F(rng, n, unc.M1.shape[1], unc.N1.shape[0], kappa)
    F2 = _draw_F(rng, n, unc.M2.shape[1], unc.N2.shape[0], kappa)
    F3 = _draw_F(rng, n, unc.M3.shape[1], unc.N3.shape[0], kappa)
    Ai = A_r + unc.M1 @ F1 @ unc.N1 + (B + unc.M2 @ F2 @ unc.N2) @ K  # (n, nr, nr)
    Ri = A_rho + unc.M3 @ F3 @ unc.N3
    Ci = np.broadcast_to(C, (n,) + C.shape)
    # inf where A_i is not Hurwitz (max Re eig < -100 eps ||A_i||, after balancing: the
    # stability test of hinf_norm_batch, which also gives the poles it starts from)
    norms, _ = hinf_norm_batch(Ai, Ri, Ci)
    return {
        "n": int(n),
        "kappa": kappa,
        "all_stable": bool(np.all(np.isfinite(norms))),
        "max_hinf_norm": float(norms.max()),
        "min_hinf_norm": float(norms.min()),
    }


def sampled_check(A_r, B, A_rho, C, K, rate: float | None) -> dict[str, Any] | None:
    """The sampled-data check of :mod:`hinfwalk.lti.sampled` at ``rate`` Hz.

    ``None`` when ``rate`` is ``None``.
    """
    if rate is None:
        return None
    from hinfwalk.lti.sampled import sampled_certificate

    try:
        return dict(sampled_certificate(A_r, B, A_rho, C, K, rate))
    except (ArithmeticError, ValueError, np.linalg.LinAlgError) as exc:
        # the continuous certificate stands; say why the sampled one is missing
        return {"rate_hz": float(rate), "error": f"{type(exc).__name__}: {exc}"}
