"""Report section: the designs for one spatial quadruped from URDF.

:func:`spatial_section` builds the robot's model through the same code as the flat
quadruped (:func:`hinfwalk.model.robots.builtin_model`), runs the nominal H-infinity,
robust H-infinity and CLQR designs (and the observer baseline when asked), and
reports for each: the bound gamma, the certificate, the design times, CVXPY's count
of decision variables and the steady-state error caused by a contact offset.

The contact offset
------------------
Every foot's real ground contact sits ``offset_mm`` (default 5 mm, the size of the
uncertainty box) ahead of (+x) the modelled one. The robot then rests on a static
state ``rho = N_perp^T [0; J^+ d]``
(:func:`hinfwalk.model.linearize.static_state_from_contact_offset`), and the closed
loop ``r' = (A_r + B K) r + A_rho rho`` settles at
``r_ss = -(A_r + B K)^-1 A_rho rho``; the section reports ``||r_ss||`` (mixed units:
m/s, rad/s in the velocity half, m, rad in the position half) and the largest
position-part entry. For every design (the observer's included) it also reports
``||z_ss||`` from the design's own closed loop ``(A, B, C, D)`` from rho to z:
``z_ss = (D - C A^-1 B) rho``.

The observer baseline costs about 100 s on go2 (830 decision variables, a grid of
SDPs), so it runs only with ``observer=True``.
"""

from __future__ import annotations

import time
import warnings
from typing import Any

import numpy as np

from hinfwalk.errors import HinfwalkError
from hinfwalk.model.linearize import static_state_from_contact_offset

__all__ = ["contact_offset_rho", "steady_state_error", "spatial_section"]


def contact_offset_rho(model, offset_mm: float = 5.0) -> np.ndarray:
    """Static state of every contact displaced ``offset_mm`` along world +x."""
    rows = [c["rows"] for c in model.parameters["contacts"]]
    d = np.concatenate([[offset_mm * 1e-3 if r == 0 else 0.0 for r in rr] for rr in rows])
    return static_state_from_contact_offset(model, d)


def steady_state_error(model, K: np.ndarray, rho: np.ndarray) -> dict[str, float]:
    """``r_ss = -(A_r + B K)^-1 A_rho rho``: its norm and the largest position entry."""
    Acl = model.A_r + model.B @ K
    r_ss = -np.linalg.solve(Acl, model.A_rho @ rho)
    n = r_ss.size
    return {
        "norm": float(np.linalg.norm(r_ss)),
        "max_velocity_part": float(np.abs(r_ss[: n // 2]).max()),
        "max_position_part": float(np.abs(r_ss[n // 2 :]).max()),
    }


def spatial_section(
    robot: str = "go2",
    quick: bool = False,
    *,
    methods: tuple[str, ...] | None = None,
    observer: bool = False,
    offset_mm: float = 5.0,
    solver: str | None = None,
) -> dict[str, Any]:
    """Designs, certificates, steady-state errors and times for one spatial quadruped.

    Parameters
    ----------
    robot : str
        A built-in robot name (go2, solo12, anymal, anymal-c; talos and g1 work too).
    quick : bool
        Fewer uncertainty samples (8 instead of 32).
    methods : tuple of str, optional
        Default ``("hinf", "robust", "clqr")``, plus ``"observer"`` with ``observer=True``.
    observer : bool
        Add the observer-based baseline (about 100 s on go2).
    offset_mm : float
        Contact offset of the steady-state error (see the module docstring).
    solver : str, optional
        Passed to :func:`hinfwalk.design.design`.

    Returns
    -------
    dict
        ``robot``, ``dims``, ``model_time_s``, ``uncertainty`` (sampling box and count),
        ``contact_offset_mm``, and ``designs``: per method ``gamma``, ``certificate``,
        ``valid``, ``solve_time_s``, ``wall_time_s``, ``n_variables``, ``gain_norm``,
        ``steady_state``; a design that raised has ``error`` instead.
    """
    from hinfwalk.design import design
    from hinfwalk.model.robots import builtin_model

    if methods is None:
        methods = ("hinf", "robust", "clqr") + (("observer",) if observer else ())
    t0 = time.perf_counter()
    model = builtin_model(robot, samples=8 if quick else 32)
    t_model = time.perf_counter() - t0
    rho = contact_offset_rho(model, offset_mm)
    out: dict[str, Any] = {
        "robot": robot,
        "dims": model.dims,
        "model_time_s": t_model,
        "uncertainty": model.parameters.get("uncertainty", {}).get("box"),
        "uncertainty_samples": model.parameters.get("uncertainty", {}).get("samples"),
        "contact_offset_mm": offset_mm,
        "rho_norm": float(np.linalg.norm(rho)),
        "open_loop_max_real_eig": float(np.linalg.eigvals(model.A_r).real.max()),
        "designs": {},
    }
    for meth in methods:
        t1 = time.perf_counter()
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                ctrl = design(model, meth, **({"solver": solver} if solver else {}))
        except HinfwalkError as exc:
            out["designs"][meth] = {
                "error": f"{type(exc).__name__}: {exc}",
                "wall_time_s": time.perf_counter() - t1,
            }
            continue
        c = ctrl.certificate
        K = np.asarray(ctrl.K)
        entry = {
            "gamma": float(ctrl.gamma),
            "valid": bool(c.valid),
            "certificate": {
                "max_real_eig": float(c.max_real_eig),
                "hinf_norm": float(c.hinf_norm),
                "lmi_margin": float(c.lmi_margin),
                "cond_P": float(c.cond_P),
            },
            "solver": ctrl.solver.name,
            "solve_time_s": float(ctrl.solver.solve_time_s),
            "wall_time_s": float(ctrl.solver.wall_time_s),
            "n_variables": int(ctrl.solver.n_variables),
            "gain_norm": float(np.linalg.norm(K, 2)),
        }
        if K.shape == (model.n_input, model.n_active):
            entry["steady_state"] = steady_state_error(model, K, rho)
        cl = ctrl.closed_loop
        try:
            z_ss = np.asarray(cl.D) @ rho - np.asarray(cl.C) @ np.linalg.solve(
                np.asarray(cl.A), np.asarray(cl.B) @ rho
            )
            entry["steady_state_output_norm"] = float(np.linalg.norm(z_ss))
        except (ValueError, np.linalg.LinAlgError):
            entry["steady_state_output_norm"] = None
        out["designs"][meth] = entry
    out["total_time_s"] = time.perf_counter() - t0
    return out
