"""``report.json`` and ``report.md`` of ``hinfwalk reproduce``.

``report.json`` holds every number of :func:`hinfwalk.experiments.paper.run_all`
(arrays as lists; non-finite floats as the strings ``"inf"``, ``"-inf"``, ``"nan"``,
as in ``controller.json``). ``report.md`` states each claim of the paper beside ours,
marked reproduced or not, followed by the tables of every experiment. Everything in
both files is computed by the run; the only fixed numbers are the paper's, quoted
as the paper's.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from hinfwalk.design.types import json_safe

__all__ = ["REPORT_KEYS", "to_json", "write_json", "render_markdown", "write_markdown",
           "solvers_used"]

#: Top-level keys of report.json (a contract: tests check them).
REPORT_KEYS = (
    "format", "format_version", "settings", "meta", "model", "designs", "table2", "responses",
    "rms_gain", "brl_vs_exact", "realizations", "kappa_sweep", "alpha_sweeps", "pareto",
    "robot", "spatial", "paper_model", "fronts", "claims", "figures", "errors",
)


def to_json(results: dict[str, Any], figures: dict[str, str] | None = None,
            skipped: dict[str, str] | None = None) -> dict[str, Any]:
    """The JSON-ready report: ``results`` without ``_arrays``, with the figure list."""
    data = {k: v for k, v in results.items() if not k.startswith("_")}
    data = {"format": "hinfwalk.report", "format_version": 1, **data}
    data["figures"] = {"written": dict(figures or {}), "skipped": dict(skipped or {})}
    for key in REPORT_KEYS:
        data.setdefault(key, None)
    return json_safe(data)


def write_json(data: dict[str, Any], path: str | Path) -> Path:
    """Write the report dictionary as JSON (indented)."""
    path = Path(path)
    path.write_text(json.dumps(data, indent=1, allow_nan=False) + "\n")
    return path


# ------------------------------------------------------------------------ markdown
def _f(x: Any, digits: int = 4) -> str:
    if x is None:
        return "n/a"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, str):
        try:
            x = float(x)
        except ValueError:
            return x
    if isinstance(x, int | np.integer):
        return str(int(x))
    try:
        v = float(x)
    except (TypeError, ValueError):
        return str(x)
    if not math.isfinite(v):
        return str(v)
    if v == 0:
        return "0"
    if abs(v) < 1e-3 or abs(v) >= 1e5:
        return f"{v:.{digits - 1}e}"
    return f"{v:.{digits}g}"


def _table(header: list[str], rows: list[list[Any]]) -> str:
    def cell(v: Any) -> str:
        return (_f(v) if not isinstance(v, str) else v).replace("|", "\\|").replace("\n", " ")

    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(cell(v) for v in r) + " |" for r in rows]
    return "\n".join(lines)


def _mark(ok: Any) -> str:
    return {True: "**reproduced**", False: "**not reproduced**"}.get(ok, "not tested")


def _generic_section(data: Any, depth: int = 0) -> list[str]:
    """Render an unknown section (robot / spatial): lists of dicts as tables, scalars as a list."""
    out: list[str] = []
    if not isinstance(data, dict):
        return [f"`{json.dumps(json_safe(data))[:2000]}`"]
    scalars = [(k, v) for k, v in data.items() if not isinstance(v, dict | list)]
    if scalars:
        out += [f"- {k}: {_f(v)}" for k, v in scalars]
        out.append("")
    for k, v in data.items():
        if isinstance(v, list) and v and all(isinstance(r, dict) for r in v):
            cols: list[str] = []
            for r in v:
                cols += [c for c, x in r.items()
                         if c not in cols and not isinstance(x, dict | list)]
            out += [f"**{k}**", "", _table(cols, [[r.get(c) for c in cols] for r in v]), ""]
        elif isinstance(v, dict) and depth < 2:
            if v and all(isinstance(x, dict) for x in v.values()):
                cols = []
                for r in v.values():
                    cols += [c for c, x in r.items()
                             if c not in cols and not isinstance(x, dict | list)]
                if cols:
                    out += [f"**{k}**", "", _table(["name"] + cols,
                                                   [[n] + [r.get(c) for c in cols]
                                                    for n, r in v.items()]), ""]
                    continue
            out += [f"**{k}**", ""] + _generic_section(v, depth + 1)
        elif isinstance(v, list) and v and not isinstance(v[0], dict | list) and len(v) <= 20:
            out.append(f"- {k}: " + ", ".join(_f(x) for x in v))
    return out


def _solver_names(entries: Any) -> list[str]:
    """The distinct ``summary["solver"]["name"]`` of the successful SDP design entries
    (hinf, robust, observer; not the Riccati equations of CLQR / DLQR)."""
    out: list[str] = []
    for e in entries:
        if not isinstance(e, dict) or not e.get("ok"):
            continue
        summary = e.get("summary") or {}
        if (e.get("method") or summary.get("method")) not in ("hinf", "robust", "observer"):
            continue
        name = (summary.get("solver") or {}).get("name")
        if name and name not in out:
            out.append(str(name))
    return out


def solvers_used(data: dict[str, Any]) -> str:
    """The SDP solvers the run's results report, for the report's first line.

    Read from the results, not from the settings: the solvers that answered the
    continuous SDP designs (``designs``), the designs for the sampled loop
    (``robot.sampled_designs``), the second solver of Table 2's cross-check
    (``table2.rows[*].solvers``) and the solvers of the analyses (the realizations' BRL
    bounds, ``brl_solvers``, and the fixed-K LMI of the worst-case brackets,
    ``upper_fixed_K_lmi_solver``), each list in order of first use.
    """
    s = data.get("settings") or {}
    cont = _solver_names((data.get("designs") or {}).values())
    sampled = _solver_names(((data.get("robot") or {}).get("sampled_designs") or {}).values())
    cross: list[str] = []
    for row in ((data.get("table2") or {}).get("rows") or {}).values():
        for sv in ((row or {}).get("solvers") or {}).values():
            name = sv.get("solver") if isinstance(sv, dict) else None
            if name and name not in cont and name not in cross:
                cross.append(str(name))
    analysis: list[str] = []
    rz, kz = data.get("realizations") or {}, data.get("kappa_sweep") or {}
    brackets = [rz.get("worst_case")] + list(kz.get("worst_case") or [])
    for name in [*(rz.get("brl_solvers") or []), *(kz.get("brl_solvers") or []),
                 *((b or {}).get("upper_fixed_K_lmi_solver") for b in brackets)]:
        if name and name not in analysis:
            analysis.append(str(name))
    parts = []
    if cont:
        parts.append(f"continuous SDP designs {' / '.join(cont)}")
    if sampled:
        parts.append(f"sampled-loop designs {' / '.join(sampled)}")
    if cross:
        parts.append("Table 2 cross-check " + " / ".join(
            n if n == "NATIVE" else f"{n} (CVXPY)" for n in cross))
    if analysis:
        parts.append("realization bounds and worst-case LMI " + " / ".join(
            n if n == "NATIVE" else f"{n} (CVXPY)" for n in analysis))
    asked = f" (asked: {s['solver']})" if s.get("solver") else ""
    return ("solvers: " + "; ".join(parts) + asked) if parts else f"no SDP solved{asked}"


def render_markdown(data: dict[str, Any]) -> str:
    """report.md from the JSON-ready report (:func:`to_json`)."""
    s = data.get("settings") or {}
    meta = data.get("meta") or {}
    model = data.get("model") or {}
    L: list[str] = []
    L += ["# hinfwalk reproduce: Aldaher & Savin, H-inf control for walking robots", ""]
    L += [f"Run with seed {s.get('seed')}, {'quick' if s.get('quick') else 'full'} mode, "
          f"{solvers_used(data)}; total {_f(meta.get('total_time_s'))} s. "
          "Every number below was computed by this run; the paper's numbers are quoted "
          "from its text (NOTES.md). Our robot's pose and model differ from the paper's "
          "(Appendix A lost its signs), so the **shape** of each claim is what is tested, "
          "not its digits.", ""]
    L += ["## The paper's claims beside ours", ""]
    rows = []
    for c in data.get("claims") or []:
        rows.append([c["claim"], c["paper"], c["ours"], _mark(c["reproduced"]), c["why"]])
    L += [_table(["claim", "paper", "ours", "verdict", "why / how they differ"], rows), ""]
    n_ok = sum(1 for c in data.get("claims") or [] if c["reproduced"] is True)
    n_no = sum(1 for c in data.get("claims") or [] if c["reproduced"] is False)
    n_na = len(data.get("claims") or []) - n_ok - n_no
    L += [f"{n_ok} reproduced, {n_no} not reproduced, {n_na} not tested.", ""]

    L += ["## Set-up", ""]
    L += [f"- model: {model.get('name')} {model.get('dims')}; parameters "
          f"{model.get('parameters')}",
          f"- static states: foot offset {[round(v, 4) for v in model.get('contact_offset_m', [])]}"
          f" m (direction [dx_f, dz_f, dx_r, dz_r] = {model.get('contact_offset_direction')}), "
          f"||rho|| = {_f(model.get('rho_norm'))}",
          f"- initial error: configuration error {model.get('configuration_error')} projected on "
          f"the constraint tangent, ||r(0)|| = {_f(model.get('r0_norm'))}",
          "- disturbance d(t) enters along "
          + ("rho/||rho||" if model.get("disturbance_direction") == "rho"
             else "the all-ones vector") + " on top of rho", ""]

    L += ["## Table 2: proposed vs CLQR vs observer-based (one run)", ""]
    t2 = (data.get("table2") or {}).get("rows") or {}
    paper = (data.get("table2") or {}).get("paper") or {}
    rows = []
    for name, r in t2.items():
        if r.get("ok"):
            rows.append([name, r["steady_state_error"], r["steady_state_error_closed_form"],
                         r["n_variables"], r["solve_time_s"], r["wall_time_s"], r["n_solves"],
                         f"{r['solver']} ({r['status']})", r["gamma"], r["hinf_norm"],
                         r["gain_fro"], r.get("stable_at_rate"),
                         _f(paper.get("steady_state_error", {}).get(name)) + " / "
                         + _f(paper.get("n_variables", {}).get(name)) + " / "
                         + _f(paper.get("solve_time_s", {}).get(name))])
        else:
            rows.append([name, "failed", "", "", "", "", "", r.get("error", "")[:200], "", "", "",
                         "", ""])
    L += [_table(["design", "||r(t_end)||", "closed form", "variables", "solver time [s]",
                  "wall time [s]", "SDPs", "solver", "gamma", "exact ||G||inf", "||K||_F",
                  "stable at its rate", "paper: error / variables / time"], rows), ""]
    L += ["`||r(t_end)||` is measured on the simulated response once the transients have "
          "decayed; `closed form` is ||C (A_r + B K)^-1 A_rho rho||. `stable at its rate`: the "
          "design sampled at its control rate (zero-order hold, one sample of delay).", ""]
    rows = []
    for name, r in t2.items():
        sv = r.get("solvers")
        if not sv:
            continue
        if "error" in sv:
            rows.append([name, "", "", "", "", "", "", sv["error"][:200], "", ""])
            continue
        nat, cla = sv["native"], sv["clarabel"]
        rows.append([name, nat["solve_time_s"], cla["solve_time_s"], nat["wall_time_s"],
                     cla["wall_time_s"], f"{nat['iterations']} / {cla['iterations']}",
                     sv["time_ratio_native_over_clarabel"], sv["gamma_rel_diff"],
                     sv["objective_rel_diff"], sv["both_valid"]])
    if rows:
        L += ["Both SDP solvers on each SDP design (the same problem solved twice: the "
              "native interior-point solver and CVXPY+Clarabel, `solver=\"CLARABEL\"`):", ""]
        L += [_table(["design", "native solver time [s]", "Clarabel solver time [s]",
                      "native wall time [s]", "Clarabel wall time [s]",
                      "iterations native / Clarabel", "solver time native / Clarabel",
                      "gamma rel. diff", "objective rel. diff", "both certificates valid"],
                     rows), ""]
        L += ["Both solvers timed in the same stage, after the designs above paid the one-off "
              "costs; medians over the repeats (1 with --quick, 3 otherwise) on a shared "
              "machine, so timings vary (benchmarks/bench_design.py has the benchmark). Wall "
              "time is `hinfwalk.design` end to end, certificate included. The observer-based "
              "baseline is a CVXPY problem (Clarabel) and CLQR a Riccati equation: no second "
              "solver.", ""]
    des = data.get("designs") or {}
    warn = [(n, w) for n, d in des.items() for w in d.get("warnings", [])]
    if warn:
        L += ["Design warnings:", ""] + [f"- {n}: {w[:300]}" for n, w in warn] + [""]

    from hinfwalk.experiments.paper_model import render_markdown as _paper_model_md

    L += _paper_model_md(data.get("paper_model"))

    L += ["## Responses (Figs. 3-8)", ""]
    rows = []
    for name, per in (data.get("responses") or {}).items():
        for d, r in per.items():
            rows.append([name, d, r.get("z_final"), r.get("z_peak_window"), r.get("z_rms_window"),
                         r.get("settling_time_s"), r.get("t_end")])
    L += [_table(["design", "d(t)", "||r(t_end)||", "max ||r|| after transients",
                  "RMS ||r|| after transients", "settling time [s]", "t_end [s]"], rows), ""]

    L += ["## RMS gain on almost periodic inputs (Section 2) vs the H-inf bound", ""]
    rows = []
    for name, rs in (data.get("rms_gain") or {}).items():
        for r in rs:
            rows.append([name, r["disturbance"], r["input"], r["rms_z"], r["rms_w"], r["gain"],
                         r["hinf_norm"], r["gamma"], r["below_bound"]])
    L += [_table(["design", "d(t)", "input w", "||z||_M", "||w||_M", "measured gain",
                  "exact ||G||inf", "design gamma", "gain <= ||G||inf"], rows), ""]

    L += ["## BRL bound of each closed loop vs its exact H-inf norm (Section 4.3)", ""]
    rows = [[n, r.get("design_gamma"), r.get("brl_gamma"), r.get("exact_norm"),
             r.get("ratio_brl_to_exact"), r.get("error", r.get("status"))]
            for n, r in (data.get("brl_vs_exact") or {}).items()]
    L += [_table(["design", "design gamma", "BRL gamma (K fixed)", "exact ||G||inf",
                  "BRL / exact", "status"], rows), ""]

    L += ["## Realizations of the uncertain model, kappa = 1 (Section 5.3, Fig. 9)", ""]
    rz = data.get("realizations") or {}
    if rz.get("available"):
        L += [_table(["design", "gamma", "count", "min gamma_i", "max gamma_i", "mean gamma_i",
                      "std", "relative spread", "gamma / mean", "all gamma_i <= gamma",
                      "all gamma_i >= exact", "unstable"],
                     [[rz["design"], rz["gamma"], rz["count_brl"], rz["min"], rz["max"],
                       rz["mean"], rz["std"], rz["relative_spread"], rz["gamma_over_mean"],
                       rz["all_below_gamma"], rz["all_above_exact"], rz["n_unstable"]]]), ""]
        if rz.get("note"):
            L += [f"Note: {rz['note']}", ""]
        wc, sm = rz.get("worst_case"), rz.get("stability_margin") or {}
        if wc:
            L += [f"Worst case over all ||F_i||_2 <= 1 (no sampling): [{_f(wc['lower'])}, "
                  f"{_f(wc['upper'])}] (upper: {wc['upper_method']}; fixed-K LMI (15) "
                  f"{_f(wc['upper_fixed_K_lmi'])}, scaled small gain {_f(wc['upper_mu'])}); "
                  f"robust stability margin kappa in [{_f(sm.get('lower'))}, "
                  f"{_f(sm.get('upper'))}].", ""]
    else:
        L += [f"Not available: {rz.get('reason')}", ""]

    L += ["## kappa sweep (Fig. 10)", ""]
    kz = data.get("kappa_sweep") or {}
    if kz.get("available"):
        L += [_table(["kappa", "min gamma_i", "max gamma_i", "mean gamma_i", "spread",
                      "spread of exact norms", "unstable"],
                     [[k, a, b, c, d, e, u] for k, a, b, c, d, e, u in
                      zip(kz["kappas"], kz["min"], kz["max"], kz["mean"], kz["spread"],
                          kz["exact_spread"], kz["n_unstable"], strict=True)]), ""]
        if kz.get("worst_case"):
            L += [_table(["kappa", "worst case lower", "worst case upper", "upper from",
                          "fixed-K LMI (15)", "scaled small gain"],
                         [[w["kappa"], w["lower"], w["upper"], w["upper_method"],
                           w["upper_fixed_K_lmi"], w["upper_mu"]] for w in kz["worst_case"]]),
                  ""]
        f = kz["fit"]
        L += [f"Linear fit of the spread: slope {_f(f['slope'])}, intercept {_f(f['intercept'])}, "
              f"R^2 = {_f(f['r2'])}. Design gamma = {_f(kz['gamma'])} (for kappa = 1).", ""]
    else:
        L += [f"Not available: {kz.get('reason')}", ""]

    L += ["## alpha sweeps of problem (14) (Section 5.4, Figs. 11-12)", ""]
    for sw in data.get("alpha_sweeps") or []:
        L += [f"beta = {sw['beta']}", ""]
        L += [_table(["alpha", "ok", "||K||_F", "||K||_2", "gamma", "exact ||G||inf",
                      "steady-state error", "solver time [s]", "status"],
                     [[a, o, kf, k2, g, h, e, t, st if o else (st + ": " + m[:120])]
                      for a, o, kf, k2, g, h, e, t, st, m in
                      zip(sw["alpha"], sw["ok"], sw["gain_fro"], sw["gain_2"], sw["gamma"],
                          sw["hinf_norm"], sw["steady_state_error"], sw["solve_time_s"],
                          sw["status"], sw["message"], strict=True)]), ""]

    L += ["## Pareto front: attenuation against a gain / torque bound", ""]
    par = data.get("pareto") or {}
    if par.get("rows"):
        L += [_table(["bound", "value", "feasible", "gamma", "exact ||G||inf", "||K||_2",
                      "worst torque [N m]", "steady-state error", "message"],
                     [[r["bound"], r["value"], r["feasible"], r.get("gamma"), r.get("hinf_norm"),
                       r.get("gain_norm_2"), r.get("worst_torque"), r.get("steady_state_error"),
                       (r.get("message") or "")[:160]] for r in par["rows"]]), ""]
    else:
        L += [f"Not available: {par.get('error', 'no rows')}", ""]

    for key, title in (("robot", "Nonlinear robot and MuJoCo, every design on one sampled loop"),
                       ("fronts", "Trade-off fronts of every design family on the robot's "
                                  "sampled loop"),
                       ("spatial", "Spatial quadruped"),
                       ("robot_urdf", "URDF robots on the robot: go2 and the g1 humanoid")):
        sec = data.get(key) or {}
        L += [f"## {title}", ""]
        if sec.get("available"):
            if isinstance(sec.get("markdown"), str):
                L += [sec["markdown"], ""]
            if key == "fronts":  # its markdown holds every point and comparison
                continue
            rest = {k: v for k, v in sec.items()
                    if k not in ("available", "markdown") and not (k == "rows" and
                                                                  "markdown" in sec)}
            L += _generic_section(rest) + [""]
        else:
            L += [f"Not available: {sec.get('reason')}", ""]

    figs = (data.get("figures") or {})
    L += ["## Figures", ""]
    L += [f"- {k}: [{v}]({v})" for k, v in (figs.get("written") or {}).items()]
    L += [f"- {k}: not drawn ({v})" for k, v in (figs.get("skipped") or {}).items()]
    L.append("")
    errs = data.get("errors") or {}
    if errs:
        L += ["## Errors", ""] + [f"- {k}: {v}" for k, v in errs.items()] + [""]
    st = meta.get("stage_times_s") or {}
    if st:
        L += ["## Timings", "", _table(["stage", "time [s]"], [[k, v] for k, v in st.items()]),
              ""]
        laned = meta.get("stages_in_workers") or []
        if laned:
            L += [f"Computed in {meta.get('jobs')} worker processes beside the other stages "
                  f"(each time is its own compute time there): {', '.join(laned)}; the paper's "
                  f"stages took {_f(meta.get('total_time_s'))} s wall from the first to the "
                  "last.", ""]
    L += ["## Versions", "", ", ".join(f"{k} {v}" for k, v in (meta.get("versions") or {}).items()),
          ""]
    return "\n".join(L)


def write_markdown(data: dict[str, Any], path: str | Path) -> Path:
    """Write report.md."""
    path = Path(path)
    path.write_text(render_markdown(data))
    return path
