"""tools/compare_reports.py: report.json field by field, timings left out."""

from __future__ import annotations

import copy
import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _tool():
    spec = importlib.util.spec_from_file_location("compare_reports",
                                                  ROOT / "tools" / "compare_reports.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


REPORT = {
    "designs": {"hinf": {"gamma": 0.2086, "K": [[1.0, -2.5e3]], "solver": {
        "solve_time_s": 0.01, "iterations": 19}}},
    "claims": [{"id": "solve_time", "ours": "0.0136 s", "reproduced": True},
               {"id": "kappa", "ours": "spread 0.0597", "reproduced": False}],
    "meta": {"stage_times_s": {"model": 1.6}},
    "robot": {"rows": [{"settling_time_s": 0.4, "stands": True, "ss": float("inf")}]},
}


def test_identical_reports_and_timings_differ_only():
    tool = _tool()
    other = copy.deepcopy(REPORT)
    other["designs"]["hinf"]["solver"]["solve_time_s"] = 0.5
    other["claims"][0]["ours"] = "0.0201 s"
    other["meta"]["stage_times_s"]["model"] = 9.0
    assert tool.compare(REPORT, other, 0.0) == []


def test_a_changed_number_flag_or_text_is_reported():
    tool = _tool()
    for path, value in ((("designs", "hinf", "K"), [[1.0, -2.5e3 * (1 + 1e-8)]]),
                        (("designs", "hinf", "solver", "iterations"), 20),
                        (("robot", "rows"), [{"settling_time_s": 0.41, "stands": True,
                                              "ss": float("inf")}]),
                        (("claims",), [REPORT["claims"][0], {"id": "kappa",
                                                             "ours": "spread 0.06",
                                                             "reproduced": False}])):
        other = copy.deepcopy(REPORT)
        node = other
        for k in path[:-1]:
            node = node[k]
        node[path[-1]] = value
        assert tool.compare(REPORT, other, 1e-9), path
    # within the relative tolerance a repeated solve passes, identity does not
    other = copy.deepcopy(REPORT)
    other["designs"]["hinf"]["gamma"] = 0.2086 * (1 + 1e-12)
    assert tool.compare(REPORT, other, 1e-9) == []
    assert tool.compare(REPORT, other, 0.0)
