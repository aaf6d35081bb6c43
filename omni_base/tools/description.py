"""The robot description (URDF) of a base, built from the geometry the nodes use.

One function turns a ``BaseGeometry`` (R, L, wheel angles α_i, motor signs) and the joint and
frame names of the parameters into URDF text, so the model RViz shows cannot disagree with the
YAML the controller and the drivers read.

Tree (names before any ``frame_prefix``)::

    base_footprint                 the odometry child frame (base_frame_id), on the floor
      └─ base_link                 fixed, z = R: base_link sits at the height of the wheel axles
           ├─ wheel_1_link         continuous wheel_joint_names[0] at (L cos α_1, L sin α_1, 0)
           ├─ ...
           └─ imu_link             fixed (imu_frame_id) at imu_xyz_m, yawed by imu_yaw_deg: the
                                   frame of the ``imu`` topic (default: the plate's centre, 3 cm up)

Each wheel joint frame is yawed by α_i, so the wheel link's x axis points out along the radius.
The joint axis is the radius, with the sign that makes a positive joint angle (the motor's
positive direction, ``joint_states``' convention) roll the wheel so that the base moves along
+D_i, the paper's drive direction 90° counter-clockwise from the radius (errata 2): for a wheel
touching the floor at −R·z, the centre moves with ω·(axis × R·z), which is +D_i for the axis
−(cos α_i, sin α_i, 0). A motor mounted reversed (wheel sign −1) flips it.

Geometry and inertias are simple solids (a plate and three discs) with masses that scale with
the size; good enough for RViz and for a simulator that needs finite inertias, not a CAD model.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any
from xml.sax.saxutils import quoteattr

from omni_base.gyro import IMU_FRAME_ID, ImuMounting
from omni_base.kinematics import BaseGeometry

ROOT_LINK = "base_footprint"
BODY_LINK = "base_link"
ROBOT_NAME = "omni_base"

# Plausible sizes of the paper's base (L = 0.23 m, R = 0.05 m), scaled with the geometry.
_PLATE_THICKNESS_M = 0.02
_PLATE_MASS_KG_PER_M2 = 60.0  # a 0.2 m-radius plate of ~7.5 kg with motors and batteries
_WHEEL_WIDTH_PER_RADIUS = 0.5
_WHEEL_MASS_KG_PER_M3 = 1000.0  # ~0.2 kg for an R = 0.05 m omni wheel
_IMU_BOX_M = (0.02, 0.015, 0.004)  # a small breakout board
_IMU_MASS_KG = 0.005
DEFAULT_IMU_MOUNTING = ImuMounting()


def wheel_axis(geometry: BaseGeometry, index: int) -> tuple[float, float, float]:
    """Axis of wheel ``index`` in base_link: −sign_i·(cos α_i, sin α_i, 0) (module docstring)."""
    alpha, sign = geometry.wheel_angles_rad[index], geometry.wheel_signs[index]
    return (-sign * math.cos(alpha), -sign * math.sin(alpha), 0.0)


def wheel_origin(geometry: BaseGeometry, index: int) -> tuple[float, float, float]:
    """Centre of wheel ``index`` in base_link: (L cos α_i, L sin α_i, 0)."""
    alpha, L = geometry.wheel_angles_rad[index], geometry.base_radius_m
    return (L * math.cos(alpha), L * math.sin(alpha), 0.0)


def wheel_link_names(n_wheels: int) -> tuple[str, ...]:
    return tuple(f"wheel_{i + 1}_link" for i in range(n_wheels))


def _num(value: float) -> str:
    text = f"{value:.9g}"
    return "0" if text == "-0" else text


def _vec(values: Sequence[float]) -> str:
    return " ".join(_num(v) for v in values)


def _cylinder_inertia(mass_kg: float, radius_m: float, length_m: float) -> tuple[float, float]:
    """(about the axis, about a diameter through the centre) of a solid cylinder (kg·m²)."""
    axial = 0.5 * mass_kg * radius_m**2
    transverse = mass_kg * (3.0 * radius_m**2 + length_m**2) / 12.0
    return axial, transverse


def _inertial(mass_kg: float, ixx: float, iyy: float, izz: float) -> list[str]:
    return [
        "    <inertial>",
        f'      <mass value="{_num(mass_kg)}"/>',
        '      <origin xyz="0 0 0" rpy="0 0 0"/>',
        f'      <inertia ixx="{_num(ixx)}" ixy="0" ixz="0" iyy="{_num(iyy)}" iyz="0" '
        f'izz="{_num(izz)}"/>',
        "    </inertial>",
    ]


def _cylinder_shape(tag: str, radius_m: float, length_m: float, rpy: str, material: str) -> list:
    lines = [
        f"    <{tag}>",
        f'      <origin xyz="0 0 0" rpy="{rpy}"/>',
        "      <geometry>",
        f'        <cylinder radius="{_num(radius_m)}" length="{_num(length_m)}"/>',
        "      </geometry>",
    ]
    if material:
        lines.append(f'      <material name="{material}"/>')
    lines.append(f"    </{tag}>")
    return lines


def _checked_name(what: str, name: str) -> str:
    if not name or any(c.isspace() for c in name):
        raise ValueError(f"{what} must be a non-empty name without spaces, got {name!r}")
    return name


def robot_description(
    geometry: BaseGeometry,
    joint_names: Sequence[str],
    *,
    frame_prefix: str = "",
    root_link: str = ROOT_LINK,
    imu_link: str = IMU_FRAME_ID,
    imu_mounting: ImuMounting = DEFAULT_IMU_MOUNTING,
) -> str:
    """URDF text of the base (module docstring for the tree and the axis convention).

    ``root_link`` is the odometry child frame (the ``base_frame_id`` parameter); ``frame_prefix``
    is put in front of every link name, for tools that read the URDF without
    robot_state_publisher's own ``frame_prefix`` (give one or the other, not both). Joint names
    are used as given: they must equal the ``wheel_joint_names`` of ``joint_states``.
    """
    n = geometry.n_wheels
    names = tuple(_checked_name("wheel joint name", str(j)) for j in joint_names)
    if len(names) != n or len(set(names)) != n:
        raise ValueError(f"need {n} distinct wheel joint names, got {names}")
    if frame_prefix and any(c.isspace() for c in frame_prefix):
        raise ValueError(f"frame_prefix must not contain spaces, got {frame_prefix!r}")
    root = _checked_name("root link", root_link)
    if root == BODY_LINK:
        raise ValueError(
            f"the odometry child frame is the URDF root, and '{BODY_LINK}' is its child: "
            f"use base_frame_id '{ROOT_LINK}' (or any other name)"
        )
    imu = _checked_name("IMU link", imu_link)
    links = (root, BODY_LINK, *wheel_link_names(n), imu)
    if len(set(links)) != len(links):
        raise ValueError(f"root link {root!r} or IMU link {imu!r} collides with another link")
    taken = set(links)
    clash = taken & set((*names, f"{BODY_LINK}_joint", f"{imu}_joint"))
    if clash:
        raise ValueError(f"joint names {sorted(clash)} equal link names; URDF needs them apart")

    R, L = geometry.wheel_radius_m, geometry.base_radius_m
    wheel_width = _WHEEL_WIDTH_PER_RADIUS * R
    # The plate stops short of the wheels so RViz shows them; never thinner than half of L.
    plate_radius = max(L - wheel_width, 0.5 * L)
    plate_mass = _PLATE_MASS_KG_PER_M2 * math.pi * plate_radius**2
    plate_axial, plate_transverse = _cylinder_inertia(plate_mass, plate_radius, _PLATE_THICKNESS_M)
    wheel_mass = _WHEEL_MASS_KG_PER_M3 * math.pi * R**2 * wheel_width
    wheel_axial, wheel_transverse = _cylinder_inertia(wheel_mass, R, wheel_width)
    p = frame_prefix

    out = [
        '<?xml version="1.0"?>',
        "<!-- Generated by omni_base.tools.description from the base's geometry parameters;",
        "     regenerate (omni-base-sim urdf) instead of editing. -->",
        f"<robot name={quoteattr(ROBOT_NAME)}>",
        '  <material name="plate"><color rgba="0.25 0.35 0.6 1"/></material>',
        '  <material name="wheel"><color rgba="0.1 0.1 0.1 1"/></material>',
        '  <material name="mark"><color rgba="0.9 0.5 0.1 1"/></material>',
        f'  <link name="{p}{root}"/>',
        f'  <link name="{p}{BODY_LINK}">',
        *_cylinder_shape("visual", plate_radius, _PLATE_THICKNESS_M, "0 0 0", "plate"),
        # A front mark: +x (the heading) is visible in RViz.
        "    <visual>",
        f'      <origin xyz="{_num(0.75 * plate_radius)} 0 {_num(_PLATE_THICKNESS_M)}" '
        'rpy="0 0 0"/>',
        "      <geometry>",
        f'        <box size="{_num(0.3 * plate_radius)} {_num(0.08 * plate_radius)} '
        f'{_num(0.5 * _PLATE_THICKNESS_M)}"/>',
        "      </geometry>",
        '      <material name="mark"/>',
        "    </visual>",
        *_cylinder_shape("collision", plate_radius, _PLATE_THICKNESS_M, "0 0 0", ""),
        *_inertial(plate_mass, plate_transverse, plate_transverse, plate_axial),
        "  </link>",
        f'  <joint name="{BODY_LINK}_joint" type="fixed">',
        f'    <parent link="{p}{root}"/>',
        f'    <child link="{p}{BODY_LINK}"/>',
        f'    <origin xyz="0 0 {_num(R)}" rpy="0 0 0"/>',
        "  </joint>",
    ]
    # The disc's axis is z in URDF; pitch by π/2 lays it along the wheel link's x (the radius).
    disc_rpy = f"0 {_num(math.pi / 2)} 0"
    for i, (joint, link) in enumerate(zip(names, wheel_link_names(n))):
        alpha = geometry.wheel_angles_rad[i]
        # Axis in the joint frame (yawed by α_i): the radius is its x.
        local_axis = (-float(geometry.wheel_signs[i]), 0.0, 0.0)
        out += [
            f'  <link name="{p}{link}">',
            *_cylinder_shape("visual", R, wheel_width, disc_rpy, "wheel"),
            *_cylinder_shape("collision", R, wheel_width, disc_rpy, ""),
            *_inertial(wheel_mass, wheel_axial, wheel_transverse, wheel_transverse),
            "  </link>",
            f'  <joint name={quoteattr(joint)} type="continuous">',
            f'    <parent link="{p}{BODY_LINK}"/>',
            f'    <child link="{p}{link}"/>',
            f'    <origin xyz="{_vec(wheel_origin(geometry, i))}" rpy="0 0 {_num(alpha)}"/>',
            f'    <axis xyz="{_vec(local_axis)}"/>',
            "  </joint>",
        ]
    bx, by, bz = _IMU_BOX_M
    out += [
        f'  <link name="{p}{imu}">',
        "    <visual>",
        '      <origin xyz="0 0 0" rpy="0 0 0"/>',
        f'      <geometry><box size="{_vec(_IMU_BOX_M)}"/></geometry>',
        '      <material name="mark"/>',
        "    </visual>",
        *_inertial(
            _IMU_MASS_KG,
            _IMU_MASS_KG * (by * by + bz * bz) / 12.0,
            _IMU_MASS_KG * (bx * bx + bz * bz) / 12.0,
            _IMU_MASS_KG * (bx * bx + by * by) / 12.0,
        ),
        "  </link>",
        f'  <joint name="{imu}_joint" type="fixed">',
        f'    <parent link="{p}{BODY_LINK}"/>',
        f'    <child link="{p}{imu}"/>',
        f'    <origin xyz="{_vec(imu_mounting.xyz_m)}" rpy="0 0 {_num(imu_mounting.yaw_rad)}"/>',
        "  </joint>",
    ]
    out.append("</robot>")
    return "\n".join(out) + "\n"


def description_from_values(values: Mapping[str, Any], frame_prefix: str = "") -> str:
    """The URDF for a driver's merged parameter values (the shared section and its own)."""
    # Imported here: the parameter table lives with the nodes, the URDF itself needs only numbers.
    from omni_base.nodes.plumbing.parameter_spec import (
        geometry_from_values,
        joint_names_from_values,
    )

    geometry = geometry_from_values(values)
    xyz = tuple(float(v) for v in values.get("imu_xyz_m", DEFAULT_IMU_MOUNTING.xyz_m))
    yaw = math.radians(float(values.get("imu_yaw_deg", 0.0)))
    return robot_description(
        geometry,
        joint_names_from_values(values, geometry.n_wheels),
        frame_prefix=frame_prefix,
        root_link=str(values["base_frame_id"]),
        imu_link=str(values.get("imu_frame_id", IMU_FRAME_ID)),
        imu_mounting=ImuMounting(xyz, yaw),
    )


def description_from_params_file(
    path: str | None, node: str = "sim_driver", frame_prefix: str = ""
) -> str:
    """The URDF for ``node``'s parameters in a params file (None: the built-in defaults)."""
    from omni_base.nodes.plumbing.parameter_spec import (
        HEADING_PARAMS,
        ODOMETRY_OUTPUT_PARAMS,
        SHARED_PARAMS,
        defaults,
    )
    from omni_base.nodes.plumbing.params_file import load, node_parameters

    values: dict[str, Any] = dict(defaults(SHARED_PARAMS + ODOMETRY_OUTPUT_PARAMS + HEADING_PARAMS))
    if path is not None:
        values.update(node_parameters(load(path), node))
    return description_from_values(values, frame_prefix)
