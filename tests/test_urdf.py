"""The URDF export (snakesense.model.urdf): what RViz, Foxglove and Pinocchio see.

Every body has <visual> and <collision> geometry and every moving link an <inertial>; the
joints have their limits; Pinocchio loads the model and its VISUAL and COLLISION geometry
models (coal primitives), and the geometry sits where snakesense's own kinematics puts the
platforms, the joint centres and G. That Pinocchio's kinematics equal snakesense's is
tests/test_kinematics.py.
"""

import math
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

from snakesense import Geometry, Robot, Tool

ROBOT_TOML = """\
name = "urdf-n3"
modules = 3
d1_mm = 25.0
d2_mm = 30.0
joint_order = "xy"
joint_limit_deg = 50.0
joint_effort_nm = 3.5
joint_velocity_deg_s = 180.0
[tool]
xyz_mm = [10, -5, 40]
rpy_deg = [0, 20, 10]
[[module]]
d1_mm = 40.0
[geometry]
platform_radius_mm = 28.0
platform_thickness_mm = 5.0
joint_block_mm = 14.0
platform_mass_kg = 0.08
"""


def links(root):
    return {link.get("name"): link for link in root.iter("link")}


def test_every_body_is_drawn_and_every_moving_link_has_an_inertia(robot):
    root = ET.fromstring(robot.to_urdf())
    by_name = links(root)
    geo = robot.geometry
    for i in range(robot.modules + 1):
        link = by_name[f"p{i}"]
        disc = link.find("visual/geometry/cylinder")
        assert float(disc.get("radius")) == pytest.approx(geo.platform_radius_mm / 1000)
        assert float(disc.get("length")) == pytest.approx(geo.platform_thickness_mm / 1000)
        assert link.find("visual/material").get("name") == "platform"
        assert link.find("collision/geometry/cylinder") is not None
        rods = len(link.findall("visual")) - 1
        assert rods == (1 if i in (0, robot.modules) else 2) + (i == robot.modules)  # Pn: also the rod to G
        inertial = link.find("inertial")
        if i == 0:
            assert inertial is None  # the fixed base: KDL refuses an inertia on the root link
            continue
        m, r, h = geo.platform_mass_kg, geo.platform_radius_mm / 1000, geo.platform_thickness_mm / 1000
        assert float(inertial.find("mass").get("value")) == pytest.approx(m)
        inertia = inertial.find("inertia")
        assert float(inertia.get("ixx")) == pytest.approx(m * (3 * r * r + h * h) / 12)
        assert float(inertia.get("izz")) == pytest.approx(m * r * r / 2)
    for j in range(1, robot.modules + 1):
        cross = by_name[f"j{j}_cross"]
        a = geo.joint_block_mm / 1000
        assert [float(v) for v in cross.find("visual/geometry/box").get("size").split()] == pytest.approx([a] * 3)
        assert float(cross.find("inertial/inertia").get("iyy")) == pytest.approx(geo.joint_mass_kg * a * a / 6)
    assert float(by_name["g"].find("visual/geometry/sphere").get("radius")) == pytest.approx(geo.g_radius_mm / 1000)
    revolute = [j for j in root.iter("joint") if j.get("type") == "revolute"]
    assert len(revolute) == 2 * robot.modules
    for joint in revolute:
        limit = joint.find("limit")
        assert float(limit.get("upper")) == pytest.approx(math.radians(50.0))
        assert float(limit.get("lower")) == pytest.approx(-math.radians(50.0))
        assert float(limit.get("effort")) == 3.5
        assert float(limit.get("velocity")) == pytest.approx(math.pi)
    materials = {m.get("name") for m in root.findall("material")}
    assert {m.get("name") for m in root.iter("material") if m.find("color") is None} <= materials


