"""One node's parameters from a params file, whatever namespace the node is launched in.

rclpy applies a params file section only when its key is exactly ``/**`` or the node's fully
qualified name (rclpy/src/rclpy/node.cpp ``get_node_parameters``: "TODO implement further wildcard
matching"), so a ``controller:`` section stops applying once the node runs in ``/robot1``. The
launch file therefore merges ``/**`` and the node's own section here and hands the node a plain
dict, which launch_ros writes to a file keyed by the node's full name.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

WILDCARD = "/**"


def load(path: str | Path) -> dict[str, Any]:
    import yaml  # PyYAML ships with ROS (launch needs it); only the launch file calls load()

    with open(path, encoding="utf-8") as f:
        data = yaml.safe_load(f) or {}
    if not isinstance(data, dict):
        raise ValueError(f"{path}: a params file maps node names to 'ros__parameters'")
    return data


def node_parameters(document: Mapping[str, Any], node_name: str) -> dict[str, Any]:
    """``/**`` parameters overlaid with those of ``node_name`` (also accepted as ``/name``)."""
    merged: dict[str, Any] = {}
    for key in (WILDCARD, node_name, f"/{node_name}"):
        section = document.get(key)
        if section is None:
            continue
        if not isinstance(section, dict) or "ros__parameters" not in section:
            raise ValueError(f"section '{key}' has no 'ros__parameters'")
        merged.update(section["ros__parameters"] or {})
    return merged
