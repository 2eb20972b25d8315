"""Sampled-loop designs (docs/sampled.md): speed and conditioning on the flat quadruped at 1 kHz.

    python benchmarks/bench_sampled.py [--repeat 5] [--rate 1000] [--robots go2 g1]
    python benchmarks/bench_sampled.py --baseline ../main/src [--rounds 2]   # before / after
    python benchmarks/bench_sampled.py --centering   # + the centering factor's A/B in-process

For every sampled design (hinf, robust, each with and without integral action) and the
continuous design of the same method, in one process: the median CPU time
(``time.process_time``) and wall time of ``hinfwalk.design`` end to end (the closed-form
balancing, the solve and the certificate), the ratio sampled / continuous, where the time
of a sampled design goes (reference balance, problem build, solve, certificate), the
solver and its status, and ``cond`` of the scaled ``P~`` at the returned solution in the
coordinates of the design against the plain coordinates of :class:`Scaling` (no torque
balance, no time-scale factor). Then ``hinfwalk.design(model)`` (the default) after its
first call, the robust certificate's 16 exactly discretized realizations (their exact
discrete norms in one batched call against a loop of single norms), and the robots' robust
sampled designs where example-robot-data is installed.
Prints one JSON line per row and a table. Ratios are meaningful only within one run.
With ``--baseline SRC`` (another checkout's ``src``, e.g. the main branch's) the script
runs itself once per tree and round, alternating, in fresh processes with ``PYTHONPATH``
set to each tree, and prints every row's median CPU before and after and their ratio.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
import warnings
from typing import Any

import numpy as np

from hinfwalk.design.api import design
from hinfwalk.design.backends import native
from hinfwalk.design.sampled import design as sampled_design
from hinfwalk.design.sampled import solve as sampled_solve
from hinfwalk.design.scaling import Scaling
from hinfwalk.model.flat_quadruped import flat_quadruped_model

CASES = [("hinf", False), ("hinf", True), ("robust", False), ("robust", True)]


class _Phases:
    """CPU seconds spent in the phases of a sampled design (patched wrappers)."""

    def __init__(self) -> None:
        self.t: dict[str, float] = {}
        self._undo: list[tuple[Any, str, Any]] = []

    def wrap(self, mod: Any, name: str, label: str) -> None:
        orig = getattr(mod, name)

        def timed(*a, **k):
            t0 = time.process_time()
            try:
                return orig(*a, **k)
            finally:
                self.t[label] = self.t.get(label, 0.0) + time.process_time() - t0

        setattr(mod, name, timed)
        self._undo.append((mod, name, orig))

    def undo(self) -> None:
        for mod, name, orig in reversed(self._undo):
            setattr(mod, name, orig)


def _timed(fn, repeat: int) -> tuple[Any, float, float]:
    cpu, wall, out = [], [], None
    for _ in range(repeat):
        c0, w0 = time.process_time(), time.perf_counter()
        out = fn()
        cpu.append(time.process_time() - c0)
        wall.append(time.perf_counter() - w0)
    return out, statistics.median(cpu), statistics.median(wall)


def _cond_plain(model, ctrl, integral: bool) -> float:
    """cond of the returned P in the plain scaled coordinates (D = [T, S, tau T_rows],
    the time scale of :class:`Scaling` alone): the conditioning before the balance."""
    robust = ctrl.method == "robust"
    sc = Scaling.for_model(model.A_r, model.B, model.A_rho, model.C,
                           model.uncertainty if robust else None)
    rows = ctrl.sampling["integral"]["rows"] if ctrl.sampling["integral"] else []
    D = np.concatenate([sc.T, sc.S, sc.tau * sc.T[rows]])
    P = np.asarray(ctrl.extra["P"])
    return float(np.linalg.cond(P / np.outer(D, D)))


def sampled_row(model, method: str, integral: bool, rate: float, repeat: int) -> dict[str, Any]:
    kw = dict(discrete=True, rate=rate, integral=integral)
    ph = _Phases()
    ph.wrap(sampled_solve, "reference_balance", "balance")
    ph.wrap(sampled_solve, "sampled_problem", "build")
    ph.wrap(sampled_solve, "solve_problem", "solve")
    ph.wrap(sampled_design, "robust_law_samples", "robust_samples")
    ph.wrap(sampled_design, "law_certificate", "exact_loop_certificate")
    try:
        c, cpu, wall = _timed(lambda: design(model, method, **kw), repeat)
    finally:
        ph.undo()
    phases = {k: round(v / repeat, 4) for k, v in ph.t.items()}
    return {"design": f"sampled {method}" + (" integral" if integral else ""),
            "cpu_s": round(cpu, 4), "wall_s": round(wall, 4), "phases_cpu_s": phases,
            "solver": c.solver.name, "status": c.solver.status,
            "iterations": c.solver.iterations, "tried": c.solver.tried,
            "objective": c.extra["objective_value"], "gamma": c.gamma,
            "hinf_norm": c.certificate.hinf_norm, "gain_norm_2": float(np.linalg.norm(c.K, 2)),
            "valid": c.certificate.valid, "cond_P": c.certificate.cond_P,
            "cond_P_scaled": c.certificate.extra["cond_P_scaled"],
            "cond_P_scaled_plain": _cond_plain(model, c, integral)}


def continuous_row(model, method: str, repeat: int) -> dict[str, Any]:
    c, cpu, wall = _timed(lambda: design(model, method), repeat)
    return {"design": f"continuous {method}", "cpu_s": round(cpu, 4), "wall_s": round(wall, 4),
            "solver": c.solver.name, "status": c.solver.status, "gamma": c.gamma,
            "valid": c.certificate.valid}


def realizations_row(model, rate: float, repeat: int) -> dict[str, Any]:
    """The robust certificate's exactly discretized realizations under the default law: the
    closed loops, then their exact discrete norms as one batched call against a loop of
    single norms (the same numbers; CPU ms and the ratio, in one run)."""
    from hinfwalk.design.sampled.certificate import _draw_F
    from hinfwalk.design.sampled.plant import (
        augmented_plant,
        exact_realization,
        law_closed_loop,
    )
    from hinfwalk.lti.sampled import discrete_hinf_norm_batch, discrete_hinf_norm_peak

    c = design(model, "robust", discrete=True, rate=rate)
    Kxi = np.hstack([c.K, np.asarray(c.sampling["K_u"])])
    unc = model.uncertainty

    def loops():
        rng = np.random.default_rng(0)
        out = []
        for i in range(16):
            F = [_draw_F(rng, M.shape[1], N.shape[0], i)
                 for M, N in ((unc.M1, unc.N1), (unc.M2, unc.N2), (unc.M3, unc.N3))]
            out.append(law_closed_loop(augmented_plant(
                *exact_realization(model.A_r, model.B, model.A_rho, unc, *F), model.C, rate),
                Kxi))
        return out

    cls, cpu_build, _ = _timed(loops, repeat)
    st = [np.stack([getattr(cl, x) for cl in cls]) for x in "ABCD"]
    (nb, _), cpu_batch, _ = _timed(lambda: discrete_hinf_norm_batch(*st), repeat)
    ns, cpu_loop, _ = _timed(
        lambda: [discrete_hinf_norm_peak(cl.A, cl.B, cl.C, cl.D)[0] for cl in cls], repeat)
    return {"design": "robust realizations (16, exact ZOH): norms batched vs loop",
            "cpu_build_s": round(cpu_build, 4), "cpu_norms_batched_s": round(cpu_batch, 4),
            "cpu_norms_loop_s": round(cpu_loop, 4),
            "ratio_loop_to_batched": round(cpu_loop / cpu_batch, 2),
            "max_rel_difference": float(np.max(np.abs(nb / np.array(ns) - 1.0)))}


def centering_rows(models: dict[str, Any], rate: float, repeat: int) -> list[dict[str, Any]]:
    """The native solver on each sampled design's own problem with the centering factor 1
    (Mehrotra's rule) against :data:`SAMPLED_CENTERING`, alternated in this process (the
    before / after of that factor without the noise of separate runs): median solve CPU,
    iterations, statuses and the objectives' relative difference."""
    from hinfwalk.design.sampled.problem import SAMPLED_CENTERING

    out = []
    for label, (model, method, integral) in models.items():
        caught = []
        orig = sampled_solve.sampled_problem

        def keep(*a, _orig=orig, _caught=caught, **k):
            pb, bounds = _orig(*a, **k)
            _caught.append(pb)
            return pb, bounds

        sampled_solve.sampled_problem = keep
        try:
            design(model, method, discrete=True, rate=rate, integral=integral)
        finally:
            sampled_solve.sampled_problem = orig
        pb = caught[0]
        cpu: dict[float, list[float]] = {1.0: [], SAMPLED_CENTERING: []}
        res: dict[float, Any] = {}
        for _ in range(repeat):
            for f in cpu:
                pb.centering = f
                cp = native.compile_problem(pb)
                c0 = time.process_time()
                res[f] = native.solve(cp)
                cpu[f].append(time.process_time() - c0)
        a, b = (statistics.median(cpu[f]) for f in cpu)
        r1, r2 = res[1.0], res[SAMPLED_CENTERING]
        out.append({"design": f"{label}: centering 1 -> {SAMPLED_CENTERING:g}",
                    "solve_cpu_s": [round(a, 4), round(b, 4)], "ratio": round(b / a, 2),
                    "iterations": [r1.iterations, r2.iterations],
                    "status": [r1.status, r2.status],
                    "objective_rel_diff": abs(r2.objective / r1.objective - 1.0)})
        print(json.dumps(out[-1], default=float), flush=True)
    return out


