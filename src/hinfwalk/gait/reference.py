"""Reference gaits of a quadruped on point feet: a trot and a crawl, exact at every knot.

The generator (``docs/walking.md``, section *How the gait is generated*) is a kinematic
plan made dynamically exact:

1. **Contact schedule**: each leg lifts off at a phase ``phi_i`` of the period ``T`` and
   swings for ``(1 - duty) T``. Trot: the diagonal pairs (FL, RR) at phase 0 and (FR, RL)
   at 1/2. Crawl: RL, FL, RR, FR at 0, 1/4, 1/2, 3/4 (one leg in swing at a time).
2. **Footholds and swing feet**: a foot lands where it is, relative to the base at the
   middle of its stance, as in the standing pose; a swing foot follows a quintic
   (zero velocity and acceleration at both ends) forward and the bump
   ``h 64 s^3 (1 - s)^3`` up.
3. **Base**: forward at the constant speed, at the standing height and level; sideways a
   periodic sway ``y(t)``. The crawl's sway moves the body over the support triangle
   (the first harmonic of "away from the swinging leg"). In a trot two feet cannot push
   a moment about the line through them, so at every knot with only a diagonal pair in
   stance the sway must make that moment of the whole body's motion zero: one scalar
   equation per such knot, solved by Gauss-Newton (a minimum-norm step on the Fourier
   coefficients of ``y``, weighted toward smoothness) to round-off.
4. **Joints**: inverse kinematics (Newton, every foot on its planned position), then the
   velocities and accelerations that put every foot on its planned velocity and
   classical acceleration exactly (``J v = p'``, ``J a + Jdot v = p''``): a stance foot
   does not move, to round-off.
5. **Forces and torques**: with ``(q, v, a)`` fixed, ``H a + b = S u + J_c^T lambda``; the
   base rows fix the contact forces up to the internal ones, and among those the least
   torque is taken (the friction cones are enforced by a small NLP when that solution
   leaves them).

The result is checked by :func:`check_gait` with the inverse dynamics of Pinocchio
(RNEA), the frames' velocities and accelerations, the friction cones, the URDF's effort
and position limits and periodicity; an impossible request fails with the reason.

The gait's record, its robot and its files are in :mod:`hinfwalk.gait.record`, the check
in :mod:`hinfwalk.gait.check`; this module re-exports their names.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from numpy.polynomial import Polynomial

from hinfwalk.errors import InputError
from hinfwalk.gait.check import GaitCheck, check_gait
from hinfwalk.gait.record import Gait, gait_robot, load_gait, save_gait

__all__ = [
    "GAITS",
    "Gait",
    "GaitCheck",
    "generate_gait",
    "check_gait",
    "save_gait",
    "load_gait",
    "gait_robot",
]

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

#: Per gait: default speed [m/s], period [s], duty factor, liftoff phase per leg
#: (legs in the order front-left, front-right, hind-left, hind-right) and the least duty.
GAITS: dict[str, dict] = {
    "trot": {"speed": 0.3, "period": 0.5, "duty": 0.6, "phases": (0.0, 0.5, 0.5, 0.0),
             "min_duty": 0.5},
    "crawl": {"speed": 0.1, "period": 1.6, "duty": 0.85, "phases": (0.25, 0.75, 0.0, 0.5),
              "min_duty": 0.75},
}
_SIDE = np.array([1.0, -1.0, 1.0, -1.0])  # +1 left legs, -1 right legs
#: crawl sway: the fraction of the feet's half width by which the body leans away
_CRAWL_SWAY = 0.35
#: crawl sway: weight of smoothness against the target in its least-squares fit
_CRAWL_SMOOTH = 1e-2

_S5 = Polynomial([0, 0, 0, 10, -15, 6])  # quintic 0 -> 1, zero velocity/acceleration at ends
_BUMP = 64 * Polynomial([0, 0, 0, 1, -3, 3, -1])  # 64 s^3 (1 - s)^3, peak 1 at s = 1/2


class _Kin:
    """Kinematics and inverse dynamics of the feet, with the base level (identity rotation)."""

    def __init__(self, robot, q0: np.ndarray):
        self.model = robot.model
        self.data = self.model.createData()
        self.fids = list(robot.frame_ids)
        self.legs = [c.frame for c in robot.contacts]
        self.nv = self.model.nv
        self.q0 = q0.copy()
        self.z0 = float(q0[2])
        pin.framesForwardKinematics(self.model, self.data, q0)
        self.r_feet = np.array([self.data.oMf[f].translation - q0[:3] for f in self.fids])
        self.limits = np.asarray(self.model.effortLimit[6:], dtype=float)
        self.qlo = np.asarray(self.model.lowerPositionLimit[7:], dtype=float)
        self.qhi = np.asarray(self.model.upperPositionLimit[7:], dtype=float)
        self.mass = float(pin.computeTotalMass(self.model))

    def feet(self, q: np.ndarray) -> np.ndarray:
        pin.framesForwardKinematics(self.model, self.data, q)
        return np.array([self.data.oMf[f].translation for f in self.fids])

    def jac(self, q: np.ndarray) -> np.ndarray:
        """Stacked linear rows (world axes) of the feet's Jacobians, shape (3 n_legs, nv)."""
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        return np.vstack([
            pin.getFrameJacobian(self.model, self.data, f, _LWA)[:3] for f in self.fids
        ])

    def drift(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Feet's classical accelerations at ``a = 0`` (``Jdot v``), stacked."""
        pin.forwardKinematics(self.model, self.data, q, v, np.zeros(self.nv))
        pin.updateFramePlacements(self.model, self.data)
        return np.concatenate([
            pin.getFrameClassicalAcceleration(self.model, self.data, f, _LWA).linear
            for f in self.fids
        ])

    def ik(self, q_guess: np.ndarray, base: np.ndarray, feet: np.ndarray, t: float) -> np.ndarray:
        """Leg joints that put every foot at ``feet`` with the base at ``base`` (level)."""
        q = q_guess.copy()
        q[:3] = base
        q[3:7] = (0.0, 0.0, 0.0, 1.0)
        for _ in range(60):
            err = (self.feet(q) - feet).ravel()
            if np.abs(err).max() < 1e-12:
                return q
            Jl = self.jac(q)[:, 6:]
            if np.linalg.cond(Jl) > 1e8:
                break
            q[7:] -= np.linalg.solve(Jl, err)
            q[7:] = np.mod(q[7:] + np.pi, 2 * np.pi) - np.pi  # revolute joints: one turn
        err = np.abs(self.feet(q) - feet).max(axis=1)
        if err.max() < 1e-10:  # converged to round-off, if not to the strict tolerance
            return q
        i = int(np.argmax(err))
        raise InputError(
            f"the {self.legs[i]} foot cannot reach its planned position at t = {t:.4f} s "
            f"(off by {err[i]:.3g} m after inverse kinematics): the step (speed x period, "
            "step height) is beyond the leg's reach; lower --speed, --period or --step-height"
        )

    def state(self, q_guess, t, base, base_d, base_dd, feet, feet_d, feet_dd):
        """``(q, v, a)`` that put the base and every foot exactly on the plan at ``t``."""
        q = self.ik(q_guess, base, feet, t)
        J = self.jac(q)
        Jl = J[:, 6:]
        vb = np.concatenate([base_d, np.zeros(3)])
        v = np.concatenate([vb, np.linalg.solve(Jl, feet_d.ravel() - J[:, :6] @ vb)])
        ab = np.concatenate([base_dd, np.zeros(3)])
        rhs = feet_dd.ravel() - J[:, :6] @ ab - self.drift(q, v)
        a = np.concatenate([ab, np.linalg.solve(Jl, rhs)])
        return q, v, a, J

    def rnea(self, q, v, a) -> np.ndarray:
        return pin.rnea(self.model, self.data, q, v, a).copy()


# ---------------------------------------------------------------------------------------
# the plan


class _Plan:
    """Contact schedule, footholds, swing feet and the forward motion of the base."""

    def __init__(self, kin: _Kin, gait: str, speed, period, duty, step_height):
        self.kin, self.gait = kin, gait
        self.vx, self.T, self.duty, self.h = speed, period, duty, step_height
        self.phases = np.array(GAITS[gait]["phases"], dtype=float)
        self.Ts = (1.0 - duty) * period

    def in_stance(self, t: float) -> np.ndarray:
        s = np.mod(t / self.T - self.phases, 1.0)
        # a foot lands at the end of its swing with zero velocity: the touchdown knot is stance
        return s >= (1.0 - self.duty) - 1e-12

    def foothold(self, i: int, t_td: float) -> np.ndarray:
        """Where leg ``i`` lands at ``t_td``: as standing, relative to the base at mid-stance."""
        t_mid = t_td + 0.5 * self.duty * self.T
        p = self.kin.r_feet[i].copy() + np.array([0.0, 0.0, self.kin.z0])
        p[0] += self.vx * t_mid
        p[2] = 0.0
        return p

    def feet(self, t: float):
        """Planned positions, velocities and classical accelerations of the feet at ``t``."""
        P, V, A = (np.zeros((4, 3)) for _ in range(3))
        for i, phi in enumerate(self.phases):
            c = np.floor(t / self.T - phi + 1e-12)
            t_lo = (c + phi) * self.T
            t_td = t_lo + self.Ts
            if t >= t_td - 1e-12:  # stance since t_td
                P[i] = self.foothold(i, t_td)
                continue
            p0, p1 = self.foothold(i, t_td - self.T), self.foothold(i, t_td)
            s = (t - t_lo) / self.Ts
            d = p1 - p0
            P[i] = p0 + d * _S5(s)
            V[i] = d * _S5.deriv(1)(s) / self.Ts
            A[i] = d * _S5.deriv(2)(s) / self.Ts**2
            P[i, 2] += self.h * _BUMP(s)
            V[i, 2] += self.h * _BUMP.deriv(1)(s) / self.Ts
            A[i, 2] += self.h * _BUMP.deriv(2)(s) / self.Ts**2
        return P, V, A


class _Sway:
    """Sideways base motion ``y(t)``: a fixed plan plus a Fourier series ``theta``."""

    def __init__(self, T: float, harmonics: int):
        self.w = 2 * np.pi / T
        self.K = harmonics
        j = np.arange(1, harmonics + 1)
        # the weight of each coefficient in the step's norm: ~ the energy of y'' (+ of y)
        wj = 1.0 + (j * self.w) ** 4 / self.w**4
        self.weight = np.concatenate([[1.0], wj, wj])

    def basis(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Rows ``phi(t)`` with ``y = phi theta``, and those of ``y'`` and ``y''``."""
        t = np.atleast_1d(t)[:, None]
        wj = self.w * np.arange(1, self.K + 1)[None, :]
        c, s = np.cos(wj * t), np.sin(wj * t)
        one = np.ones((t.shape[0], 1))
        zero = np.zeros_like(one)
        return (
            np.hstack([one, c, s]),
            np.hstack([zero, -wj * s, wj * c]),
            np.hstack([zero, -(wj**2) * c, -(wj**2) * s]),
        )


def _crawl_target(plan: _Plan, amplitude: float, phase: np.ndarray) -> np.ndarray:
    """The crawl's sway at ``phase``: held away from each swinging leg's side, moved in between.

    The body holds ``-side x amplitude`` while a leg swings and moves to the next hold along
    the quintic during the four-foot support in between (where the polygon is widest).
    """
    swings = sorted((float(phi), -_SIDE[i] * amplitude) for i, phi in enumerate(plan.phases))
    ds = 1.0 - plan.duty
    out = np.zeros_like(phase)
    for j, (phi, y) in enumerate(swings):
        phi_n, y_n = swings[(j + 1) % len(swings)]
        gap = (phi_n - phi - ds) % 1.0  # four-foot support before the next swing
        s = np.mod(phase - phi, 1.0)
        hold = s < ds
        out[hold] = y
        move = (s >= ds) & (s < ds + gap)
        tau = (s[move] - ds) / gap if gap > 0 else np.ones(int(move.sum()))
        out[move] = y + (y_n - y) * _S5(tau)
    return out


def _moment_about_support(kin: _Kin, q, W: np.ndarray, feet: np.ndarray, pair) -> float:
    """Moment of the base wrench ``W`` (base frame = world axes) about the line of two feet."""
    i, j = pair
    e = feet[j] - feet[i]
    e /= np.linalg.norm(e)
    F, M = W[:3], W[3:]
    return float(e @ (M - np.cross(feet[i] - q[:3], F)))


def _forces(kin: _Kin, J: np.ndarray, tau: np.ndarray, stance: np.ndarray, mu: float, t: float):
    """Contact forces and torques: base rows exact, least torque, inside the friction cones."""
    idx = np.flatnonzero(stance)
    rows = np.concatenate([np.arange(3 * i, 3 * i + 3) for i in idx])
    Jc = J[rows]
    Aeq, beq = Jc[:, :6].T, tau[:6]
    Jl, ul = Jc[:, 6:].T, tau[6:]
    lam_p, *_ = np.linalg.lstsq(Aeq, beq, rcond=None)
    Z = _null(Aeq)
    lam = lam_p
    if Z.shape[1]:
        c, *_ = np.linalg.lstsq(Jl @ Z, ul - Jl @ lam_p, rcond=None)
        lam = lam_p + Z @ c
    if _cone_margin(lam, mu) < 0 and Z.shape[1]:
        lam = _cone_nlp(lam_p, Z, Jl, ul, mu, lam)
    u = ul - Jl @ lam
    f = np.zeros((4, 3))
    f[idx] = lam.reshape(-1, 3)
    return f, u


def _null(A: np.ndarray) -> np.ndarray:
    u, s, vt = np.linalg.svd(A)
    r = int((s > 1e-10 * max(1.0, s[0])).sum())
    return vt[r:].T


def _cone_margin(lam: np.ndarray, mu: float) -> float:
    f = lam.reshape(-1, 3)
    return float(np.min(mu * f[:, 2] - np.hypot(f[:, 0], f[:, 1])))


def _cone_nlp(lam_p, Z, Jl, ul, mu, lam0):
    """Least torque over the internal forces with every force in its cone (SLSQP)."""
    from scipy.optimize import minimize

    scale = max(1.0, float(np.abs(lam0).max()))

    def lam_of(c):
        return lam_p + Z @ (scale * c)

    def cost(c):
        r = ul - Jl @ lam_of(c)
        return float(r @ r) / scale**2

    def cones(c):
        f = lam_of(c).reshape(-1, 3) / scale
        return (mu * f[:, 2]) ** 2 - f[:, 0] ** 2 - f[:, 1] ** 2

    def normal(c):
        return lam_of(c).reshape(-1, 3)[:, 2] / scale

    c0 = np.linalg.lstsq(Z, (lam0 - lam_p) / scale, rcond=None)[0]
    res = minimize(
        cost, c0, method="SLSQP", options={"maxiter": 200, "ftol": 1e-14},
        constraints=[{"type": "ineq", "fun": cones}, {"type": "ineq", "fun": normal}],
    )
    return lam_of(res.x)


# ---------------------------------------------------------------------------------------
# generation


def _validate(gait, speed, period, duty, step_height, rate, mu):
    if gait not in GAITS:
        raise InputError(f"unknown gait {gait!r}; gaits: {', '.join(GAITS)}")
    for name, val in (("speed", speed), ("period", period), ("duty", duty),
                      ("step height", step_height), ("rate", rate), ("mu", mu)):
        if not np.isfinite(val):
            raise InputError(f"the {name} must be a finite number; got {val!r}")
    if speed < 0:
        raise InputError(f"the speed must be >= 0 m/s (forward); got {speed:g}")
    if period <= 0 or rate <= 0 or mu <= 0:
        raise InputError("the period, the rate and mu must be positive")
    lo = GAITS[gait]["min_duty"]
    if not lo <= duty < 1.0:
        why = "two feet on the ground at every instant" if gait == "trot" else \
            "one leg in swing at a time"
        raise InputError(f"a {gait} needs a duty factor in [{lo:g}, 1) ({why}); got {duty:g}")
    if step_height <= 0:
        raise InputError(f"the step height must be positive; got {step_height:g} m")
    n = period * rate
    if abs(n - round(n)) > 1e-6 or round(n) < 8:
        raise InputError(
            f"period x rate must be a whole number of knots (>= 8); got {period:g} s x "
            f"{rate:g} Hz = {n:g}"
        )
    return int(round(n))


def generate_gait(
    robot: str = "go2",
    gait: str = "trot",
    *,
    speed: float | None = None,
    period: float | None = None,
    duty: float | None = None,
    step_height: float = 0.06,
    rate: float = 1000.0,
    mu: float = 0.8,
    max_iter: int = 30,
) -> Gait:
    """A periodic reference gait, dynamically exact at every knot (see the module text).

    Parameters
    ----------
    robot : str
        Built-in quadruped on point feet (``go2``, ``solo12``, ``anymal``, ``anymal-c``).
    gait : {"trot", "crawl"}
    speed, period, duty : float, optional
        Forward speed [m/s], period [s], duty factor (default per gait, :data:`GAITS`).
    step_height : float
        Swing foot clearance [m].
    rate : float
        Knots per second (``period x rate`` must be whole).
    mu : float
        Friction coefficient of the cones.
    max_iter : int
        Gauss-Newton iterations of the trot's balance (sway) equations.

    Raises
    ------
    InputError
        For a request the robot cannot do (out of reach, friction, torque or joint limits,
        a trot whose balance equations do not converge), with the reason.
    """
    from hinfwalk import _progress

    d = GAITS.get(gait, GAITS["trot"])
    speed = d["speed"] if speed is None else float(speed)
    period = d["period"] if period is None else float(period)
    duty = d["duty"] if duty is None else float(duty)
    N = _validate(gait, speed, period, duty, float(step_height), float(rate), float(mu))
    rob, q0 = gait_robot(robot)
    kin = _Kin(rob, q0)
    plan = _Plan(kin, gait, speed, period, duty, float(step_height))
    t = np.arange(N) / rate
    t_all = np.append(t, period)  # the extra knot at t = T checks periodicity
    stance = np.array([plan.in_stance(tk) for tk in t_all])
    sway = _Sway(period, max(1, (N - 1) // 2))
    P0, P1, P2 = sway.basis(t_all)
    theta = np.zeros(P0.shape[1])
    if gait == "crawl":
        half_width = float(np.abs(kin.r_feet[:, 1]).mean())
        kc = min(sway.K, 24)  # the sway's low harmonics: a smooth body motion
        cols = np.r_[0, 1:kc + 1, sway.K + 1:sway.K + kc + 1]
        fine = np.arange(16 * kc) * (period / (16 * kc))
        F0 = sway.basis(fine)[0][:, cols]
        target = _crawl_target(plan, _CRAWL_SWAY * half_width, fine / period)
        # least squares on a fine grid, weighted toward smoothness (a smooth periodic y)
        lhs = F0.T @ F0 + _CRAWL_SMOOTH * len(fine) * np.diag(sway.weight[cols])
        theta[cols] = np.linalg.solve(lhs, F0.T @ target)
    feet_plan = [plan.feet(tk) for tk in t_all]
    pairs = {k: tuple(np.flatnonzero(stance[k])) for k in range(N) if stance[k].sum() == 2}
    cons = sorted(pairs)

    def knot(k, y, yd, ydd, q_guess):
        base = np.array([speed * t_all[k], y, kin.z0])
        P, V, A = feet_plan[k]
        return kin.state(q_guess, t_all[k], base, np.array([speed, yd, 0.0]),
                         np.array([0.0, ydd, 0.0]), P, V, A)

    def balance(k, y, yd, ydd, q_guess):
        q, v, a, _ = knot(k, y, yd, ydd, q_guess)
        return _moment_about_support(kin, q, kin.rnea(q, v, a)[:6], feet_plan[k][0], pairs[k]), q

    q_prev = [q0.copy() for _ in t_all]
    it = 0
    scale = kin.mass * 9.81  # N: the balance moments are compared with m g x 1 m
    for it in range(max_iter + 1):
        Y, Yd, Ydd = P0 @ theta, P1 @ theta, P2 @ theta
        if not cons:
            break
        c = np.zeros(len(cons))
        for r, k in enumerate(cons):
            c[r], q_prev[k] = balance(k, Y[k], Yd[k], Ydd[k], q_prev[k])
        err = float(np.abs(c).max()) / scale
        _progress.say(f"gait {gait}: balance iteration {it}, largest moment {err * scale:.3g} N m")
        if err < 1e-11:
            break
        if it == max_iter or not np.isfinite(err):
            raise InputError(
                f"the trot's balance about the diagonal support did not converge "
                f"(largest moment {err * scale:.3g} N m after {max_iter} iterations): the "
                "request is too aggressive for the robot; lower --speed or raise --period"
            )
        C = np.zeros((len(cons), theta.size))
        hy = 1e-6
        for r, k in enumerate(cons):
            qg = q_prev[k]
            dy = (balance(k, Y[k] + hy, Yd[k], Ydd[k], qg)[0]
                  - balance(k, Y[k] - hy, Yd[k], Ydd[k], qg)[0]) / (2 * hy)
            dyd = (balance(k, Y[k], Yd[k] + hy, Ydd[k], qg)[0]
                   - balance(k, Y[k], Yd[k] - hy, Ydd[k], qg)[0]) / (2 * hy)
            dydd = (balance(k, Y[k], Yd[k], Ydd[k] + 1.0, qg)[0] - c[r])  # c is affine in y''
            C[r] = dy * P0[k] + dyd * P1[k] + dydd * P2[k]
        Wi = 1.0 / sway.weight
        CW = C * Wi
        step = CW.T @ np.linalg.lstsq(CW @ C.T, c, rcond=None)[0]
        theta = theta - step
    Y, Yd, Ydd = P0 @ theta, P1 @ theta, P2 @ theta
    nq, nv, nu = rob.nq, rob.nv, rob.nu
    Q, V, Aa = np.zeros((N + 1, nq)), np.zeros((N + 1, nv)), np.zeros((N + 1, nv))
    U, F = np.zeros((N + 1, nu)), np.zeros((N + 1, 4, 3))
    for k in range(N + 1):
        q, v, a, J = knot(k, Y[k], Yd[k], Ydd[k], q_prev[k] if k < N else Q[0])
        f, u = _forces(kin, J, kin.rnea(q, v, a), stance[k], mu, t_all[k])
        Q[k], V[k], Aa[k], U[k], F[k] = q, v, a, u, f
    g = Gait(
        robot=robot, gait=gait, period=period, duty=duty, speed=speed, rate=float(rate),
        step_height=float(step_height), mu=float(mu), phases=plan.phases.copy(),
        legs=list(kin.legs), t=t, q=Q[:N], v=V[:N], a=Aa[:N], u=U[:N], forces=F[:N],
        contact=stance[:N], q_end=Q[N], v_end=V[N],
        info={
            "generator": "kinematic plan + exact joint velocities/accelerations + "
                         "least-torque contact forces; trot balance by Gauss-Newton on the sway",
            "balance_iterations": int(it),
            "balance_equations": len(cons),
            "sway_amplitude_m": float(np.ptp(Y[:N]) / 2),
            "mass_kg": kin.mass,
        },
    )
    chk = check_gait(g, robot=rob)
    if not chk.feasible:
        raise InputError(f"the {gait} is not feasible for {robot}: {chk.reason}")
    g.info["check"] = chk.to_dict()
    return g
