"""The robot-run claim ("the H-inf design leaves far less steady-state error than CLQR")
evaluated on real runs of two designs that differ, not on a fabricated ``holds: True``.

At 5 kHz (one sample of delay) both the gain-capped robust design (``max_gain=500``) and
the paper's CLQR stand on the nonlinear robot. Their linear steady-state predictions are
0.0549 and 0.0130 (rho scaled by the robot experiment's factor): the capped design leaves
more error, so the claim cannot come out True; it is False where the two gains are of
matched effort and has no verdict (None) where they are not.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from hinfwalk.design.api import design
from hinfwalk.experiments import paper
from hinfwalk.experiments.robot_runs import robot_runs
from hinfwalk.model.flat_quadruped import flat_quadruped_model


@pytest.mark.slow
def test_claim_on_real_runs_of_different_designs():
    m = flat_quadruped_model()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ctrls = {"robust_500": design(m, "robust", max_gain=500.0, rate=None),
                 "clqr": design(m, "clqr", rate=None)}
    res = robot_runs(ctrls, m, engines=("nonlinear",), scenarios=("offset",), quick=True,
                     rate=5000.0, fallback_rate=None)
    rows = {r["design"]: r for r in res["rows"]}
    assert not rows["robust_500"]["diverged"] and not rows["clqr"]["diverged"]
    # the linear predictions, recomputed here from K: -(A_r + B K)^-1 A_rho rho for the
    # run's rho (the rows' own value, checked against this closed form)
    from hinfwalk.simulate.scenarios import physical_offset

    _, rho = physical_offset(m)
    rho_lin = {}
    for name, c in ctrls.items():
        rho_lin[name] = np.linalg.norm(np.linalg.solve(m.A_r + m.B @ c.K, m.A_rho @ rho))
        assert rows[name]["ss_error_linear"] == pytest.approx(rho_lin[name], rel=1e-9)
    ratio_lin = rho_lin["robust_500"] / rho_lin["clqr"]
    assert ratio_lin == pytest.approx(0.0549 / 0.0130, rel=2e-2)
    claim = res["claims"]["nonlinear"]
    # the verdict follows the two runs' numbers
    ratio = rows["clqr"]["ss_error"] / rows["robust_500"]["ss_error"]
    assert claim["ratio_clqr_over_hinf"] == pytest.approx(ratio, rel=1e-12)
    assert claim["best_hinf"] == "robust_500" and claim["clqr_design"] == "clqr"
    # a verdict only at matched effort (||K||_2 within MATCHED_EFFORT); else None
    from hinfwalk.experiments.robot_runs import MATCHED_EFFORT

    effort = (np.linalg.norm(ctrls["robust_500"].K, 2) / np.linalg.norm(ctrls["clqr"].K, 2))
    assert claim["effort_ratio"] == pytest.approx(effort, rel=1e-12)
    matched = bool(1 / MATCHED_EFFORT <= effort <= MATCHED_EFFORT)
    assert claim["matched_effort"] is matched
    assert claim["holds"] is ((ratio > 2.0) if matched else None)
    # measured 0.51: CLQR leaves less error than the capped design, as the linear model says
    assert ratio < 1 and claim["holds"] is not True
    # the report's claim row carries that verdict
    row = {c["id"]: c for c in paper.claims({"robot": {"available": True, **res}})}
    assert row["steady_state_nonlinear"]["reproduced"] is claim["holds"]
    # the integral group has no design here: no verdict
    assert res["claims"]["nonlinear_integral"]["holds"] is None


def test_linear_prediction_of_the_rows_is_the_closed_form():
    """ss_error_linear = ||(A_r + B K)^-1 A_rho (s rho)|| with the robot experiment's rho."""
    from hinfwalk.simulate.scenarios import physical_offset

    m = flat_quadruped_model()
    c = design(m, "clqr", rate=None)
    _, rho = physical_offset(m)
    r_inf = np.linalg.solve(m.A_r + m.B @ c.K, m.A_rho @ rho)
    # docs/simulation.md: CLQR's linear prediction 0.013 at the robot's offset
    assert np.linalg.norm(r_inf) == pytest.approx(0.0130, rel=2e-2)
