"""``hinfwalk reproduce --quick``: every file and every key of report.json, atomic output,
claims computed from the run's numbers, and the report's numbers against independent routes."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import scipy.linalg as sla

from hinfwalk.cli import main
from hinfwalk.experiments import paper
from hinfwalk.experiments.figures import FIGURES
from hinfwalk.experiments.report import REPORT_KEYS, render_markdown

#: Every title, label and legend text of the figures the quick run draws.
FIGURE_TEXT: list[str] = []


def _figure_text(fig) -> list[str]:
    texts = [t.get_text() for t in fig.texts]
    for ax in fig.axes:
        texts += [ax.get_title(loc) for loc in ("left", "center", "right")]
        texts += [ax.get_xlabel(), ax.get_ylabel()]
        if ax.get_legend() is not None:
            texts += [t.get_text() for t in ax.get_legend().get_texts()]
    return [t for t in texts if t]


@pytest.fixture(scope="module")
def quick_report(tmp_path_factory):
    from matplotlib.figure import Figure

    root = tmp_path_factory.mktemp("reproduce")
    out = root / "report"
    out.mkdir()
    (out / "stale.txt").write_text("from an earlier run")
    savefig = Figure.savefig

    def recording_savefig(fig, *args, **kwargs):
        FIGURE_TEXT.extend(_figure_text(fig))
        return savefig(fig, *args, **kwargs)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(Figure, "savefig", recording_savefig)
        # one native engine for the whole run: on "auto" the compiled kernel takes over once
        # its background compile ends, and its optimum differs from the numpy loop's by
        # ~1e-5, which would make the Table 2 re-solve differ from the run's own design
        mp.setenv("HINFWALK_NATIVE_ENGINE", "python")
        rc = main(["reproduce", "--out", str(out), "--quick", "--seed", "3", "--skip", "robot",
                   "spatial", "robot-urdf", "walking", "fronts"])
    data = json.loads((out / "report.json").read_text())
    return root, out, rc, data


def test_writes_every_file_and_key(quick_report):
    root, out, rc, data = quick_report
    assert rc == 0, data.get("errors")
    for key in REPORT_KEYS:
        assert key in data, key
    assert data["errors"] == {}
    names = {p.name for p in out.iterdir()}
    assert {"report.json", "report.md"} <= names
    for key, fname in FIGURES.items():
        if key.startswith("robot"):  # the robot section is skipped in this run
            assert "skipped" in data["figures"]["skipped"][key]
            continue
        assert fname in names, (key, data["figures"]["skipped"].get(key))
        assert (out / fname).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # the old folder was replaced as a whole; no temporary folder is left beside it
    assert "stale.txt" not in names
    assert [p.name for p in root.iterdir()] == ["report"]
    # Table 2 rows, the studies and the claims are there
    rows = data["table2"]["rows"]
    for name in ("proposed", "clqr", "observer"):
        assert rows[name]["ok"], rows[name]
        for k in ("steady_state_error", "n_variables", "solve_time_s"):
            assert k in rows[name]
    assert data["realizations"]["available"]
    for k in ("gamma", "min", "max", "mean", "count"):
        assert k in data["realizations"]
    assert data["kappa_sweep"]["available"]
    assert [s["beta"] for s in data["alpha_sweeps"]] == [0.001, 0.01]
    assert data["pareto"]["rows"]
    assert {c["id"] for c in data["claims"]} >= {
        "n_variables", "solve_time", "steady_state", "clqr_weights", "disturbances",
        "realizations_gap", "realizations_spread", "kappa", "alpha", "recommendation",
        "spatial_variables", "cost"}
    md = (out / "report.md").read_text()
    assert "## The paper's claims beside ours" in md
    assert md.count("reproduced**") >= 1


def test_no_internal_work_item_names(quick_report):
    """A user reads the report and the figures: no project work item is named there."""
    import re

    _, out, _, _ = quick_report
    work_item = re.compile(r"issues? ?#?[0-9]+", re.IGNORECASE)
    # negative control: the pattern finds the names this test guards against
    assert work_item.search("Pareto front of the gain-bounded design (issue 7)")
    assert work_item.search("Nonlinear robot and MuJoCo (Issue 5)")
    assert len(FIGURE_TEXT) > 20 and any("Pareto front" in t for t in FIGURE_TEXT)
    for name, text in (("report.md", (out / "report.md").read_text()),
                       ("report.json", (out / "report.json").read_text()),
                       ("figure titles", "\n".join(FIGURE_TEXT))):
        hits = work_item.findall(text)
        assert not hits, (name, hits)


def test_numbers_are_computed_not_copied(quick_report):
    _, _, _, data = quick_report
    model = data["model"]
    rho = np.asarray(model["rho"])
    assert np.linalg.norm(rho) == pytest.approx(0.412)
    from hinfwalk.model.flat_quadruped import flat_quadruped_model

    m = flat_quadruped_model()
    # CLQR's steady-state error in the report against an independent Riccati solve
    X = sla.solve_continuous_are(m.A_r, m.B, 2000 * np.eye(6), 0.5 * np.eye(4))
    K = -np.linalg.solve(0.5 * np.eye(4), m.B.T @ X)
    r_inf = np.linalg.solve(m.A_r + m.B @ K, m.A_rho @ rho)
    row = data["table2"]["rows"]["clqr"]
    assert row["steady_state_error"] == pytest.approx(np.linalg.norm(r_inf), rel=1e-5)
    # the proposed design's steady state from its own K
    Kp = np.asarray(data["designs"]["proposed"]["summary"]["K"])
    rp = np.linalg.solve(m.A_r + m.B @ Kp, m.A_rho @ rho)
    assert data["table2"]["rows"]["proposed"]["steady_state_error_closed_form"] == pytest.approx(
        np.linalg.norm(rp), rel=1e-6)
    # realization bounds: gamma_i >= exact norm of the same realization. (That the robust
    # gamma bounds them is not re-read here: on this model gamma is ~40x the realizations'
    # norms and a non-robust gain passes too; the guarantee is tested where gamma is tight,
    # tests/test_robust_guarantee.py.)
    rz = data["realizations"]
    assert rz["all_above_exact"]
    # RMS gains below the exact norm
    for rows in data["rms_gain"].values():
        for r in rows:
            assert r["gain"] <= r["hinf_norm"] * (1 + 1e-6)
    # claims' verdicts follow the numbers: change a number, the verdict changes
    fake = json.loads(json.dumps(data))
    fake["table2"]["rows"]["proposed"]["steady_state_error"] = 10.0
    verdict = {c["id"]: c["reproduced"] for c in paper.claims(fake)}
    assert verdict["steady_state"] is False
    fake["table2"]["rows"]["proposed"]["steady_state_error"] = 1e-6
    verdict = {c["id"]: c["reproduced"] for c in paper.claims(fake)}
    assert verdict["steady_state"] is True


def test_table2_reports_both_solvers_on_the_same_problem(quick_report):
    """Each SDP design of Table 2 carries the native and the CVXPY+Clarabel solve of the
    same problem; the Clarabel numbers are checked against a solve made here."""
    _, out, _, data = quick_report
    from hinfwalk.design import design
    from hinfwalk.model.flat_quadruped import flat_quadruped_model

    rows = data["table2"]["rows"]
    sdp = [n for n, d in data["designs"].items() if d["method"] in ("hinf", "robust")]
    assert {"proposed", "robust"} <= set(sdp)
    for name in sdp:
        sv = rows[name]["solvers"]
        nat, cla = sv["native"], sv["clarabel"]
        # two different solvers really ran (a second native run would read NATIVE twice)
        assert nat["solver"] == "NATIVE" and cla["solver"] == "CLARABEL", (name, sv)
        for run in (nat, cla):
            assert run["solve_time_s"] > 0 and run["wall_time_s"] >= run["solve_time_s"]
            assert run["certificate_valid"] and run["status"] == "optimal"
        assert sv["both_valid"]
        # the run's own design (native, the default) is solved again: the same gamma
        assert nat["gamma"] == pytest.approx(rows[name]["gamma"], rel=1e-9)
        assert nat["repeats"] == cla["repeats"] == 1  # --quick
        rel = abs(nat["gamma"] - cla["gamma"]) / max(nat["gamma"], cla["gamma"])
        assert sv["gamma_rel_diff"] == pytest.approx(rel, rel=1e-12, abs=1e-300)
        assert sv["gamma_agree"] == (rel <= paper.GAMMA_AGREE_RTOL)
        assert rel <= paper.GAMMA_AGREE_RTOL, (name, rel)
        # the same optimum: the objectives agree to the solvers' gap (~1e-8; the flat
        # max_gain optimum to 1.2e-4, docs/solver.md)
        assert sv["objective_rel_diff"] <= 2e-4, (name, sv["objective_rel_diff"])
        assert sv["time_ratio_native_over_clarabel"] == pytest.approx(
            nat["solve_time_s"] / cla["solve_time_s"])
    assert "native" not in rows.get("clqr", {}).get("solvers", {})
    # independent route: Clarabel on the robust problem here gives the report's gamma
    # (the same deterministic solver on the same data: to its gap, 1e-8)
    m = flat_quadruped_model()
    ref = design(m, "robust", solver="CLARABEL", rate=None)
    assert rows["robust"]["solvers"]["clarabel"]["gamma"] == pytest.approx(ref.gamma, rel=1e-7)
    md = (out / "report.md").read_text()
    assert "Clarabel solver time [s]" in md


def test_solver_comparison_under_another_run_solver():
    """A run made with Clarabel gets both solvers' runs; repeats give medians."""
    from hinfwalk.design import design
    from hinfwalk.model.flat_quadruped import flat_quadruped_model

    m = flat_quadruped_model()
    ctrl = design(m, "hinf", solver="CLARABEL", rate=None)
    entry = {"method": "hinf", "ok": True, "controller": ctrl, "model": m,
             "options": {"solver": "CLARABEL", "rate": None}}
    failed = {"method": "hinf", "ok": False, "controller": None, "options": {}}
    comp = paper.solver_comparison({"p": entry, "f": failed, "c": {**entry, "method": "clqr"}},
                                   repeats=2)
    assert set(comp) == {"p"}
    row = comp["p"]
    assert row["clarabel"]["gamma"] == pytest.approx(ctrl.gamma, rel=1e-9)
    assert row["native"]["solver"] == "NATIVE" and row["clarabel"]["solver"] == "CLARABEL"
    assert row["native"]["repeats"] == row["clarabel"]["repeats"] == 2
    assert row["gamma_rel_diff"] <= paper.GAMMA_AGREE_RTOL and row["both_valid"]


