"""Bring up one omni base: controller + driver (sim by default) in an optional namespace.

ros2 launch omni_base bringup.launch.py
ros2 launch omni_base bringup.launch.py driver:=hardware namespace:=robot1
ros2 launch omni_base bringup.launch.py params_file:=/path/to/my.yaml cmd_vel_stamped:=false

With namespace:=robot1 every topic moves under /robot1 and, by default, every frame gets the
prefix robot1/ (robot1/odom, robot1/base_link), so several bases share one TF tree.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, LogInfo, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from omni_base.nodes.params_file import (
    fully_qualified_name,
    launch_parameters,
    load,
    unmatched_sections,
)

DRIVERS = {"sim": "sim_driver", "hardware": "driver"}
AUTO = "auto"


def _flag(context, name):
    """A true/false launch argument as a bool, or None when left at its default (\"\")."""
    value = LaunchConfiguration(name).perform(context).strip().lower()
    if value == "":
        return None
    if value not in ("true", "false"):
        raise RuntimeError(f"{name}:={value} must be true or false")
    return value == "true"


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
    unmatched = unmatched_sections(document, [fully_qualified_name(namespace, n) for n in names])
    if unmatched:
        actions.append(
            LogInfo(
                msg=f"WARNING: {params_path}: sections {unmatched} match no launched node "
                f"({', '.join(fully_qualified_name(namespace, n) for n in names)}); ignored"
            )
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
                description="prefix of every frame (e.g. robot1/); auto: '<namespace>/' when a "
                "namespace is given (else the params file's frame_prefix, else none)",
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
            OpaqueFunction(function=_nodes),
        ]
    )
