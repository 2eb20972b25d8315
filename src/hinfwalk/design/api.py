"""``hinfwalk.design(model, method=...)``: the one entry point of the synthesis.

Also :func:`pareto_sweep` (gamma against a gain / torque bound),
:func:`check_stabilizable` (PBH test) and :func:`random_model` (a random
stabilizable stand-in with the flat quadruped's shapes, for tests and benchmarks).
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np

from hinfwalk.design import certificate as cert_mod
from hinfwalk.design.checks import check_stabilizable
from hinfwalk.design.checks import positive as _positive
from hinfwalk.design.spec import Bounds, ClqrOptions, DesignSpec, option_names
from hinfwalk.design.types import Controller
from hinfwalk.errors import InfeasibleError, InputError
from hinfwalk.model.linear import ConstrainedLinearModel, Uncertainty

__all__ = [
    "DEFAULT_ALPHA",
    "DEFAULT_BETA",
    "DEFAULT_DISCRETE_MAX_GAIN",
    "DEFAULT_MAX_COND",
    "METHODS",
    "check_stabilizable",
    "design",
    "pareto_sweep",
    "random_model",
]

METHODS = ("hinf", "robust", "clqr", "observer")
#: The paper's recommendation (Section 5.4).
DEFAULT_BETA = 1e-3
#: Default alpha; see docs/design.md ("Choosing alpha").
DEFAULT_ALPHA = 1.0
#: Default bound on ||K||_2 of the sampled hinf / robust designs (``max_gain=None`` removes
#: it): without it the sampled designs of the flat quadruped have ||K||_2 ~ 4000 and stand
#: on the rigid-contact robot but fall in MuJoCo, whose contacts are compliant (solref
#: 4 ms); see docs/sampled.md.
DEFAULT_DISCRETE_MAX_GAIN = 500.0
#: Default bound on cond(P) of the hinf / robust designs (``max_cond=None`` removes it);
#: see docs/design.md ("Numerics").
DEFAULT_MAX_COND = 1e3


def _as_model(model: Any) -> ConstrainedLinearModel:
    if isinstance(model, ConstrainedLinearModel):
        return model
    if isinstance(model, dict):
        from hinfwalk.model.linear import model_from_dict

        return model_from_dict(model)
    raise InputError(
        f"model must be a ConstrainedLinearModel (see hinfwalk.load_model), got "
        f"{type(model).__name__}"
    )


def design(
    model: ConstrainedLinearModel,
    method: str | None = None,
    *,
    alpha: float | None = None,
    beta: float | None = None,
    solver: str | Sequence[str] | None = None,
    tol: float | None = None,
    max_gain: float | str | None = "auto",
    max_torque: float | Sequence[float] | None = None,
    rate: float | None = 1000.0,
    Q: np.ndarray | None = None,
    R: np.ndarray | None = None,
    discrete: bool | None = None,
    integral: bool = False,
    warm_start: Controller | None = None,
    **options: Any,
) -> Controller:
    """Synthesize a state-feedback gain ``u = K r`` with a certificate.

    With no ``method`` the result is the robust design *for the sampled loop* at ``rate``
    (``discrete=True``): a law that stands at its own rate. Naming a method gives the
    paper's continuous design of that method unless ``discrete=True``.

    Parameters
    ----------
    model
        The constrained linear model (or a ``model.json`` dictionary).
    method
        ``"hinf"`` (problem (14), LMI (13)), ``"robust"`` (problem (21), LMI (15)),
        ``"clqr"`` (LQR on ``(A_r, B)``) or ``"observer"`` (the observer-based
        baseline, :mod:`hinfwalk.design.observer`). ``None`` (default): ``"robust"``
        with ``discrete=True`` (unless ``discrete=False`` is given).
    discrete
        Design for the loop the robot runs (:mod:`hinfwalk.design.discrete`): sampled at
        ``rate`` with zero-order hold and one sample of delay, law
        ``u[k+1] = K r[k] + K_u u[k]`` (``hinf``, ``robust``: LMIs (D6)/(D7); ``clqr``:
        DLQR on that loop). The controller's ``sampling`` holds ``K_u``.
    integral
        Append the integral of the position rows of ``r`` to the sampled law (needs
        ``discrete``); a constant ``rho`` then leaves no steady-state error.
    alpha, beta
        Weights of ``alpha gamma + beta tr(U^T U) - eta`` (defaults
        :data:`DEFAULT_ALPHA`, :data:`DEFAULT_BETA`).
    solver
        ``"native"`` (default: :mod:`hinfwalk.design.backends.native`, with Clarabel
        as fallback when no solver is named), ``"CLARABEL"``, ``"SCS"``,
        ``"CVXOPT"``, ``"MOSEK"`` or a list tried in order (fallback).
    tol
        Solver tolerance (gap and feasibility).
    max_gain
        ``||K||_2 <= max_gain`` (hinf / robust). ``"auto"`` (default): none for the
        continuous designs, :data:`DEFAULT_DISCRETE_MAX_GAIN` for the sampled ones (a
        conditioning guard, not filled); ``None``: none. A number is met: where it binds,
        ``||K||_2 >= gain_fill max_gain`` (option ``gain_fill``, default 0.9; ``None``
        keeps the LMI's bound alone), by an outer bisection on the LMI's bound
        (docs/design.md, "Gain bounds that are met").
    max_torque
        ``|(K r)_i| <= max_torque_i`` over the ellipsoid ``r^T P^-1 r <= 1``; one value or
        one per joint (hinf / robust).
    rate
        Control rate [Hz]: of the sampled design (``discrete``), else of the sampled-data
        check of the continuous gain (zero-order hold, one sample of delay; ``None``
        skips it; a continuous design unstable at its rate gives a warning).
    Q, R
        CLQR weights (default ``2000 I``, ``0.5 I``).
    warm_start
        An earlier continuous ``hinf`` / ``robust`` :class:`Controller` of a problem of
        the same shape (same method, bounds and dimensions; other weights or data, as
        in a sweep): the native solver starts from its stored solution
        (``Controller.native_solution``) instead of its cold start, which reaches the
        same optimum in fewer iterations when the problems are close. A controller that
        holds no native solution (read from controller.json, or solved by a CVXPY
        solver) or a problem of another shape leaves the cold start (the former is noted
        in ``solver.messages``). The CVXPY solvers ignore it.
    **options
        ``max_cond`` (bound on cond(P), default :data:`DEFAULT_MAX_COND`; ``None``
        gives the paper's problem exactly), ``max_pole`` (closed-loop poles in
        ``|lambda| <= max_pole`` rad/s), ``eta_min`` (floor on eta, scaled coordinates),
        ``p_max`` (``P <= p_max I``),
        ``ellipsoid_points`` (states the torque ellipsoid must contain),
        ``objective`` (``"paper"`` or ``"gamma"``), ``margin`` (strict-inequality
        margin, default 1e-8 in scaled coordinates), ``scale`` (default True),
        ``rtol`` (certificate tolerance, default 1e-5), ``robust_samples`` (sampled
        realizations checked for ``"robust"``, default 16), ``min_decay`` (the sampled
        design's decay rate [1/s], LMI (D8); 0.5 with integral action); for
        ``"observer"`` the options of :func:`hinfwalk.design.observer.design_observer`.
        The names are the fields of :mod:`hinfwalk.design.spec`.

    Returns
    -------
    Controller
        With ``certificate.valid`` True.

    Raises
    ------
    InputError, ModelFormatError
        Bad arguments / model.
    NotStabilizableError
        ``(A_r, B)`` is not stabilizable.
    InfeasibleError
        The SDP is infeasible (naming the bound to loosen, if any).
    SolverError, InaccurateSolutionError
        The solver failed, is missing, or was inaccurate.
    CertificateError
        The returned gain failed its certificate.

    Examples
    --------
    >>> from hinfwalk.design.api import random_model
    >>> ctrl = design(random_model(0), "hinf", rate=None)
    >>> ctrl.certificate.valid
    True
    >>> law = design(random_model(0), "hinf", discrete=True, rate=1000.0)
    >>> law.sampling["rate_hz"], law.certificate.extra["discrete"]["spectral_radius"] < 1
    (1000.0, True)
    """
    t0 = time.perf_counter()
    model = _as_model(model)
    if isinstance(max_gain, str):
        if max_gain != "auto":
            raise InputError(f"max_gain must be a number, None or 'auto'; got {max_gain!r}")
        max_gain = DEFAULT_DISCRETE_MAX_GAIN if (discrete or (method is None and discrete is None)
                                                 ) and method != "clqr" else None
        if max_gain is not None:  # a conditioning default, not a target to fill
            options = {"gain_fill": None, **options}
    if method is None:
        method = "robust"
        if discrete is None:
            discrete = True
    discrete = bool(discrete)
    if integral and not discrete:
        raise InputError("integral action is a feature of the sampled law: give discrete=True "
                         "(CLI: --discrete --integral)")
    if not isinstance(method, str) or method not in METHODS:
        raise InputError(f"method must be one of {', '.join(METHODS)}; got {method!r}")
    if rate is not None:
        rate = _positive(rate, "rate")
    if method in ("clqr", "observer"):
        bad = [k for k, v in (("max_gain", max_gain), ("max_torque", max_torque)) if v is not None]
        if method == "clqr":
            bad += [k for k in sorted(option_names("continuous", keyword=False)
                                      & {f.name for f in dataclasses.fields(Bounds)})
                    if k in options]
        if bad:
            raise InputError(
                f"{', '.join(bad)} are options of the 'hinf' and 'robust' designs, not of "
                f"'{method}'"
            )
    warm = None
    warm_note: list[str] = []
    if warm_start is not None:
        if not isinstance(warm_start, Controller):
            raise InputError(f"warm_start must be a Controller (an earlier design) or None; "
                             f"got {type(warm_start).__name__}")
        if discrete or method not in ("hinf", "robust"):
            raise InputError("warm_start is an option of the continuous 'hinf' and 'robust' "
                             "designs (native solver)")
        warm = warm_start.native_solution
        if warm is None:
            warm_note = ["warm start: the given controller holds no native solution "
                         "(read from a file or solved by a CVXPY solver); cold start"]
    check_stabilizable(model.A_r, model.B)

    if discrete:
        ctrl = _design_discrete(model, method, rate=rate, alpha=alpha, beta=beta, solver=solver,
                                tol=tol, max_gain=max_gain, max_torque=max_torque, Q=Q, R=R,
                                integral=integral, options=options)
        solver_info = dataclasses.replace(ctrl.solver, wall_time_s=time.perf_counter() - t0)
        return dataclasses.replace(ctrl, solver=solver_info)

    if method == "clqr":
        from hinfwalk.design.clqr import design_clqr

        ctrl = design_clqr(model, Q=Q, R=R, **ClqrOptions.from_options(**options).keywords())
    elif method == "observer":
        try:
            from hinfwalk.design.observer import design_observer
        except ImportError as exc:
            raise InputError(
                f"method 'observer' is not available in this installation ({exc})"
            ) from None
        a = DEFAULT_ALPHA if alpha is None else _positive(alpha, "alpha")
        b = DEFAULT_BETA if beta is None else _positive(beta, "beta", allow_zero=True)
        if tol is not None:
            options["tol"] = tol
        if Q is not None or R is not None:
            raise InputError("Q and R are weights of method 'clqr'")
        ctrl = design_observer(model, alpha=a, beta=b, solver=solver, **options)
    else:
        if Q is not None or R is not None:
            raise InputError("Q and R are weights of method 'clqr'")
        known = option_names("continuous", keyword=False)
        unknown = set(options) - known
        if unknown:
            raise InputError(
                f"unknown option(s) {', '.join(sorted(unknown))}; known: {', '.join(sorted(known))}"
            )
        spec = DesignSpec.from_options(
            robust=method == "robust", alpha=DEFAULT_ALPHA if alpha is None else alpha,
            beta=DEFAULT_BETA if beta is None else beta, solver=solver, tol=tol, warm=warm,
            max_gain=max_gain, max_torque=max_torque,
            **{"max_cond": DEFAULT_MAX_COND, **options})
        spec = dataclasses.replace(spec, bounds=spec.bounds.for_model(model.n_active,
                                                                      model.n_input))
        if method == "hinf":
            from hinfwalk.design.continuous.design import design_hinf

            ctrl = design_hinf(model, spec)
        else:
            from hinfwalk.design.continuous.design import design_robust

            ctrl = design_robust(model, spec)

    if method != "observer" and rate is not None:
        sampled = cert_mod.sampled_check(model.A_r, model.B, model.A_rho, model.C, ctrl.K, rate)
        if sampled is not None:
            cert = dataclasses.replace(
                ctrl.certificate, extra={**ctrl.certificate.extra, "sampled": sampled}
            )
            ctrl = dataclasses.replace(ctrl, certificate=cert)
            if not sampled.get("stable", True):
                sr = sampled.get("spectral_radius", math.nan)
                dm = sampled.get("delay_margin_s")
                dm = math.nan if dm is None else dm
                dm_text = "" if math.isnan(dm) else f", delay margin {dm:.3g} s"
                msg = (
                    f"{method} design is NOT stable when sampled at {rate:g} Hz (zero-order "
                    f"hold, one sample of delay; spectral radius {sr:.4g}{dm_text}): bound "
                    f"the closed-loop poles (max_pole, e.g. {0.2 * rate:.3g} rad/s) or the "
                    f"gain (max_gain), or raise the rate"
                )
                warnings.warn(msg, stacklevel=2)
    solver_info = dataclasses.replace(ctrl.solver, wall_time_s=time.perf_counter() - t0,
                                      messages=[*ctrl.solver.messages, *warm_note])
    opts = dict(ctrl.options)
    if rate is not None:
        opts["rate"] = rate
    return dataclasses.replace(ctrl, solver=solver_info, options=opts)


def _design_discrete(model, method: str, *, rate, alpha, beta, solver, tol, max_gain, max_torque,
                     Q, R, integral: bool, options: dict[str, Any]) -> Controller:
    """The ``discrete=True`` branch of :func:`design`."""
    if rate is None:
        raise InputError("discrete=True needs the control rate (rate=..., in Hz)")
    if method == "observer":
        raise InputError(
            "the observer-based design has no sampled-loop synthesis here: design it "
            "continuous (discrete=False) and run it at the rate in 'hinfwalk simulate', whose "
            "engines discretize its observer exactly for the held input, with the same delay"
        )
    if max_gain is not None and method == "clqr":
        raise InputError("max_gain is an option of the 'hinf' and 'robust' designs, not of 'clqr'")
    if method == "clqr":
        from hinfwalk.design.clqr import design_dlqr

        opts = ClqrOptions.from_options(sampled=True, **options)
        return design_dlqr(model, rate=rate, Q=Q, R=R, integral=integral,
                           **opts.keywords(sampled=True))
    if Q is not None or R is not None:
        raise InputError("Q and R are weights of method 'clqr'")
    known = option_names("sampled", keyword=False)
    unknown = set(options) - known
    if unknown:
        raise InputError(
            f"unknown option(s) {', '.join(sorted(unknown))} for the sampled design; known: "
            f"{', '.join(sorted(known))}"
        )
    spec = DesignSpec.from_options(
        sampled=True, robust=method == "robust", rate=rate, integral=integral,
        alpha=DEFAULT_ALPHA if alpha is None else alpha,
        beta=DEFAULT_BETA if beta is None else beta, solver=solver, tol=tol,
        max_gain=max_gain, max_torque=max_torque, **{"max_cond": DEFAULT_MAX_COND, **options})
    spec = dataclasses.replace(spec, bounds=spec.bounds.for_model(model.n_active, model.n_input))
    from hinfwalk.design.sampled.design import design_sampled

    return design_sampled(model, method, spec)


def _steady_state(A_cl: np.ndarray, A_rho: np.ndarray, rho: np.ndarray) -> float:
    """``||r(inf)|| = ||(A_r + B K)^-1 A_rho rho||`` for constant rho."""
    return float(np.linalg.norm(np.linalg.solve(A_cl, A_rho @ rho)))


def default_rho(model: ConstrainedLinearModel) -> np.ndarray:
    """The static offset of the steady-state error: ``model.extra['rho']`` if present,
    else ``0.412 * ones(s) / sqrt(s)`` (the paper's ``||rho|| = 0.412``)."""
    if "rho" in model.extra:
        return np.asarray(model.extra["rho"], dtype=float).reshape(-1)
    s = model.n_static
    return 0.412 * np.ones(s) / math.sqrt(s)


def pareto_sweep(
    model: ConstrainedLinearModel,
    method: str = "robust",
    *,
    max_gains: Sequence[float] | None = None,
    max_torques: Sequence[float] | None = None,
    rho: np.ndarray | None = None,
    **design_kw: Any,
) -> list[dict[str, Any]]:
    """The trade-off between attenuation and effort (a Pareto front).

    For each bound (``max_gains`` and/or ``max_torques``, each value a separate
    design) returns a dict with ``bound`` (``"max_gain"`` / ``"max_torque"``),
    ``value``, ``feasible``, and when feasible ``gamma``, ``hinf_norm`` (exact),
    ``gain_norm_2``, ``worst_torque`` (max over joints) and ``steady_state_error``
    ``||(A_r + B K)^-1 A_rho rho||`` (``rho`` default :func:`default_rho`), ``K``.
    Infeasible bounds are reported, not raised.
    """
    model = _as_model(model)
    rho = default_rho(model) if rho is None else np.asarray(rho, dtype=float).reshape(-1)
    if rho.shape != (model.n_static,):
        raise InputError(f"rho must have {model.n_static} entries, got {rho.size}")
    design_kw.setdefault("rate", None)
    runs: list[tuple[str, float]] = [("max_gain", float(g)) for g in (max_gains or [])]
    runs += [("max_torque", float(t)) for t in (max_torques or [])]
    if not runs:
        raise InputError("give max_gains and/or max_torques to sweep")
    out = []
    from hinfwalk._progress import track

    for key, val in track(runs, desc="Pareto sweep", unit="design"):
        row: dict[str, Any] = {"bound": key, "value": val}
        try:
            ctrl = design(model, method, **{key: val}, **design_kw)
        except InfeasibleError as exc:
            row.update(feasible=False, message=str(exc))
            out.append(row)
            continue
        c = ctrl.certificate
        row.update(
            feasible=True,
            gamma=ctrl.gamma,
            hinf_norm=c.hinf_norm,
            gain_norm_2=c.extra.get("gain_norm_2"),
            worst_torque=max(c.extra.get("worst_torque", [math.nan])),
            steady_state_error=_steady_state(ctrl.closed_loop.A, model.A_rho, rho),
            K=ctrl.K,
        )
        out.append(row)
    return out


def random_model(
    seed: int = 0,
    n_dof: int = 3,
    m: int = 4,
    s: int = 8,
    *,
    with_uncertainty: bool = True,
    unstable: bool = True,
) -> ConstrainedLinearModel:
    """A random stabilizable model shaped like the flat quadruped (n = 2 n_dof).

    Mechanical structure ``r = [v; q]``: ``v' = D v + G q + B1 u + R1 rho``,
    ``q' = v``, in a random orthonormal basis; ``B1`` (n_dof x m) has full row rank
    (so the pair is controllable), ``G`` has an unstable (gravity-like) part when
    ``unstable``. Uncertainty blocks have the paper's shapes (M1 n x 3, N1 3 x n,
    M2 n x 2, N2 2 x m, M3 n x 3, N3 3 x s) and magnitudes (M ~ 1e-3, N ~ 0.5).
    """
    rng = np.random.default_rng(seed)
    k = n_dof
    n = 2 * k
    G = rng.normal(size=(k, k)) * 10
    G = (G + G.T) / 2 + (15.0 if unstable else -15.0) * np.eye(k) / 2
    D = -0.5 * np.eye(k) + 0.2 * rng.normal(size=(k, k))
    A = np.block([[D, G], [np.eye(k), np.zeros((k, k))]])
    B1 = rng.normal(size=(k, m)) * 3
    Bx = np.vstack([B1, np.zeros((k, m))])
    Rx = np.vstack([rng.normal(size=(k, s)) * 10, np.zeros((k, s))])
    Qb, _ = np.linalg.qr(rng.normal(size=(n, n)))
    A_r, B, A_rho = Qb.T @ A @ Qb, Qb.T @ Bx, Qb.T @ Rx
    unc = None
    if with_uncertainty:
        unc = Uncertainty(
            M1=1e-3 * rng.normal(size=(n, 3)), N1=0.5 * rng.normal(size=(3, n)),
            M2=1e-3 * rng.normal(size=(n, 2)), N2=0.5 * rng.normal(size=(2, m)),
            M3=1e-3 * rng.normal(size=(n, 3)), N3=0.5 * rng.normal(size=(3, s)),
        )
    return ConstrainedLinearModel(
        name=f"random-{seed}", A_r=A_r, B=B, A_rho=A_rho, C=np.eye(n), uncertainty=unc,
        parameters={"random_seed": seed},
    )


def random_plant(seed: int = 0, n: int | None = None, m: int | None = None,
                 s: int | None = None) -> ConstrainedLinearModel:
    """A random stabilizable plant of any shape (states ``n`` 2..10, inputs ``m`` 1..5,
    static inputs ``s`` 1..5 drawn from ``seed`` where not given).

    ``A_r`` has normal entries shifted so that one to two eigenvalues are unstable,
    ``B`` and ``A_rho`` normal entries, ``C = I``; uncertainty blocks of the paper's
    shapes (M ~ 1e-3, N ~ 0.5). Drawn again (same stream) until ``(A_r, B)`` is
    stabilizable.
    """
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 11)) if n is None else int(n)
    m = int(rng.integers(1, 6)) if m is None else int(m)
    s = int(rng.integers(1, 6)) if s is None else int(s)
    for _ in range(100):
        A = rng.normal(size=(n, n)) / math.sqrt(n)
        ev = np.sort(np.linalg.eigvals(A).real)
        A = A - (ev[-min(2, n)] - 0.5) * np.eye(n)  # the top one or two eigenvalues unstable
        B = rng.normal(size=(n, m))
        try:
            check_stabilizable(A, B)
        except Exception:  # noqa: BLE001 - draw again
            continue
        break
    unc = Uncertainty(
        M1=1e-3 * rng.normal(size=(n, 3)), N1=0.5 * rng.normal(size=(3, n)),
        M2=1e-3 * rng.normal(size=(n, 2)), N2=0.5 * rng.normal(size=(2, m)),
        M3=1e-3 * rng.normal(size=(n, 3)), N3=0.5 * rng.normal(size=(3, s)),
    )
    return ConstrainedLinearModel(
        name=f"random-plant-{seed}", A_r=A, B=B, A_rho=rng.normal(size=(n, s)), C=np.eye(n),
        uncertainty=unc, parameters={"random_seed": seed},
    )


def _stderr(msg: str) -> None:  # used by the CLI
    print(msg, file=sys.stderr)