def test_deterministic_for_a_seed(quick_report, monkeypatch):
    _, _, _, data = quick_report
    # the realizations again; their worst-case bracket and stability margin are searches
    # without sampling (tested in test_worstcase), so they are left out of the repeats
    # (patched where the realization study calls them)
    from hinfwalk.experiments.sections import realizations as section

    monkeypatch.setattr(section, "_worst_case_bracket", lambda *a, **k: {})
    monkeypatch.setattr(section, "_stability_margin", lambda *a, **k: {})
    # the random part (realizations) again, with the same seed and the report's gain
    from types import SimpleNamespace

    settings = paper.Settings.make(seed=3, quick=True)
    su = paper.setup(settings)
    rz = data["realizations"]
    summ = data["designs"][rz["design"]]["summary"]
    ctrl = SimpleNamespace(K=np.asarray(summ["K"]), gamma=summ["gamma"])
    model = su.model.with_uncertainty(su.model.uncertainty.scaled(rz["uncertainty_scale"]))
    designs = {rz["design"]: {"ok": True, "controller": ctrl, "model": model,
                              "uncertainty_scale": rz["uncertainty_scale"]}}
    if rz["design"] != "robust":
        designs["robust"] = {"ok": False, "error": "failed"}
    again = paper.realizations(su, designs, settings)
    assert again["worst_case"] == {} and again["stability_margin"] == {}  # the patches hold
    assert again["gammas"] == pytest.approx(data["realizations"]["gammas"], rel=1e-6)
    other = paper.realizations(su, designs, paper.Settings.make(seed=4, quick=True))
    assert other["gammas"] != pytest.approx(data["realizations"]["gammas"], rel=1e-6)


