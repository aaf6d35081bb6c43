"""Bring up one omni base: controller + driver (sim by default) in an optional namespace.

ros2 launch omni_base bringup.launch.py
ros2 launch omni_base bringup.launch.py driver:=hardware namespace:=robot1
ros2 launch omni_base bringup.launch.py params_file:=/path/to/my.yaml
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from omni_base.nodes.params_file import load, node_parameters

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
        ]
    )
