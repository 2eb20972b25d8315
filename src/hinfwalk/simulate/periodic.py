"""A periodic controller on the robot engines: a gait's gains per knot, on a phase clock.

The law of a periodic design (``hinfwalk design --gait``; ``docs/walking.md``, section
*Walking in the engines*) runs on a **time-based phase clock** at the controller's rate:
sample ``j`` is knot ``k = j mod N`` of cycle ``c = j div N``, whatever the feet do (a
touchdown measured early or late is reported, the clock is not reset). The reference of
sample ``j`` is the gait's knot ``k`` moved forward by ``c`` strides. With the one
sample of delay the torque held over ``[t_j, t_{j+1})`` is ``u_j``, computed at sample
``j - 1``:

    u_{j+1} = u_ref[k+1] + K_k r_j + K_u,k (u_j - u_ref[k]),   r_j = N_k^T dx_j,

``dx_j = [v_c - v_ref; difference(q_ref, q)]`` (Pinocchio's tangent-space difference at
the knot; ``v_c`` the measured velocity after the plastic-impact map of the contacts
scheduled at the knot, :meth:`PeriodicLaw.constrained_velocity`), clipped to the URDF's
effort limits (the clipped value is the one held and fed back through ``K_u``). ``K = 0``
is the feed-forward-only law (``u_ref`` alone).

Two engines run it, with the same :class:`WalkOptions` (:func:`simulate_walk`):

* :func:`simulate_periodic_nonlinear`: the constrained (KKT) dynamics by Lie-group RK4
  (:func:`~hinfwalk.simulate.rk4.rk4_step`) with the contact set switched on the gait's
  schedule: a foot that lands at sample ``j`` becomes a contact where it is
  horizontally, at the ground's height there (the state projected onto it by
  :func:`~hinfwalk.simulate.constrained.project_state`), with the plastic impact on the
  velocity; a foot that lifts leaves the set. The feet cannot slip or lift in these
  dynamics: a stance foot whose contact force pulls (``f_n < 0``) is reported as a lift,
  one whose force leaves the friction cone as a slip.
* :func:`simulate_periodic_mujoco`: MuJoCo on the MJCF generated from the Pinocchio
  model (:func:`~hinfwalk.simulate.mjcf.robot_mjcf`), friction as given; lift and slip
  are then real and measured.

The law and its clock are in :mod:`hinfwalk.simulate.periodic_law`; a run's settings,
ground and records in :mod:`hinfwalk.simulate.walk_results`; the engines' loops in
:mod:`hinfwalk.simulate.walk_nonlinear` and :mod:`hinfwalk.simulate.walk_mujoco`. This
module runs them and re-exports their names.
"""

from __future__ import annotations

from hinfwalk.errors import InputError
from hinfwalk.simulate.periodic_law import (  # noqa: F401 (re-exported)
    PeriodicLaw,
    _Clock,
    _stance_jacobian,
    design_law,
    load_periodic,
)
from hinfwalk.simulate.walk_mujoco import _mujoco, _terrain_xml  # noqa: F401 (re-exported)
from hinfwalk.simulate.walk_nonlinear import (  # noqa: F401 (re-exported)
    _impact,
    _nonlinear,
    _second_half_of_swing,
    _stance_robot,
)
from hinfwalk.simulate.walk_results import (  # noqa: F401 (re-exported)
    EARLY_DEPTH,
    FALL_HEIGHT,
    FALL_TILT,
    TOUCHDOWN_TOL,
    Ground,
    WalkOptions,
    WalkRun,
    _feet,
    _rpy,
    _walk_options,
    fell,
    walk_metrics,
)

__all__ = [
    "PeriodicLaw",
    "load_periodic",
    "design_law",
    "WalkRun",
    "Ground",
    "WalkOptions",
    "simulate_walk",
    "simulate_periodic_nonlinear",
    "simulate_periodic_mujoco",
    "walk_metrics",
]


ENGINES = ("nonlinear", "mujoco")


def simulate_walk(law: PeriodicLaw, robot, options: WalkOptions, *,
                  engine: str = "nonlinear") -> WalkRun:
    """Run the periodic ``law`` on ``robot`` in ``engine`` (``nonlinear`` or ``mujoco``).

    Parameters
    ----------
    law : PeriodicLaw
    robot : ContactRobot
        The gait's robot (its contacts name the feet, in the gait's leg order).
    options : WalkOptions
    engine : {"nonlinear", "mujoco"}

    Returns
    -------
    WalkRun
    """
    if engine == "nonlinear":
        return _nonlinear(law, robot, options)
    if engine == "mujoco":
        return _mujoco(law, robot, options)
    raise InputError(f"a periodic controller runs in the engines {', '.join(ENGINES)}; got "
                     f"{engine!r}")


# ---------------------------------------------------------------------------------------
# the engines' entry points


def simulate_periodic_nonlinear(law: PeriodicLaw, robot, options: WalkOptions | None = None,
                                **kwargs) -> WalkRun:
    """The periodic law on the constrained nonlinear dynamics (module text).

    Parameters
    ----------
    law : PeriodicLaw
    robot : ContactRobot
        The gait's robot (its contacts name the feet, in the gait's leg order).
    options : WalkOptions, optional
        The run's settings; keywords given beside it replace its fields.

    Other Parameters
    ----------------
    **kwargs
        Any field of :class:`WalkOptions` (``duration`` is required without ``options``).

    Returns
    -------
    WalkRun
    """
    return simulate_walk(law, robot, _walk_options(options, kwargs), engine="nonlinear")


def simulate_periodic_mujoco(law: PeriodicLaw, robot, options: WalkOptions | None = None,
                             **kwargs) -> WalkRun:
    """The periodic law in MuJoCo on the MJCF generated from the robot (module text).

    ``options.timestep`` is MuJoCo's step (default
    :data:`~hinfwalk.simulate.mjcf.TIMESTEP`), a whole number of which make one control
    period. ``run.extra['mjcf']`` is the MJCF text.

    Parameters
    ----------
    law : PeriodicLaw
    robot : ContactRobot
    options : WalkOptions, optional
        The run's settings; keywords given beside it replace its fields.

    Other Parameters
    ----------------
    **kwargs
        Any field of :class:`WalkOptions`.

    Returns
    -------
    WalkRun
    """
    return simulate_walk(law, robot, _walk_options(options, kwargs), engine="mujoco")
