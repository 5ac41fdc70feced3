"""Export a robot as URDF, so RViz, Foxglove, Pinocchio or any URDF tool can load and show it.

Each module j becomes two revolute joints at the U-joint centre, in the robot's joint
order: for "yx" (R = Ry * Rx) first ``j{j}_y`` (axis y) then ``j{j}_x`` (axis x), for
"xy" the other way round. Links: ``p0`` .. ``pN`` for the platforms, ``j{j}_cross``
and ``j{j}_out`` inside each joint, and ``g`` for the end-effector point. URDF's
``rpy`` is the same ZYX convention as the sensors, so the tool transform goes in as is.
Generalised coordinates in a URDF tool are therefore, per module, the two joint angles
in radians in the order of the joint rotations.

What the URDF draws (sizes and masses: ``robot.geometry``, the robot file's ``[geometry]``;
docs/formats.md and docs/conventions.md):

- every platform ``p{i}``: a disc (cylinder along its z axis) at its origin, and the rods that
  join it to the U-joint blocks below (``d2_mm``) and above (``d1_mm``); Pn also a thin rod to G;
- every U-joint: a cube at the joint centre on ``j{j}_cross`` (it turns with the first axis);
- G: a sphere (visual only: G is a point of the tool, not a body).

<collision> repeats the discs, cubes and rods. <inertial>: each moving platform a uniform disc
of ``platform_mass_kg``, each cross-piece a uniform cube of ``joint_mass_kg``; ``p0`` has none
(it is the fixed base; KDL, under robot_state_publisher, refuses an inertia on the root link),
nor do ``j{j}_out`` (rigid with ``p{j}``) and ``g``. Joint limits: +-``joint_limit_deg``,
``joint_effort_nm``, ``joint_velocity_deg_s``. None of this changes the kinematics.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # for annotations only: robot.py imports this module
    from .robot import Robot

MATERIALS = {"platform": "0.55 0.63 0.75 1", "joint": "0.25 0.25 0.3 1", "link": "0.82 0.82 0.82 1",
             "tool": "0.85 0.2 0.15 1"}



def _quoteattr(text: str) -> str:
    """xml.sax.saxutils.quoteattr, imported when used (it loads urllib and email: 25 ms at start-up)."""
    from xml.sax.saxutils import quoteattr

    return quoteattr(text)

def _f(v: float) -> str:
    return repr(float(v))


def _xyz(v) -> str:
    return " ".join(_f(c) for c in v)


def urdf_joint_names(robot: Robot) -> list[str]:
    """Revolute joint names in chain order (the order of q in Pinocchio)."""
    names = []
    for j in range(1, robot.modules + 1):
        axes = robot.joint_order  # "yx": first y then x
        names += [f"j{j}_{axes[0]}", f"j{j}_{axes[1]}"]
    return names


def _shape(kind: str, geometry: str, material: str | None, xyz=(0.0, 0.0, 0.0), rpy=(0.0, 0.0, 0.0)) -> list[str]:
    """One <visual> or <collision> element."""
    lines = [f"    <{kind}>", f'      <origin xyz="{_xyz(xyz)}" rpy="{_xyz(rpy)}"/>',
             f"      <geometry>{geometry}</geometry>"]
    if material is not None:
        lines.append(f'      <material name="{material}"/>')
    return lines + [f"    </{kind}>"]


def _cylinder(radius_m: float, length_m: float) -> str:
    return f'<cylinder radius="{_f(radius_m)}" length="{_f(length_m)}"/>'


def _inertial(mass_kg: float, ixx: float, iyy: float, izz: float) -> list[str]:
    return ["    <inertial>", '      <origin xyz="0 0 0" rpy="0 0 0"/>', f'      <mass value="{_f(mass_kg)}"/>',
            f'      <inertia ixx="{_f(ixx)}" ixy="0" ixz="0" iyy="{_f(iyy)}" iyz="0" izz="{_f(izz)}"/>',
            "    </inertial>"]


def _platform_link(robot: Robot, i: int) -> list[str]:
    """Link p{i}: its disc, the rods to the joint blocks below and above, Pn's rod to G; inertia if it moves."""
    geo, n = robot.geometry, robot.modules
    radius, thick = geo.platform_radius_mm / 1000.0, geo.platform_thickness_mm / 1000.0
    rod, block = geo.link_radius_mm / 1000.0, geo.joint_block_mm / 1000.0
    parts: list[tuple[str, tuple[float, float, float], tuple[float, float, float], bool]] = [
        (_cylinder(radius, thick), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), True)]  # (geometry, xyz, rpy, collides)
    if i >= 1:  # the upper half of module i, down to its U-joint block
        length = robot.d2_mm[i - 1] / 1000.0 - thick / 2 - block / 2
        if length > 0:
            parts.append((_cylinder(rod, length), (0.0, 0.0, -(thick / 2 + length / 2)), (0.0, 0.0, 0.0), True))
    if i < n:  # the lower half of module i + 1, up to its U-joint block
        length = robot.d1_mm[i] / 1000.0 - thick / 2 - block / 2
        if length > 0:
            parts.append((_cylinder(rod, length), (0.0, 0.0, thick / 2 + length / 2), (0.0, 0.0, 0.0), True))
    else:  # Pn: a thin rod from its centre to G, along the tool offset
        v = [c / 1000.0 for c in robot.tool.xyz_mm]
        length = math.sqrt(sum(c * c for c in v))
        if length > 0:
            pitch = math.atan2(math.hypot(v[0], v[1]), v[2])  # Rz(yaw) Ry(pitch) turns z onto v
            yaw = math.atan2(v[1], v[0])
            parts.append((_cylinder(rod / 2, length), tuple(c / 2 for c in v), (0.0, pitch, yaw), False))
    lines = [f'  <link name="p{i}">']
    if i >= 1:
        m = geo.platform_mass_kg
        side = m * (3 * radius ** 2 + thick ** 2) / 12
        lines += _inertial(m, side, side, m * radius ** 2 / 2)
    for k, (geometry, xyz, rpy, _) in enumerate(parts):
        lines += _shape("visual", geometry, "platform" if k == 0 else "link", xyz, rpy)
    for geometry, xyz, rpy, collides in parts:
        if collides:
            lines += _shape("collision", geometry, None, xyz, rpy)
    return lines + ["  </link>"]