def test_claims_are_one_record_per_row_built_by_section(quick_report):
    import dataclasses

    from hinfwalk.experiments.sections import claims as sections
    from hinfwalk.experiments.sections.records import Claim

    _, _, _, data = quick_report
    records = paper.claim_records(data)
    assert records and all(isinstance(c, Claim) for c in records)
    with pytest.raises(dataclasses.FrozenInstanceError):
        records[0].reproduced = True
    rows = paper.claims(data)
    assert rows == [c.to_dict() for c in records]
    assert all(list(r) == ["id", "claim", "paper", "ours", "reproduced", "why"] for r in rows)
    # the report's rows, in its order, are the sections' rows chained in SECTIONS order
    by_section = [[c.id for c in build(data)] for build in sections.SECTIONS]
    assert [i for ids in by_section for i in ids] == [c["id"] for c in data["claims"]]
    assert by_section[0][:4] == ["n_variables", "solve_time", "steady_state", "clqr_weights"]
    assert len({i for ids in by_section for i in ids}) == len(rows)  # each id once
    # with nothing run, every section still has its rows and says why they have no verdict
    empty = paper.claim_records({})
    assert {c.id for c in empty} >= {"n_variables", "realizations_gap", "kappa", "alpha",
                                      "spatial_variables", "cost"}
    assert all(c.reproduced is None and c.why for c in empty)


