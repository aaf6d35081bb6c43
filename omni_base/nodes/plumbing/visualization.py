"""What bringup.launch.py gives robot_state_publisher and RViz (pure: no rclpy, no launch).

robot_state_publisher (Jazzy, ros/robot_state_publisher src/robot_state_publisher.cpp) reads
``robot_description`` (the URDF text), ``frame_prefix`` (put in front of every frame it
publishes, root and tip alike) and ``publish_frequency``; it subscribes to ``joint_states``
relative to its namespace. The URDF comes from the same params file and driver section as the
nodes, so its root is the odometry child frame and its joint names are ``wheel_joint_names``.

The installed ``rviz/omni_base.rviz`` uses relative topics and the frame ``odom``; for a frame
prefix the launch file writes a copy with the prefixed Fixed Frame and the RobotModel's TF Prefix
(RViz joins that prefix and a link name with "/" itself, rviz_default_plugins
robot/tf_link_updater.cpp).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from omni_base.tools.description import description_from_values

RVIZ_CONFIG = "omni_base.rviz"
PUBLISH_FREQUENCY_HZ = 50.0  # the drivers' joint_states rate: every message moves the wheels
_FIXED_FRAME_LINE = "    Fixed Frame: odom\n"
_TF_PREFIX_LINE = '      TF Prefix: ""\n'


def robot_state_publisher_parameters(
    driver_values: Mapping[str, Any], frame_prefix: str = ""
) -> dict[str, Any]:
    """Parameters for robot_state_publisher: the URDF of the driver's parameter values (its
    sections of the params file, as the launch file merges them), unprefixed: robot_state_publisher
    puts ``frame_prefix`` in front of every frame itself."""
    from omni_base.nodes.plumbing.parameter_spec import (
        ODOMETRY_OUTPUT_PARAMS,
        SHARED_PARAMS,
        defaults,
    )

    values = {**defaults(SHARED_PARAMS + ODOMETRY_OUTPUT_PARAMS), **driver_values}
    return {
        "robot_description": description_from_values(values),
        "frame_prefix": frame_prefix,
        "publish_frequency": PUBLISH_FREQUENCY_HZ,
    }


def rviz_config_for(template: str, frame_prefix: str, odom_frame_id: str = "odom") -> str:
    """The RViz config with the (prefixed) odometry frame as Fixed Frame and the RobotModel's
    TF Prefix; the template is returned unchanged for no prefix and the default frame."""
    if _FIXED_FRAME_LINE not in template or _TF_PREFIX_LINE not in template:
        raise ValueError("not the omni_base RViz template: Fixed Frame / TF Prefix lines missing")
    text = template.replace(_FIXED_FRAME_LINE, f"    Fixed Frame: {frame_prefix}{odom_frame_id}\n")
    tf_prefix = frame_prefix.rstrip("/")
    return text.replace(_TF_PREFIX_LINE, f'      TF Prefix: "{tf_prefix}"\n')
