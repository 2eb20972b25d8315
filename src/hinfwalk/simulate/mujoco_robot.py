"""The former path of the MuJoCo engine for generated MJCF.

:func:`simulate_mujoco_robot` and :data:`TILT_ANGLE` are
:mod:`hinfwalk.simulate.mujoco_sim`'s: one engine runs the flat quadruped's own MJCF
and the one generated from any robot's Pinocchio model.
"""

from hinfwalk.simulate.mujoco_sim import TILT_ANGLE, simulate_mujoco_robot

__all__ = ["TILT_ANGLE", "simulate_mujoco_robot"]