def test_markdown_renders_a_failed_run():
    # a report whose every stage failed still renders and says so
    data = {"settings": {"seed": 0, "quick": True}, "claims": paper.claims({}), "errors":
            {"designs": "SolverError: boom"}, "meta": {}}
    md = render_markdown(data)
    assert "not tested" in md and "SolverError: boom" in md
    assert all(c["reproduced"] is None for c in data["claims"])
    assert math.isnan(paper._fit_exponent([]))
    # the cost exponent of exact power laws
    pts = [("a", 10, 2.0 * 10**4), ("b", 100, 2.0 * 100**4), ("c", 300, 2.0 * 300**4)]
    assert paper._fit_exponent(pts) == pytest.approx(4.0)


def test_alpha_sweep_keeps_failures_and_reads_the_gain():
    from types import SimpleNamespace

    from hinfwalk.analysis.sweeps import alpha_sweep
    from hinfwalk.design.api import random_model
    from hinfwalk.errors import InfeasibleError

    model = random_model(0)
    K = np.ones((model.n_input, model.n_active))

    def fake(model, method, *, alpha, beta, **kw):
        if alpha > 5:
            raise InfeasibleError("too tight")
        return SimpleNamespace(K=alpha * K, gamma=1 / alpha,
                               certificate=SimpleNamespace(hinf_norm=0.5 / alpha),
                               solver=SimpleNamespace(solve_time_s=0.01, status="optimal"))

    sw = alpha_sweep(model, [1.0, 2.0, 10.0], 1e-3, designer=fake)
    assert sw["ok"] == [True, True, False]
    assert sw["gain_fro"][:2] == pytest.approx([np.linalg.norm(K), 2 * np.linalg.norm(K)])
    assert sw["gain_2"][1] == pytest.approx(2 * np.linalg.norm(K, 2))
    assert sw["gamma"][:2] == pytest.approx([1.0, 0.5])
    assert math.isnan(sw["gamma"][2]) and sw["status"][2] == "InfeasibleError"
    assert "too tight" in sw["message"][2]


