"""``--help`` for the nodes: usage, the ROS arguments, the parameters and topics a node has.

``ros2 run omni_base board_emulator --help`` started the node (the emulator made its link in
/tmp) instead of answering. Every node's ``main`` asks ``wants_help`` first, before
rclpy is initialised, and prints ``node_usage`` from the same tables the nodes declare their
parameters and endpoints from (so the help cannot drift from the code). No rclpy import.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

from omni_base.nodes.plumbing import topics
from omni_base.nodes.plumbing.parameter_spec import ParamSpec, format_default

HELP_FLAGS = ("-h", "--help")


def non_ros_args(argv: Sequence[str]) -> list[str]:
    """``argv`` without the program name and without its ROS arguments (``--ros-args`` up to
    ``--`` or the end, as rclpy's remove_ros_args takes them out)."""
    out: list[str] = []
    in_ros = False
    for token in list(argv)[1:]:
        if token == "--ros-args":
            in_ros = True
        elif in_ros and token == "--":
            in_ros = False
        elif not in_ros:
            out.append(token)
    return out


def wants_help(argv: Sequence[str]) -> bool:
    """True if the user asked for ``-h``/``--help`` outside the ROS arguments."""
    return any(token in HELP_FLAGS for token in non_ros_args(argv))


def _range(spec: ParamSpec) -> str:
    if spec.minimum is not None:
        return f"[{spec.minimum:g}, {spec.maximum:g}]"
    return spec.constraints


def parameters_text(specs: Iterable[ParamSpec]) -> str:
    """One block per parameter: name, type, default, range, live or read-only, description."""
    lines = []
    for spec in specs:
        range_text = _range(spec)
        mode = "read-only" if spec.read_only else "live"
        head = f"  {spec.name} ({spec.type_name}, default {format_default(spec.default)}"
        head += f", {range_text}" if range_text else ""
        lines.append(f"{head}, {mode})")
        lines.append(f"      {spec.description}")
    return "\n".join(lines)


def topics_text(node: str) -> str:
    """The node's endpoints from the topic table (names relative to its namespace)."""
    roles = {"sub": "subscribes", "pub": "publishes", "srv": "service", "action": "action"}
    lines = [
        f"  {roles[t.role]:<10} {t.name} ({t.msg_type})" for t in topics.TOPICS if t.node == node
    ]
    return "\n".join(lines)


def node_usage(executable: str, doc: str | None, specs: Sequence[ParamSpec]) -> str:
    """The text ``--help`` prints for a node run as ``ros2 run omni_base <executable>``."""
    summary = (doc or "").strip().split("\n\n")[0]
    parts = [
        f"usage: ros2 run omni_base {executable} [--help] "
        "[--ros-args [-p NAME:=VALUE]... [--params-file FILE] [-r __ns:=/NAMESPACE] "
        "[-r __node:=NAME]]",
        "",
        summary,
        "",
        "ROS arguments (after --ros-args):",
        "  -p NAME:=VALUE        set one parameter, e.g. -p use_sim_time:=true",
        "  --params-file FILE    YAML keyed '<node name>: ros__parameters:'",
        "  -r __ns:=/robot1      run in a namespace (topics and, with frame_prefix, frames)",
        "  -r __node:=NAME       another node name (and params file section)",
        "",
        f"Parameters ({len(specs)}; `ros2 param describe` shows the same):",
        parameters_text(specs),
    ]
    endpoints = topics_text(executable)
    if endpoints:
        parts += ["", "Topics and services:", endpoints]
    return "\n".join(parts) + "\n"
