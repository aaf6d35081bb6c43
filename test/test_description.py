"""The URDF from the geometry parameters: valid, and equal to what the nodes and eq. (6) use."""

from __future__ import annotations

import math
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from omni_base.gyro import IMU_FRAME_ID
from omni_base.kinematics import BaseGeometry
from omni_base.nodes.plumbing import parameter_spec as ps
from omni_base.tools.description import (
    BODY_LINK,
    ROOT_LINK,
    description_from_params_file,
    robot_description,
    wheel_axis,
)

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "config" / "omni_base.yaml"
TOL = 1e-8  # the URDF prints 9 significant digits

PAPER = BaseGeometry(0.05, 0.23)
FOUR_WHEELS = BaseGeometry(
    0.04,
    0.3,
    tuple(math.radians(a) for a in (45.0, 135.0, 225.0, 315.0)),
    (1, -1, 1, 1),
)
LAYOUTS = {"paper": PAPER, "four-wheel": FOUR_WHEELS}


def joint_names(n: int) -> tuple[str, ...]:
    return tuple(f"wheel_{i + 1}_joint" for i in range(n))


def floats(text: str) -> np.ndarray:
    return np.array([float(v) for v in text.split()])


def yaw_matrix(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def continuous_joints(urdf: str) -> list[ET.Element]:
    return [j for j in ET.fromstring(urdf).iter("joint") if j.get("type") == "continuous"]


@pytest.mark.parametrize("layout", sorted(LAYOUTS))
def test_check_urdf_accepts_the_description(layout, tmp_path):
    check_urdf = shutil.which("check_urdf")
    if check_urdf is None:
        pytest.skip("check_urdf not installed (Debian package liburdfdom-tools)")
    geometry = LAYOUTS[layout]
    path = tmp_path / "base.urdf"
    path.write_text(robot_description(geometry, joint_names(geometry.n_wheels)))
    out = subprocess.run([check_urdf, str(path)], capture_output=True, text=True, timeout=30)
    assert out.returncode == 0, out.stdout + out.stderr
    assert f"root Link: {ROOT_LINK} has 1 child(ren)" in out.stdout
    assert f"child(1):  {BODY_LINK}" in out.stdout
    # base_link's children: the wheels and the IMU (check_urdf's order is its map's).
    children = {line.split(":")[1].strip() for line in out.stdout.splitlines()[4:]}
    assert children == {*(f"wheel_{i + 1}_link" for i in range(geometry.n_wheels)), IMU_FRAME_ID}


@pytest.mark.parametrize("layout", sorted(LAYOUTS))
def test_joint_names_and_wheel_origins_match_the_geometry(layout):
    geometry = LAYOUTS[layout]
    names = joint_names(geometry.n_wheels)
    joints = continuous_joints(robot_description(geometry, names))
    assert tuple(j.get("name") for j in joints) == names
    L = geometry.base_radius_m
    for joint, alpha in zip(joints, geometry.wheel_angles_rad):
        origin = joint.find("origin")
        xyz, rpy = floats(origin.get("xyz")), floats(origin.get("rpy"))
        np.testing.assert_allclose(xyz, [L * math.cos(alpha), L * math.sin(alpha), 0.0], atol=TOL)
        np.testing.assert_allclose(rpy[:2], [0.0, 0.0], atol=TOL)
        assert math.remainder(rpy[2] - alpha, 2 * math.pi) == pytest.approx(0.0, abs=TOL)


@pytest.mark.parametrize("layout", sorted(LAYOUTS))
def test_positive_joint_velocity_drives_the_base_along_the_motor_direction_of_eq6(layout):
    """The axis lies along the radius, and ω·(axis × R·z) (the centre's velocity when the wheel
    rolls on the floor at −R·z) is sign_i·R·D_i, D_i being row i of P(0): the same convention
    as the joint_states angles (motor sign) and BaseGeometry's ω_i = sign_i·V_i/R."""
    geometry = LAYOUTS[layout]
    R = geometry.wheel_radius_m
    joints = continuous_joints(robot_description(geometry, joint_names(geometry.n_wheels)))
    rows = geometry.rim_matrix(0.0)
    for i, joint in enumerate(joints):
        yaw = floats(joint.find("origin").get("rpy"))[2]
        axis = yaw_matrix(yaw) @ floats(joint.find("axis").get("xyz"))
        np.testing.assert_allclose(axis, wheel_axis(geometry, i), atol=TOL)
        alpha = geometry.wheel_angles_rad[i]
        radial = np.array([math.cos(alpha), math.sin(alpha), 0.0])
        assert abs(abs(axis @ radial) - 1.0) < TOL  # along the radius
        centre_velocity = np.cross(axis, [0.0, 0.0, R])
        drive = np.array([rows[i, 0], rows[i, 1], 0.0])
        np.testing.assert_allclose(centre_velocity, geometry.wheel_signs[i] * R * drive, atol=TOL)
        # And the numbers eq. (6) gives: 1 rad/s of motor i alone moves the body with V_i = sign·R.
        rim = rows[i, :2] @ centre_velocity[:2]
        assert rim == pytest.approx(geometry.wheel_signs[i] * R, abs=TOL)


def test_base_link_sits_at_axle_height_on_the_footprint():
    urdf = robot_description(PAPER, joint_names(3))
    fixed = [j for j in ET.fromstring(urdf).iter("joint") if j.get("type") == "fixed"]
    assert [j.get("name") for j in fixed] == [f"{BODY_LINK}_joint", f"{IMU_FRAME_ID}_joint"]
    assert fixed[0].find("parent").get("link") == ROOT_LINK
    assert fixed[0].find("child").get("link") == BODY_LINK
    np.testing.assert_allclose(floats(fixed[0].find("origin").get("xyz")), [0, 0, 0.05])


def test_every_link_but_the_root_has_a_positive_mass_and_inertia():
    root = ET.fromstring(robot_description(PAPER, joint_names(3)))
    for link in root.iter("link"):
        inertial = link.find("inertial")
        if link.get("name") == ROOT_LINK:
            assert inertial is None  # KDL ignores (and warns about) an inertia on the root
            continue
        assert float(inertial.find("mass").get("value")) > 0.0
        inertia = inertial.find("inertia")
        ixx, iyy, izz = (float(inertia.get(k)) for k in ("ixx", "iyy", "izz"))
        assert min(ixx, iyy, izz) > 0.0
        # Triangle inequality of principal moments: a physical body.
        assert ixx + iyy >= izz and iyy + izz >= ixx and ixx + izz >= iyy


def test_frame_prefix_goes_on_every_link_and_not_on_the_joints():
    root = ET.fromstring(robot_description(PAPER, joint_names(3), frame_prefix="robot1/"))
    assert all(link.get("name").startswith("robot1/") for link in root.iter("link"))
    for joint in root.iter("joint"):
        assert not joint.get("name").startswith("robot1/")
        assert joint.find("parent").get("link").startswith("robot1/")
        assert joint.find("child").get("link").startswith("robot1/")


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"joint_names": ("a", "b")}, "need 3 distinct"),
        ({"joint_names": ("a", "a", "b")}, "need 3 distinct"),
        ({"joint_names": ("a", "b", "base_link")}, "equal link names"),
        ({"joint_names": ("a", "b", "c d")}, "without spaces"),
        ({"root_link": "base_link"}, "base_footprint"),
        ({"root_link": "wheel_1_link"}, "collides"),
    ],
)
def test_inconsistent_names_are_refused(kwargs, match):
    args = {"joint_names": joint_names(3), **kwargs}
    names = args.pop("joint_names")
    with pytest.raises(ValueError, match=match):
        robot_description(PAPER, names, **args)