def test_robot_and_spatial_sections_are_wired(monkeypatch):
    """The glue to the robot and spatial sections (the robot claim on real runs is tested in
    test_robot_claims.py; here only the wiring)."""
    from types import SimpleNamespace

    import hinfwalk.experiments.robot_runs as rr

    seen = {}

    def fake_runs(ctrls, model, *, quick, progress=None, **kw):
        seen["names"] = sorted(ctrls)
        return {"rows": [{"engine": "nonlinear", "scenario": "offset", "design": "proposed"}],
                "claims": {"nonlinear": {"claim": "H-inf beats CLQR", "holds": True,
                                         "why": "ratio 5", "hinf_designs": {"proposed": 0.01},
                                         "clqr": {"clqr": 0.05}}}}

    monkeypatch.setattr(rr, "robot_runs", fake_runs)
    monkeypatch.setattr(rr, "table_markdown", lambda data: "| engine |\n|---|\n| nonlinear |\n")
    designs = {"proposed": {"ok": True, "controller": SimpleNamespace(K=np.zeros((4, 6)))},
               "robust": {"ok": False, "controller": None}}
    su = SimpleNamespace(model=None)
    sec = paper.robot_section(su, designs, paper.Settings.make(quick=True, robot_sampled=False))
    assert seen["names"] == ["proposed"]
    assert sec["available"] and sec["markdown"].startswith("| engine |")
    rows = {c["id"]: c for c in paper.claims({"robot": sec})}
    assert rows["steady_state_nonlinear"]["reproduced"] is True
    md = render_markdown({"robot": sec, "claims": list(rows.values())})
    assert "| nonlinear |" in md
    spatial = {"available": True, "robot": "go2", "dims": {"n_active": 12, "n_input": 12},
               "designs": {"hinf": {"n_variables": 290, "solve_time_s": 0.3}}}
    rows = {c["id"]: c for c in paper.claims({"spatial": spatial})}
    assert rows["spatial_variables"]["reproduced"] is True
    assert rows["spatial_variables"]["ours"] == "290"


