"""The walking section's table and claim rows (``hinfwalk.experiments.walking``) on rows
made by hand: the claims pair the runs like for like (same scenario, seed, engine)."""

from __future__ import annotations

from hinfwalk.experiments import walking


def _res(falls: dict) -> dict:
    """Runs of two methods on ``push`` seeds 0 and 1 and ``terrain`` seed 0 (MuJoCo);
    ``falls[(method, scenario, seed)]`` says which fell."""
    runs = []
    for (m, sc, s), fell in falls.items():
        runs.append({"method": m, "scenario": sc, "seed": s, "engine": "mujoco",
                     "fell": fell, "time_to_fall_s": 1.0 if fell else None,
                     "distance_m": 1.0, "speed_error_m_s": 0.0, "max_stance_slip_m": 0.0,
                     "peak_torque_nm": 10.0, "base_height_rms_m": 0.002 if m == "a" else 0.003,
                     "attitude_rms_rad": 0.01, "touchdown_timing_error_s": 0.0})
    return {"runs": runs, "settings": {"scenarios": ["push", "terrain"], "engines": ["mujoco"],
                                       "methods": ["a", "b"]}}


def _claim(res, text):
    return next(c for c in walking.claims(res) if c["claim"] == text)


def test_claims_pair_the_runs_like_for_like(monkeypatch):
    monkeypatch.setattr(walking, "CLAIM_PAIRS", (("a", "b"),))
    # a walks where b falls on push seed 0; the reverse nowhere
    res = _res({("a", "push", 0): False, ("b", "push", 0): True,
                ("a", "push", 1): True, ("b", "push", 1): True,
                ("a", "terrain", 0): False, ("b", "terrain", 0): False})
    c = _claim(res, "a walks where b falls (mujoco)")
    assert c["holds"] and "in 1, the reverse in 0" in c["value"] and "of 3 runs" in c["value"]
    # negative control: the same fall counts (1 each), on different seeds: a like-for-like
    # count finds one run each way, so the claim does not hold
    res = _res({("a", "push", 0): False, ("b", "push", 0): True,
                ("a", "push", 1): True, ("b", "push", 1): False,
                ("a", "terrain", 0): False, ("b", "terrain", 0): False})
    c = _claim(res, "a walks where b falls (mujoco)")
    assert not c["holds"] and "in 1, the reverse in 1" in c["value"]
    t = _claim(res, "a leaves less height and attitude error than b on unknown terrain "
                    "(mujoco)")
    assert not t["holds"]  # less height error, the same attitude error
    rows = walking.table(res)
    assert {(r["method"], r["scenario"], r["falls"], r["runs"]) for r in rows} == {
        ("a", "push", 1, 2), ("b", "push", 1, 2), ("a", "terrain", 0, 1),
        ("b", "terrain", 0, 1)}