def test_imu_link_is_fixed_on_base_link_where_the_parameters_put_it(tmp_path):
    """Default: the plate's centre, 3 cm above base_link (ImuMounting); a params file moves
    and yaws it, and names it (imu_frame_id)."""
    joint = ET.fromstring(description_from_params_file(None)).find(
        f"joint[@name='{IMU_FRAME_ID}_joint']"
    )
    assert joint.find("parent").get("link") == BODY_LINK
    assert joint.find("child").get("link") == IMU_FRAME_ID
    np.testing.assert_allclose(floats(joint.find("origin").get("xyz")), [0.0, 0.0, 0.03])
    path = tmp_path / "imu.yaml"
    path.write_text(
        "sim_driver:\n  ros__parameters:\n    imu_frame_id: gyro_board\n"
        "    imu_xyz_m: [0.1, -0.05, 0.04]\n    imu_yaw_deg: 90.0\n",
        encoding="utf-8",
    )
    urdf = ET.fromstring(description_from_params_file(str(path)))
    joint = urdf.find("joint[@name='gyro_board_joint']")
    np.testing.assert_allclose(floats(joint.find("origin").get("xyz")), [0.1, -0.05, 0.04])
    np.testing.assert_allclose(floats(joint.find("origin").get("rpy")), [0, 0, math.pi / 2])
    with pytest.raises(ValueError, match="collides"):
        robot_description(PAPER, joint_names(3), imu_link="wheel_2_link")


