"""``hinfwalk design --gait G --method robust|hinf|clqr --out DIR``: periodic gains along a gait.

Writes ``DIR/controller.json`` (the usual keys, with ``K`` and the closed loop of the
first knot's phase, plus ``"periodic"`` and ``certificate.periodic``) and ``DIR/gains.npz``
(per knot: ``K`` on the active states, ``K_u`` on the held torque, ``K_rho`` on the
static states (zero unless ``--static-states feedback``), the bases ``N``/``M``
of ``dx = N r + M rho``, and the reference ``t, q, v, u``). The law, one sample late:
``u[k+1] = u_ref[k+1] + K_k r[k] + K_u,k (u[k] - u_ref[k])``.

``--method robust`` (:mod:`hinfwalk.design.periodic_robust`) fits the per-knot uncertainty
to perturbed robots, solves the scaled periodic H-infinity problem and checks the gains on
realizations of the uncertainty (``certificate.periodic.realizations``).
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from hinfwalk import _progress
from hinfwalk._io import dumps, write_atomic
from hinfwalk.design import periodic as per
from hinfwalk.design import periodic_robust as per_rob
from hinfwalk.design.types import Certificate, Controller, SolverInfo, StateSpace
from hinfwalk.errors import CertificateError, InputError
from hinfwalk.gait.linear import linearize_gait
from hinfwalk.gait.reference import load_gait


def _pad(mats: list, rows: int, cols: int) -> np.ndarray:
    out = np.zeros((len(mats), rows, cols))
    for k, m in enumerate(mats):
        out[k, : m.shape[0], : m.shape[1]] = m
    return out


def default_method(method: str | None) -> str:
    """The periodic design's method: ``robust`` when none is given."""
    return "robust" if method is None else method


def run_periodic(args) -> int:
    """Periodic gains along the gait ``args.gait`` (one BLAS thread: the matrices are small)."""
    from threadpoolctl import threadpool_limits

    args.method = default_method(args.method)
    if args.method != "robust":
        per.check_method(args.method)
    with threadpool_limits(limits=1, user_api="blas"):
        return _run(args)


