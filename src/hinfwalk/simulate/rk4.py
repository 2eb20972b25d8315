"""The fixed-step classical Runge-Kutta step of the nonlinear engine.

The configuration lives on the robot's manifold (a free flyer's quaternion): every
stage moves it in the tangent space with ``robot.integrate(q, h * qdot)``, the
velocity is a plain vector; the torque is held over the step (zero-order hold).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from hinfwalk.model.contact_robot import ContactRobot

__all__ = ["rk4_step"]


def rk4_step(
    robot: ContactRobot,
    f: Callable[..., tuple[np.ndarray, np.ndarray]],
    q: np.ndarray,
    v: np.ndarray,
    u: np.ndarray,
    t: float,
    h: float,
    a1: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """One classical RK4 step of ``qdot = v, vdot = f(q, v, u, t)[0]`` over ``[t, t + h]``.

    Parameters
    ----------
    robot : ContactRobot
        Its ``integrate`` moves a configuration along a tangent vector.
    f : callable
        ``f(q, v, u, t) -> (vdot, multipliers)``.
    q, v : ndarray
        The state at ``t``.
    u : ndarray
        The torque held over the step.
    t, h : float
        Start time and step [s].
    a1 : ndarray
        ``f(q, v, u, t)[0]``, already computed by the caller.

    Returns
    -------
    q, v : ndarray
        The state at ``t + h``.
    """
    k1q, k1v = v, a1
    q2, v2 = robot.integrate(q, 0.5 * h * k1q), v + 0.5 * h * k1v
    k2v, _ = f(q2, v2, u, t + 0.5 * h)
    k2q = v2
    q3, v3 = robot.integrate(q, 0.5 * h * k2q), v + 0.5 * h * k2v
    k3v, _ = f(q3, v3, u, t + 0.5 * h)
    k3q = v3
    q4, v4 = robot.integrate(q, h * k3q), v + h * k3v
    k4v, _ = f(q4, v4, u, t + h)
    k4q = v4
    q = robot.integrate(q, h / 6.0 * (k1q + 2 * k2q + 2 * k3q + k4q))
    v = v + h / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v)
    return q, v