def test_interrupted_run_leaves_the_old_report(monkeypatch, tmp_path):
    from hinfwalk.commands.reproduce import reproduce

    out = tmp_path / "rep"
    out.mkdir()
    (out / "report.json").write_text("{}")
    stale = tmp_path / ".rep.tmp-999999999"  # a killed run's leftover (no such process)
    stale.mkdir()

    def boom(settings, progress=None, model=None, lanes=None):
        raise KeyboardInterrupt

    monkeypatch.setattr(paper, "run_all", boom)
    with pytest.raises(KeyboardInterrupt):
        reproduce(out, quick=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rep"]
    assert (out / "report.json").read_text() == "{}"


def test_first_line_names_the_solvers_the_results_report(quick_report):
    """The report's first line lists the solvers read from the results: the continuous
    designs' (each design's own summary), the sampled designs' and the cross-check's."""
    from hinfwalk.experiments.report import solvers_used

    root, out, rc, data = quick_report
    first = (out / "report.md").read_text().splitlines()[2]
    used = {e["summary"]["solver"]["name"] for e in data["designs"].values()
            if e["ok"] and e["method"] in ("hinf", "robust", "observer")}
    cross = {sv["solver"] for row in data["table2"]["rows"].values()
             for sv in (row.get("solvers") or {}).values() if isinstance(sv, dict)} - used
    assert used and cross  # the run solved its designs and cross-checked them
    listed = first.split("continuous SDP designs ", 1)[1].split(";")[0].split(" / ")
    assert set(listed) == used
    assert all(f"{n} (CVXPY)" in first for n in cross) and "Clarabel)" not in first
    assert "sampled-loop" not in first  # the robot section (its sampled designs) skipped
    # the analyses' SDPs (the realizations' BRL bounds, the worst-case brackets' LMI)
    analysis = set(data["realizations"]["brl_solvers"]) | {
        data["realizations"]["worst_case"]["upper_fixed_K_lmi_solver"]} - {None}
    assert analysis and first.count("realization bounds and worst-case LMI ") == 1
    assert all(f"{n} (CVXPY)" in first.split("worst-case LMI ", 1)[1] for n in analysis)
    # negative control: other solvers in the results give another line
    fake = json.loads(json.dumps(data))
    for e in fake["designs"].values():
        if e["ok"] and e["method"] in ("hinf", "robust"):
            e["summary"]["solver"]["name"] = "SCS"
    fake["robot"] = {"sampled_designs": {"robust_sampled": {"ok": True, "summary": {
        "method": "robust", "solver": {"name": "CVXOPT"}}}, "dlqr": {"ok": True, "summary": {
            "method": "clqr", "solver": {"name": "scipy.solve_discrete_are"}}}}}
    line = solvers_used(fake)
    assert line.startswith("solvers: continuous SDP designs SCS") and line != solvers_used(data)
    assert "sampled-loop designs CVXOPT;" in line and "scipy" not in line


def test_independent_stages_ran_in_workers_and_say_so(quick_report):
    """A default run on a machine with several cores hands the realization studies to
    worker processes (their numbers: test_deterministic_for_a_seed recomputes them here)
    and the timings table says which stages ran there."""
    from hinfwalk.experiments.lanes import default_jobs

    _, out, _, data = quick_report
    meta = data["meta"]
    assert meta["jobs"] == default_jobs()
    if meta["jobs"] > 1:
        assert {"realizations", "kappa_sweep"} <= set(meta["stages_in_workers"])
        assert "robot" not in meta["stages_in_workers"]  # skipped in this run
        assert all(meta["stage_times_s"][s] > 0 for s in ("realizations", "kappa_sweep"))
        assert "worker processes beside the other stages" in (out / "report.md").read_text()
    else:
        assert meta["stages_in_workers"] == []


def test_paper_model_section_numbers_against_independent_routes(quick_report):
    """The paper's-model section: its counts and steady-state ranges recomputed here (scipy
    Riccati for CLQR, an SVD of the DC gain), the notebook point's verdicts from numbers."""
    _, out, _, data = quick_report
    sec = data["paper_model"]
    assert sec["available"], sec
    assert (sec["designs"]["proposed"]["n_variables"], sec["clqr_lmi"]["n_variables"],
            sec["designs"]["observer_authors"]["n_variables"]) == (62, 60, 369)
    from hinfwalk.model.paper import paper_model

    m = paper_model()
    X = sla.solve_continuous_are(m.A_r, m.B, 2000 * np.eye(6), 0.5 * np.eye(4))
    K = -np.linalg.solve(0.5 * np.eye(4), m.B.T @ X)
    sv = np.linalg.svd(np.linalg.solve(m.A_r + m.B @ K, m.A_rho), compute_uv=False)
    st = sec["designs"]["clqr"]["steady"]
    assert st["max"] == pytest.approx(0.412 * sv[0], rel=1e-6)
    assert st["ones"] <= st["max"] and st["min"] == 0.0
    nb = sec["notebook"]
    assert nb["resolve"]["certificate"]["valid"] and nb["printed_gains_certificate"]["valid"]
    assert nb["resolve"]["gamma"] == pytest.approx(nb["gamma_printed"], rel=1e-2)
    assert nb["other_order"]["gamma"] > 2 * nb["gamma_printed"]
    ids = {c["id"] for c in data["claims"]}
    assert any(i.startswith("paper_model_") for i in ids)
    md = (out / "report.md").read_text()
    assert "## Table 2 and the claims on the paper's own model" in md
    # the verdict follows the numbers: an other-order optimum near the printed gamma
    from hinfwalk.experiments.paper_model import _explained

    assert _explained(nb)
    fake = json.loads(json.dumps(nb))
    fake["other_order"]["gamma"] = nb["gamma_printed"]
    assert not _explained(fake)