def test_pinocchio_loads_the_geometry_and_it_sits_on_snakesense_kinematics(robot):
    urdf = robot.to_urdf()
    model = pin.buildModelFromXML(urdf)
    visual = pin.buildGeomFromUrdfString(model, urdf, pin.GeometryType.VISUAL)
    collision = pin.buildGeomFromUrdfString(model, urdf, pin.GeometryType.COLLISION)
    n = robot.modules
    # discs of P0..Pn, rods (P0: 1, P1..P(n-1): 2, Pn: 1 + the tool rod), blocks, G's sphere
    assert visual.ngeoms == (n + 1) + (1 + 2 * (n - 1) + 2) + n + 1
    assert collision.ngeoms == visual.ngeoms - 2  # the tool rod and G are drawn only
    kinds = {type(o.geometry).__name__ for o in collision.geometryObjects}
    assert kinds == {"Cylinder", "Box"}  # coal primitives: collision checking works on them
    masses = [model.inertias[model.getJointId(f"j{j}_{robot.joint_order[1]}")].mass for j in range(1, n + 1)]
    assert masses == pytest.approx([robot.geometry.platform_mass_kg] * n)  # Pj, lumped through its fixed mount

    rng = np.random.default_rng(7)
    joint_deg = rng.uniform(-45, 45, (n, 2))
    ours = robot.forward(joint_deg)  # snakesense's C core
    q = np.zeros(model.nq)
    for j in range(1, n + 1):
        for a, axis in enumerate("xy"):
            q[model.joints[model.getJointId(f"j{j}_{axis}")].idx_q] = math.radians(joint_deg[j - 1, a])
    data, vdata = model.createData(), visual.createData()
    pin.forwardKinematics(model, data, q)
    pin.updateGeometryPlacements(model, data, visual, vdata)
    placed = {o.name: vdata.oMg[k] for k, o in enumerate(visual.geometryObjects)}
    base = robot.forward(np.zeros((n, 2)))  # P0 is the origin: the poses are in P0
    half_block = robot.geometry.joint_block_mm / 2
    for i in range(1, n + 1):
        disc = placed[f"p{i}_0"]
        np.testing.assert_allclose(disc.translation * 1000, ours.xyz_mm[i - 1], atol=1e-9)
        np.testing.assert_allclose(disc.rotation, ours.p0_from_body[i - 1], atol=1e-12)
        # the rod below Pi ends at the face of joint i's block: half a block from the joint centre
        below = ours.p0_from_body[i - 1]
        centre = ours.xyz_mm[i - 1] - robot.d2_mm[i - 1] * below[:, 2]
        rod = placed[f"p{i}_1"]
        length = robot.d2_mm[i - 1] - robot.geometry.platform_thickness_mm / 2 - half_block
        end = rod.translation * 1000 - rod.rotation[:, 2] * length / 2
        np.testing.assert_allclose(end, centre + half_block * below[:, 2], atol=1e-9)
        np.testing.assert_allclose(placed[f"j{i}_cross_0"].translation * 1000, centre, atol=1e-9)
    np.testing.assert_allclose(placed["g_0"].translation * 1000, ours.g_xyz_mm, atol=1e-9)
    tool_rod = placed[f"p{n}_{len([k for k in placed if k.startswith(f'p{n}_')]) - 1}"]
    np.testing.assert_allclose(tool_rod.translation * 1000, (ours.xyz_mm[n - 1] + ours.g_xyz_mm) / 2, atol=1e-9)
    assert base.xyz_mm[0] == pytest.approx([0, 0, 40 + 30])  # module 1 is 40 + 30 mm long


def test_zero_lengths_and_a_tool_at_pn_give_a_loadable_urdf_without_rods():
    robot = Robot(2, d1_mm=0.0, d2_mm=(0.0, 4.0), tool=Tool((0.0, 0.0, 0.0)), geometry=Geometry(joint_block_mm=6.0))
    urdf = robot.to_urdf()
    model = pin.buildModelFromXML(urdf)
    visual = pin.buildGeomFromUrdfString(model, urdf, pin.GeometryType.VISUAL)
    assert visual.ngeoms == 3 + 2 + 1  # discs, blocks, G: no rod has room (4 mm < 2 + 3 mm) and no tool rod
    for link in links(ET.fromstring(urdf)).values():
        for cylinder in link.iter("cylinder"):
            assert float(cylinder.get("length")) > 0


@pytest.mark.parametrize("key", ["platform_radius_mm", "joint_mass_kg"])
def test_geometry_refuses_non_physical_values(key):
    with pytest.raises(ValueError, match=f"geometry {key} must be a finite number > 0"):
        Geometry(**{key: 0.0})
    with pytest.raises(ValueError, match="joint_effort_nm must be a finite number > 0"):
        Robot(1, joint_effort_nm=-1.0)