def _cross_link(robot: Robot, j: int) -> list[str]:
    """Link j{j}_cross: the U-joint's block at the joint centre."""
    geo = robot.geometry
    a = geo.joint_block_mm / 1000.0
    box = f'<box size="{_xyz((a, a, a))}"/>'
    m = geo.joint_mass_kg
    return ([f'  <link name="j{j}_cross">'] + _inertial(m, m * a * a / 6, m * a * a / 6, m * a * a / 6)
            + _shape("visual", box, "joint") + _shape("collision", box, None) + ["  </link>"])


def urdf_from_robot(robot: Robot) -> str:
    limit = math.radians(robot.joint_limit_deg)
    velocity = math.radians(robot.joint_velocity_deg_s)
    axis = {"x": "1 0 0", "y": "0 1 0"}
    lines = [
        '<?xml version="1.0"?>',
        f"<!-- generated by snakesense from robot {robot.name!r}: {robot.modules} modules, "
        f"joint order {robot.joint_order}; lengths in m, masses in kg, angles in rad -->",
        f"<robot name={_quoteattr(robot.name)}>",
    ]
    lines += [f'  <material name="{name}"><color rgba="{rgba}"/></material>' for name, rgba in MATERIALS.items()]
    lines += _platform_link(robot, 0)

    def joint(name: str, kind: str, parent: str, child: str, xyz=(0.0, 0.0, 0.0), rpy=(0.0, 0.0, 0.0), ax=None):
        lines.append(f'  <joint name="{name}" type="{kind}">')
        lines.append(f'    <parent link="{parent}"/>')
        lines.append(f'    <child link="{child}"/>')
        lines.append(f'    <origin xyz="{_xyz(xyz)}" rpy="{_xyz(rpy)}"/>')
        if ax is not None:
            lines.append(f'    <axis xyz="{axis[ax]}"/>')
            lines.append(f'    <limit lower="{_f(-limit)}" upper="{_f(limit)}" effort="{_f(robot.joint_effort_nm)}" '
                         f'velocity="{_f(velocity)}"/>')
        lines.append("  </joint>")

    for j in range(1, robot.modules + 1):
        first, second = robot.joint_order[0], robot.joint_order[1]
        d1 = robot.d1_mm[j - 1] / 1000.0
        d2 = robot.d2_mm[j - 1] / 1000.0
        lines += _cross_link(robot, j)
        joint(f"j{j}_{first}", "revolute", f"p{j - 1}", f"j{j}_cross", xyz=(0, 0, d1), ax=first)
        lines.append(f'  <link name="j{j}_out"/>')
        joint(f"j{j}_{second}", "revolute", f"j{j}_cross", f"j{j}_out", ax=second)
        lines += _platform_link(robot, j)
        joint(f"p{j}_mount", "fixed", f"j{j}_out", f"p{j}", xyz=(0, 0, d2))
    sphere = f'<sphere radius="{_f(robot.geometry.g_radius_mm / 1000.0)}"/>'
    lines += ['  <link name="g">'] + _shape("visual", sphere, "tool") + ["  </link>"]
    tool = robot.tool
    joint(
        "g_mount",
        "fixed",
        f"p{robot.modules}",
        "g",
        xyz=[v / 1000.0 for v in tool.xyz_mm],
        rpy=[math.radians(v) for v in tool.rpy_deg],
    )
    lines.append("</robot>")
    return "\n".join(lines) + "\n"
