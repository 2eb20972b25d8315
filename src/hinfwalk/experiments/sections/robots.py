"""The robot sections: the nonlinear-robot / MuJoCo table with the designs for the sampled
loop, the spatial quadruped, and their claims (the steady-state claims like for like)."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from hinfwalk.errors import HinfwalkError
from hinfwalk.experiments.sections.designs import controller_summary
from hinfwalk.experiments.sections.records import Claim, _get, collector
from hinfwalk.experiments.sections.settings import (
    PAPER,
    SAMPLED_DESIGNS,
    Settings,
    Setup,
    _solver_kw,
)

__all__ = ["robot_section", "spatial_section", "robot_claims", "spatial_claims"]


def robot_section(setup_: Setup, designs: dict, settings: Settings,
                  progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """The nonlinear-robot and MuJoCo table (:mod:`hinfwalk.experiments.robot_runs`)."""
    from hinfwalk.design import design
    from hinfwalk.experiments import robot_runs as rr

    ctrls = {n: e["controller"] for n, e in designs.items() if e.get("ok")}
    sampled: dict[str, dict[str, Any]] = {}
    if settings.robot_sampled:
        for name, method, extra, label in SAMPLED_DESIGNS:
            t0 = time.perf_counter()
            kw = dict(extra)
            if method != "clqr":
                kw.update(_solver_kw(settings))
            try:
                ctrl = design(setup_.model, method, discrete=True, rate=settings.robot_rate,
                              **kw)
            except HinfwalkError as exc:
                sampled[name] = {"label": label, "ok": False,
                                 "error": f"{type(exc).__name__}: {exc}"[:400]}
                continue
            ctrls[name] = ctrl
            sampled[name] = {"label": label, "ok": True, "summary": controller_summary(ctrl),
                             "discrete": ctrl.certificate.extra.get("discrete"),
                             "wall_time_s": time.perf_counter() - t0}
            if progress:
                progress(f"design {name}: {time.perf_counter() - t0:.1f} s")
    data = rr.robot_runs(ctrls, setup_.model, quick=settings.quick, progress=progress,
                         rate=settings.robot_rate, torque_limit=settings.robot_torque_limit)
    data["markdown"] = rr.table_markdown(data)
    return {"available": True, "sampled_designs": sampled, **data}


def spatial_section(settings: Settings) -> dict[str, Any]:
    """The spatial-quadruped section (:mod:`hinfwalk.experiments.spatial`)."""
    from hinfwalk.experiments.spatial import spatial_section as _spatial

    return {"available": True, **_spatial(robot="go2", quick=settings.quick)}


def robot_claims(results: dict[str, Any]) -> list[Claim]:
    """The steady-state claims like for like: the robot runs' rows
    (:func:`hinfwalk.experiments.robot_runs.claim_rows`) and the trade-off fronts' rows
    (:func:`hinfwalk.experiments.fronts_compare.claim_rows`).
    """
    out: list[Claim] = []
    add = collector(out)

    # steady-state claims like for like: the robot runs at the report's tunings (a verdict
    # only at matched ||K||_2) and the trade-off fronts (whole sweeps at matched effort)
    from hinfwalk.experiments import fronts as _fronts
    from hinfwalk.experiments import robot_runs as _rr

    for row in _rr.claim_rows(_get(results, "robot")) + _fronts.claim_rows(
            _get(results, "fronts")):
        add(**row)

    return out


def spatial_claims(results: dict[str, Any]) -> list[Claim]:
    """The spatial quadruped's decision-variable count."""
    out: list[Claim] = []
    add = collector(out)

    sp = _get(results, "spatial", default={}) or {}
    nvs = None
    for path in (("designs", "hinf", "n_variables"), ("designs", "proposed", "n_variables"),
                 ("n_variables", "hinf"), ("n_variables",)):
        v = _get(sp, *path)
        if isinstance(v, int | float) and not isinstance(v, bool):
            nvs = int(v)
            break
    dims = _get(sp, "dims", default={}) or {}
    if nvs is None:
        add("spatial_variables", "a spatial quadruped (12 active states) gives 288 decision "
            "variables", "288", "n/a", None, sp.get("reason", "spatial section not available"))
    else:
        n, m = dims.get("n_active"), dims.get("n_input")
        ok = nvs == PAPER["spatial_n_variables"] or nvs - 2 == PAPER["spatial_n_variables"]
        why = (f"{sp.get('robot', 'spatial robot')}: n = {n}, m = {m}: P (n x n) + U (m x n) "
               f"+ gamma + eta = {nvs}")
        if ok and nvs != PAPER["spatial_n_variables"]:
            why += ("; the paper's 288 is P + U without the two scalars (its flat count 62 "
                    "includes them)")
        add("spatial_variables", "a spatial quadruped (12 active states) gives 288 decision "
            "variables", "288", str(nvs), bool(ok), why)

    return out
