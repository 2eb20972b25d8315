"""Timing of the syntheses, native solver and CVXPY + Clarabel side by side: not a test.

Rows (model, method, options): the flat quadruped (hinf, robust, robust with
``max_gain=500``), go2, talos and talos-full (hinf and robust), and the observer-based
design on the flat quadruped and go2. For each row and each
solver (``native`` and ``CLARABEL`` through CVXPY, the same problem description),
``--runs`` designs after one warm-up, each cell in a fresh subprocess (so that its peak
resident size is its own): the median and spread of the wall time of
``hinfwalk.design`` end to end (certificate included, ``rate=None``), of the solver's
own time, the iterations, the peak RSS, gamma, the objective, the certificate's
validity; per row the ratio native / Clarabel of the medians; then each target of the
solver (:data:`TARGETS`) the run measured: met or by what factor it is missed, with the
iterations, time per iteration and solver share that explain it. JSON on stdout
(``--out FILE`` writes it too).

    python benchmarks/bench_design.py [--runs 5] [--budget 120] [--rows fq-hinf go2-robust]
                                      [--solvers native CLARABEL] [--out bench.json]

``--budget`` caps the seconds of one cell (warm-up included); a cell over it is killed
and reported with ``"timed_out": true``. The observer rows compare different designs
where Clarabel fails grid points the native solver solves (their gamma differ);
``bench_observer.py`` compares the two on the same grid points. CLQR keeps its timing in
``bench_scaling.py``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time

ROWS: dict[str, tuple[str, str, dict]] = {
    "fq-hinf": ("flat-quadruped", "hinf", {}),
    "fq-robust": ("flat-quadruped", "robust", {}),
    "fq-robust-max_gain": ("flat-quadruped", "robust", {"max_gain": 500.0}),
    "go2-hinf": ("go2", "hinf", {}),
    "go2-robust": ("go2", "robust", {}),
    "talos-hinf": ("talos", "hinf", {}),
    "talos-robust": ("talos", "robust", {}),
    "talos-full-hinf": ("talos-full", "hinf", {}),
    "talos-full-robust": ("talos-full", "robust", {}),
    "fq-observer": ("flat-quadruped", "observer", {}),
    "go2-observer": ("go2", "observer", {}),
}

#: The targets of the native solver (median wall or solver time, s; ratio; MB), checked
#: against whatever rows a run measured: (name, row, quantity, bound, kind).
TARGETS: list[tuple[str, str, str, float, str]] = [
    ("flat quadruped hinf: native solve <= 1 ms", "fq-hinf", "solve", 1e-3, "max"),
    ("flat quadruped robust: native solve <= 1 ms", "fq-robust", "solve", 1e-3, "max"),
    ("flat quadruped hinf: design end to end <= 5 ms", "fq-hinf", "wall", 5e-3, "max"),
    ("flat quadruped robust: design end to end <= 5 ms", "fq-robust", "wall", 5e-3, "max"),
    ("flat quadruped hinf: >= 30x faster than CVXPY + Clarabel", "fq-hinf", "speedup",
     30.0, "min"),
    ("flat quadruped robust: >= 30x faster than CVXPY + Clarabel", "fq-robust", "speedup",
     30.0, "min"),
    ("go2 robust: design end to end <= 30 ms", "go2-robust", "wall", 30e-3, "max"),
    ("go2 observer-based design <= 0.5 s", "go2-observer", "wall", 0.5, "max"),
    ("talos-full hinf <= 5 s", "talos-full-hinf", "wall", 5.0, "max"),
    ("talos-full robust <= 5 s", "talos-full-robust", "wall", 5.0, "max"),
    ("talos-full hinf: peak RSS <= 1 GB", "talos-full-hinf", "rss", 1024.0, "max"),
    ("talos-full robust: peak RSS <= 1 GB", "talos-full-robust", "rss", 1024.0, "max"),
]


def _why(nat: dict, qty: str, bound: float) -> str | None:
    """Where a missed target's time goes, from the cell's ``native_detail``: for the
    compiled iteration its dense LAPACK floor (:func:`_lapack_floor`) against the time
    per iteration; for the numpy loop the seconds factoring and forming the Schur
    complement."""
    det = nat.get("native_detail")
    if not det or qty == "rss":
        return None
    it = max(det["iterations"], 1)
    per = det["solve_time_s"] / it
    ns = nat.get("n_solves") or 1
    pre = ""
    if ns > 1:  # (the observer's grid: the last SDP's iteration stands for all)
        pre = (f"{ns} SDPs, {1e3 * nat['solve_time_s']['median']:.3g} ms of solver time "
               f"in all; in the last one ")
    if det["engine"] == "compiled":
        fl = det.get("lapack_floor_s_per_iteration")
        if fl is None:
            return None
        text = pre + (f"an iteration (N = {det['N']}, cones {det['cones']}) takes "
                f"{1e3 * per:.3g} ms, of which its dense LAPACK calls alone "
                f"{1e3 * fl:.3g} ms; {it} iterations of those calls alone take "
                f"{1e3 * fl * it:.3g} ms" + (f" ({ns} SDPs: ~{1e3 * fl * it * ns:.3g} ms)"
                                              if ns > 1 else ""))
        # (over a bound of wall time only for one SDP: the observer's run in two threads)
        if (qty == "solve" or (qty == "wall" and ns == 1)) and fl * it * ns > bound:
            text += " (over the bound: the target needs fewer or cheaper iterations " \
                    "than this interior-point method's)"
        else:
            text += (f"; the rest ({1e3 * (per - fl):.3g} ms per iteration) is the Schur "
                     "complement's formation and the operators of the compiled loop")
        return text
    rest = det["solve_time_s"] - det["factor_time_s"] - det["schur_time_s"]
    return pre + (f"{it} iterations (N = {det['N']}, cones {det['cones']}): factoring the "
            f"Schur complement {det['factor_time_s']:.3g} s ({det['single_iterations']} "
            f"iterations in single precision), forming it {det['schur_time_s']:.3g} s, "
            f"the rest of the iterations {rest:.3g} s")


def _targets(results: list[dict]) -> list[dict]:
    """Each target the run measured: the value, met or not, by what factor, and the
    measured split that explains it (iterations x time per iteration, solver share)."""
    rows = {r["row"]: r for r in results}
    out = []
    for name, row, qty, bound, kind in TARGETS:
        nat = rows.get(row, {}).get("cells", {}).get("native", {})
        if "wall_time_s" not in nat:
            continue
        wall, solve = nat["wall_time_s"]["median"], nat["solve_time_s"]["median"]
        it, ns = nat.get("iterations") or 0, nat.get("n_solves") or 1
        split = (f"{it} iterations x {1e3 * solve / max(it, 1):.3g} ms per iteration "
                 if ns == 1 else f"{ns} SDPs (the chosen one {it} iterations) ") + (
                 f"(solver {1e3 * solve:.3g} ms of {1e3 * wall:.3g} ms end to end)")
        if qty == "speedup":
            cla = rows[row]["cells"].get("CLARABEL", {})
            if "wall_time_s" not in cla:
                continue
            value = cla["wall_time_s"]["median"] / wall
            split += f"; CVXPY + Clarabel {1e3 * cla['wall_time_s']['median']:.3g} ms"
        else:
            value = {"solve": solve, "wall": wall, "rss": nat.get("peak_rss_mb")}[qty]
        met = value <= bound if kind == "max" else value >= bound
        factor = value / bound if kind == "max" else bound / value
        out.append({"target": name, "value": value, "bound": bound, "met": bool(met),
                    "factor_over": None if met else factor, "measured": split,
                    "why": None if met else _why(nat, qty, bound)})
    for r in results:  # the same optimum wherever both solve (not the observer rows:
        # there Clarabel fails grid points and the designs differ)
        if "objective_rel_diff" not in r:
            continue
        cells = r["cells"]
        valid = all(cells[k].get("valid") for k in ("native", "CLARABEL"))
        met = r["objective_rel_diff"] <= 1e-6 and r["gamma_rel_diff"] <= 1e-5 and valid
        n_cla = cells["CLARABEL"].get("n_solves") or 1
        why = None
        if not met and n_cla > 1:
            why = ("Clarabel's first solve failed; its value is the rescaled retry's "
                   f"({n_cla} solves), the optimum of the problem with its strict-inequality "
                   "margins rescaled (docs/solver.md, Benchmark: another solver decides)")
        elif not met:
            why = "the two optima differ: see the residuals of both solvers"
        out.append({"target": f"{r['row']}: same optimum as CVXPY + Clarabel (objective "
                              "1e-6, gamma 1e-5 relative, both certificates valid)",
                    "value": r["objective_rel_diff"], "bound": 1e-6, "met": bool(met),
                    "factor_over": None if met else r["objective_rel_diff"] / 1e-6,
                    "measured": f"objective {r['objective_rel_diff']:.2g}, gamma "
                                f"{r['gamma_rel_diff']:.2g} relative; certificates "
                                f"{'valid' if valid else 'NOT all valid'}; Clarabel "
                                f"{cells['CLARABEL'].get('n_solves')} solve(s)",
                    "why": why})
    return out


def _lapack_floor(sizes: list[int], N: int, reps: int = 200) -> float | None:
    """Seconds per iteration of the dense LAPACK calls the compiled iteration makes on
    cones of these sizes and a Schur complement of order ``N``, timed in a compiled loop
    of the same calls (the kernel's own wrappers): per cone two Cholesky factorizations
    and an SVD (NT scaling) and six Cholesky tests of positive definiteness (two step
    lengths, the back-off test), then the factorization of the Schur complement and
    three solves with it. The floor of an iteration that does nothing else; None
    without numba."""
    import numpy as np

    from hinfwalk.design.backends import native_jit as nj

    if not nj.AVAILABLE:
        return None
    import numba

    @numba.njit(cache=False)
    def work(mats, M, v, reps):  # pragma: no cover - compiled
        acc = 0.0
        for _ in range(reps):
            for S in mats:
                L1 = np.linalg.cholesky(S)
                L2 = np.linalg.cholesky(S)
                sv = np.linalg.svd(L1.T @ L2)[1]
                acc += sv[0]
                for _k in range(6):
                    T = S.copy()
                    acc += nj._potrf_lower(T)
            Lc = M.copy()
            nj._potrf_lower(Lc)
            for _k in range(3):
                acc += nj._chol_solve(Lc, v)[0]
        return acc

    rng = np.random.default_rng(0)

    def spd(d):
        G = rng.standard_normal((d, d))
        return G @ G.T + d * np.eye(d)

    mats = numba.typed.List([spd(d) for d in sizes])
    M, v = spd(N), rng.standard_normal(N)
    work(mats, M, v, 1)  # compile
    t0 = time.perf_counter()
    work(mats, M, v, reps)
    return (time.perf_counter() - t0) / reps


#: The machine-speed probe timed before and after the designs of a cell (:func:`_calibrate`).
CALIBRATION = "best of 3 of 20 x (Cholesky of a 200 x 200 matrix + SVD of a 60 x 60 one)"


def _calibrate() -> float:
    """Seconds of a fixed dense workload (:data:`CALIBRATION`), timed before a cell's
    designs and after them: the machine's speed at the time of the cell. On a shared
    machine whose speed comes and goes by phases of tens of seconds, a cell whose
    calibration is well above the others' ran in a slow phase."""
    import numpy as np

    rng = np.random.default_rng(0)
    G = rng.standard_normal((200, 200))
    S = G @ G.T + 200 * np.eye(200)
    B = rng.standard_normal((60, 60))
    best = float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        for _ in range(20):
            np.linalg.cholesky(S)
            np.linalg.svd(B)
        best = min(best, time.perf_counter() - t0)
    return best


def _model(name: str):
    if name == "flat-quadruped":
        from hinfwalk.model.flat_quadruped import flat_quadruped_model

        return flat_quadruped_model()
    from hinfwalk.model.robots import builtin_model

    return builtin_model(name)


def _cell(row: str, solver: str, runs: int, budget: float) -> dict:
    """Run one (row, solver) cell in this process; returns its measurements."""
    import resource
    import warnings

    import numpy as np

    from hinfwalk.design.api import design

    model_name, method, opts = ROWS[row]
    t_start = time.perf_counter()
    model = _model(model_name)
    out: dict = {"row": row, "model": model_name, "method": method, "options": opts,
                 "solver": solver, "n_active": model.n_active, "n_input": model.n_input,
                 "n_static": model.n_static}
    walls, solves, iters, calib = [], [], [], []
    ctrl = None
    seen: dict = {}  # the native solver's last problem and result (where its time goes)
    if solver == "native":
        from hinfwalk.design.backends import native

        real = native.solve

        def spy(pb, **kw):
            res = real(pb, **kw)
            seen["pb"], seen["res"] = pb, res
            return res

        native.solve = spy
    from hinfwalk.design.backends import native as _native

    # the compiled iteration loaded (or compiled) in the foreground: a design never waits
    # for the compile, it runs the numpy loop until the kernel is cached, which would mix
    # the two engines in one cell's timings
    _native.warm_up()
    calib.append(_calibrate())  # (before the cell's designs and after them, not between)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            ctrl = design(model, method, solver=solver, rate=None, **opts)  # warm-up
            for _ in range(runs):
                if time.perf_counter() - t_start > budget:
                    out["truncated"] = True
                    break
                t0 = time.perf_counter()
                ctrl = design(model, method, solver=solver, rate=None, **opts)
                walls.append(time.perf_counter() - t0)
                solves.append(ctrl.solver.solve_time_s)
                iters.append(ctrl.solver.iterations)
        except Exception as exc:  # noqa: BLE001 - record and go on
            out["error"] = f"{type(exc).__name__}: {str(exc)[:300]}"
    calib.append(_calibrate())
    if not walls and ctrl is not None:  # only the warm-up fitted in the budget
        walls, solves, iters = ([ctrl.solver.wall_time_s], [ctrl.solver.solve_time_s],
                                [ctrl.solver.iterations])
        out["warm_up_only"] = True
    if ctrl is not None:
        out.update(
            runs=len(walls),
            wall_time_s={"median": float(np.median(walls)), "min": float(min(walls)),
                         "max": float(max(walls))},
            solve_time_s={"median": float(np.median(solves)), "min": float(min(solves))},
            iterations=int(np.median([i or 0 for i in iters])),
            solver_used=ctrl.solver.name, n_solves=ctrl.solver.n_solves,
            gamma=ctrl.gamma, objective=ctrl.extra.get("objective_value"),
            hinf_norm=ctrl.certificate.hinf_norm, valid=bool(ctrl.certificate.valid),
        )
    out["calibration_ms"] = {"before": 1e3 * calib[0], "after": 1e3 * calib[1]}
    out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    if seen:
        native.solve = real
        res = seen["res"]
        cp_ = seen["pb"] if isinstance(seen["pb"], native.Compiled) else \
            native.compile_problem(seen["pb"])
        sizes = [cn.d for cn in cp_.cones]
        out["native_detail"] = {
            "N": cp_.N, "cones": sizes, "engine": res.engine, "iterations": res.iterations,
            "solve_time_s": res.solve_time_s, "single_iterations": res.single_iterations,
            "schur_time_s": res.schur_time_s, "factor_time_s": res.factor_time_s,
            "lapack_floor_s_per_iteration": (_lapack_floor(sizes, cp_.N)
                                             if res.engine == "compiled" else None)}
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=5)
    p.add_argument("--budget", type=float, default=120.0, help="seconds per cell")
    p.add_argument("--rows", nargs="+", default=list(ROWS), choices=list(ROWS))
    p.add_argument("--solvers", nargs="+", default=["native", "CLARABEL"])
    p.add_argument("--out", default=None)
    p.add_argument("--cell", nargs=2, metavar=("ROW", "SOLVER"), help=argparse.SUPPRESS)
    args = p.parse_args(argv)

    if args.cell:  # child process
        print(json.dumps(_cell(args.cell[0], args.cell[1], args.runs, args.budget)))
        return 0

    results = []
    for row in args.rows:
        cells = {}
        for solver in args.solvers:
            t0 = time.perf_counter()
            cmd = [sys.executable, __file__, "--cell", row, solver, "--runs", str(args.runs),
                   "--budget", str(args.budget)]
            try:
                # the child stops starting runs after budget s; a single run that does
                # not end is killed at 1.5 budget
                r = subprocess.run(cmd, capture_output=True, text=True,
                                   timeout=1.5 * args.budget + 30)
                cell = json.loads(r.stdout.strip().splitlines()[-1]) if r.stdout.strip() else {
                    "row": row, "solver": solver, "error": r.stderr[-500:]}
            except subprocess.TimeoutExpired:
                cell = {"row": row, "solver": solver, "timed_out": True,
                        "error": f"no answer within {1.5 * args.budget + 30:.0f} s"}
            cell["cell_wall_s"] = time.perf_counter() - t0
            cells[solver] = cell
            med = cell.get("wall_time_s", {}).get("median")
            cal = cell.get("calibration_ms")
            print(f"{row:20s} {solver:9s} " + (f"median {med:.4f} s, solve "
                  f"{cell['solve_time_s']['median']:.4f} s, {cell.get('iterations')} it, "
                  f"{cell.get('peak_rss_mb', 0):.0f} MB, valid {cell.get('valid')}"
                  + (f", calibration {cal['before']:.2f} / {cal['after']:.2f} ms"
                     if cal else "")
                  if med is not None else f"-- {cell.get('error', '')[:120]}"),
                  file=sys.stderr, flush=True)
        row_out = {"row": row, "cells": cells}
        a, b = cells.get("native", {}), cells.get("CLARABEL", {})
        if "wall_time_s" in a and "wall_time_s" in b:
            row_out["ratio_native_over_clarabel"] = {
                "wall": a["wall_time_s"]["median"] / b["wall_time_s"]["median"],
                "solve": a["solve_time_s"]["median"] / b["solve_time_s"]["median"],
            }
            if a.get("objective") is not None and b.get("objective") is not None:
                row_out["objective_rel_diff"] = abs(a["objective"] - b["objective"]) / max(
                    1.0, abs(b["objective"]))
                row_out["gamma_rel_diff"] = abs(a["gamma"] - b["gamma"]) / abs(b["gamma"])
        results.append(row_out)
    out = {"benchmark": "design", "runs": args.runs, "budget_s": args.budget,
           "python": sys.version.split()[0], "machine": platform.platform(),
           "cpus": os.cpu_count(), "load_average_at_end": os.getloadavg(),
           "blas_threads_env": {k: os.environ.get(k) for k in (
               "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")},
           "native_engine_env": os.environ.get("HINFWALK_NATIVE_ENGINE"),
           "calibration": CALIBRATION + ", before and after the designs of each cell "
                          "(calibration_ms)",
           "results": results, "targets": _targets(results)}
    for t in out["targets"]:
        print(f"{'met    ' if t['met'] else 'MISSED '} {t['target']}: {t['value']:.4g}"
              + ("" if t["met"] else f" ({t['factor_over']:.3g}x the bound)")
              + f"; {t['measured']}" + (f"; why: {t['why']}" if t.get("why") else ""),
              file=sys.stderr)
    text = json.dumps(out, indent=1)
    print(text)
    if args.out:
        with open(args.out, "w") as f:
            f.write(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