def run_rows(args) -> tuple[list[dict[str, Any]], dict[str, dict[str, Any]], dict[str, Any],
                             dict[str, Any], list[dict[str, Any]]]:
    """Every measurement of one run in this process: the sampled rows, the continuous
    rows, the default design, the robust realizations and the robots' rows."""
    native.warm_up()
    model = flat_quadruped_model()
    c0 = time.process_time()
    design(model)  # the first call (imports, caches)
    first = time.process_time() - c0
    rows = []
    cont = {m: continuous_row(model, m, args.repeat) for m in ("hinf", "robust")}
    for method, integral in CASES:
        r = sampled_row(model, method, integral, args.rate, args.repeat)
        r["ratio_to_continuous_cpu"] = round(r["cpu_s"] / cont[method]["cpu_s"], 2)
        rows.append(r)
        print(json.dumps(r, default=float), flush=True)
    for r in cont.values():
        print(json.dumps(r, default=float), flush=True)
    _, cpu, wall = _timed(lambda: design(model), args.repeat)
    dflt = {"design": "hinfwalk.design(model) (default: robust sampled, 1 kHz)",
            "first_call_cpu_s": round(first, 4), "cpu_s": round(cpu, 4), "wall_s": round(wall, 4)}
    print(json.dumps(dflt), flush=True)
    real = realizations_row(model, args.rate, args.repeat)
    print(json.dumps(real), flush=True)
    robots = []
    for name in args.robots:
        try:
            from hinfwalk.model.robots import builtin_model

            rm = builtin_model(name)
        except Exception as exc:  # noqa: BLE001 - a missing robot is a result here
            print(json.dumps({"design": f"{name} robust sampled",
                              "skipped": f"{type(exc).__name__}: {str(exc)[:120]}"}))
            continue
        r = sampled_row(rm, "robust", False, args.rate, args.robot_repeat)
        r["design"] = f"{name} robust sampled"
        r["_model"] = rm
        robots.append(r)
        print(json.dumps({k: v for k, v in r.items() if k != "_model"}, default=float),
              flush=True)
    if args.centering:
        cases = {f"flat {m}" + (" integral" if i else ""): (model, m, i) for m, i in CASES}
        cases.update({r["design"].split()[0]: (r["_model"], "robust", False) for r in robots})
        cen = centering_rows(cases, args.rate, args.repeat)
        print(f"\n{'problem (native solve only)':<44}{'x1 ms':>8}{'x0.2 ms':>9}{'ratio':>7}"
              f"{'iterations':>12}  objectives' rel. diff")
        for r in cen:
            print(f"{r['design']:<44}{1e3 * r['solve_cpu_s'][0]:>8.1f}"
                  f"{1e3 * r['solve_cpu_s'][1]:>9.1f}{r['ratio']:>7.2f}"
                  f"{r['iterations'][0]:>6d} ->{r['iterations'][1]:>3d}  "
                  f"{r['objective_rel_diff']:.1e}")
    for r in robots:
        r.pop("_model", None)
    return rows, cont, dflt, real, robots


