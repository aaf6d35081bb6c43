"""One node's parameters from a params file, whatever namespace the node is launched in.

rclpy applies a params file section only when its key is exactly ``/**`` or the node's fully
qualified name (rclpy/src/rclpy/node.cpp ``get_node_parameters``: "TODO implement further wildcard
matching"), so a ``controller:`` or ``/**/controller:`` section stops applying once the node runs
in ``/robot1``. The launch file therefore matches the sections here and hands each node a plain
dict, which launch_ros writes to a file keyed by the node's full name.

Keys are matched as rcl matches node names: ``/`` separates tokens, ``*`` matches one token and
``**`` any number (``/**``, ``/**/controller``, ``/robot1/*``, ``/robot1/controller`` — what
``ros2 param dump`` writes). A key without a leading ``/`` (``controller``) means that node name
in any namespace, as this package's own config writes it. Sections apply from the most general
to the most specific, so ``/robot1/controller`` overrides ``controller`` overrides ``/**``.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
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


def fully_qualified_name(namespace: str, node_name: str) -> str:
    """``/ns/name`` from a launch namespace ("", "robot1", "/robot1/") and a node name."""
    parts = [p for p in namespace.split("/") if p] + [node_name]
    return "/" + "/".join(parts)


def _tokens_match(pattern: list[str], name: list[str]) -> bool:
    if not pattern:
        return not name
    head, rest = pattern[0], pattern[1:]
    if head == "**":
        return any(_tokens_match(rest, name[i:]) for i in range(len(name) + 1))
    return bool(name) and head in ("*", name[0]) and _tokens_match(rest, name[1:])


def key_matches(key: str, fqn: str) -> bool:
    """Whether params-file section ``key`` applies to the node ``fqn`` (``/ns/name``)."""
    pattern = key if key.startswith("/") else f"/**/{key}"
    return _tokens_match(pattern.strip("/").split("/"), fqn.strip("/").split("/"))


def _specificity(key: str) -> tuple[int, int]:
    """Sort key: wildcard tokens first (most general), then longer exact names."""
    tokens = key.strip("/").split("/") if key.startswith("/") else ["**", key]
    wild = sum(t in ("*", "**") for t in tokens)
    return (-wild, len(tokens))


def node_parameters(document: Mapping[str, Any], node_name: str, namespace: str = "") -> dict:
    """The parameters of ``namespace``/``node_name``: every matching section, general first."""
    fqn = fully_qualified_name(namespace, node_name)
    merged: dict[str, Any] = {}
    for key in sorted((k for k in document if key_matches(str(k), fqn)), key=_specificity):
        section = document[key]
        if not isinstance(section, dict) or "ros__parameters" not in section:
            raise ValueError(f"section '{key}' has no 'ros__parameters'")
        merged.update(section["ros__parameters"] or {})
    return merged


def unmatched_sections(
    document: Mapping[str, Any], namespace: str, node_names: Iterable[str]
) -> list[str]:
    """Section keys that apply to none of ``node_names`` in ``namespace`` (a typo in a name, or
    another namespace's section). ``node_names`` are all the nodes the file may configure, not
    only those launched this time: the default file's ``driver:`` section is not a mistake when
    the simulated driver runs instead."""
    names = [fully_qualified_name(namespace, n) for n in node_names]
    return [str(k) for k in document if not any(key_matches(str(k), n) for n in names)]


def launch_parameters(
    document: Mapping[str, Any],
    node_name: str,
    namespace: str = "",
    frame_prefix: str | None = None,
    use_sim_time: bool | None = None,
    cmd_vel_stamped: bool | None = None,
) -> dict:
    """What bringup.launch.py hands a node: its sections, then the launch arguments given.

    ``frame_prefix`` None (the launch's ``auto``) keeps the file's prefix, or when the file
    leaves it empty and a namespace is given, uses ``<namespace>/``: two namespaced bases then
    publish robot1/odom → robot1/base_link and robot2/odom → robot2/base_link, not one tree.
    """
    parameters = node_parameters(document, node_name, namespace)
    ns = namespace.strip("/")
    if frame_prefix is not None:
        parameters["frame_prefix"] = frame_prefix
    elif not parameters.get("frame_prefix") and ns:
        parameters["frame_prefix"] = f"{ns}/"
    if use_sim_time is not None:
        parameters["use_sim_time"] = use_sim_time
    if cmd_vel_stamped is not None:
        parameters["cmd_vel_stamped"] = cmd_vel_stamped
    return parameters
