"""The ROS packaging around the nodes: installed files, the params file, the launch file."""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from pathlib import Path

import pytest

from omni_base.nodes.plumbing import parameter_spec as ps
from omni_base.nodes.plumbing.params_file import (
    WILDCARD,
    launch_parameters,
    load,
    node_parameters,
    unmatched_sections,
)

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "config" / "omni_base.yaml"
LAUNCH = ROOT / "launch" / "bringup.launch.py"
NODE_SPECS = {"controller": ps.CONTROLLER_NODE_PARAMS, "sim_driver": ps.SIM_DRIVER_NODE_PARAMS}


def test_setup_data_files_install_launch_and_config(tmp_path):
    subprocess.run(
        [sys.executable, "setup.py", "-q", "install_data", "-d", str(tmp_path)],
        cwd=ROOT,
        check=True,
        capture_output=True,
        timeout=120,
    )
    share = tmp_path / "share" / "omni_base"
    assert (share / "launch" / "bringup.launch.py").is_file()
    assert (share / "config" / "omni_base.yaml").is_file()
    assert (share / "package.xml").is_file()
    assert (tmp_path / "share/ament_index/resource_index/packages/omni_base").is_file()


@pytest.mark.parametrize("node", sorted(NODE_SPECS))
def test_params_file_sections_are_declared_typed_and_valid(node):
    document = load(CONFIG)
    values = node_parameters(document, node)
    specs = ps.specs_by_name(NODE_SPECS[node])
    unknown = sorted(set(values) - set(specs))
    assert not unknown, f"{node}: parameters in the YAML that the node does not declare: {unknown}"
    for name, value in values.items():
        default = specs[name].default
        kind = type(default[0]) if isinstance(default, tuple) else type(default)
        items = value if isinstance(default, tuple) else [value]
        assert isinstance(value, list) == isinstance(default, tuple), name
        # rclpy's type check is exact: 5 is not a double, True is not an integer.
        assert all(type(v) is kind for v in items), f"{node}.{name}={value!r} is not {kind}"
    merged = {**ps.defaults(NODE_SPECS[node]), **values}
    ps.check_scalar_ranges(NODE_SPECS[node], merged)
    ps.geometry_from_values(merged)
    ps.encoder_from_values(merged)
    if node == "controller":
        ps.controller_config_from_values(merged)
    else:
        ps.plant_config_from_values(merged)
        ps.covariance_from_values(merged)


def test_geometry_lives_only_in_the_shared_section():
    document = load(CONFIG)
    shared = {s.name for s in ps.SHARED_PARAMS}
    assert shared <= set(document[WILDCARD]["ros__parameters"])
    for key, section in document.items():
        if key != WILDCARD:
            assert not shared & set(section["ros__parameters"]), key
    c = node_parameters(document, "controller")
    d = node_parameters(document, "sim_driver")
    assert all(c[name] == d[name] for name in shared)


def test_node_section_overrides_wildcard_and_slash_form_accepted():
    doc = {
        "/**": {"ros__parameters": {"a": 1.0, "b": 2.0}},
        "controller": {"ros__parameters": {"b": 3.0}},
        "/sim_driver": {"ros__parameters": {"a": 4.0}},
    }
    assert node_parameters(doc, "controller") == {"a": 1.0, "b": 3.0}
    assert node_parameters(doc, "sim_driver") == {"a": 4.0, "b": 2.0}
    with pytest.raises(ValueError, match="ros__parameters"):
        node_parameters({"controller": {"kp": 1.0}}, "controller")


@pytest.mark.parametrize(
    "key",
    ["/**", "/**/controller", "controller", "/robot1/controller", "/robot1/*", "/**/robot1/**"],
)
def test_every_section_form_rcl_accepts_applies_to_a_namespaced_node(key):
    """What `ros2 param dump` writes (/robot1/controller) was silently ignored."""
    doc = {key: {"ros__parameters": {"kp": [6.0, 6.0, 6.0]}}}
    assert node_parameters(doc, "controller", "robot1") == {"kp": [6.0, 6.0, 6.0]}


@pytest.mark.parametrize("key", ["/controller", "/robot2/controller", "/robot1/sim_driver", "/*"])
def test_sections_for_other_nodes_do_not_apply_and_are_reported(key):
    doc = {key: {"ros__parameters": {"kp": [6.0, 6.0, 6.0]}}}
    assert node_parameters(doc, "controller", "/robot1/") == {}
    assert unmatched_sections(doc, "robot1", ("controller", "driver")) == [key]


def test_specific_sections_override_general_ones_whatever_their_order_in_the_file():
    doc = {
        "/robot1/controller": {"ros__parameters": {"a": 3.0}},
        "controller": {"ros__parameters": {"a": 2.0, "b": 2.0}},
        "/**": {"ros__parameters": {"a": 1.0, "b": 1.0, "c": 1.0}},
    }
    assert node_parameters(doc, "controller", "robot1") == {"a": 3.0, "b": 2.0, "c": 1.0}
    assert node_parameters(doc, "controller") == {"a": 2.0, "b": 2.0, "c": 1.0}


