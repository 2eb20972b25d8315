"""Before/after CPU times of the periodic designs and certificates, and their agreement.

Loads :mod:`hinfwalk.design.periodic` as it was at a git revision (``--before``, default
``main``) next to the working tree's, and for go2's trot and crawl at ``--rate`` (default
1000 Hz), with the static states exogenous and fed back, times (``time.process_time``, one
BLAS thread) on the same linearization: the periodic DLQR, the certificate of its gains
(bracketed from 1), the periodic H-infinity design (5 % gamma margin, from 1.05 times the
DLQR's norm) and the certificate of its gains (from gamma). Prints per case the times
before and after, their ratios, and the largest relative differences of the gains, of
gamma and of the certified norms; ``K_vs_tight``: both DLQRs against the old recursion
swept to ``tol = 1e-14`` (the floor the default tolerance 1e-10 leaves).

    python benchmarks/bench_walking.py is the pipeline's bench; this one compares revisions:
    python benchmarks/bench_periodic_speed.py [--before main] [--rate 1000] [--gaits trot crawl]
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
    src = subprocess.run(["git", "-C", str(root), "show", f"{rev}:src/hinfwalk/design/periodic.py"],
                         check=True, capture_output=True, text=True).stdout
    path = Path(tempfile.mkdtemp()) / "periodic_before.py"
    path.write_text(src)
    spec = importlib.util.spec_from_file_location("periodic_before", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules["periodic_before"] = mod
    spec.loader.exec_module(mod)
    return mod


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--before", default="main", help="git revision of the 'before' code")
    p.add_argument("--rate", type=float, default=1000.0)
    p.add_argument("--gaits", nargs="+", default=["trot", "crawl"])
    args = p.parse_args(argv)

    import numpy as np
    from threadpoolctl import threadpool_limits

    from hinfwalk import _progress
    from hinfwalk.design import periodic as new
    from hinfwalk.gait import generate_gait
    from hinfwalk.gait.linear import linearize_gait

    _progress.set_quiet(True)
    old = _old_module(args.before)

    def rel(a, b):
        return float(max(np.abs(x - y).max() / np.abs(y).max() for x, y in zip(a, b, strict=True)))

    def timed(f, *a, **k):
        t = time.process_time()
        out = f(*a, **k)
        return out, time.process_time() - t

    out = {"before": args.before, "rate_hz": args.rate, "cases": {}}
    with threadpool_limits(limits=1, user_api="blas"):
        for name in args.gaits:
            lin = linearize_gait(generate_gait("go2", name, rate=args.rate))
            for static in ("exogenous", "feedback"):
                r: dict = {}
                po = old.periodic_plant(lin, static=static)
                pn = new.periodic_plant(lin, static=static)
                (_, Ko, so), r["dlqr_before_s"] = timed(old.periodic_dlqr, po)
                (_, Kn, sn), r["dlqr_after_s"] = timed(new.periodic_dlqr, pn)
                r["dlqr_sweeps"] = [so, sn]
                _, Kt, _ = old.periodic_dlqr(po, tol=1e-14, max_sweeps=4000)
                r["K_rel"] = rel(Kn, Ko)
                r["K_vs_tight"] = [rel(Ko, Kt), rel(Kn, Kt)]
                co, r["cert_before_s"] = timed(old.periodic_certificate, po, Ko)
                cn, r["cert_after_s"] = timed(new.periodic_certificate, pn, Ko)
                r["norm"] = [co["lifted_hinf_norm"], cn["lifted_hinf_norm"]]
                r["radius"] = [co["floquet_radius"], cn["floquet_radius"]]
                gmax = 1.05 * co["lifted_hinf_norm"]
                (go, Kho, _, _), r["hinf_before_s"] = timed(old.periodic_hinf, po, gamma_max=gmax,
                                                            margin=0.05)
                (gn, Khn, _, _), r["hinf_after_s"] = timed(new.periodic_hinf, pn, gamma_max=gmax,
                                                           margin=0.05)
                r["gamma"] = [go, gn]
                r["Kh_rel"] = rel(Khn, Kho)
                co, r["hcert_before_s"] = timed(old.periodic_certificate, po, Kho, gamma_hint=go)
                cn, r["hcert_after_s"] = timed(new.periodic_certificate, pn, Kho, gamma_hint=go)
                r["hnorm"] = [co["lifted_hinf_norm"], cn["lifted_hinf_norm"]]
                for k in ("dlqr", "cert", "hinf", "hcert"):
                    r[f"{k}_speedup"] = r[f"{k}_before_s"] / r[f"{k}_after_s"]
                out["cases"][f"{name}/{static}"] = r
                print(json.dumps({f"{name}/{static}": r}), flush=True)
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
