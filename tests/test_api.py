"""The Python API of snakesense.Robot and Shape: validation, error messages, out= buffers, views."""

from __future__ import annotations

import re

import numpy as np
import pytest

from snakesense import Robot, Shape, Tool, _core


@pytest.fixture
def robot() -> Robot:
    return Robot(modules=4, d1_mm=[20.0, 25.0, 30.0, 35.0], d2_mm=25.0, tool=Tool((0, 0, 40), (0, 10, 0)))


def euler_frames(frames: int | None, sensors: int = 5, seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    lead = () if frames is None else (frames,)
    return rng.uniform([-30, -30, -180], [30, 30, 180], lead + (sensors, 3))


def unit_quaternions(frames: int | None, sensors: int = 5, seed: int = 2) -> np.ndarray:
    rng = np.random.default_rng(seed)
    lead = () if frames is None else (frames,)
    q = rng.normal(size=lead + (sensors, 4))
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


FIELDS = ("joint_deg", "twist_deg", "xyz_mm", "p0_from_body", "rpy_deg")


# ---- input shapes ----


@pytest.mark.parametrize("bad", [(5, 4), (4, 3), (6, 3), (3,), (15,), (2, 5, 4), (2, 4, 3), (1, 2, 5, 3)])
def test_euler_shape_error_names_expected_shape(robot, bad):
    msg = re.escape(f"euler_deg must have shape (5, 3) or (T, 5, 3) for a robot with 4 modules; got {bad}")
    with pytest.raises(ValueError, match=msg):
        robot.shape(np.zeros(bad))
    with pytest.raises(ValueError, match=re.escape("euler_deg must have shape (5, 3) or (T, 5, 3)")):
        robot.shape(np.zeros(bad), out=robot.empty_shape())


@pytest.mark.parametrize("method, expected, bad", [
    ("shape_from_quaternion", "wxyz must have shape (5, 4) or (T, 5, 4)", (5, 3)),
    ("shape_from_matrix", "world_from_platform must have shape (5, 3, 3) or (T, 5, 3, 3)", (5, 9)),
    ("shape_from_matrix", "world_from_platform must have shape (5, 3, 3) or (T, 5, 3, 3)", (2, 4, 3, 3)),
    ("forward", "joint_deg must have shape (4, 2) or (T, 4, 2)", (5, 2)),
    ("forward", "joint_deg must have shape (4, 2) or (T, 4, 2)", (3, 4, 3)),
])
def test_other_inputs_shape_errors(robot, method, expected, bad):
    with pytest.raises(ValueError, match=re.escape(expected)):
        getattr(robot, method)(np.zeros(bad))


def test_joint_angles_shape(robot):
    assert robot.joint_angles(euler_frames(None)).shape == (4, 2)
    e = euler_frames(7)
    j = robot.joint_angles(e)
    assert j.shape == (7, 4, 2)
    np.testing.assert_array_equal(j, robot.shape(e).joint_deg)
    with pytest.raises(ValueError, match=re.escape("euler_deg must have shape (5, 3) or (T, 5, 3)")):
        robot.joint_angles(np.zeros((4, 3)))


# ---- bad values ----


def test_nan_names_sensor_single_frame(robot):
    e = euler_frames(None)
    e[2, 1] = np.nan
    with pytest.raises(ValueError, match=re.escape("euler_deg[2] (sensor 2) is not finite")):
        robot.shape(e)
    with pytest.raises(ValueError, match=re.escape("euler_deg[2] (sensor 2) is not finite")):
        robot.shape(e, out=robot.empty_shape())


def test_nan_names_frame_and_sensor_batch(robot):
    e = euler_frames(20)
    e[13, 4, 2] = np.inf
    e[17, 0, 0] = np.nan  # a later bad frame: the first one is reported
    with pytest.raises(ValueError, match=re.escape("euler_deg[13, 4] (sensor 4) is not finite")):
        robot.shape(e)


def test_nan_found_by_any_worker(robot):
    e = euler_frames(4000)
    e[3500, 3, 0] = np.nan  # in the second worker's chunk
    with pytest.raises(ValueError, match=re.escape("euler_deg[3500, 3] (sensor 3) is not finite")):
        robot.shape(e, threads=2)


def test_nan_joint_named(robot):
    j = np.zeros((3, 4, 2))
    j[1, 2, 0] = np.nan
    with pytest.raises(ValueError, match=re.escape("joint_deg[1, 2] (joint 3) is not finite")):
        robot.forward(j)


def test_non_unit_quaternion_named(robot):
    q = unit_quaternions(6)
    q[3, 1] *= 2.0
    with pytest.raises(ValueError, match=re.escape("wxyz[3, 1] (sensor 1) has norm 2; a unit quaternion")):
        robot.shape_from_quaternion(q)
    q1 = unit_quaternions(None)
    q1[4] *= 0.5
    with pytest.raises(ValueError, match=re.escape("wxyz[4] (sensor 4) has norm 0.5")):
        robot.shape_from_quaternion(q1)


def test_slightly_non_unit_quaternion_is_normalised(robot):
    q = unit_quaternions(6)
    scaled = q * 1.05
    np.testing.assert_allclose(robot.shape_from_quaternion(scaled).xyz_mm, robot.shape_from_quaternion(q).xyz_mm,
                               rtol=0, atol=1e-9)


# ---- out= buffers ----


def test_out_reuse_fills_in_place(robot):
    out = robot.empty_shape()
    e1, e2 = euler_frames(None, seed=10), euler_frames(None, seed=11)
    got = robot.shape(e1, out=out)
    assert got is out
    for key in FIELDS:
        np.testing.assert_array_equal(getattr(out, key), getattr(robot.shape(e1), key))
        assert np.shares_memory(getattr(out, key), out.buffer), key
    views = {key: getattr(out, key) for key in FIELDS}
    assert robot.shape(e2, out=out) is out
    for key in FIELDS:
        assert getattr(out, key) is views[key]  # the same arrays, refilled
        np.testing.assert_array_equal(views[key], getattr(robot.shape(e2), key))


def test_out_reuse_batch_and_other_inputs(robot):
    out = robot.empty_shape(9)
    e = euler_frames(9)
    assert robot.shape(e, out=out, threads=2) is out
    np.testing.assert_array_equal(out.buffer, robot.shape(e).buffer)
    q = unit_quaternions(9)
    assert robot.shape_from_quaternion(q, out=out) is out
    np.testing.assert_array_equal(out.buffer, robot.shape_from_quaternion(q).buffer)
    j = np.random.default_rng(3).uniform(-50, 50, (9, 4, 2))
    assert robot.forward(j, out=out) is out
    np.testing.assert_array_equal(out.joint_deg, j)
    np.testing.assert_array_equal(out.twist_deg, 0.0)
    for key in FIELDS:
        assert np.shares_memory(getattr(out, key), out.buffer), key


@pytest.mark.parametrize("frames_out, frames_in", [(3, None), (None, 3), (4, 3), (3, 4)])
def test_out_of_wrong_frames_rejected(robot, frames_out, frames_in):
    out = robot.empty_shape(frames_out)
    want = "" if frames_in is None else str(frames_in)
    with pytest.raises(ValueError, match=re.escape(f"out must be robot.empty_shape({want}) for this input")):
        robot.shape(euler_frames(frames_in), out=out)


def test_out_of_other_robot_rejected(robot):
    with pytest.raises(ValueError, match="out was made for a robot with 5 modules; this robot has 4"):
        robot.shape(euler_frames(3), out=Robot(modules=5).empty_shape(3))


def test_out_not_a_shape_rejected(robot):
    with pytest.raises(TypeError, match="out must be a Shape from robot.empty_shape"):
        robot.shape(euler_frames(None), out=np.zeros(100))
    with pytest.raises(TypeError, match="out must be a Shape from robot.empty_shape"):
        robot.forward(np.zeros((4, 2)), out=object())


def test_results_without_out_are_views_of_one_buffer(robot):
    s = robot.shape(euler_frames(5))
    for key in FIELDS:
        assert np.shares_memory(getattr(s, key), s.buffer), key


# ---- input types ----


def test_list_input_accepted(robot):
    e = euler_frames(3)
    want = robot.shape(e)
    np.testing.assert_array_equal(robot.shape(e.tolist()).buffer, want.buffer)
    np.testing.assert_array_equal(robot.shape(e[0].tolist()).buffer, robot.shape(e[0]).buffer)
    out = robot.empty_shape(3)
    assert robot.shape(e.tolist(), out=out) is out
    np.testing.assert_array_equal(out.buffer, want.buffer)


def test_float32_and_non_contiguous_input_accepted(robot):
    e32 = euler_frames(4).astype(np.float32)
    want = robot.shape(e32.astype(np.float64))
    np.testing.assert_array_equal(robot.shape(e32).buffer, want.buffer)
    out = robot.empty_shape(4)
    assert robot.shape(e32, out=out) is out
    np.testing.assert_array_equal(out.buffer, want.buffer)
    e = euler_frames(4)
    fortran = np.asfortranarray(e)
    strided = np.repeat(e, 2, axis=0)[::2]
    for x in (fortran, strided):
        np.testing.assert_array_equal(robot.shape(x).buffer, robot.shape(e).buffer)
    np.testing.assert_array_equal(robot.shape(e.astype(np.int64)).buffer,
                                  robot.shape(e.astype(np.int64).astype(float)).buffer)


def test_empty_batch(robot):
    s = robot.shape(np.zeros((0, 5, 3)))
    assert s.joint_deg.shape == (0, 4, 2) and s.xyz_mm.shape == (0, 5, 3)
    assert robot.forward(np.zeros((0, 4, 2))).rpy_deg.shape == (0, 5, 3)


# ---- Robot construction ----


@pytest.mark.parametrize("kwargs, message", [
    (dict(modules=0), f"modules must be an integer in 1..{_core.MAX_MODULES}, got 0"),
    (dict(modules=_core.MAX_MODULES + 1), f"modules must be an integer in 1..{_core.MAX_MODULES}"),
    (dict(modules=-3), "modules must be an integer"),
    (dict(modules=4.0), "modules must be an integer"),
    (dict(modules=True), "modules must be an integer"),
    (dict(modules=4, d1_mm=-1.0), "d1_mm of module 1 must be a finite length >= 0 mm, got -1.0"),
    (dict(modules=4, d2_mm=[25, 25, -0.5, 25]), "d2_mm of module 3 must be a finite length >= 0 mm, got -0.5"),
    (dict(modules=4, d1_mm=float("nan")), "d1_mm of module 1 must be a finite length"),
    (dict(modules=4, d2_mm=float("inf")), "d2_mm of module 1 must be a finite length"),
    (dict(modules=4, d1_mm=[25, 25, 25]), "d1_mm must be one number or 4 numbers, got 3"),
    (dict(modules=2, d2_mm=[25, 25, 25]), "d2_mm must be one number or 2 numbers, got 3"),
    (dict(modules=4, joint_order="zx"), 'joint_order must be "yx" or "xy"'),
    (dict(modules=4, joint_order="YX"), 'joint_order must be "yx" or "xy"'),
    (dict(modules=4, tool=Tool((0, 0, float("nan")))), "tool.xyz_mm must be 3 finite numbers"),
    (dict(modules=4, tool=Tool((0, 0, 0), (0, 0))), "tool.rpy_deg must be 3 finite numbers"),
    (dict(modules=4, joint_limit_deg=0.0), "joint_limit_deg must be in (0, 180]"),
    (dict(modules=4, joint_limit_deg=200.0), "joint_limit_deg must be in (0, 180]"),
])
def test_robot_constructor_validation(kwargs, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        Robot(**kwargs)


def test_robot_constructor_accepts_limits_and_per_module_lengths():
    r = Robot(modules=_core.MAX_MODULES, d1_mm=0.0)
    assert r.sensor_count == _core.MAX_MODULES + 1
    r = Robot(modules=3, d1_mm=[10, 20, 30], d2_mm=(1, 2, 3), joint_order="xy")
    assert r.d1_mm == (10.0, 20.0, 30.0) and r.d2_mm == (1.0, 2.0, 3.0)
    # Straight robot: P_j at the sum of the lengths along z.
    np.testing.assert_allclose(r.forward(np.zeros((3, 2))).platform_xyz_mm[:, 2], [11, 33, 66], rtol=0, atol=1e-12)


# ---- Shape views ----


@pytest.mark.parametrize("frames", [None, 1, 6])
def test_shape_view_shapes(robot, frames):
    s = robot.shape(euler_frames(frames))
    lead = () if frames is None else (frames,)
    assert isinstance(s, Shape) and s.modules == 4 and s.frames == frames
    expected = {"joint_deg": (4, 2), "twist_deg": (4,), "xyz_mm": (5, 3), "p0_from_body": (5, 3, 3),
                "rpy_deg": (5, 3), "platform_xyz_mm": (4, 3), "platform_rpy_deg": (4, 3), "g_xyz_mm": (3,),
                "g_rpy_deg": (3,), "p0_from_g": (3, 3)}
    for key, shape in expected.items():
        value = getattr(s, key)
        assert value.shape == lead + shape, key
        assert value.dtype == np.float64
        assert np.shares_memory(value, s.buffer), key
    np.testing.assert_array_equal(s.g_xyz_mm, s.xyz_mm[..., 4, :])
    np.testing.assert_array_equal(s.platform_rpy_deg, s.rpy_deg[..., :4, :])
    np.testing.assert_array_equal(s.p0_from_g, s.p0_from_body[..., 4, :, :])
    assert robot.empty_shape(frames).xyz_mm.shape == lead + (5, 3)


def test_empty_shape_rejects_negative_frames(robot):
    with pytest.raises(ValueError, match="frames must be >= 0"):
        robot.empty_shape(-1)