def test_the_default_file_has_no_section_for_an_unknown_node():
    """Its driver: and board_emulator: sections are for nodes that are not always launched."""
    document = load(CONFIG)
    nodes = ("controller", "sim_driver", "driver", "board_emulator", "board_check")
    assert unmatched_sections(document, "", nodes) == []
    assert unmatched_sections(document, "robot1", nodes) == []
    assert unmatched_sections(document, "", ("controller", "sim_driver")) != []


def test_launch_parameters_prefix_frames_per_namespace_and_apply_launch_arguments():
    document = load(CONFIG)
    one = launch_parameters(document, "sim_driver", "robot1")
    two = launch_parameters(document, "sim_driver", "/robot2")
    assert ps.frames_from_values({**ps.defaults(ps.SHARED_PARAMS), **one}).odom == "robot1/odom"
    assert ps.frames_from_values({**ps.defaults(ps.SHARED_PARAMS), **two}).base == (
        "robot2/base_footprint"
    )
    assert launch_parameters(document, "controller")["frame_prefix"] == ""
    explicit = launch_parameters(document, "controller", "robot1", frame_prefix="")
    assert explicit["frame_prefix"] == ""
    flags = launch_parameters(document, "controller", use_sim_time=True, cmd_vel_stamped=False)
    assert flags["use_sim_time"] is True and flags["cmd_vel_stamped"] is False
    assert "use_sim_time" not in launch_parameters(document, "controller")


def test_launch_file_declares_driver_params_file_and_namespace():
    tree = ast.parse(LAUNCH.read_text(encoding="utf-8"))
    declared = {
        node.args[0].value: {kw.arg: kw.value for kw in node.keywords}
        for node in ast.walk(tree)
        if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "DeclareLaunchArgument"
    }
    assert {
        "driver",
        "params_file",
        "namespace",
        "frame_prefix",
        "use_sim_time",
        "cmd_vel_stamped",
    } <= set(declared)
    assert declared["driver"]["default_value"].value == "sim"
    source = LAUNCH.read_text(encoding="utf-8")
    assert '"hardware": "driver"' in source and '"sim": "sim_driver"' in source


def test_a_colcon_install_puts_omni_base_sim_on_path(tmp_path):
    """`omni-base-sim ...` as documented was 127 in a colcon workspace.

    The same setup.py command colcon's ament_python build runs; colcon then puts the prefix's
    bin/ on PATH (its path.dsv hook), while `ros2 run` finds the nodes in lib/omni_base.
    """
    prefix = tmp_path / "install"
    subprocess.run(
        [
            sys.executable,
            "setup.py",
            "-q",
            "egg_info",
            "--egg-base",
            str(tmp_path),
            "build",
            "--build-base",
            str(tmp_path / "build"),
            "install",
            "--prefix",
            str(prefix),
            "--record",
            str(tmp_path / "install.log"),
            "--install-scripts",
            "$base/lib/omni_base",
            "--single-version-externally-managed",
        ],
        cwd=ROOT,
        check=True,
        capture_output=True,
        timeout=300,
    )
    tool = prefix / "bin" / "omni-base-sim"
    assert tool.is_file() and os.access(tool, os.X_OK)
    assert (prefix / "lib" / "omni_base" / "controller").is_file()  # ros2 run's place
    env = dict(
        os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])
    )
    run = subprocess.run(
        [sys.executable, str(tool), "list"], capture_output=True, text=True, env=env, timeout=120
    )
    assert run.returncode == 0 and "sim-5.1" in run.stdout, run.stdout + run.stderr


def test_colcon_symlink_install_sees_omni_base_sim_and_a_wheel_does_not():
    """colcon --symlink-install links into its build folder the data_files a `--dry-run` of
    setup.py lists (colcon_python_setup_py); a `develop` with a file it did not link fails
    ("can't copy build/omni_base/scripts/omni-base-sim", seen on Jazzy). A wheel must not carry a
    second omni-base-sim beside its console script."""
    probe = (
        "import sys; from distutils.core import run_setup; "
        "d = run_setup('setup.py', script_args=tuple(sys.argv[1:]), stop_after='config'); "
        "print(repr(d.data_files))"
    )

    def data_files(*args: str) -> str:
        out = subprocess.run(
            [sys.executable, "-c", probe, *args],
            cwd=ROOT,
            check=True,
            capture_output=True,
            text=True,
            timeout=120,
        )
        return out.stdout

    assert "('bin', ['scripts/omni-base-sim'])" in data_files("--dry-run")
    assert "scripts/omni-base-sim" not in data_files("--dry-run", "bdist_wheel")


def test_a_minimal_params_file_gives_the_driver_no_prefix_and_a_description(tmp_path):
    """A file without frame_prefix crashed the launch's visualization part (it
    popped a key the driver's values did not have); what that part computes works without it.
    The launch itself: test_launch_shutdown.py (Jazzy)."""
    from omni_base.nodes.plumbing.visualization import robot_state_publisher_parameters

    path = tmp_path / "m.yaml"
    path.write_text("controller:\n  ros__parameters:\n    kp: [6, 6, 6]\n")
    values = launch_parameters(load(path), "sim_driver", "")
    assert "frame_prefix" not in values
    rsp = robot_state_publisher_parameters(values, values.pop("frame_prefix", ""))
    assert rsp["frame_prefix"] == "" and "<robot" in rsp["robot_description"]
