"""Bring up one omni base: controller + driver (sim by default) in an optional namespace.

ros2 launch omni_base bringup.launch.py
ros2 launch omni_base bringup.launch.py driver:=hardware namespace:=robot1
ros2 launch omni_base bringup.launch.py params_file:=/path/to/my.yaml cmd_vel_stamped:=false
ros2 launch omni_base bringup.launch.py rviz:=true     # robot_state_publisher + RViz

With namespace:=robot1 every topic moves under /robot1 and, by default, every frame gets the
prefix robot1/ (robot1/odom, robot1/base_footprint), so several bases share one TF tree.
"""

import os
import tempfile

import launch.logging
from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from omni_base.nodes.plumbing.params_file import (
    fully_qualified_name,
    launch_parameters,
    load,
    unmatched_sections,
)
from omni_base.nodes.plumbing.visualization import (
    RVIZ_CONFIG,
    robot_state_publisher_parameters,
    rviz_config_for,
)

DRIVERS = {"sim": "sim_driver", "hardware": "driver"}
# Every node a params file of this package may have a section for (launched here or not).
CONFIGURABLE_NODES = ("controller", *DRIVERS.values(), "board_emulator", "board_check")
AUTO = "auto"


def _flag(context, name):
    """A true/false launch argument as a bool, or None when left at its default (\"\")."""
    value = LaunchConfiguration(name).perform(context).strip().lower()
    if value == "":
        return None
    if value not in ("true", "false"):
        raise RuntimeError(f"{name}:={value} must be true or false")
    return value == "true"


def _bringup(context):
    """Every action of the launch, all computed before any is returned: an error in this file's
    logic (a bad argument, a params file it cannot use) then ends the launch before a single
    node started, instead of after some did (launch would exit and leave them running)."""
    return [*_nodes(context), *_visualization(context)]


def _nodes(context):
    driver = LaunchConfiguration("driver").perform(context)
    if driver not in DRIVERS:
        raise RuntimeError(f"driver:={driver} is not one of {sorted(DRIVERS)}")
    namespace = LaunchConfiguration("namespace").perform(context)
    params_path = LaunchConfiguration("params_file").perform(context)
    document = load(params_path)
    prefix = LaunchConfiguration("frame_prefix").perform(context)
    names = ("controller", DRIVERS[driver])
    actions = []
    unmatched = unmatched_sections(document, namespace, CONFIGURABLE_NODES)
    if unmatched:
        launch.logging.get_logger("omni_base.bringup").warning(
            f"{params_path}: sections {unmatched} match no omni_base node in namespace "
            f"'{namespace or '/'}' (launched: "
            f"{', '.join(fully_qualified_name(namespace, n) for n in names)}); ignored"
        )
    for name in names:
        parameters = launch_parameters(
            document,
            name,
            namespace,
            frame_prefix=None if prefix == AUTO else prefix,
            use_sim_time=_flag(context, "use_sim_time"),
            cmd_vel_stamped=_flag(context, "cmd_vel_stamped") if name == "controller" else None,
        )
        actions.append(
            Node(
                package="omni_base",
                executable=name,
                name=name,
                namespace=namespace,
                parameters=[parameters],
                output="screen",
                emulate_tty=True,
            )
        )
    return actions


def _visualization(context):
    """robot_state_publisher with the URDF of the params (robot_description:=true), RViz
    (rviz:=true); both in the base's namespace, with the frame prefix the driver gets."""
    driver = DRIVERS.get(LaunchConfiguration("driver").perform(context), "sim_driver")
    namespace = LaunchConfiguration("namespace").perform(context)
    prefix = LaunchConfiguration("frame_prefix").perform(context)
    driver_values = launch_parameters(
        load(LaunchConfiguration("params_file").perform(context)),
        driver,
        namespace,
        frame_prefix=None if prefix == AUTO else prefix,
        use_sim_time=_flag(context, "use_sim_time"),
    )
    # A params file without frame_prefix (a minimal one, a controller-only dump) means none.
    frame_prefix = driver_values.pop("frame_prefix", "")
    common = {k: v for k, v in driver_values.items() if k == "use_sim_time"}
    actions = []
    wanted = [
        (flag, package)
        for flag, package in (("robot_description", "robot_state_publisher"), ("rviz", "rviz2"))
        if LaunchConfiguration(flag).perform(context) == "true"
    ]
    for flag, package in wanted:
        try:
            get_package_share_directory(package)
        except PackageNotFoundError:
            # Raising here would end the launch after the base's nodes started, and leave them
            # running without a parent: start the base, say what is missing instead.
            launch.logging.get_logger("omni_base.bringup").warning(
                f"{package} is not installed: not started (install it, e.g. with rosdep, or "
                f"launch with {flag}:=false)"
            )
            context.launch_configurations[flag] = "false"
    if LaunchConfiguration("robot_description").perform(context) == "true":
        actions.append(
            Node(
                package="robot_state_publisher",
                executable="robot_state_publisher",
                namespace=namespace,
                parameters=[
                    {**robot_state_publisher_parameters(driver_values, frame_prefix), **common}
                ],
                output="screen",
            )
        )
    if LaunchConfiguration("rviz").perform(context) == "true":
        installed = os.path.join(get_package_share_directory("omni_base"), "rviz", RVIZ_CONFIG)
        with open(installed, encoding="utf-8") as f:
            template = f.read()
        odom = driver_values.get("odom_frame_id", "odom")
        text = rviz_config_for(template, frame_prefix, odom)
        config = installed
        if text != template:
            fd, config = tempfile.mkstemp(prefix="omni_base_", suffix=".rviz")
            with os.fdopen(fd, "w", encoding="utf-8") as f:
                f.write(text)
        actions.append(
            Node(
                package="rviz2",
                executable="rviz2",
                namespace=namespace,
                arguments=["-d", config],
                parameters=[common],
                output="screen",
            )
        )
    return actions


def generate_launch_description():
    default_params = os.path.join(
        get_package_share_directory("omni_base"), "config", "omni_base.yaml"
    )
    return LaunchDescription(
        [
            DeclareLaunchArgument(
                "driver",
                default_value="sim",
                description="sim (simulated plant) or hardware",
                choices=sorted(DRIVERS),
            ),
            DeclareLaunchArgument(
                "params_file", default_value=default_params, description="parameters YAML"
            ),
            DeclareLaunchArgument(
                "namespace", default_value="", description="namespace of the base, e.g. robot1"
            ),
            DeclareLaunchArgument(
                "frame_prefix",
                default_value=AUTO,
                description="prefix of every frame (e.g. robot1/); auto: the params file's "
                "frame_prefix when it sets one, else '<namespace>/' when a namespace is given, "
                "else none",
            ),
            DeclareLaunchArgument(
                "use_sim_time",
                default_value="",
                description="true/false for every node (empty: as in the params file)",
            ),
            DeclareLaunchArgument(
                "cmd_vel_stamped",
                default_value="",
                description="controller's cmd_vel type: true TwistStamped, false Twist "
                "(teleop_twist_keyboard, Nav2 defaults); empty: as in the params file",
            ),
            DeclareLaunchArgument(
                "robot_description",
                default_value="true",
                description="start robot_state_publisher with the URDF of the params",
                choices=["true", "false"],
            ),
            DeclareLaunchArgument(
                "rviz",
                default_value="false",
                description="start RViz with the installed rviz/omni_base.rviz",
                choices=["true", "false"],
            ),
            OpaqueFunction(function=_bringup),
        ]
    )
