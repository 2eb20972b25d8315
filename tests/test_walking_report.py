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
    return {"runs": runs, "controllers": {},
            "settings": {"scenarios": ["push", "terrain"], "engines": ["mujoco"],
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


def test_crawl_rows_are_keyed_apart_and_paired_like_for_like(monkeypatch, tmp_path):
    monkeypatch.setattr(walking, "CLAIM_PAIRS", (("a", "b"),))
    trot = _res({("a", "push", 0): True, ("b", "push", 0): False,
                 ("a", "terrain", 0): False, ("b", "terrain", 0): False})
    crawl = _res({("a", "push", 0): False, ("b", "push", 0): True,
                  ("a", "push", 1): False, ("b", "push", 1): False,
                  ("a", "terrain", 0): False, ("b", "terrain", 0): False})
    crawl["settings"]["gait"] = "crawl"
    trot["settings"]["gait"] = "trot"
    trot["crawl"] = crawl
    sec = walking.summary(trot)
    # the trot's fields are the trot's alone: its claim text and counts as without a crawl
    alone = walking.summary({k: v for k, v in trot.items() if k != "crawl"})
    assert {k: v for k, v in sec.items() if k != "crawl"} == alone
    c = next(c for c in sec["claims"] if c["claim"] == "a walks where b falls (mujoco)")
    assert not c["holds"] and "in 0, the reverse in 1" in c["value"]
    # the crawl's rows: under "crawl", its claims named so, paired on its own runs
    assert {(r["method"], r["scenario"], r["runs"], r["falls"])
            for r in sec["crawl"]["table"]} == {("a", "push", 2, 0), ("b", "push", 2, 1),
                                                ("a", "terrain", 1, 0), ("b", "terrain", 1, 0)}
    cc = next(c for c in sec["crawl"]["claims"]
              if c["claim"] == "crawl: a walks where b falls (mujoco)")
    assert cc["holds"] and "of 3 runs" in cc["value"] and "in 1, the reverse in 0" in cc["value"]
    assert not any(c["claim"].startswith("crawl:") for c in sec["claims"])
    # negative control: a crawl whose one fall of each is on a different seed does not hold
    crawl["runs"] = _res({("a", "push", 0): False, ("b", "push", 0): True,
                          ("a", "push", 1): True, ("b", "push", 1): False})["runs"]
    cc = next(c for c in walking.claims(crawl)
              if c["claim"] == "crawl: a walks where b falls (mujoco)")
    assert not cc["holds"] and "in 1, the reverse in 1" in cc["value"]
    # the markdown has the crawl's table after the trot's; a skipped crawl says why
    sec["figures"] = {}
    for r in (sec, sec["crawl"]):
        r["settings"].update(rate_hz=500.0, duration_s=10.0, seeds=2)
    text = walking.write_markdown(sec, tmp_path / "w.md").read_text()
    assert text.index("# Walking: go2 trot") < text.index("## Crawl: go2 crawl")
    assert "| crawl: a walks where b falls (mujoco) |" in text
    sec["crawl"] = walking.summary({**trot, "crawl": {"skipped": "over budget"}})["crawl"]
    assert sec["crawl"] == {"skipped": "over budget"}
    assert "Not run: over budget." in walking.write_markdown(sec, tmp_path / "w.md").read_text()
