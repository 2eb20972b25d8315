"""The trade-off fronts (:mod:`hinfwalk.experiments.fronts`).

* the closed-form DC response of the sampled loop equals the steady state of the law
  stepped as the robot runs it on the ZOH plant (1e-9 of ``||rho||``); the negative
  control: the closed form of the loop without the held-torque feedback ``K_u`` (the
  continuous formula ``(A_r + B K)^-1``) misses it by orders of magnitude more;
* the like-for-like claim logic on two synthetic pairs of integral fronts, one where the
  integral DLQR wins at every matched effort and one where it loses, and a crossing pair;
* a tiny front of the DLQR families on the flat quadruped (the designs take
  milliseconds), with the cross-checks of every point and one nonlinear-robot run.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from hinfwalk.experiments import fronts as fr
from hinfwalk.model.flat_quadruped import flat_quadruped_model


@pytest.fixture(scope="module")
def fq():
    return flat_quadruped_model()


def _dlqr(model, q, integral=False):
    return fr.family_design(model, fr.FAMILIES["dlqr_integral" if integral else "dlqr"], q)


def test_dc_closed_form_equals_the_simulated_steady_state(fq):
    ctrl = _dlqr(fq, 2e4)
    rho = np.linspace(-1.0, 1.0, fq.n_static) * 0.05
    A, E, Cz, _ = fr.sampled_loop_of(ctrl, fq, 1000.0)
    z_closed = fr.dc_response(A, E, Cz, rho)
    rad = float(np.max(np.abs(np.linalg.eigvals(A))))
    sim = fr.simulate_linear_loop(ctrl, fq, rho, 1000.0, steps=fr.settling_steps(rad))
    err = abs(sim["ss_error"] - np.linalg.norm(z_closed)) / np.linalg.norm(rho)
    assert err < 1e-9
    # negative control: the continuous closed form u = K r (no K_u, no delay) is a
    # different steady state, far outside the tolerance
    z_cont = np.linalg.solve(fq.A_r + fq.B @ ctrl.K, -fq.A_rho @ rho)
    miss = abs(sim["ss_error"] - np.linalg.norm(z_cont)) / np.linalg.norm(rho)
    assert miss > 1e-3


def _front(errs_by_gain):
    return [{"ok": True, "gain_norm_2": g, "peak_torque": 10.0 * math.sqrt(g),
             "window_error_linear": e} for g, e in errs_by_gain]


def _res(robust_pts, dlqr_pts):
    return {"available": True, "families": {
        "robust_integral": {"label": "robust + I", "integral": True, "points": robust_pts},
        "dlqr_integral": {"label": "DLQR + I", "integral": True, "points": dlqr_pts}}}


def test_like_for_like_where_integral_dlqr_wins_and_where_it_loses():
    gains = [300.0, 450.0, 700.0, 1000.0]
    robust = _front([(g, 1e-3 * (300 / g)) for g in gains])
    dlqr_better = _front([(g * 0.9, 0.5e-3 * (300 / g)) for g in gains])  # half the error
    dlqr_worse = _front([(g * 1.1, 3e-3 * (300 / g)) for g in gains])  # three times
    win = fr.like_for_like(_res(robust, dlqr_better))["robust_integral_vs_dlqr_integral"]
    lose = fr.like_for_like(_res(robust, dlqr_worse))["robust_integral_vs_dlqr_integral"]
    cg = win["linear_gain_norm_2"]
    assert cg["dominant"] == "dlqr_integral" and cg["b_wins"] == len(cg["matched"])
    # the matched error is read off the fronts by log-log interpolation: at ||K|| = 500 the
    # robust front is 1e-3 * 300/500 exactly (a power law is a line in log-log)
    for m in cg["matched"]:
        assert m["error_a"] == pytest.approx(0.3 / m["effort"], rel=1e-9)
        assert m["error_b"] == pytest.approx(0.5e-3 * 300 * 0.9 / m["effort"], rel=1e-9)
        assert m["held"] == []
    lo, hi = cg["overlap"]
    assert lo == pytest.approx(300.0) and hi == pytest.approx(900.0)
    # fronts with no common range: read as budgets, the one that ends first held at its
    # last error (here the DLQR front, all of it below the robust one's least gain)
    low = _front([(g / 10, 0.5e-3) for g in gains])
    b = fr.like_for_like(_res(robust, low))["robust_integral_vs_dlqr_integral"]
    cb = b["linear_gain_norm_2"]
    assert cb["overlap"] == pytest.approx([300.0, 1000.0])
    assert all(m["held"] == ["dlqr_integral"] and m["error_b"] == pytest.approx(0.5e-3)
               for m in cb["matched"])
    # robust 1e-3 at 300 .. 3e-4 at 1000 against DLQR's 5e-4 from 100: crossing at 600
    assert cb["dominant"] == "mixed"
    assert lose["linear_gain_norm_2"]["dominant"] == "robust_integral"
    rows_win = {r["cid"]: r for r in fr.claim_rows({**_res(robust, dlqr_better),
                                                    "comparisons": {"x": win}})}
    rows_lose = {r["cid"]: r for r in fr.claim_rows({**_res(robust, dlqr_worse),
                                                     "comparisons": {"x": lose}})}
    assert rows_win["steady_state_x"]["ok"] is False
    assert rows_lose["steady_state_x"]["ok"] is True
    # a crossing pair is "mixed" and not counted for the H-inf family
    cross = _front([(g, 2e-3 * (300 / g) ** 2) for g in gains])
    c = fr.like_for_like(_res(robust, cross))["robust_integral_vs_dlqr_integral"]
    assert c["linear_gain_norm_2"]["dominant"] == "mixed"
    # a front with no point is not compared
    d = fr.like_for_like(_res(robust, []))["robust_integral_vs_dlqr_integral"]
    assert d["linear_gain_norm_2"]["overlap"] is None
    assert fr.claim_rows({**_res(robust, []), "comparisons": {"x": d}})[0]["ok"] is None


def test_tiny_front_on_the_flat_quadruped(fq):
    # weights of 2e4 and more: the slowest mode decays within ~30 000 samples
    st = fr.FrontSettings(points=2, families=("dlqr", "dlqr_integral"), engines=("nonlinear",),
                          engine_points=1, worst_case_points=0, engine_families=("dlqr",),
                          ranges={"dlqr": (2e4, 2e6), "dlqr_integral": (2e4, 2e6)})
    res = fr.fronts(fq, st)
    for name in st.families:
        pts = res["families"][name]["points"]
        assert len(pts) == 2 and all(p["ok"] and p["stable"] for p in pts)
        for p in pts:
            assert p["ss_check"] < 1e-9
            assert p["hinf_norm"] == pytest.approx(p["hinf_norm_control"], rel=1e-6)
            assert p["peak_torque"] == pytest.approx(p["peak_torque_matrix"], rel=1e-9)
            assert p["dc_gain"] <= p["hinf_norm"] * (1 + 1e-9)  # DC is one frequency
        # a larger weight gives a larger gain and less DC error (the front's direction)
        assert pts[1]["gain_norm_2"] > pts[0]["gain_norm_2"]
    d = res["families"]["dlqr"]["points"]
    assert d[1]["dc_gain"] < d[0]["dc_gain"]
    assert all(p.get("engines") is None for p in res["families"]["dlqr_integral"]["points"])
    # integral action: no DC error, an error left at the end of the window
    for p in res["families"]["dlqr_integral"]["points"]:
        assert p["ss_error_linear"] < 1e-12 < p["window_error_linear"]
    # the robot's steady error near the linear prediction over the same window, from the
    # same measured start (no integral action; the nonlinear robot differs by its
    # linearization error: measured 0.0129 against 0.0140 at Q = 2e6 I), and its peak
    # torque near the linear run's (37.5 against 39.6 N m)
    eng = d[-1]["engines"]["nonlinear"]
    assert not eng["diverged"]
    assert eng["ss_error"] == pytest.approx(d[-1]["window_error_linear"], rel=0.15)
    assert eng["peak_torque"] == pytest.approx(d[-1]["peak_torque"], rel=0.1)
    assert "robust_vs_dlqr" not in res["comparisons"]
    assert "| dlqr |" in res["markdown"]


def test_reproduce_collects_the_fronts_recomputes_the_claims_and_draws(tmp_path):
    """The glue of ``hinfwalk reproduce`` (the stage itself: the tiny front above): the
    section is collected into the results, the steady-state claim rows are made from its
    comparisons, its figure is drawn; ``--skip fronts`` leaves a reason."""
    from hinfwalk.commands import reproduce as rep
    from hinfwalk.experiments.lanes import Lanes

    gains = [300.0, 450.0, 700.0, 1000.0]
    sec = _res(_front([(g, 1e-3 * (300 / g)) for g in gains]),
               _front([(g * 0.9, 0.5e-3 * (300 / g)) for g in gains]))
    for f in sec["families"].values():
        for p in f["points"]:
            p["stable"] = True
    sec["comparisons"] = fr.like_for_like(sec)
    results: dict = {"meta": {}, "errors": {}}
    with Lanes(1) as lanes:
        task = lanes.submit("fronts", lambda progress=None: sec, progress=True)
        draw = rep._fronts(results, task, (), lambda m: None)
    assert results["fronts"] is sec and results["meta"]["stage_times_s"]["fronts"] >= 0
    rows = {c["id"]: c for c in results["claims"]}
    row = rows["steady_state_robust_integral_vs_dlqr_integral"]
    assert row["reproduced"] is False and "dlqr_integral" in row["why"]
    assert draw(tmp_path) is None
    assert (tmp_path / fr.FIGURE).read_bytes()[:4] == b"\x89PNG"
    skipped: dict = {"claims": []}
    assert rep._fronts(skipped, None, ("fronts",), lambda m: None) is None
    assert skipped["fronts"]["available"] is False
    row = {c["id"]: c for c in skipped["claims"]}["steady_state_fronts"]
    assert row["reproduced"] is None and "--skip fronts" in row["why"]


def test_a_dominated_point_is_not_on_the_front():
    """More effort and more error: off the Pareto front (so a knob that is not monotone in
    the effort still gives a decreasing front)."""
    pts = [{"e": 1.0, "y": 3.0}, {"e": 2.0, "y": 1.0}, {"e": 1.5, "y": 4.0}, {"e": 3.0, "y": 2.0}]
    xs, ys = fr.pareto_curve(pts, "e", "y")
    assert xs.tolist() == [1.0, 2.0] and ys.tolist() == [3.0, 1.0]