def _run(args) -> int:
    t0 = time.perf_counter()
    g = load_gait(args.gait)
    _progress.say(f"design: linearizing the {g.gait} at {g.knots} knots")
    lin = linearize_gait(g)
    t_lin = time.perf_counter() - t0
    static = getattr(args, "static_states", None) or "exogenous"
    plant = per.periodic_plant(lin, static=static)
    t1 = time.perf_counter()
    robust = None
    if args.method == "robust":
        gamma, K, P, info, robust = _robust(args, g, lin, plant)
    elif args.method == "clqr":
        P, K, sweeps = per.periodic_dlqr(plant)
        info = {"sweeps": sweeps}
        gamma = math.nan
    else:
        margin = getattr(args, "gamma_margin", None)
        margin = per.GAMMA_MARGIN if margin is None else float(margin)
        if not (math.isfinite(margin) and margin >= 0):
            raise InputError(f"--gamma-margin must be >= 0, got {margin}")
        gamma, K, P, info = per.periodic_hinf(plant, progress=_progress.say, margin=margin)
    t_syn = time.perf_counter() - t1
    cert = per.periodic_certificate(plant, K, gamma_hint=None if args.method == "clqr" else gamma)
    if args.method == "clqr":
        gamma = cert["lifted_hinf_norm"]  # as for CLQR at a pose: gamma is the exact norm
    cert["gamma"] = float(gamma)
    if robust is not None:
        cert["young_scalars"] = info["young_scalars"]
        if "gamma_one_scalar" in info:
            cert["gamma_one_scalar"] = float(info["gamma_one_scalar"])
            cert["eps_per_phase"] = info["eps_per_phase"]
    if "gamma_optimal" in info:
        cert["gamma_optimal"] = float(info["gamma_optimal"])
        cert["gamma_margin"] = float(info["gamma_margin"])
    valid = cert["stable"] and (
        cert["lifted_hinf_norm_lower"] <= gamma * (1 + cert["lifted_hinf_norm_rtol"]))
    if robust is not None:
        _progress.say(f"design: checking {robust['count']} realizations of the uncertainty")
        cert["realizations"] = per_rob.check_realizations(plant, robust.pop("unc"), K, gamma,
                                                         count=robust["count"])
        cert["uncertainty"] = robust["info"]
        valid = valid and cert["realizations"]["all_stable"] and \
            cert["realizations"]["all_below_gamma"]
    if not cert["stable"]:
        raise CertificateError(
            f"the periodic {args.method} gains do not stabilize the loop (Floquet radius "
            f"{cert['floquet_radius']:.4g})"
        )
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    N = g.knots
    n = lin.n_active
    nmax, mmax = int(n.max()), int(lin.n_static.max())
    np.savez(
        out / "gains.npz",
        K=_pad([Kk[:, : n[k]] for k, Kk in enumerate(K)], plant.nu, nmax),
        K_u=np.array([Kk[:, n[k]:n[k] + plant.nu] for k, Kk in enumerate(K)]),
        K_rho=_pad([Kk[:, n[k] + plant.nu:] for k, Kk in enumerate(K)], plant.nu, mmax),
        N=_pad(lin.N, lin.N[0].shape[0], nmax), M=_pad(lin.M, lin.M[0].shape[0], mmax),
        n_active=n, n_static=lin.n_static, touchdown=lin.touchdown,
        t=g.t, q=g.q, v=g.v, u=g.u, P0=P[0],
    )
    Phi = per.closed_loop_maps(plant, K)
    mono = per.monodromy(Phi)
    certificate = Certificate(
        max_real_eig=float(math.log(max(cert["floquet_radius"], 1e-300)) / g.period),
        hinf_norm=float(cert["lifted_hinf_norm"]), lmi_margin=math.nan,
        cond_P=float(np.linalg.cond(P[0])), gamma=float(gamma), valid=bool(valid),
        extra={"periodic": cert},
    )
    ctrl = Controller(
        method=args.method, K=K[0][:, : n[0]], gamma=float(gamma), alpha=None, beta=None,
        closed_loop=StateSpace(mono, np.zeros((mono.shape[0], 0)), np.zeros((0, mono.shape[0])),
                               np.zeros((0, 0))),
        certificate=certificate,
        solver=SolverInfo(
            name="periodic Riccati sweeps", status="optimal", solve_time_s=t_syn,
            wall_time_s=time.perf_counter() - t0, iterations=int(info.get("sweeps", 0)),
            n_variables=0, tried=["periodic Riccati sweeps"],
        ),
        model_name=f"{g.robot} {g.gait} (periodic)",
        options={"Q": per.Q_WEIGHT, "R": per.R_WEIGHT, "gait": str(Path(args.gait)),
                 **({"uncertainty_samples": cert["uncertainty"]["samples"],
                     "mass_rel": cert["uncertainty"]["mass_rel"],
                     "length_rel": cert["uncertainty"]["length_rel"],
                     "uncertainty_scale": cert["uncertainty"].get("scale", 1.0),
                     "realizations": cert["realizations"]["count"]} if robust else {}),
                 "static_states": static,
                 "Q_static": per.Q_STATIC if static == "feedback" else None},
        extra={"linearization_s": t_lin, "synthesis": info,
               "closed_loop_is": "the monodromy over one period, from knot 0"},
    )
    data = ctrl.to_dict()
    data["periodic"] = {
        "rate_hz": g.rate, "period_s": g.period, "knots": N, "gains": "gains.npz",
        "gait": str(Path(args.gait).resolve()),
        "law": "u[k+1] = u_ref[k+1] + K_k r[k] + K_u,k (u[k] - u_ref[k]) (+ K_rho,k rho[k] "
               "with --static-states feedback), r = N_k^T dx, rho = stance feet's errors",
        "static_states": static,
    }
    p = write_atomic(out / "controller.json", dumps(data))
    print(
        f"periodic {args.method} along the {g.robot} {g.gait} ({N} knots at {g.rate:g} Hz): "
        f"gamma = {gamma:.5g}, lifted H-inf norm = {cert['lifted_hinf_norm']:.5g}, Floquet "
        f"radius = {cert['floquet_radius']:.4f} (with the static states' update "
        f"{cert['floquet_radius_with_static_states']:.4f}); linearization {t_lin:.2f} s, "
        f"synthesis {t_syn:.2f} s, certificate {cert['certificate_time_s']:.2f} s -> {p}"
    )
    if robust is not None:
        rz = cert["realizations"]
        print(f"  robust: {rz['count']} realizations of the per-knot uncertainty, Floquet "
              f"radius <= {rz['floquet_radius_max']:.4f}, lifted norm below gamma on "
              f"{rz['count'] - rz['exceeding']} ({rz['time_s']:.1f} s); nominal periodic "
              f"H-inf gamma {info['gamma_nominal']:.5g}, Young's scalar {info['eps']:.4g}"
              + (f" (one scalar: gamma {info['gamma_one_scalar']:.5g}; per phase "
                 + ", ".join(f"{e:.4g}" for e in info["eps_per_phase"]) + ")"
                 if "eps_per_phase" in info else ""))
    if robust is not None and not valid:
        raise CertificateError(f"the periodic {args.method} certificate does not hold: see "
                               f"{p} (certificate.periodic)")
    return 0


def _robust(args, g, lin, plant):
    """The robust periodic design: fit, scaled synthesis; the check is done by the caller."""
    samples = getattr(args, "uncertainty_samples", None) or per_rob.SAMPLES
    count = getattr(args, "realizations", None)
    count = 100 if count is None else count
    if samples < 2 or count < 1:
        raise InputError(f"--uncertainty-samples must be >= 2 and --realizations >= 1 (got "
                         f"{samples}, {count})")
    _progress.say("design: nominal periodic H-infinity (the robust gamma's lower bound)")
    gn, _, _, ninfo = per.periodic_hinf(plant, progress=_progress.say)
    _progress.say(f"design: fitting the per-knot uncertainty to {samples} perturbed robots")
    length_rel = getattr(args, "length_rel", None)
    length_rel = per_rob.LENGTH_REL if length_rel is None else float(length_rel)
    if not (math.isfinite(length_rel) and length_rel >= 0):
        raise InputError(f"--length-rel must be >= 0, got {length_rel}")
    unc = per_rob.fit_gait_uncertainty(g, lin, count=samples, length_rel=length_rel,
                                       progress=_progress.say)
    if any(S is None for S in plant.S):  # --static-states feedback: rho is a state
        unc = per_rob.feedback_uncertainty(unc, plant)
    scale = getattr(args, "uncertainty_scale", None)
    if scale is not None:
        if not (math.isfinite(scale) and scale >= 0):
            raise InputError(f"--uncertainty-scale must be >= 0, got {scale}")
        unc = unc.scaled(scale)
    gamma, K, P, info = per_rob.robust_periodic_hinf(
        plant, unc, nominal=(gn, ninfo["gamma_lower"]), progress=_progress.say,
        young_scalars=getattr(args, "young_scalars", None))
    info["nominal_bisection_steps"] = ninfo["bisection_steps"]
    return gamma, K, P, info, {"unc": unc, "info": unc.info, "count": count}
