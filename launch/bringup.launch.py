"""Bring up one omni base: controller + driver (sim by default) in an optional namespace.

ros2 launch omni_base bringup.launch.py
ros2 launch omni_base bringup.launch.py driver:=hardware namespace:=robot1
ros2 launch omni_base bringup.launch.py params_file:=/path/to/my.yaml
ros2 launch omni_base bringup.launch.py rviz:=true     # robot_state_publisher + RViz
"""

import os
import tempfile

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from omni_base.nodes.params_file import load, node_parameters
from omni_base.nodes.visualization import (
    RVIZ_CONFIG,
    robot_state_publisher_parameters,
    rviz_config_for,
)

DRIVERS = {"sim": "sim_driver", "hardware": "driver"}


def _nodes(context):
    driver = LaunchConfiguration("driver").perform(context)
    if driver not in DRIVERS:
        raise RuntimeError(f"driver:={driver} is not one of {sorted(DRIVERS)}")
    namespace = LaunchConfiguration("namespace").perform(context)
    document = load(LaunchConfiguration("params_file").perform(context))
    nodes = []
    for name in ("controller", DRIVERS[driver]):
        nodes.append(
            Node(
                package="omni_base",
                executable=name,
                name=name,
                namespace=namespace,
                # /** merged with the node's section: applies in any namespace (see params_file)
                parameters=[node_parameters(document, name)],
                output="screen",
                emulate_tty=True,
            )
        )
    return nodes


def _visualization(context):
    """robot_state_publisher with the URDF of the params (robot_description:=true), RViz
    (rviz:=true); both in the base's namespace, with the launch's frame prefix."""
    driver = DRIVERS.get(LaunchConfiguration("driver").perform(context), "sim_driver")
    namespace = LaunchConfiguration("namespace").perform(context)
    params_file = LaunchConfiguration("params_file").perform(context)
    frame_prefix = LaunchConfiguration("frame_prefix", default="").perform(context)
    actions = []
    if LaunchConfiguration("robot_description").perform(context) == "true":
        actions.append(
            Node(
                package="robot_state_publisher",
                executable="robot_state_publisher",
                namespace=namespace,
                parameters=[robot_state_publisher_parameters(params_file, driver, frame_prefix)],
                output="screen",
            )
        )
    if LaunchConfiguration("rviz").perform(context) == "true":
        installed = os.path.join(get_package_share_directory("omni_base"), "rviz", RVIZ_CONFIG)
        with open(installed, encoding="utf-8") as f:
            template = f.read()
        odom = node_parameters(load(params_file), driver).get("odom_frame_id", "odom")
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
            OpaqueFunction(function=_nodes),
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
            OpaqueFunction(function=_visualization),
        ]
    )
