"""The kappa sweep's worst-case bracket at kappa = 1 taken from the realization study
(``kappa_sweep(shared_bracket=True)`` then ``share_bracket``): the same entries as the
sweep computing all of them, one bracket fewer; negative control: without a usable study
the bracket is computed."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from hinfwalk.analysis import realizations as analysis
from hinfwalk.experiments import paper
from hinfwalk.experiments.sections import realizations as section


def _fakes(monkeypatch):
    calls: list[float] = []

    def bracket(model, K, kappa, settings):
        calls.append(float(kappa))
        return {"kappa": float(kappa), "lower": kappa, "upper": 2 * kappa,
                "upper_method": "mu", "lower_F": [np.eye(2) * kappa]}

    def sweep(model, K, kappas, count, seed, **kw):
        studies = [{"gamma_brl": [k, 2 * k], "brl_solvers": ["CLARABEL"]} for k in kappas]
        return {"kappas": [float(k) for k in kappas], "count_per_kappa": count,
                "studies": studies, "spread": [k for k in kappas],
                "n_unstable": [0 for _ in kappas], "nominal_hinf_norm": 0.1}

    monkeypatch.setattr(section, "_worst_case_bracket", bracket)
    monkeypatch.setattr(analysis, "kappa_sweep", sweep)
    model = SimpleNamespace(uncertainty=object())
    designs = {"robust": {"ok": True, "controller": SimpleNamespace(K=np.zeros((1, 2)),
                                                                     gamma=1.0),
                          "model": model, "uncertainty_scale": 1.0}}
    su = SimpleNamespace(model=model)
    return calls, designs, su, paper.Settings.make(quick=True)


def test_bracket_taken_from_the_study_equals_the_computed_one(monkeypatch):
    calls, designs, su, st = _fakes(monkeypatch)
    full = section.kappa_sweep(su, designs, st)
    assert calls == [0.5, 1.0, 2.0]
    calls.clear()
    part = section.kappa_sweep(su, designs, st, shared_bracket=True)
    assert calls == [0.5, 2.0] and part["worst_case"][1] is None
    study = {"available": True, "design": "robust", "uncertainty_scale": 1.0,
             "worst_case": section._worst_case_bracket(None, None, 1.0, st)}
    calls.clear()
    done = section.share_bracket(part, study, su, designs, st)
    assert not calls  # nothing computed: taken from the study, without its worst F
    assert done["worst_case"] == full["worst_case"] and done["kappas"] == full["kappas"]
    assert "lower_F" not in done["worst_case"][1]
    # negative controls: a failed study, one of another design or at another kappa gives
    # no bracket to take; it is computed (the same entry)
    for other in ({"available": False, "reason": "stage failed"},
                  {**study, "design": "proposed"},
                  {**study, "worst_case": {**study["worst_case"], "kappa": 0.5}}):
        calls.clear()
        again = section.share_bracket(part, other, su, designs, st)
        assert calls == [1.0] and again["worst_case"] == full["worst_case"]
