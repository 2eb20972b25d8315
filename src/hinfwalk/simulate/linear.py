"""Linear closed-loop simulation (Sections 5.1-5.2 of the paper).

The closed loop of a state-feedback design ``u = K r`` on the model (9) is::

    r' = (A_r + B K) r + A_rho w(t),     z = C r,
    w(t) = rho + d(t) e                                            (Figs. 3-8)

with ``rho`` a constant static state (an offset of the feet from where the model
puts them, :func:`static_state`), ``d(t)`` a scalar disturbance of
:mod:`hinfwalk.simulate.signals` and ``e`` its direction in the 8 static-state
channels (:func:`hinfwalk.simulate.signals.disturbance_direction`). For the
observer-based design the closed loop is the controller's own ``closed_loop``
state space (plant and observer states; input ``w``, output ``z = r``), started with
the observer at the model's equilibrium (all observer states zero, so the estimate
error equals the initial error).

Integration is exact for the held input: on a uniform grid of step ``h`` the state
advances by ``x_{k+1} = Phi x_k + Gamma_0 w_k + Gamma_1 w_{k+1}`` with ``Phi =
e^{A h}`` and the Gammas from the exponential of an augmented matrix (Van Loan):
zero-order hold (``hold="zoh"``, ``Gamma_1 = 0``) or first-order hold (``"foh"``,
linear interpolation of ``w`` between samples; the default, exact for piecewise
linear inputs). The matrix exponential is unconditionally stable, so closed loops
with eigenvalues of ``-1e10`` (the large gains of problem (14)) are integrated on
a millisecond grid without any step-size restriction: their fast modes decay to
zero within one step, as they do in the continuous system.

The steady-state error ``||r(inf)||`` for a constant ``w`` is
``||C (A_r + B K)^{-1} A_rho rho||`` (:func:`steady_state`); the simulation reports
``||z(t_end)||`` after the transients have decayed (the horizon is extended until
the slowest mode has decayed by ``transient_tol``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla

from hinfwalk.design.types import StateSpace
from hinfwalk.errors import InputError
from hinfwalk.lti.statespace import check_system, settling_time, steady_state
from hinfwalk.model.linear import ConstrainedLinearModel
from hinfwalk.simulate.signals import Disturbance, disturbance_direction, get_disturbance, rms_norm

__all__ = [
    "RHO_NORM",
    "DEFAULT_CONTACT_OFFSET",
    "DEFAULT_CONFIGURATION_ERROR",
    "LinearResponse",
    "closed_loop",
    "closed_loop_of",
    "discretize",
    "simulate_lti",
    "simulate",
    "steady_state",
    "settling_time",
    "static_state",
    "initial_active_state",
    "rms_gain",
    "law_loop",
    "simulate_law",
]

#: ``||rho||`` of the paper's experiments (Section 5.1).
RHO_NORM = 0.412

#: Default physical direction of ``rho``: ``[dx_front, dz_front, dx_rear, dz_rear]``.
#: The ground under the front foot is higher than modelled and both feet stand
#: further apart than modelled (front foot ahead, rear foot behind), in the ratio
#: 1 : 1 : -1 : 0 (a foot on an unmodelled step on uneven ground with a stance
#: wider than planned). Scaled so that ``||rho|| = RHO_NORM``.
DEFAULT_CONTACT_OFFSET = (1.0, 1.0, -1.0, 0.0)

#: Default initial configuration error of the flat quadruped, in the coordinates
#: ``q = [x, z, pitch, hip_f, knee_f, hip_r, knee_r]``: the body 2 cm high, 1 cm
#: forward and pitched by 0.05 rad, projected onto the constraint tangent (the legs
#: follow so that the feet stay on the ground).
DEFAULT_CONFIGURATION_ERROR = (0.01, 0.02, 0.05, 0.0, 0.0, 0.0, 0.0)


def closed_loop(model: ConstrainedLinearModel, K: np.ndarray) -> StateSpace:
    """The closed loop ``rho -> z`` of ``u = K r``: ``(A_r + B K, A_rho, C, 0)``.

    Raises
    ------
    InputError
        If ``K`` is not ``m x n``.
    """
    K = np.asarray(K, dtype=float)
    n, m = model.B.shape
    if K.shape != (m, n):
        raise InputError(f"K must be {m} x {n} (inputs x active states); got {K.shape}")
    if not np.all(np.isfinite(K)):
        raise InputError("K contains NaN or Inf")
    A = model.A_r + model.B @ K
    C = np.asarray(model.C, dtype=float)
    return StateSpace(A, np.asarray(model.A_rho, dtype=float), C,
                      np.zeros((C.shape[0], model.A_rho.shape[1])))


def closed_loop_of(controller, model: ConstrainedLinearModel) -> StateSpace:
    """The closed loop to simulate for a :class:`~hinfwalk.design.types.Controller`.

    State-feedback methods: :func:`closed_loop` of ``controller.K``. The observer
    method: ``controller.closed_loop`` (plant and observer states, input ``w``,
    output ``z``), checked to have the model's input and output sizes.
    """
    if controller.method == "observer":
        cl = controller.closed_loop
        if cl.B.shape[1] != model.n_static or cl.C.shape[0] != model.C.shape[0]:
            raise InputError(
                f"observer closed loop has {cl.B.shape[1]} inputs / {cl.C.shape[0]} outputs; the "
                f"model has {model.n_static} static states / {model.C.shape[0]} outputs"
            )
        return StateSpace(*(np.asarray(getattr(cl, k), dtype=float) for k in "ABCD"))
    return closed_loop(model, controller.K)


def discretize(
    A: np.ndarray, B: np.ndarray, h: float, hold: str = "foh"
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact discretization of ``x' = A x + B w`` over one step ``h``.

    Returns ``(Phi, Gamma0, Gamma1)`` with ``x_{k+1} = Phi x_k + Gamma0 w_k +
    Gamma1 w_{k+1}``: for ``hold="zoh"`` (``w`` held at ``w_k``) ``Gamma1 = 0``; for
    ``hold="foh"`` (``w`` linear between ``w_k`` and ``w_{k+1}``) both are nonzero.
    Computed from one matrix exponential of the augmented matrix
    ``[[A, B, 0], [0, 0, I/h], [0, 0, 0]] h`` (Van Loan).
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    n, m = B.shape
    if not (h > 0 and math.isfinite(h)):
        raise InputError(f"step h must be positive and finite, got {h}")
    if hold == "zoh":
        M = np.zeros((n + m, n + m))
        M[:n, :n] = A * h
        M[:n, n:] = B * h
        E = sla.expm(M)
        return E[:n, :n], E[:n, n:], np.zeros((n, m))
    if hold == "foh":
        M = np.zeros((n + 2 * m, n + 2 * m))
        M[:n, :n] = A * h
        M[:n, n : n + m] = B * h
        M[n : n + m, n + m :] = np.eye(m)
        E = sla.expm(M)
        Phi = E[:n, :n]
        G1 = E[:n, n : n + m]  # int_0^h e^{A s} ds B
        G2 = E[:n, n + m :]  # int_0^h e^{A s} (h - s)/h ds B
        return Phi, G1 - G2, G2
    raise InputError(f"hold must be 'zoh' or 'foh', got {hold!r}")


def simulate_lti(
    sys: StateSpace,
    t: np.ndarray,
    w: np.ndarray,
    x0: np.ndarray | None = None,
    hold: str = "foh",
) -> tuple[np.ndarray, np.ndarray]:
    """Simulate ``x' = A x + B w``, ``z = C x + D w`` on a uniform grid.

    Parameters
    ----------
    sys : StateSpace
    t : array (T,)
        Uniform, increasing sample times.
    w : array (T, nw)
        Input samples at ``t``.
    x0 : array (nx,), optional
        Initial state (default zero).
    hold : {"foh", "zoh"}
        Inter-sample model of the input (see :func:`discretize`).

    Returns
    -------
    x : array (T, nx)
    z : array (T, nz)
    """
    A, B, C, D = check_system(sys)
    t = np.asarray(t, dtype=float).ravel()
    w = np.asarray(w, dtype=float)
    if w.ndim == 1:
        w = w[:, None]
    if t.size < 2:
        raise InputError("simulate_lti needs at least two time samples")
    if w.shape != (t.size, B.shape[1]):
        raise InputError(f"w must be ({t.size}, {B.shape[1]}); got {w.shape}")
    steps = np.diff(t)
    h = float(steps.mean())
    if h <= 0 or np.max(np.abs(steps - h)) > 1e-9 * max(1.0, abs(t[-1])):
        raise InputError("simulate_lti needs a uniform, increasing time grid")
    nx = A.shape[0]
    x0 = np.zeros(nx) if x0 is None else np.asarray(x0, dtype=float).ravel()
    if x0.shape != (nx,):
        raise InputError(f"x0 must have {nx} entries; got {x0.size}")
    Phi, G0, G1 = discretize(A, B, h, hold)
    # forcing term of every step at once, then the recursion
    f = w[:-1] @ G0.T + w[1:] @ G1.T
    x = np.empty((t.size, nx))
    x[0] = x0
    xk = x0.copy()
    PhiT = Phi.T
    for k in range(t.size - 1):
        xk = xk @ PhiT + f[k]
        x[k + 1] = xk
    z = x @ C.T + w @ D.T
    return x, z


def static_state(
    model: ConstrainedLinearModel,
    offset: np.ndarray | tuple[float, ...] = DEFAULT_CONTACT_OFFSET,
    norm: float = RHO_NORM,
) -> np.ndarray:
    """Static state ``rho`` of a foot offset, scaled to ``||rho|| = norm``.

    Uses :func:`hinfwalk.model.linearize.static_state_from_contact_offset` (the
    physical route: ``offset`` is a displacement of the real contacts from the
    modelled ones, ``[dx_front, dz_front, dx_rear, dz_rear]`` for the flat
    quadruped), then scales. A model without a contact Jacobian (a minimal
    ``model.json``) gets the direction ``ones(s) / sqrt(s)`` instead.
    """
    from hinfwalk.errors import RobotError
    from hinfwalk.model.linearize import static_state_from_contact_offset

    try:
        rho = static_state_from_contact_offset(model, np.asarray(offset, dtype=float))
    except RobotError:
        rho = np.ones(model.n_static)
    nrm = float(np.linalg.norm(rho))
    if nrm == 0:
        raise InputError(f"contact offset {list(offset)} gives a zero static state")
    return rho * (norm / nrm)


def initial_active_state(
    model: ConstrainedLinearModel,
    dq: np.ndarray | tuple[float, ...] = DEFAULT_CONFIGURATION_ERROR,
    dv: np.ndarray | None = None,
) -> np.ndarray:
    """Active state ``r = N^T [dv; dq]`` of a state error ``x - x0 = [dv; dq]``.

    The projection onto ``N`` drops the part that violates the constraints (that
    part is a static state). A model without ``N`` or of another size gets
    ``0.05 * ones(n)``.
    """
    N = model.N
    n = model.n_active
    if N is None:
        return 0.05 * np.ones(n)
    N = np.asarray(N, dtype=float)
    nq = N.shape[0] // 2
    dq = np.asarray(dq, dtype=float).ravel()
    if dq.shape != (nq,):
        return 0.05 * np.ones(n)
    dv = np.zeros(nq) if dv is None else np.asarray(dv, dtype=float).ravel()
    return N.T @ np.concatenate([dv, dq])


@dataclass(frozen=True)
class LinearResponse:
    """A simulated closed-loop response.

    Attributes
    ----------
    t : array (T,)
    x : array (T, nx)
        Closed-loop states (``r``; for the observer design, plant and observer).
    z : array (T, nz)
        Output (the active-state error ``r`` when ``C = I``).
    w : array (T, s)
        Total static-state input ``rho + d(t) e``.
    d : array (T,)
        The scalar disturbance ``d(t)``.
    rho : array (s,)
    direction : array (s,)
        ``e``, how ``d`` enters the channels.
    disturbance : str
        Name of ``d``.
    z_final : float
        ``||z(t_end)||``.
    z_steady : float
        ``||z(inf)||`` for the constant part ``rho`` (closed form).
    settling_time : float
        :func:`settling_time` of the closed loop.
    window : tuple of float
        ``(t_start, t_end)`` over which the disturbed steady-state statistics are taken.
    z_peak_window : float
        ``max ||z(t)||`` over the window.
    z_rms_window : float
        RMS of ``z`` over the window.
    extra : dict
    """

    t: np.ndarray
    x: np.ndarray
    z: np.ndarray
    w: np.ndarray
    d: np.ndarray
    rho: np.ndarray
    direction: np.ndarray
    disturbance: str
    z_final: float
    z_steady: float
    settling_time: float
    window: tuple[float, float]
    z_peak_window: float
    z_rms_window: float
    extra: dict = field(default_factory=dict)

    def summary(self) -> dict:
        """The scalar results as a plain dict (for report.json)."""
        return {
            "disturbance": self.disturbance,
            "t_end": float(self.t[-1]),
            "dt": float(self.t[1] - self.t[0]),
            "rho_norm": float(np.linalg.norm(self.rho)),
            "z_final": self.z_final,
            "z_steady_closed_form": self.z_steady,
            "settling_time_s": self.settling_time,
            "window": list(self.window),
            "z_peak_window": self.z_peak_window,
            "z_rms_window": self.z_rms_window,
            **self.extra,
        }


def simulate(
    system: StateSpace,
    rho: np.ndarray,
    *,
    disturbance: str | Disturbance = "none",
    direction: str | np.ndarray = "rho",
    x0: np.ndarray | None = None,
    t_final: float = 20.0,
    dt: float = 1e-3,
    hold: str | None = None,
    transient_tol: float = 1e-8,
    max_t_final: float = 600.0,
    window: float | None = None,
) -> LinearResponse:
    """Simulate a closed loop ``x' = A x + B w``, ``z = C x`` with ``w = rho + d(t) e``.

    Parameters
    ----------
    system : StateSpace
        The closed loop from ``w`` to ``z`` (:func:`closed_loop` or
        :func:`closed_loop_of`).
    rho : array (s,)
        Constant static state.
    disturbance : str or Disturbance
        ``"none"``, ``"sines"`` or ``"square"``.
    direction : {"rho", "ones"} or array (s,)
        How the scalar ``d(t)`` enters the channels (see
        :func:`hinfwalk.simulate.signals.disturbance_direction`).
    x0 : array, optional
        Initial state; shorter than the state (e.g. ``r0`` for an observer loop)
        it is padded with zeros. Default zero.
    t_final, dt : float
        Horizon and grid step [s]. The horizon is extended (up to ``max_t_final``)
        until the slowest mode has decayed by ``transient_tol``, so that
        ``z_final`` is a steady-state value.
    hold : {"foh", "zoh"}, optional
        Default ``"foh"`` for continuous signals, ``"zoh"`` for the square wave.
    window : float, optional
        Length of the final window of the disturbed statistics (default: two
        periods of the disturbance, or the last 10 % of the horizon).

    Returns
    -------
    LinearResponse
    """
    A, B, C, D = check_system(system)
    nx, s = B.shape
    rho = np.asarray(rho, dtype=float).ravel()
    if rho.shape != (s,):
        raise InputError(f"rho must have {s} entries; got {rho.size}")
    dist = get_disturbance(disturbance)
    if isinstance(direction, str):
        e = (
            disturbance_direction(rho, direction)
            if np.linalg.norm(rho) > 0 or direction != "rho"
            else np.zeros(s)
        )
    else:
        e = np.asarray(direction, dtype=float).ravel()
        if e.shape != (s,):
            raise InputError(f"direction must have {s} entries; got {e.size}")
    if x0 is None:
        x0v = np.zeros(nx)
    else:
        x0v = np.asarray(x0, dtype=float).ravel()
        if x0v.size > nx:
            raise InputError(f"x0 has {x0v.size} entries; the closed loop has {nx} states")
        x0v = np.concatenate([x0v, np.zeros(nx - x0v.size)])
    sysm = StateSpace(A, B, C, D)
    if not math.isfinite(settling_time(sysm, transient_tol)):
        raise InputError("the closed loop is unstable: no steady state to simulate to")
    x_inf, z_inf = steady_state(sysm, rho)
    # the transient left at t_end must be small against the steady state itself:
    # decay by transient_tol, and by 1e-3 of ||z(inf)|| relative to the initial
    # transient's size (the small steady errors of large gains need a longer horizon)
    scale = max(float(np.linalg.norm(x0v - x_inf)), 1e-300)
    tol = min(transient_tol, max(1e-3 * float(np.linalg.norm(z_inf)) / scale, 1e-14))
    ts = settling_time(sysm, tol)
    if window is None and dist.period is not None:
        window = 2 * dist.period
    T = float(t_final)
    need = ts + (window or 0.0)
    if need > T:
        T = min(max_t_final, need)
    if window is None:
        window = 0.1 * T
    n_steps = max(int(math.ceil(T / dt)), 2)
    t = np.linspace(0.0, n_steps * dt, n_steps + 1)
    d = np.asarray(dist(t), dtype=float)
    w = rho[None, :] + d[:, None] * e[None, :]
    if hold is None:
        hold = "foh" if dist.smooth else "zoh"
    x, z = simulate_lti(sysm, t, w, x0v, hold)
    t0w = max(float(t[-1]) - window, 0.0)
    keep = t >= t0w - 1e-12
    zn = np.linalg.norm(z, axis=1)
    return LinearResponse(
        t=t,
        x=x,
        z=z,
        w=w,
        d=d,
        rho=rho,
        direction=e,
        disturbance=dist.name,
        z_final=float(zn[-1]),
        z_steady=float(np.linalg.norm(z_inf)),
        settling_time=ts,
        window=(t0w, float(t[-1])),
        z_peak_window=float(zn[keep].max()),
        z_rms_window=rms_norm(t, z, t0w),
        extra={
            "hold": hold,
            "transient_tol": tol,
            "transients_decayed": bool(ts <= t[-1]),
        },
    )


def rms_gain(
    system: StateSpace,
    w_fun,
    *,
    t_final: float,
    dt: float = 1e-3,
    t_start: float | None = None,
    hold: str = "foh",
) -> dict:
    """Measured RMS gain ``||z||_M / ||w||_M`` of a closed loop for one input signal.

    Simulates from rest (``x0 = 0``) and takes the RMS norms of Section 2 over
    ``[t_start, t_final]`` (default: after the transients, :func:`settling_time`
    with tolerance 1e-6, or the second half of the horizon if that is later). For
    a stable system the ratio never exceeds the H-infinity norm (up to the finite
    window and the integration error).

    Parameters
    ----------
    system : StateSpace
    w_fun : callable
        ``w_fun(t) -> array (T, s)``.
    t_final, dt : float
    t_start : float, optional
    hold : {"foh", "zoh"}

    Returns
    -------
    dict
        ``rms_z``, ``rms_w``, ``gain``, ``window``.
    """
    n_steps = max(int(math.ceil(t_final / dt)), 2)
    t = np.linspace(0.0, n_steps * dt, n_steps + 1)
    w = np.asarray(w_fun(t), dtype=float)
    _, z = simulate_lti(system, t, w, None, hold)
    if t_start is None:
        ts = settling_time(system, 1e-6)
        t_start = min(max(ts, 0.5 * t[-1]), 0.9 * t[-1])
    rz = rms_norm(t, z, t_start)
    rw = rms_norm(t, w, t_start)
    return {
        "rms_z": rz,
        "rms_w": rw,
        "gain": rz / rw if rw > 0 else math.nan,
        "window": [float(t_start), float(t[-1])],
    }


def law_loop(controller, model: ConstrainedLinearModel):
    """The sampled loop (D4) of a controller designed for it (``controller.sampling``).

    Returns ``(plant, Kxi, system)``: :func:`hinfwalk.design.sampled.plant.augmented_plant`,
    the law ``[K, K_u, K_i]`` and the discrete closed loop on ``xi = [r; u; zeta]``
    (input ``rho``, output ``z = C r``).
    """
    from hinfwalk.design.sampled.plant import augmented_plant, law_closed_loop

    samp = getattr(controller, "sampling", None)
    if not samp:
        raise InputError("the controller has no sampled law (design it with discrete=True)")
    integ = samp.get("integral")
    rows = list(integ["rows"]) if integ else []
    K = np.asarray(controller.K, dtype=float)
    K_u = np.asarray(samp["K_u"], dtype=float)
    K_i = np.asarray(integ["K_i"], dtype=float) if integ else np.zeros((K.shape[0], 0))
    plant = augmented_plant(model.A_r, model.B, model.A_rho, model.C, samp["rate_hz"], rows)
    Kxi = np.hstack([K, K_u, K_i])
    return plant, Kxi, law_closed_loop(plant, Kxi)


def simulate_law(
    controller,
    model: ConstrainedLinearModel,
    rho: np.ndarray,
    *,
    disturbance: str | Disturbance = "none",
    direction: str | np.ndarray = "rho",
    r0: np.ndarray | None = None,
    t_final: float = 20.0,
    transient_tol: float = 1e-8,
    max_t_final: float = 600.0,
    window: float | None = None,
) -> LinearResponse:
    """The linear model under a sampled law, exactly at the controller's rate.

    ``xi[k+1] = (A + B Kxi) xi[k] + E w[k]`` (:func:`law_loop`; exact for the ZOH plant
    when ``w`` is constant over each period: ``rho``, and the disturbance sampled at
    ``t_k``), from ``xi[0] = [r0; K r0; 0]`` (the law starts holding ``u0 + K r0``, as
    the robot engines do). The horizon is extended until the slowest mode has decayed by
    ``transient_tol``. ``x`` holds ``xi`` at the samples; ``z = C r``.
    """
    plant, Kxi, sysd = law_loop(controller, model)
    A, E, C = sysd.A, sysd.B, sysd.C
    nx, s = E.shape
    rho = np.asarray(rho, dtype=float).ravel()
    if rho.shape != (s,):
        raise InputError(f"rho must have {s} entries; got {rho.size}")
    rad = float(np.max(np.abs(np.linalg.eigvals(A))))
    if not rad < 1.0:
        raise InputError(f"the sampled loop is not Schur stable (spectral radius {rad:.6g})")
    dist = get_disturbance(disturbance)
    if isinstance(direction, str):
        e = (disturbance_direction(rho, direction)
             if np.linalg.norm(rho) > 0 or direction != "rho" else np.zeros(s))
    else:
        e = np.asarray(direction, dtype=float).ravel()
    n = plant.n
    xi = np.zeros(nx)
    if r0 is not None:
        r0 = np.asarray(r0, dtype=float).ravel()
        if r0.shape != (n,):
            raise InputError(f"r0 must have {n} entries; got {r0.size}")
        xi[:n] = r0
        xi[n:n + plant.m] = Kxi[:, :n] @ r0
    x_inf = np.linalg.solve(np.eye(nx) - A, E @ rho)
    z_inf = C @ x_inf
    T = plant.T
    scale = max(float(np.linalg.norm(xi - x_inf)), 1e-300)
    tol = min(transient_tol, max(1e-3 * float(np.linalg.norm(z_inf)) / scale, 1e-14))
    ts = (math.log(tol) / math.log(rad) * T) if rad > 0 else T
    if window is None and dist.period is not None:
        window = 2 * dist.period
    horizon = float(t_final)
    if ts + (window or 0.0) > horizon:
        horizon = min(max_t_final, ts + (window or 0.0))
    if window is None:
        window = 0.1 * horizon
    steps = max(int(math.ceil(horizon / T)), 2)
    t = np.arange(steps + 1) * T
    d = np.asarray(dist(t), dtype=float)
    w = rho[None, :] + d[:, None] * e[None, :]
    X = np.zeros((steps + 1, nx))
    X[0] = xi
    for k in range(steps):
        X[k + 1] = A @ X[k] + E @ w[k]
    z = X @ C.T
    t0w = max(float(t[-1]) - window, 0.0)
    keep = t >= t0w - 1e-12
    zn = np.linalg.norm(z, axis=1)
    return LinearResponse(
        t=t, x=X, z=z, w=w, d=d, rho=rho, direction=e, disturbance=dist.name,
        z_final=float(zn[-1]), z_steady=float(np.linalg.norm(z_inf)), settling_time=ts,
        window=(t0w, float(t[-1])), z_peak_window=float(zn[keep].max()),
        z_rms_window=rms_norm(t, z, t0w),
        extra={"hold": "zoh (sampled law)", "rate_hz": 1.0 / T, "delay_samples": 1,
               "spectral_radius": rad, "transient_tol": tol,
               "transients_decayed": bool(ts <= t[-1])},
    )