def _table(rows, cont, dflt, real, robots) -> None:
    print(f"\n{'design':<28}{'cpu ms':>8}{'wall ms':>9}{'x cont':>8}  {'status':<32}"
          f"{'cond P~ (plain -> balanced)':>30}")
    for r in rows:
        print(f"{r['design']:<28}{1e3 * r['cpu_s']:>8.1f}{1e3 * r['wall_s']:>9.1f}"
              f"{r['ratio_to_continuous_cpu']:>8.2f}  {r['status']:<32}"
              f"{r['cond_P_scaled_plain']:>14.2e} -> {r['cond_P_scaled']:.2e}")
    for r in cont.values():
        print(f"{r['design']:<28}{1e3 * r['cpu_s']:>8.1f}{1e3 * r['wall_s']:>9.1f}")
    for r in robots:
        print(f"{r['design']:<28}{1e3 * r['cpu_s']:>8.1f}{1e3 * r['wall_s']:>9.1f}"
              f"{'':>8}  {r['status']:<32}")
    print(f"{'design(model), 2nd call on':<28}{1e3 * dflt['cpu_s']:>8.1f}"
          f"{1e3 * dflt['wall_s']:>9.1f}   "
          f"(first call {1e3 * dflt['first_call_cpu_s']:.0f} ms cpu)")
    print(f"robust realizations' norms: batched {1e3 * real['cpu_norms_batched_s']:.1f} ms, "
          f"loop {1e3 * real['cpu_norms_loop_s']:.1f} ms (x{real['ratio_loop_to_batched']}), "
          f"closed loops {1e3 * real['cpu_build_s']:.1f} ms cpu; max rel. difference "
          f"{real['max_rel_difference']:.1e}")


