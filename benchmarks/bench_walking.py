"""Times of the walking pipeline on go2: gait, linearization, periodic syntheses, certificate.

For each gait (trot and crawl at ``--rate``, default 1000 Hz): the reference gait
(:func:`hinfwalk.gait.generate_gait`), its linearization along the period
(:func:`hinfwalk.gait.linear.linearize_gait`), the periodic DLQR and the periodic
H-infinity synthesis (:mod:`hinfwalk.design.periodic`) and the certificate of each
(Floquet radius, lifted H-infinity norm), with the static states exogenous and fed
back (``static="feedback"``); the robust periodic design
(:mod:`hinfwalk.design.periodic_robust`: the per-knot fit, the scaled synthesis, and the
check of the robust and of the nominal H-infinity gains on realizations of the
uncertainty). One BLAS thread (the matrices are small).
Prints JSON (seconds, and the figures each step measured; the robust design's times
also as process CPU time, ``*_cpu_s``, which a loaded machine inflates less).

    python benchmarks/bench_walking.py [--rate 1000] [--gaits trot crawl] [--no-robust]
"""

from __future__ import annotations

import argparse
import json
import platform
import time


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rate", type=float, default=1000.0)
    p.add_argument("--gaits", nargs="+", default=["trot", "crawl"])
    p.add_argument("--realizations", type=int, default=0,
                   help="mass/inertia realizations (+-2 %%) on which to check the H-inf gains")
    p.add_argument("--no-robust", action="store_true", help="skip the robust periodic design")
    p.add_argument("--robust-realizations", type=int, default=20,
                   help="realizations of the per-knot uncertainty checked (default 20)")
    args = p.parse_args(argv)

    from threadpoolctl import threadpool_limits

    from hinfwalk import _progress
    from hinfwalk.design import periodic as per
    from hinfwalk.design import periodic_robust as per_rob
    from hinfwalk.gait import generate_gait
    from hinfwalk.gait.linear import linearize_gait, perturbed_robot
    from hinfwalk.gait.reference import gait_robot

    _progress.set_quiet(True)
    out = {"machine": platform.processor() or platform.machine(), "rate_hz": args.rate,
           "gaits": {}}
    with threadpool_limits(limits=1, user_api="blas"):
        for name in args.gaits:
            r: dict = {}
            t = time.perf_counter()
            g = generate_gait("go2", name, rate=args.rate)
            r["gait_s"] = time.perf_counter() - t
            r["knots"] = g.knots
            r["gait_check"] = {k: g.info["check"][k] for k in (
                "dynamics_residual", "stance_velocity", "cone_ratio", "torque_ratio",
                "periodicity")}
            t = time.perf_counter()
            lin = linearize_gait(g)
            r["linearization_s"] = time.perf_counter() - t
            r["active_states"] = sorted({int(n) for n in lin.n_active})
            plant = per.periodic_plant(lin)
            t = time.perf_counter()
            _, K, sweeps = per.periodic_dlqr(plant)
            r["dlqr_s"] = time.perf_counter() - t
            r["dlqr_sweeps"] = sweeps
            c = per.periodic_certificate(plant, K)
            r["dlqr_certificate_s"] = c["certificate_time_s"]
            r["dlqr_floquet_radius"] = c["floquet_radius"]
            r["dlqr_floquet_radius_with_static_states"] = c["floquet_radius_with_static_states"]
            r["dlqr_lifted_hinf_norm"] = c["lifted_hinf_norm"]
            t = time.perf_counter()
            gamma, Kh, _, info = per.periodic_hinf(
                plant, gamma_max=1.05 * c["lifted_hinf_norm"])
            r["hinf_s"] = time.perf_counter() - t
            r["hinf_gamma"] = gamma
            r["hinf_bisection_steps"] = info["bisection_steps"]
            c = per.periodic_certificate(plant, Kh, gamma_hint=gamma)
            r["hinf_certificate_s"] = c["certificate_time_s"]
            r["hinf_floquet_radius"] = c["floquet_radius"]
            r["hinf_floquet_radius_with_static_states"] = c["floquet_radius_with_static_states"]
            r["hinf_lifted_hinf_norm"] = c["lifted_hinf_norm"]
            if args.realizations:
                import numpy as np

                robot, _ = gait_robot("go2")
                rng = np.random.default_rng(0)
                rr, nn = [], []
                t = time.perf_counter()
                for _ in range(args.realizations):
                    pr = per.periodic_plant(linearize_gait(g, perturbed_robot(robot, 0.02, rng)))
                    cr = per.periodic_certificate(pr, Kh, gamma_hint=gamma)
                    rr.append(cr["floquet_radius"])
                    nn.append(cr["lifted_hinf_norm"])
                r["realizations"] = {
                    "count": args.realizations, "mass_rel": 0.02,
                    "hinf_floquet_radius_max": max(rr), "hinf_lifted_norm_max": max(nn),
                    "hinf_lifted_norm_min": min(nn), "gamma": gamma,
                    "time_s": time.perf_counter() - t,
                }
            if not args.no_robust:
                t, tc = time.perf_counter(), time.process_time()
                unc = per_rob.fit_gait_uncertainty(g, lin)
                r["robust_fit_s"] = time.perf_counter() - t
                r["robust_fit_cpu_s"] = time.process_time() - tc
                r["robust_uncertainty"] = {k: unc.info[k] for k in (
                    "samples", "mass_rel", "rank_max", "uncovered_max",
                    "sample_linearization_s", "fit_s")}
                t, tc = time.perf_counter(), time.process_time()
                gr, Kr, _, rinfo = per_rob.robust_periodic_hinf(
                    plant, unc, nominal=(gamma, info["gamma_lower"]))
                r["robust_s"] = time.perf_counter() - t
                r["robust_cpu_s"] = time.process_time() - tc
                r["robust_gamma"] = gr
                r["robust_eps"] = rinfo["eps"]
                r["robust_game_calls"] = rinfo["game_calls"]
                c = per.periodic_certificate(plant, Kr, gamma_hint=gr)
                r["robust_certificate_s"] = c["certificate_time_s"]
                r["robust_floquet_radius"] = c["floquet_radius"]
                r["robust_lifted_hinf_norm"] = c["lifted_hinf_norm"]
                n = args.robust_realizations
                r["robust_realizations"] = per_rob.check_realizations(plant, unc, Kr, gr,
                                                                      count=n, norms=3)
                r["nominal_hinf_on_realizations"] = per_rob.check_realizations(
                    plant, unc, Kh, gamma, count=n, norms=3)
                r["robust_physical"] = per_rob.check_physical(g, Kr, gr, count=2)
                r["robust_total_s"] = r["robust_fit_s"] + r["robust_s"]
                r["robust_total_cpu_s"] = r["robust_fit_cpu_s"] + r["robust_cpu_s"]
            fp = per.periodic_plant(lin, static="feedback")
            t = time.perf_counter()
            _, Kf, sweeps = per.periodic_dlqr(fp)
            r["feedback_dlqr_s"] = time.perf_counter() - t
            c = per.periodic_certificate(fp, Kf)
            r["feedback_dlqr_floquet_radius"] = c["floquet_radius"]
            r["feedback_dlqr_lifted_hinf_norm"] = c["lifted_hinf_norm"]
            t = time.perf_counter()
            gamma, Kf, _, _ = per.periodic_hinf(fp, gamma_max=1.05 * c["lifted_hinf_norm"])
            r["feedback_hinf_s"] = time.perf_counter() - t
            c = per.periodic_certificate(fp, Kf, gamma_hint=gamma)
            r["feedback_hinf_gamma"] = gamma
            r["feedback_hinf_certificate_s"] = c["certificate_time_s"]
            r["feedback_hinf_floquet_radius"] = c["floquet_radius"]
            r["feedback_hinf_lifted_hinf_norm"] = c["lifted_hinf_norm"]
            out["gaits"][name] = r
            print(json.dumps({name: r}), flush=True)
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
