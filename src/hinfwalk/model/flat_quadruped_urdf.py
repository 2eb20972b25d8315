"""The flat quadruped of Table 1 written as a URDF file with a planar base.

:func:`write_flat_quadruped_urdf` writes the file that
:func:`hinfwalk.model.urdf.load_urdf` reads back as the same multibody system as
:func:`hinfwalk.model.flat_quadruped.build_flat_quadruped` (the shipped
``hinfwalk/data/flat_quadruped.urdf`` is its output): the URDF route of a robot
checked against the built-in one.
"""

from __future__ import annotations

from pathlib import Path

from hinfwalk.errors import RobotError
from hinfwalk.model.flat_quadruped import FlatQuadrupedParams

__all__ = ["write_flat_quadruped_urdf"]


def write_flat_quadruped_urdf(path: str | Path, params=None) -> Path:
    """Write the flat quadruped of Table 1 as a fixed-base URDF with a planar base.

    The base is the URDF's own first three joints, prismatic x (``base_x``), prismatic z
    (``base_z``) and revolute y (``base_pitch``), each with ``effort="0"`` (unactuated: see
    :func:`~hinfwalk.model.urdf.load_urdf`); then the body (a rod of length ``l2``), and
    front and rear legs (hip, knee: revolute y) with point feet ``front_foot`` /
    ``rear_foot`` at the shank ends: the same joints, bodies, inertias and frame names as
    :func:`hinfwalk.model.flat_quadruped.build_flat_quadruped`.
    """
    p = params or FlatQuadrupedParams()
    if min(p.l1, p.m1, p.l2, p.m2) <= 0:
        raise RobotError(f"link lengths and masses must be positive; got {p}")
    I2 = p.m2 * p.l2**2 / 12.0
    I1 = p.m1 * p.l1**2 / 12.0

    def inertial(mass, z, ixx, iyy, izz):
        return (
            f'    <inertial><origin xyz="0 0 {z!r}" rpy="0 0 0"/><mass value="{mass!r}"/>'
            f'<inertia ixx="{ixx!r}" ixy="0" ixz="0" iyy="{iyy!r}" iyz="0" izz="{izz!r}"/>'
            "</inertial>\n"
        )

    def joint(name, kind, parent, child, xyz, axis, effort):
        lim = f'<limit lower="-10" upper="10" effort="{effort}" velocity="100"/>'
        return (
            f'  <joint name="{name}" type="{kind}">\n'
            f'    <parent link="{parent}"/><child link="{child}"/>\n'
            f'    <origin xyz="{xyz}" rpy="0 0 0"/><axis xyz="{axis}"/>{lim}\n'
            "  </joint>\n"
        )

    s = [
        '<?xml version="1.0"?>\n',
        "<!-- The flat quadruped of Table 1 (Aldaher & Savin), written by hinfwalk. -->\n",
        '<robot name="flat-quadruped">\n  <link name="world"/>\n',
        '  <link name="base_x_link"/>\n  <link name="base_z_link"/>\n',
        f'  <link name="body">\n{inertial(p.m2, 0.0, 1e-9, I2, I2)}  </link>\n',
        joint("base_x", "prismatic", "world", "base_x_link", "0 0 0", "1 0 0", 0),
        joint("base_z", "prismatic", "base_x_link", "base_z_link", "0 0 0", "0 0 1", 0),
        joint("base_pitch", "revolute", "base_z_link", "body", "0 0 0", "0 1 0", 0),
    ]
    for leg, sx in (("front", 1.0), ("rear", -1.0)):
        s += [
            f'  <link name="{leg}_thigh">\n{inertial(p.m1, -p.l1 / 2, I1, I1, 1e-9)}  </link>\n',
            f'  <link name="{leg}_shank">\n{inertial(p.m1, -p.l1 / 2, I1, I1, 1e-9)}  </link>\n',
            f'  <link name="{leg}_foot"/>\n',
            joint(
                f"{leg}_hip",
                "revolute",
                "body",
                f"{leg}_thigh",
                f"{sx * p.l2 / 2!r} 0 0",
                "0 1 0",
                100,
            ),
            joint(
                f"{leg}_knee",
                "revolute",
                f"{leg}_thigh",
                f"{leg}_shank",
                f"0 0 {-p.l1!r}",
                "0 1 0",
                100,
            ),
            f'  <joint name="{leg}_foot_joint" type="fixed">\n'
            f'    <parent link="{leg}_shank"/><child link="{leg}_foot"/>\n'
            f'    <origin xyz="0 0 {-p.l1!r}" rpy="0 0 0"/>\n  </joint>\n',
        ]
    s.append("</robot>\n")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("".join(s))
    return path