def _flat(rows, cont, dflt, real, robots) -> dict[str, dict[str, Any]]:
    """Every row by its design name (the rows compared before / after)."""
    out = {r["design"]: r for r in [*rows, *cont.values(), *robots]}
    out["hinfwalk.design(model), 2nd call"] = dflt
    out["robust realizations: closed loops"] = {"cpu_s": real["cpu_build_s"]}
    out["robust realizations: norms (batched)"] = {"cpu_s": real["cpu_norms_batched_s"]}
    return out


def _compare(args) -> None:
    """This source tree against ``args.baseline`` (another checkout's ``src``), each run
    in its own process by this script, alternated ``args.rounds`` times (the median CPU
    of each row over the rounds); prints before, after and after / before."""
    import os
    import pathlib
    import subprocess
    import sys
    import tempfile

    here = str(pathlib.Path(__file__).resolve().parents[1] / "src")
    trees = {"before": str(pathlib.Path(args.baseline).resolve()), "after": here}
    got: dict[str, list[dict[str, Any]]] = {"before": [], "after": []}
    base = [sys.executable, str(pathlib.Path(__file__).resolve()), "--repeat", str(args.repeat),
            "--rate", str(args.rate), "--robot-repeat", str(args.robot_repeat), "--robots",
            *args.robots]
    with tempfile.TemporaryDirectory() as tmp:
        for rnd in range(args.rounds):
            for label in (("before", "after") if rnd % 2 == 0 else ("after", "before")):
                out = pathlib.Path(tmp) / f"{label}{rnd}.json"
                env = dict(os.environ, PYTHONPATH=trees[label])
                subprocess.run([*base, "--emit", str(out)], env=env, check=True,
                               stdout=subprocess.DEVNULL)
                got[label].append(json.loads(out.read_text()))
    print(f"\nbefore: {trees['before']}\nafter:  {trees['after']}\n"
          f"(median CPU of {args.rounds} alternated runs, each the median of "
          f"{args.repeat} calls)\n")
    print(f"{'design':<44}{'before ms':>10}{'after ms':>10}{'after/before':>13}"
          f"{'iterations':>12}  status after")
    for name in got["after"][0]:
        b = [r[name]["cpu_s"] for r in got["before"] if name in r]
        a = [r[name]["cpu_s"] for r in got["after"] if name in r]
        if not a or not b:
            continue
        mb, ma = statistics.median(b), statistics.median(a)
        last_a, last_b = got["after"][-1][name], got["before"][-1].get(name, {})
        its = (f"{last_b.get('iterations', '')}->{last_a.get('iterations', '')}"
               if "iterations" in last_a else "")
        print(f"{name:<44}{1e3 * mb:>10.1f}{1e3 * ma:>10.1f}{ma / mb:>13.2f}{its:>12}  "
              f"{last_a.get('status', '')}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--rate", type=float, default=1000.0)
    ap.add_argument("--robots", nargs="*", default=["go2", "g1"])
    ap.add_argument("--robot-repeat", type=int, default=1,
                    help="calls per robot design (the median is reported)")
    ap.add_argument("--baseline", default=None,
                    help="another checkout's src directory (e.g. the main branch's): run "
                         "both trees in turn and print before / after ratios")
    ap.add_argument("--rounds", type=int, default=2,
                    help="with --baseline: alternated runs of each tree")
    ap.add_argument("--centering", action="store_true",
                    help="also solve each sampled design's problem with the centering "
                         "factor 1 and the sampled problems' factor, alternated in this "
                         "process (the factor's before / after)")
    ap.add_argument("--emit", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    warnings.filterwarnings("ignore")
    if args.baseline:
        _compare(args)
        return
    parts = run_rows(args)
    if args.emit:
        with open(args.emit, "w") as fh:
            json.dump(_flat(*parts), fh, default=float)
        return
    _table(*parts)


if __name__ == "__main__":
    main()
