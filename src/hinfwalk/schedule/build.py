"""Build a gain schedule: one design per grid point, then the midpoint checks.

Layout of the output folder ``s``::

    s/schedule.json                      the index (written atomically after every point)
    s/points/<i>_<j>/model.json          the point's model (the model.json contract)
    s/points/<i>_<j>/controller.json     its design (the controller.json contract)
    s/points/<i>_<j>/point.json          its entry of schedule.json (what --resume reads)

``schedule.json``: ``format``, ``format_version``, ``model`` (the robot), ``axes``
(name -> values), ``method``, ``options`` (the design options), ``model_options``,
``points`` (per point ``index``, ``pose``, ``status`` ``"ok"`` / ``"error"``, ``error``,
``error_type``, ``gamma``, ``hinf_norm``, ``certificate_valid``, ``sampled_stable``,
``warnings``, ``worker``, ``wall_time_s``, ``dir``), ``midpoints`` (per cell
``cell``, ``pose``, ``status``, the results of
:func:`~hinfwalk.schedule.law.check_law`, ``worker``, ``wall_time_s``), ``coverage``,
``complete`` and ``execution`` (mode, scheduler, workers, timings).

Each task (a point's model and design, a cell's check) runs where the
:class:`~hinfwalk.distributed.Executor` sends it and returns plain data; only this
process writes files, so the workers need no shared file system.
"""

from __future__ import annotations

import json
import math
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from hinfwalk._io import dumps, write_atomic
from hinfwalk.distributed import Executor, TaskResult
from hinfwalk.errors import InputError, ModelFormatError
from hinfwalk.schedule.grid import check_axes, point_model
from hinfwalk.schedule.law import GainSchedule, PhysicalLaw, check_law, point_law

__all__ = ["design_point", "check_midpoint", "build_schedule", "FORMAT"]

FORMAT = "hinfwalk.schedule"
FORMAT_VERSION = 1


def _clean(x: Any) -> Any:
    from hinfwalk.design.types import json_safe as clean

    return clean(x)


def _finite(x: Any) -> float | None:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


# ---------------------------------------------------------------------- the tasks
def design_point(robot: str, pose: dict[str, float], method: str, options: dict[str, Any],
                 model_options: dict[str, Any]) -> dict[str, Any]:
    """One grid point: build its model, design its controller (runs on a worker).

    ``options`` are keyword arguments of :func:`hinfwalk.design.design` (every one is
    passed on; ``uncertainty_scale`` first scales the model's ``M`` blocks).

    Returns
    -------
    dict
        ``model`` and ``controller`` (the JSON dictionaries of model.json and
        controller.json) and ``warnings`` (the design's messages).
    """
    from hinfwalk.design import design
    from hinfwalk.model.linear import model_to_dict

    model = point_model(robot, pose, model_options)
    kw = dict(options)
    scale = kw.pop("uncertainty_scale", None)
    target = model
    if scale is not None:
        if model.uncertainty is None:
            raise InputError("uncertainty_scale: the model has no uncertainty blocks")
        target = model.with_uncertainty(model.uncertainty.scaled(float(scale)))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        ctrl = design(target, method, **kw)
    return {"model": model_to_dict(model), "controller": ctrl.to_dict(),
            "warnings": [str(w.message) for w in caught]}


def check_midpoint(robot: str, pose: dict[str, float], model_options: dict[str, Any],
                   law: PhysicalLaw, rate: float | None) -> dict[str, Any]:
    """The true model at ``pose`` under the interpolated ``law`` (runs on a worker)."""
    model = point_model(robot, pose, {**model_options, "uncertainty": None})
    return check_law(model, law, rate=rate)


# ---------------------------------------------------------------------- bookkeeping
def _dirname(index: tuple[int, ...]) -> str:
    return "points/" + "_".join(str(i) for i in index)


def _point_entry(index, pose, res: TaskResult) -> dict[str, Any]:
    entry: dict[str, Any] = {"index": list(index), "pose": pose, "dir": _dirname(index),
                             "worker": res.worker, "wall_time_s": res.wall_time_s}
    if res.ok:
        c = res.value["controller"]
        cert = c.get("certificate", {})
        sampled = cert.get("sampled") or {}
        if cert.get("discrete"):  # a sampled-data design: its own loop's certificate
            sampled = {"stable": bool(cert["discrete"]["spectral_radius"] < 1.0)}
        entry.update(status="ok", error=None, error_type=None, gamma=_finite(c.get("gamma")),
                     hinf_norm=_finite(cert.get("hinf_norm")),
                     certificate_valid=bool(cert.get("valid", False)),
                     sampled_stable=sampled.get("stable"),
                     warnings=res.value.get("warnings", []))
    else:
        entry.update(status="error", error=res.error, error_type=res.error_type,
                     error_kind=res.kind, gamma=None, hinf_norm=None, certificate_valid=False,
                     sampled_stable=None, warnings=[])
    return entry


