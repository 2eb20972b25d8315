"""Time of the a-posteriori certificate of the flat quadruped's robust design: not a test.

Solves the robust design (21) once, then times ``certify_brl`` (every check on the
returned K: stability, the exact H-infinity norm, the LMI margin, the gain checks and
the 16 robust samples) ``--runs`` times, and, in the same run, one exact norm of the
nominal closed loop by the level-set iteration, by the bisection oracle and by Slycot
(python-control ``linfnorm``, SLICOT AB13DD). Prints JSON (medians, ms).

    python benchmarks/bench_certificate.py [--runs 50]

Run it with ``PYTHONPATH`` on two checkouts to compare an older certificate with this
one (the script only calls ``certify_brl`` and ``hinf_norm``, which both have).
"""

from __future__ import annotations

import argparse
import json
import platform
import time
import warnings

import numpy as np


def _median_ms(f, runs: int) -> float:
    f()  # warm-up
    ts = []
    for _ in range(runs):
        t0 = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(ts))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=50)
    args = p.parse_args(argv)

    import control

    from hinfwalk.analysis import norms
    from hinfwalk.design import hinf as H
    from hinfwalk.model.flat_quadruped import flat_quadruped_model

    m = flat_quadruped_model()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sol = H.solve_brl(m.A_r, m.B, m.A_rho, m.C, m.uncertainty, robust=True, alpha=1.0,
                          beta=1e-3, max_cond=1e3)
    Acl = m.A_r + m.B @ sol.K
    D = np.zeros((m.C.shape[0], m.A_rho.shape[1]))
    out = {
        "machine": platform.platform(),
        "model": m.name,
        "runs": args.runs,
        "certify_brl_ms": _median_ms(
            lambda: H.certify_brl(sol, m.A_r, m.B, m.A_rho, m.C, m.uncertainty, robust=True),
            args.runs),
        "hinf_norm_ms": _median_ms(lambda: norms.hinf_norm(Acl, m.A_rho, m.C), args.runs),
        "slycot_linfnorm_ms": _median_ms(
            lambda: control.linfnorm(control.ss(Acl, m.A_rho, m.C, D)), args.runs),
    }
    if hasattr(norms, "hinf_norm_bisection"):
        out["bisection_oracle_ms"] = _median_ms(
            lambda: norms.hinf_norm_bisection(Acl, m.A_rho, m.C), max(5, args.runs // 10))
    _, cert = H.certify_brl(sol, m.A_r, m.B, m.A_rho, m.C, m.uncertainty, robust=True)
    out["hinf_norm"] = float(cert.hinf_norm)
    out["robust_samples_max"] = float(cert.extra["robust_samples"]["max_hinf_norm"])
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
