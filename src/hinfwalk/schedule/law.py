"""Gain schedules on the physical state: each point's law, their interpolation, the checks.

Why not interpolate ``K``
-------------------------
A design's gain acts on the active states ``r = N^T (x - x0)`` of its pose, and the
null-space basis ``N`` is unique only up to a rotation: two neighbouring poses can
have bases that differ by a rotation ``R`` (``N' = N R``), and then the same physical
feedback has the gains ``K`` and ``K' = K R``. An average of ``K`` and ``K'`` is no
feedback of either. The law on the physical state does not depend on the basis::

    u = u0 + Kx e(x),   Kx = K N^T,   e(x) = [v - v0; q (-) q0]          (the point's law)

(``q (-) q0`` the configuration difference in the tangent space: ``q - q0`` for the
flat quadruped; Pinocchio's ``difference`` for a free-flyer base) because
``K' N'^T = K R R^T N^T = K N^T``. A :class:`GainSchedule` interpolates
``(Kx, x0, u0)`` multilinearly between the grid points (the configurations of a
free-flyer base are interpolated on their coordinates and the quaternion
renormalized).

Sampled-data laws
-----------------
A sampled-data design (``controller.sampling``, (D2) of docs/sampled.md, without
integral action) runs ``u[k+1] = u0 + K r[k] + K_u (u[k] - u0)``; its physical law is
``(Kx, K_u, x0, u0)`` at its ``rate_hz``. ``K_u`` acts on the torque deviation, which
means the same at every pose: it is interpolated as it is. A schedule's laws share one
rate. Integral action is refused (its integrator state is not interpolated).

Midpoint check
--------------
Between the points nothing is certified. :func:`check_law` takes the true model at a
pose (its own ``A_r, B, A_rho, N, N_perp, x0, u0``) and the interpolated law there and
computes what the law does on it: the gain on that model's active states
``K_c = Kx N``, the static-state input ``A_rho + B Kx N_perp`` (zero at a grid point,
where ``Kx N_perp = K N^T N_perp = 0``), and the closed loop's stability, exact
H-infinity norm (rho -> z) and, at a control rate, the spectral radius and the exact
discrete norm of the sampled loop (zero-order hold, one sample of delay, as in the
design's sampled-data certificate). The interpolated ``x0, u0`` differ from the true
equilibrium: the difference is a constant torque ``b = u0_law - u0 + Kx d0``
(``d0`` the law's reference minus the true one in the tangent space), reported with
the steady shift of ``r`` it causes, ``||(A_r + B K_c)^-1 B b||``. A sampled-data law is
checked on its own loop (D4) at its rate: ``[Kx N, K_u]`` on the true model's augmented
plant (``design.discrete``), ``rho`` entering through ``Kx N_perp`` on the ``u`` rows;
the continuous entries are ``None``.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hinfwalk._io import read_json
from hinfwalk.errors import InputError, ModelFormatError
from hinfwalk.model.linear import ConstrainedLinearModel

__all__ = ["PhysicalLaw", "GainSchedule", "point_law", "check_law", "config_difference"]


def _ff_model():
    import pinocchio as pin

    m = pin.Model()
    m.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "base")
    return m


_FF: list = []


def config_difference(q0: np.ndarray, q: np.ndarray, nv: int) -> np.ndarray:
    """``q (-) q0`` in the tangent space (size ``nv``).

    ``nq == nv``: ``q - q0``; ``nq == nv + 1``: a free-flyer base (Pinocchio's
    ``[x, y, z, qx, qy, qz, qw]`` first, its ``difference``) and the joints subtracted.
    """
    q0 = np.asarray(q0, dtype=float)
    q = np.asarray(q, dtype=float)
    if q.size == nv:
        return q - q0
    if q.size != nv + 1:
        raise InputError(f"a configuration of {q.size} entries does not fit {nv} velocities")
    import pinocchio as pin

    if not _FF:
        _FF.append(_ff_model())
    base = pin.difference(_FF[0], q0[:7], q[:7])
    return np.concatenate([base, q[7:] - q0[7:]])


@dataclass(frozen=True)
class PhysicalLaw:
    """``u = u0 + Kx [v - v0; q (-) q0]``: a state feedback on the physical state.

    Attributes
    ----------
    Kx : ndarray, shape (m, 2 nv)
        Gain on the tangent-space error ``[dv; dq]``.
    x0 : ndarray, shape (nv + nq,)
        Reference state ``[v0; q0]``.
    u0 : ndarray, shape (m,)
        Feedforward torque.
    K_u : ndarray, shape (m, m), optional
        Of a sampled-data law ``u[k+1] = u0 + Kx e[k] + K_u (u[k] - u0)``: the gain on the
        held torque's deviation; ``None`` for a static law.
    rate_hz : float, optional
        The sampled-data law's rate (``None`` for a static law).
    """

    Kx: np.ndarray
    x0: np.ndarray
    u0: np.ndarray
    K_u: np.ndarray | None = None
    rate_hz: float | None = None

    @property
    def sampled(self) -> bool:
        """A sampled-data law ``u[k+1] = u0 + Kx e[k] + K_u (u[k] - u0)`` (see
        "Sampled-data laws" in the module docstring)."""
        return self.K_u is not None

    @property
    def nv(self) -> int:
        """Number of velocities."""
        return self.Kx.shape[1] // 2

    @property
    def q0(self) -> np.ndarray:
        return self.x0[self.nv:]

    @property
    def v0(self) -> np.ndarray:
        return self.x0[: self.nv]

    def error(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``[v - v0; q (-) q0]``."""
        return np.concatenate([np.asarray(v, float) - self.v0,
                               config_difference(self.q0, q, self.nv)])

    def torque(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``u0 + Kx e(q, v)`` (of a sampled law: its first command, ``u[0]``)."""
        return self.u0 + self.Kx @ self.error(q, v)

    def next_torque(self, q: np.ndarray, v: np.ndarray, held: np.ndarray) -> np.ndarray:
        """A sampled law's next command ``u0 + Kx e(q, v) + K_u (held - u0)``.

        Raises
        ------
        InputError
            If the law is not a sampled-data law.
        """
        if self.K_u is None:
            raise InputError("next_torque is the update of a sampled-data law; this law is "
                             "static (u = u0 + Kx e: use torque)")
        return self.torque(q, v) + self.K_u @ (np.asarray(held, float) - self.u0)

    def gain_on(self, model: ConstrainedLinearModel) -> np.ndarray:
        """The gain on ``model``'s active states, ``Kx N`` (``m x n``)."""
        return self.Kx @ np.asarray(model.N, dtype=float)


def point_law(model: ConstrainedLinearModel, K) -> PhysicalLaw:
    """The physical law of a design on ``model``.

    ``K`` is the gain of ``u = u0 + K r``, or the controller that holds it. A sampled-data
    controller (``controller.sampling``, without integral action) gives the sampled law
    ``(K N^T, K_u, x0, u0)`` at its ``rate_hz``.

    Raises
    ------
    InputError
        If the model lacks ``N``, ``x0``, ``u0``, ``K`` does not fit it, or the controller
        is a sampled-data design with integral action (its integrator state is not
        interpolated) or another delay than one sample.
    """
    sampling = getattr(K, "sampling", None) or None
    K = getattr(K, "K", K)
    if model.N is None or model.x0 is None or model.u0 is None:
        raise InputError(f"model {model.name!r} needs N, x0 and u0 for a law on the physical "
                         "state (a full model.json, not a minimal one)")
    K = np.asarray(K, dtype=float)
    if K.shape != (model.n_input, model.n_active):
        raise InputError(
            f"K is {K.shape[0]} x {K.shape[1]}; the model needs {model.n_input} x "
            f"{model.n_active} (inputs x active states): a law on other states (a sampled "
            "law on [r; u]) is not supported by the schedule"
        )
    N = np.asarray(model.N, dtype=float)
    K_u, rate = None, None
    if sampling:
        if sampling.get("integral"):
            raise InputError("a sampled-data controller with integral action (sampling.integral"
                             ") runs u[k+1] = K r[k] + K_u u[k] + K_i zeta[k]; the schedule "
                             "does not interpolate the integrator state: design the points "
                             "without --integral")
        if int(sampling.get("delay_samples", 1)) != 1:
            raise InputError("sampling.delay_samples must be 1 (the law computes u[k+1] from "
                             f"r[k]); got {sampling.get('delay_samples')!r}")
        K_u = np.asarray(sampling["K_u"], dtype=float)
        m = model.n_input
        if K_u.shape != (m, m):
            raise InputError(f"sampling.K_u is {K_u.shape}; the model needs {m} x {m}")
        rate = float(sampling["rate_hz"])
    return PhysicalLaw(K @ N.T, np.asarray(model.x0, float).copy(),
                       np.asarray(model.u0, float).copy(), K_u, rate)


def _interp_q(qs: list[np.ndarray], ws: list[float], nv: int) -> np.ndarray:
    q = sum(w * qi for w, qi in zip(ws, qs, strict=True))
    if q.size == nv + 1:  # free flyer: same hemisphere as the first, then renormalize
        ref = qs[0][3:7]
        quat = sum(w * (qi[3:7] if float(qi[3:7] @ ref) >= 0 else -qi[3:7])
                   for w, qi in zip(ws, qs, strict=True))
        q = q.copy()
        q[3:7] = quat / np.linalg.norm(quat)
    return q


class GainSchedule:
    """Laws on a grid of poses, interpolated multilinearly on the physical state.

    Parameters
    ----------
    axes : mapping
        Axis name -> increasing values.
    laws : mapping
        Grid index (tuple) -> :class:`PhysicalLaw`; a missing index is a failed point.
    method : str
    meta : dict
        Everything else of ``schedule.json`` (kept for the records).

    Examples
    --------
    >>> sched = GainSchedule.load("s")                              # doctest: +SKIP
    >>> law = sched.law(height=0.41, pitch=0.02)                    # doctest: +SKIP
    >>> u = law.torque(q, v)                                         # doctest: +SKIP
    """

    def __init__(self, axes: Mapping[str, Any], laws: Mapping[tuple[int, ...], PhysicalLaw],
                 *, method: str = "", meta: dict | None = None,
                 errors: Mapping[tuple[int, ...], str] | None = None) -> None:
        self.axes = {k: np.asarray(v, dtype=float) for k, v in axes.items()}
        self.shape = tuple(len(v) for v in self.axes.values())
        self.laws = dict(laws)
        self.errors = dict(errors or {})
        self.method = method
        self.meta = dict(meta or {})
        for idx in self.laws:
            if len(idx) != len(self.shape) or any(not 0 <= i < n for i, n in
                                                  zip(idx, self.shape, strict=True)):
                raise InputError(f"law index {idx} is outside the grid {self.shape}")
        shapes = {(law.Kx.shape, law.x0.shape, law.u0.shape) for law in self.laws.values()}
        if len(shapes) > 1:
            raise InputError(f"the points' laws have different shapes: {sorted(shapes)}")
        rates = {law.rate_hz for law in self.laws.values()}
        if len(rates) > 1:
            raise InputError("the points' laws are not all sampled at one rate (rate_hz "
                             f"{sorted(rates, key=lambda r: -1.0 if r is None else r)}; None: "
                             "a static law): a schedule interpolates laws of one rate only")
        self.rate_hz: float | None = rates.pop() if rates else None

    @property
    def sampling(self) -> dict[str, Any] | None:
        """``{"rate_hz", "delay_samples"}`` of a schedule of sampled-data laws, else None."""
        return None if self.rate_hz is None else {"rate_hz": self.rate_hz, "delay_samples": 1}

    # ------------------------------------------------------------------ reading
    @classmethod
    def load(cls, path: str | Path) -> GainSchedule:
        """Read a schedule folder written by ``hinfwalk schedule`` (or its schedule.json).

        Raises
        ------
        ModelFormatError
            Missing or malformed files.
        """
        from hinfwalk.design.types import load_controller
        from hinfwalk.model.linear import load_model

        path = Path(path)
        root = path.parent if path.name == "schedule.json" else path
        f = root / "schedule.json"
        data = read_json(f, "schedule file", ModelFormatError)
        for key in ("axes", "points"):
            if key not in data:
                raise ModelFormatError(f"{f}: required field '{key}' is missing")
        laws, errors = {}, {}
        for p in data["points"]:
            idx = tuple(int(i) for i in p["index"])
            if p.get("status") != "ok":
                errors[idx] = p.get("error") or p.get("status", "missing")
                continue
            d = root / p["dir"]
            model = load_model(d / "model.json")
            ctrl = load_controller(d / "controller.json")
            laws[idx] = point_law(model, ctrl)
        return cls(data["axes"], laws, method=data.get("method", ""), meta=data, errors=errors)

    # ------------------------------------------------------------------ evaluation
    def _weights(self, pose: Mapping[str, float], clamp: bool):
        extra = set(pose) - set(self.axes)
        if extra:
            raise InputError(f"unknown schedule axis {', '.join(sorted(extra))}; the axes are "
                             f"{', '.join(self.axes)}")
        per_axis = []
        for name, vals in self.axes.items():
            if name not in pose:
                if vals.size == 1:
                    per_axis.append([(0, 1.0)])
                    continue
                raise InputError(f"give the schedule axis {name!r} (from {vals[0]:g} to "
                                 f"{vals[-1]:g})")
            x = float(pose[name])
            lo, hi = float(vals[0]), float(vals[-1])
            tol = 1e-12 * max(1.0, abs(lo), abs(hi))
            if not math.isfinite(x) or ((x < lo - tol or x > hi + tol) and not clamp):
                raise InputError(f"{name} = {x:g} is outside the schedule's range "
                                 f"[{lo:g}, {hi:g}]")
            x = min(max(x, lo), hi)
            if vals.size == 1:
                per_axis.append([(0, 1.0)])
                continue
            i = int(np.clip(np.searchsorted(vals, x, side="right") - 1, 0, vals.size - 2))
            t = (x - vals[i]) / (vals[i + 1] - vals[i])
            per_axis.append([(i, 1.0 - t), (i + 1, t)])
        corners = []
        for combo in itertools.product(*per_axis):
            w = float(np.prod([c[1] for c in combo]))
            if w > 0.0:
                corners.append((tuple(c[0] for c in combo), w))
        return corners

    def law(self, *, clamp: bool = False, **pose: float) -> PhysicalLaw:
        """The interpolated law at ``pose`` (axis name -> value).

        Parameters
        ----------
        clamp : bool
            Clamp a value outside an axis' range to its end instead of raising.

        Raises
        ------
        InputError
            Unknown or missing axis, a value outside the range, or a corner of the cell
            (with a positive weight) whose design failed.
        """
        corners = self._weights(pose, clamp)
        missing = [idx for idx, _ in corners if idx not in self.laws]
        if missing:
            why = self.errors.get(missing[0], "no law")
            raise InputError(f"the schedule has no law at point {missing[0]} (a corner of the "
                             f"cell around {dict(pose)}): {why}")
        laws = [self.laws[idx] for idx, _ in corners]
        ws = [w for _, w in corners]
        Kx = sum(w * law.Kx for w, law in zip(ws, laws, strict=True))
        u0 = sum(w * law.u0 for w, law in zip(ws, laws, strict=True))
        nv = laws[0].nv
        v0 = sum(w * law.v0 for w, law in zip(ws, laws, strict=True))
        q0 = _interp_q([law.q0 for law in laws], ws, nv)
        K_u = None
        if laws[0].K_u is not None:  # acts on the torque deviation: same meaning at every pose
            K_u = np.asarray(sum(w * law.K_u for w, law in zip(ws, laws, strict=True)))
        return PhysicalLaw(np.asarray(Kx), np.concatenate([v0, q0]), np.asarray(u0), K_u,
                           laws[0].rate_hz)

    def pose_of(self, index: tuple[int, ...]) -> dict[str, float]:
        """The pose of a grid index."""
        return {k: float(v[i]) for (k, v), i in zip(self.axes.items(), index, strict=True)}

    def cells(self) -> list[tuple[tuple[int, ...], dict[str, float]]]:
        """Every grid cell (lower index) with its centre pose; axes of one value are fixed."""
        ranges = [range(max(n - 1, 1)) for n in self.shape]
        out = []
        for idx in itertools.product(*ranges):
            pose = {}
            for (k, v), i in zip(self.axes.items(), idx, strict=True):
                pose[k] = float(v[0]) if v.size == 1 else float(0.5 * (v[i] + v[i + 1]))
            out.append((idx, pose))
        return out if any(n > 1 for n in self.shape) else []

    def corners_of(self, cell: tuple[int, ...]) -> list[tuple[int, ...]]:
        """The grid points at the corners of a cell."""
        return [tuple(i + d if n > 1 else i for i, d, n in zip(cell, ds, self.shape, strict=True))
                for ds in itertools.product((0, 1), repeat=len(cell))]


def check_law(model: ConstrainedLinearModel, law: PhysicalLaw, *, rate: float | None = None,
              delay_samples: int = 1) -> dict[str, Any]:
    """What a physical law does on a model (see the module docstring, "Midpoint check").

    Returns
    -------
    dict
        ``stable`` (continuous, and sampled at ``rate`` when given; of a sampled-data law:
        its own sampled loop at its rate, the continuous entries ``None``),
        ``stable_continuous``, ``max_real_eig``, ``hinf_norm`` (exact, rho -> z; ``inf``
        if unstable), ``rate_hz``, ``spectral_radius`` and ``hinf_norm_discrete`` of the
        sampled loop (``None`` without ``rate``), ``static_leak`` (``||Kx N_perp||_2``),
        ``bias_torque`` (``||b||``) and ``equilibrium_shift``.
    """
    from hinfwalk.lti.norms import hinf_norm, max_real_eig
    from hinfwalk.lti.sampled import (
        discrete_hinf_norm,
        sampled_closed_loop,
        spectral_radius,
    )

    ref = point_law(model, np.zeros((model.n_input, model.n_active)))
    if law.Kx.shape[1] != 2 * ref.nv or law.x0.shape != ref.x0.shape:
        raise InputError(f"the law (Kx {law.Kx.shape}, x0 {law.x0.shape}) does not fit model "
                         f"{model.name!r} ({2 * ref.nv} tangent states, x0 {ref.x0.shape})")
    A_r, B, A_rho, C = (np.asarray(a, float) for a in (model.A_r, model.B, model.A_rho, model.C))
    Kc = law.gain_on(model)
    leak = law.Kx @ np.asarray(model.N_perp, float) if model.N_perp is not None else None
    d0 = np.concatenate([ref.v0 - law.v0, config_difference(law.q0, ref.q0, ref.nv)])
    if law.sampled:
        out0 = {"static_leak": None if leak is None else float(np.linalg.norm(leak, 2))}
        return _check_sampled(model, law, out0, leak, ref, d0, rate, delay_samples)
    E = A_rho + (B @ leak if leak is not None else 0.0)
    Acl = A_r + B @ Kc
    mre = max_real_eig(Acl)
    stable_c = bool(mre < 0)
    norm = hinf_norm(Acl, E, C) if stable_c else math.inf
    b = law.u0 - ref.u0 + law.Kx @ d0
    shift = float(np.linalg.norm(np.linalg.solve(Acl, B @ b))) if stable_c else math.inf
    out: dict[str, Any] = {
        "stable_continuous": stable_c,
        "max_real_eig": float(mre),
        "hinf_norm": float(norm),
        "static_leak": None if leak is None else float(np.linalg.norm(leak, 2)),
        "bias_torque": float(np.linalg.norm(b)),
        "equilibrium_shift": shift,
        "rate_hz": None if rate is None else float(rate),
        "spectral_radius": None,
        "hinf_norm_discrete": None,
    }
    stable = stable_c
    if rate is not None:
        Ad, Bd, Cd, Dd = sampled_closed_loop(A_r, B, E, C, Kc, rate, delay_samples)
        sr = spectral_radius(Ad)
        out["spectral_radius"] = float(sr)
        out["hinf_norm_discrete"] = float(discrete_hinf_norm(Ad, Bd, Cd, Dd)) if sr < 1 \
            else math.inf
        stable = stable and bool(sr < 1)
    out["stable"] = bool(stable)
    return out


def _check_sampled(model, law: PhysicalLaw, out: dict[str, Any], leak, ref: PhysicalLaw,
                   d0: np.ndarray, rate: float | None, delay_samples: int) -> dict[str, Any]:
    """:func:`check_law` of a sampled-data law: its own loop (D4) at its rate."""
    from hinfwalk.design.sampled.plant import augmented_plant, law_closed_loop
    from hinfwalk.lti.sampled import discrete_hinf_norm, spectral_radius

    if rate is not None and abs(float(rate) - law.rate_hz) > 1e-9 * law.rate_hz:
        raise InputError(f"the law is sampled at {law.rate_hz:g} Hz; check it at that rate "
                         f"(asked {float(rate):g} Hz)")
    if delay_samples != 1:
        raise InputError("a sampled-data law runs one sample late (delay_samples=1)")
    plant = augmented_plant(model.A_r, model.B, model.A_rho, model.C, law.rate_hz)
    n, m = plant.n, plant.m
    cl = law_closed_loop(plant, np.hstack([law.gain_on(model), law.K_u]))
    # rho enters the law through Kx N_perp rho[k] (on the u rows of xi = [r; u]), not through
    # the hold: E = [Ed; Kx N_perp]; zero at a grid point (the design's own loop)
    E = cl.B + (plant.B @ leak if leak is not None else 0.0)
    sr = spectral_radius(cl.A)
    stable = sr < 1.0
    norm = float(discrete_hinf_norm(cl.A, E, cl.C, cl.D)) if stable else math.inf
    # constant offset of the law on the true deviations (r, du = u - u0):
    # du[k+1] = K_c r + K_u du + b,  b = (I - K_u)(u0_law - u0) + Kx d0
    b = (np.eye(m) - law.K_u) @ (law.u0 - ref.u0) + law.Kx @ d0
    shift = math.inf
    if stable:
        xi = np.linalg.solve(np.eye(n + m) - cl.A, plant.B @ b)
        shift = float(np.linalg.norm(xi[:n]))
    out.update(stable_continuous=None, max_real_eig=None, hinf_norm=None,
               bias_torque=float(np.linalg.norm(b)), equilibrium_shift=shift,
               rate_hz=float(law.rate_hz), spectral_radius=sr, hinf_norm_discrete=norm,
               stable=bool(stable))
    return {k: out[k] for k in ("stable_continuous", "max_real_eig", "hinf_norm",
                                "static_leak", "bias_torque", "equilibrium_shift", "rate_hz",
                                "spectral_radius", "hinf_norm_discrete", "stable")}


def reference_pose(schedule: GainSchedule, pose: Mapping[str, float] | None = None
                   ) -> dict[str, float]:
    """A pose inside the schedule: ``pose``'s values, the other axes at their middle."""
    out = {}
    for k, v in schedule.axes.items():
        out[k] = float((pose or {}).get(k, 0.5 * (v[0] + v[-1])))
    return out


LawFunction = Callable[..., PhysicalLaw]
