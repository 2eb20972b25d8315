"""The designs of Table 2: every controller of :data:`~.settings.DESIGNS`, designed once."""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np

from hinfwalk.errors import HinfwalkError
from hinfwalk.experiments.sections.settings import DESIGNS, Settings, Setup, _solver_kw

__all__ = ["controller_summary", "run_designs"]


def controller_summary(ctrl) -> dict[str, Any]:
    """The scalars of a :class:`~hinfwalk.design.types.Controller` (no matrices but K)."""
    c = ctrl.certificate
    sampled = c.extra.get("sampled") if isinstance(c.extra, dict) else None
    K = np.asarray(ctrl.K, dtype=float)
    return {
        "method": ctrl.method,
        "alpha": ctrl.alpha,
        "beta": ctrl.beta,
        "gamma": float(ctrl.gamma),
        "K": K.tolist(),
        "gain_fro": float(np.linalg.norm(K)),
        "gain_2": float(np.linalg.norm(K, 2)),
        "closed_loop_states": int(np.asarray(ctrl.closed_loop.A).shape[0]),
        "certificate": {
            "valid": bool(c.valid),
            "max_real_eig": float(c.max_real_eig),
            "hinf_norm": float(c.hinf_norm),
            "lmi_margin": float(c.lmi_margin),
            "cond_P": float(c.cond_P),
            "sampled": sampled,
        },
        "solver": {
            "name": ctrl.solver.name,
            "status": ctrl.solver.status,
            "solve_time_s": float(ctrl.solver.solve_time_s),
            "wall_time_s": float(ctrl.solver.wall_time_s),
            "iterations": ctrl.solver.iterations,
            "n_variables": int(ctrl.solver.n_variables),
            "n_solves": int(getattr(ctrl.solver, "n_solves", 1)),
            "tried": list(ctrl.solver.tried),
        },
        "options": dict(ctrl.options),
        "observer": (
            {"eps_best": ctrl.extra.get("eps_best"), "eps_grid": ctrl.extra.get("eps_grid"),
             "state": ctrl.extra.get("state")}
            if ctrl.method == "observer" else None
        ),
    }


def _suggested_scale(message: str) -> float | None:
    """The uncertainty scale a design error message suggests ("scaled by about 0.156")."""
    import re

    m = re.search(r"scaled by about ([0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)", message)
    if not m:
        return None
    try:
        f = float(m.group(1))
    except ValueError:
        return None
    return f if 0 < f < 1 else None


def run_designs(setup_: Setup, settings: Settings,
                progress: Callable[[str], None] | None = None) -> dict[str, dict[str, Any]]:
    """Design every controller of :data:`DESIGNS` once, with the run's solver.

    The robust design is first tried on the model's full uncertainty; if problem
    (21) is infeasible there, it is retried with the ``M`` blocks scaled down (the
    factor the design error suggests, else halving, at most three retries), and the
    entry records the scale (``uncertainty_scale``) and the model it was certified
    for (``model``); the realization studies then use that model.

    Returns
    -------
    dict
        name -> ``{"label", "method", "ok", "controller" (Controller or None),
        "summary" (dict or None), "error" (str or None), "wall_time_s",
        "uncertainty_scale", "attempts", "model"}``. A design that raises a
        :class:`~hinfwalk.errors.HinfwalkError` is reported with ``ok = False`` and
        the message.
    """
    from hinfwalk.design import design
    from hinfwalk.design.backends import native
    from hinfwalk.design.backends.native import kernel

    # load the native solver's compiled iteration before the first timed design (the
    # first solve of a process would otherwise carry its 0.25-0.6 s load); where it is
    # not compiled yet, a background process compiles it and the numpy loop answers
    t_load = native.warm_up() if kernel.ready() else 0.0
    if progress and t_load > 1.0:
        progress(f"native solver's compiled iteration loaded in {t_load:.1f} s")
    out: dict[str, dict[str, Any]] = {}
    for name, method, extra, label in DESIGNS:
        kw: dict[str, Any] = dict(extra)
        for bound in ("max_pole", "max_gain"):
            if bound in kw:
                kw[bound] = getattr(settings, bound)
                label = label.replace(bound, f"{kw[bound]:g}")
        if method != "clqr":
            kw.update(_solver_kw(settings))
        t0 = time.perf_counter()
        entry: dict[str, Any] = {"label": label, "method": method, "options": kw,
                                 "uncertainty_scale": 1.0, "attempts": [],
                                 "model": setup_.model}
        scale = 1.0
        model = setup_.model
        for _attempt in range(4):
            ta = time.perf_counter()
            try:
                with warnings.catch_warnings(record=True) as caught:
                    warnings.simplefilter("always")
                    ctrl = design(model, method, **kw)
                entry.update(ok=True, controller=ctrl, summary=controller_summary(ctrl),
                             error=None, warnings=[str(w.message) for w in caught],
                             uncertainty_scale=scale, model=model)
                entry["attempts"].append({"uncertainty_scale": scale, "ok": True,
                                          "time_s": time.perf_counter() - ta})
                break
            except HinfwalkError as exc:
                msg = f"{type(exc).__name__}: {exc}"
                entry["attempts"].append({"uncertainty_scale": scale, "ok": False,
                                          "time_s": time.perf_counter() - ta,
                                          "error": msg[:400]})
                if not entry["attempts"][0].get("error_full"):
                    entry["attempts"][0]["error_full"] = msg
                entry.update(ok=False, controller=None, summary=None,
                             error=entry["attempts"][0]["error_full"], warnings=[])
                if method != "robust" or model.uncertainty is None:
                    break
                nxt = _suggested_scale(str(exc))
                scale = 0.9 * nxt * scale if nxt is not None else 0.5 * scale
                model = setup_.model.with_uncertainty(setup_.model.uncertainty.scaled(scale))
                if progress:
                    progress(f"design {name}: infeasible at uncertainty scale "
                             f"{entry['attempts'][-1]['uncertainty_scale']:.3g}; retrying at "
                             f"{scale:.3g}")
        for a in entry["attempts"]:
            a.pop("error_full", None)
        entry["wall_time_s"] = time.perf_counter() - t0
        out[name] = entry
        if progress:
            if entry["ok"]:
                s = entry["summary"]
                sc = (f", uncertainty scaled by {scale:.3g}" if scale != 1.0 else "")
                progress(f"design {name}: gamma {s['gamma']:.4g}, ||K||_F {s['gain_fro']:.3g}, "
                         f"{s['solver']['n_variables']} variables, solver "
                         f"{s['solver']['solve_time_s']:.3f} s{sc} [{entry['wall_time_s']:.2f} s]")
            else:
                progress(f"design {name}: FAILED ({entry['error'][:160]})")
    return out


def _ok(designs: dict, name: str):
    d = designs.get(name)
    return d["controller"] if d and d.get("ok") else None