def test_the_params_file_and_the_defaults_give_the_nodes_names():
    urdf = description_from_params_file(str(CONFIG))
    defaults = ps.defaults(ps.SHARED_PARAMS + ps.ODOMETRY_OUTPUT_PARAMS)
    joints = continuous_joints(urdf)
    assert tuple(j.get("name") for j in joints) == defaults["wheel_joint_names"]
    root = ET.fromstring(urdf)
    assert root.find("link").get("name") == defaults["base_frame_id"] == ROOT_LINK
    assert description_from_params_file(None) == urdf  # the YAML holds the defaults


def test_the_description_follows_an_edited_params_file(tmp_path):
    text = CONFIG.read_text(encoding="utf-8")
    text = text.replace("wheel_radius_m: 0.05 ", "wheel_radius_m: 0.0515 ")
    text = text.replace("base_radius_m: 0.23 ", "base_radius_m: 0.236 ")
    text = text.replace(
        "wheel_joint_names: [wheel_1_joint, wheel_2_joint, wheel_3_joint]",
        "wheel_joint_names: [front, left, right]",
    )
    path = tmp_path / "edited.yaml"
    path.write_text(text, encoding="utf-8")
    joints = continuous_joints(description_from_params_file(str(path)))
    assert [j.get("name") for j in joints] == ["front", "left", "right"]
    np.testing.assert_allclose(floats(joints[0].find("origin").get("xyz")), [0.236, 0, 0])


def test_cli_prints_the_urdf_without_ros():
    out = subprocess.run(
        [sys.executable, "-m", "omni_base.tools.sim_cli", "urdf", "--params", str(CONFIG)],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=ROOT,
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout == description_from_params_file(str(CONFIG))
    bad = subprocess.run(
        [sys.executable, "-m", "omni_base.tools.sim_cli", "urdf", "--params", "/nonexistent.yaml"],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=ROOT,
    )
    assert bad.returncode == 2 and "nonexistent" in bad.stderr


@given(
    offsets=st.lists(st.floats(-180.0, 180.0), min_size=3, max_size=6),
    signs=st.lists(st.sampled_from((1, -1)), min_size=6, max_size=6),
    radius=st.floats(0.01, 0.5),
    base=st.floats(0.05, 2.0),
)
def test_axis_convention_holds_for_any_layout(offsets, signs, radius, base):
    """For any wheel layout: origin at (L cos α, L sin α), axis along the radius, and
    ω·(axis × R·z) = sign·R·D_i (row i of P(0))."""
    # Spread the wheels so they are never all parallel: 360°/n apart plus a perturbation.
    n = len(offsets)
    angles = tuple(math.radians(360.0 * i / n + 0.2 * o) for i, o in enumerate(offsets))
    geometry = BaseGeometry(radius, base, angles, tuple(signs[:n]))
    joints = continuous_joints(robot_description(geometry, joint_names(n)))
    rows = geometry.rim_matrix(0.0)
    for i, joint in enumerate(joints):
        origin = joint.find("origin")
        yaw = floats(origin.get("rpy"))[2]
        xyz = floats(origin.get("xyz"))
        np.testing.assert_allclose(
            xyz[:2], [base * math.cos(angles[i]), base * math.sin(angles[i])], atol=1e-7
        )
        axis = yaw_matrix(yaw) @ floats(joint.find("axis").get("xyz"))
        centre_velocity = np.cross(axis, [0.0, 0.0, radius])
        expected = signs[i] * radius * np.array([rows[i, 0], rows[i, 1], 0.0])
        np.testing.assert_allclose(centre_velocity, expected, atol=1e-7)
