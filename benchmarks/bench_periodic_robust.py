"""CPU times and figures of the robust periodic H-infinity design along go2's gaits.

For each gait (``--gaits``, default trot and crawl, at ``--rate``, default 1000 Hz) and each
length box (``--length-rel``, default 0.005): the per-knot fit (:func:`fit_gait_uncertainty`,
8 perturbed robots), the scaled synthesis with one Young's scalar over the period and with
one per phase (:func:`robust_periodic_hinf`, ``phases=``), the certificate of the gains on
the nominal plant, their check on ``--realizations`` (default 100) realizations of the
uncertainty, and the nominal H-infinity gains on 20 of them (the negative control). With
``--before REV`` the synthesis of :mod:`hinfwalk.design.periodic_robust` as it was at that
git revision is timed on the same uncertainty (one scalar), with the largest relative
difference of the gains. Times are ``time.process_time`` with one BLAS thread. Prints JSON.

    python benchmarks/bench_periodic_robust.py [--gaits crawl] [--rate 1000]
        [--length-rel 0 0.005] [--before main] [--realizations 100]
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def _old_module(rev: str):
    root = Path(__file__).resolve().parents[1]
    src = subprocess.run(
        ["git", "-C", str(root), "show", f"{rev}:src/hinfwalk/design/periodic_robust.py"],
        check=True, capture_output=True, text=True).stdout
    path = Path(tempfile.mkdtemp()) / "periodic_robust_before.py"
    path.write_text(src)
    spec = importlib.util.spec_from_file_location("periodic_robust_before", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules["periodic_robust_before"] = mod
    spec.loader.exec_module(mod)
    return mod


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rate", type=float, default=1000.0)
    p.add_argument("--gaits", nargs="+", default=["trot", "crawl"])
    p.add_argument("--length-rel", nargs="+", type=float, default=[0.005])
    p.add_argument("--realizations", type=int, default=100)
    p.add_argument("--before", help="git revision whose scaled synthesis is timed as well")
    args = p.parse_args(argv)

    import numpy as np
    from threadpoolctl import threadpool_limits

    from hinfwalk import _progress
    from hinfwalk.design import periodic as per
    from hinfwalk.design import periodic_robust as pr
    from hinfwalk.gait import generate_gait
    from hinfwalk.gait.linear import linearize_gait

    _progress.set_quiet(True)
    old = _old_module(args.before) if args.before else None

    def timed(f, *a, **k):
        t = time.process_time()
        out = f(*a, **k)
        return out, time.process_time() - t

    out = {"rate_hz": args.rate, "cases": {}}
    with threadpool_limits(limits=1, user_api="blas"):
        for name in args.gaits:
            g = generate_gait("go2", name, rate=args.rate)
            lin, t_lin = timed(linearize_gait, g)
            plant = per.periodic_plant(lin)
            (gn, Kn, _, ni), t_nom = timed(per.periodic_hinf, plant)
            phases = pr.gait_phases(lin.contact)
            for lr in args.length_rel:
                r: dict = {"knots": g.knots, "phases": int(phases.max() + 1),
                           "linearize_s": t_lin, "nominal_hinf_s": t_nom, "gamma_nominal": gn}
                unc, r["fit_s"] = timed(pr.fit_gait_uncertainty, g, lin, length_rel=lr)
                r["uncertainty"] = {k: unc.info[k] for k in (
                    "samples", "mass_rel", "length_rel", "rank_max", "uncovered_max")}
                nominal = (gn, ni["gamma_lower"])
                (g1, K1, _, i1), r["synthesis_one_scalar_s"] = timed(
                    pr.robust_periodic_hinf, plant, unc, nominal=nominal, young_scalars="period")
                r["gamma_one_scalar"], r["eps_one_scalar"] = g1, i1["eps"]
                r["game_calls_one_scalar"] = i1["game_calls"]
                if old is not None:
                    (go, Ko, _, _), r["synthesis_one_scalar_before_s"] = timed(
                        old.robust_periodic_hinf, plant, unc, nominal=nominal)
                    r["gamma_before"] = go
                    r["K_rel_before"] = float(max(np.abs(a - b).max() / np.abs(b).max()
                                                  for a, b in zip(K1, Ko, strict=True)))
                (gp, Kp, _, ip), r["synthesis_per_phase_s"] = timed(
                    pr.robust_periodic_hinf, plant, unc, nominal=nominal, young_scalars="phase",
                    phases=phases)
                r["gamma_per_phase"], r["eps_per_phase"] = gp, ip["eps_per_phase"]
                r["phase_search_calls"] = ip["phase_search_calls"]
                r["fit_plus_synthesis_s"] = r["fit_s"] + r["synthesis_per_phase_s"]
                for tag, K, gam in (("one_scalar", K1, g1), ("per_phase", Kp, gp)):
                    c, r[f"certificate_{tag}_s"] = timed(per.periodic_certificate, plant, K,
                                                         gamma_hint=gam)
                    r[f"nominal_plant_norm_{tag}"] = c["lifted_hinf_norm"]
                    r[f"floquet_radius_{tag}"] = c["floquet_radius"]
                rz, r["check_s"] = timed(pr.check_realizations, plant, unc, Kp, gp,
                                         count=args.realizations)
                r["realizations"] = {k: rz[k] for k in (
                    "count", "all_stable", "all_below_gamma", "exceeding", "floquet_radius_max")}
                nz = pr.check_realizations(plant, unc, Kn, gn, count=20)
                r["nominal_gains_exceeding_their_gamma"] = f"{nz['exceeding']} of 20"
                out["cases"][f"{name}/length_rel={lr:g}"] = r
                print(json.dumps({f"{name}/length_rel={lr:g}": r}), flush=True)
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