def _settings(robot, axes, method, options, model_options) -> dict[str, Any]:
    return _clean({"model": robot, "axes": {k: list(v) for k, v in axes.items()},
                   "method": method, "options": options, "model_options": model_options})


def _same(a: Any, b: Any) -> bool:
    return json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)


def _read_done(out: Path, settings: dict[str, Any]) -> dict[tuple[int, ...], dict[str, Any]]:
    """Points of an earlier run with the same settings that need no new run."""
    f = out / "schedule.json"
    try:
        old = json.loads(f.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise InputError(f"--resume: cannot read {f} ({exc}); run without --resume into a new "
                         "folder") from None
    for key in ("model", "axes", "method", "options", "model_options"):
        if not _same(old.get(key), settings[key]):
            raise InputError(
                f"--resume: {f} was written with another '{key}' ({json.dumps(old.get(key))}, "
                f"now {json.dumps(settings[key])}); resume with the same arguments or write into "
                "a new folder"
            )
    done = {}
    for pf in sorted((out / "points").glob("*/point.json")):
        try:
            e = json.loads(pf.read_text())
        except (OSError, json.JSONDecodeError):
            continue
        idx = tuple(int(i) for i in e["index"])
        d = out / e["dir"]
        if e.get("status") == "ok" and (d / "model.json").is_file() and \
                (d / "controller.json").is_file():
            done[idx] = e
        elif e.get("status") == "error" and e.get("error_kind", "task") == "task":
            done[idx] = e  # the design itself failed: running it again gives the same
    return done


def _coverage(cells: int, mids: list[dict[str, Any]]) -> dict[str, Any]:
    checked = [m for m in mids if m.get("status") == "ok"]
    stable = [m for m in checked if m.get("stable")]
    return {
        "cells": cells,
        "checked": len(checked),
        "stable": len(stable),
        "unstable": len(checked) - len(stable),
        "not_checked": cells - len(checked),
        "share_stable": len(stable) / cells if cells else None,
        "share_stable_of_checked": len(stable) / len(checked) if checked else None,
    }


# ---------------------------------------------------------------------- the run
def build_schedule(
    out: str | Path,
    robot: str,
    axes: dict[str, tuple[float, ...]],
    method: str = "robust",
    options: dict[str, Any] | None = None,
    *,
    model_options: dict[str, Any] | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    resume: bool = False,
    progress: bool = True,
    say: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Design every grid point, check every cell's centre, write the schedule folder.

    Parameters
    ----------
    out : path
        The schedule folder (created; an existing schedule there needs ``resume``).
    robot : str
        ``"flat-quadruped"`` or a built-in URDF robot.
    axes : dict
        Axis name -> increasing values (see :mod:`hinfwalk.schedule.grid`).
    method : str
        Design method of every point.
    options : dict
        Keyword arguments of :func:`hinfwalk.design.design` (all passed on); its
        ``rate`` (default 1000 Hz) is also the rate of the midpoints' sampled check.
    model_options : dict
        ``seed``, ``samples``, ``uncertainty`` (see :func:`~hinfwalk.schedule.grid.point_model`).
    workers, scheduler
        Where the tasks run (:class:`~hinfwalk.distributed.Executor`).
    resume : bool
        Keep the points an earlier run with the same settings wrote.
    progress : bool
        Progress bars on stderr.

    Returns
    -------
    dict
        The content of ``schedule.json``.

    Raises
    ------
    InputError
        Bad axes or options, an existing schedule without ``resume``, other settings on
        ``resume``, an unreachable scheduler (before anything is written).
    """
    say = say or (lambda m: None)
    options = dict(options or {})
    model_options = dict(model_options or {})
    check_axes(robot, axes)
    if method == "observer":
        raise InputError("a schedule interpolates state feedbacks u = u0 + K r; the "
                         "observer-based design has dynamics of its own: use hinf, robust or "
                         "clqr")
    if options.get("integral"):
        raise InputError("a schedule interpolates the laws u = u0 + K r and (--discrete) "
                         "u[k+1] = u0 + K r[k] + K_u (u[k] - u0); a sampled-data design with "
                         "integral action (--integral) also holds an integrator state, which "
                         "the schedule does not interpolate: design the points without "
                         "--integral")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out} exists and is not a folder")
    settings = _settings(robot, axes, method, options, model_options)
    done: dict[tuple[int, ...], dict[str, Any]] = {}
    if (out / "schedule.json").exists():
        if not resume:
            raise InputError(f"{out / 'schedule.json'} exists: add --resume to finish it, or "
                             "write into another folder")
        done = _read_done(out, settings)
    names = list(axes)
    shape = tuple(len(axes[k]) for k in names)
    indices = [tuple(int(i) for i in idx) for idx in np.ndindex(*shape)]

    def pose_of(idx):
        return {k: float(axes[k][i]) for k, i in zip(names, idx, strict=True)}

    todo = [idx for idx in indices if idx not in done]
    rate = options.get("rate", 1000.0)
    t0 = time.perf_counter()
    with Executor(workers, scheduler) as ex:  # connects (or fails) before anything is written
        execution = ex.describe()
        out.mkdir(parents=True, exist_ok=True)
        entries: dict[tuple[int, ...], dict[str, Any]] = dict(done)
        data: dict[str, Any] = {"format": FORMAT, "format_version": FORMAT_VERSION, **settings,
                                "points": [], "midpoints": [], "coverage": None,
                                "complete": False, "execution": execution}

        def write_index():
            data["points"] = [entries[i] for i in indices if i in entries]
            write_atomic(out / "schedule.json", dumps(_clean(data)))

        write_index()
        if done:
            say(f"resuming: {len(done)} of {len(indices)} points already written")
        tasks = [(idx, (robot, pose_of(idx), method, options, model_options)) for idx in todo]
        t_points = time.perf_counter()
        for res in ex.map(design_point, tasks, progress="points" if progress else None):
            idx = res.key
            d = out / _dirname(idx)
            if res.ok:
                write_atomic(d / "model.json", dumps(res.value["model"]))
                write_atomic(d / "controller.json", dumps(res.value["controller"]))
            entry = _point_entry(idx, pose_of(idx), res)
            write_atomic(d / "point.json", dumps(_clean(entry)))
            entries[idx] = entry
            write_index()
        t_points = time.perf_counter() - t_points

        # midpoints: the interpolated law on the true model at every cell's centre
        sched = _schedule_from_folder(out, data["axes"], [entries[i] for i in indices], method)
        cells = sched.cells()
        mids: dict[tuple[int, ...], dict[str, Any]] = {}
        mtasks = []
        for cell, pose in cells:
            bad = [c for c in sched.corners_of(cell) if c not in sched.laws]
            base = {"cell": list(cell), "pose": pose}
            if bad:
                mids[cell] = {**base, "status": "skipped",
                              "error": f"corner {_dirname(bad[0])[7:]} has no design",
                              "stable": None}
                continue
            gam = [entries[c].get("hinf_norm") for c in sched.corners_of(cell)]
            base["corners_hinf_norm_max"] = max((g for g in gam if g is not None), default=None)
            mids[cell] = base
            mtasks.append((cell, (robot, pose, model_options, sched.law(**pose), rate)))
        t_mid = time.perf_counter()
        for res in ex.map(check_midpoint, mtasks, progress="midpoints" if progress else None):
            m = mids[res.key]
            m.update(worker=res.worker, wall_time_s=res.wall_time_s)
            if res.ok:
                m.update(status="ok", error=None, **res.value)
            else:
                m.update(status="error", error=res.error, stable=None)
        t_mid = time.perf_counter() - t_mid
        data["midpoints"] = [mids[c] for c, _ in cells]
        data["coverage"] = _coverage(len(cells), data["midpoints"])
        data["complete"] = True
        ok = sum(1 for e in entries.values() if e["status"] == "ok")
        data["execution"] = {**execution, "points_run": len(todo), "points_resumed": len(done),
                             "points_ok": ok, "points_failed": len(indices) - ok,
                             "points_time_s": t_points, "midpoints_time_s": t_mid,
                             "total_time_s": time.perf_counter() - t0}
        write_index()
    return _clean(data)


def _schedule_from_folder(out: Path, axes, entries, method) -> GainSchedule:
    from hinfwalk.design.types import load_controller
    from hinfwalk.model.linear import load_model

    laws, errors = {}, {}
    for e in entries:
        idx = tuple(e["index"])
        if e["status"] != "ok":
            errors[idx] = e.get("error")
            continue
        d = out / e["dir"]
        try:
            laws[idx] = point_law(load_model(d / "model.json"), load_controller(d))
        except (ModelFormatError, InputError) as exc:
            errors[idx] = str(exc)
    return GainSchedule(axes, laws, method=method, errors=errors)
