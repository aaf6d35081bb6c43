"""RViz and robot_state_publisher in the bringup: the installed config, the URDF they get, and
(where launch_ros exists) the launch actions."""

from __future__ import annotations

import ast
import importlib.util
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from omni_base.nodes.plumbing import topics
from omni_base.nodes.plumbing.params_file import launch_parameters, load
from omni_base.nodes.plumbing.visualization import (
    RVIZ_CONFIG,
    robot_state_publisher_parameters,
    rviz_config_for,
)
from omni_base.tools.description import description_from_params_file

ROOT = Path(__file__).resolve().parents[1]
RVIZ = ROOT / "rviz" / RVIZ_CONFIG
CONFIG = ROOT / "config" / "omni_base.yaml"
LAUNCH = ROOT / "launch" / "bringup.launch.py"


def private(node: str, name: str) -> str:
    """A ``~/`` topic of ``node`` as another node in the same namespace names it."""
    assert name.startswith("~/")
    return f"{node}/{name[2:]}"


def rviz_document() -> dict:
    yaml = pytest.importorskip("yaml")
    return yaml.safe_load(RVIZ.read_text(encoding="utf-8"))


def displays() -> dict[str, dict]:
    return {d["Name"]: d for d in rviz_document()["Visualization Manager"]["Displays"]}


def install(tmp_path: Path) -> Path:
    subprocess.run(
        [sys.executable, "setup.py", "-q", "install_data", "-d", str(tmp_path)],
        cwd=ROOT,
        check=True,
        capture_output=True,
        timeout=120,
    )
    return tmp_path


def test_setup_installs_the_rviz_config(tmp_path):
    installed = install(tmp_path) / "share" / "omni_base" / "rviz" / RVIZ_CONFIG
    assert installed.read_bytes() == RVIZ.read_bytes()


def test_rviz_config_shows_the_model_the_odometries_the_reference_and_the_goal():
    manager = rviz_document()["Visualization Manager"]
    assert manager["Global Options"]["Fixed Frame"] == "odom"
    shown = displays()
    by_class = {}
    for d in shown.values():
        by_class.setdefault(d["Class"].split("/")[-1], []).append(d)
    model = by_class["RobotModel"][0]
    assert model["Description Source"] == "Topic"
    assert model["Description Topic"]["Value"] == "robot_description"
    assert model["Description Topic"]["Durability Policy"] == "Transient Local"  # RSP latches it
    assert by_class["TF"]
    odometry_topics = {d["Topic"]["Value"] for d in by_class["Odometry"]}
    assert odometry_topics == {topics.ODOM, private(topics.SIM_DRIVER, topics.GROUND_TRUTH)}
    path = by_class["Path"][0]["Topic"]
    assert path["Value"] == private(topics.CONTROLLER, topics.REFERENCE_PATH)
    assert path["Durability Policy"] == "Transient Local"  # the controller latches it
    pose_topics = {d["Topic"]["Value"] for d in by_class["Pose"]}
    assert pose_topics == {private(topics.CONTROLLER, topics.REFERENCE), topics.GOAL_POSE}
    # Every topic is relative, so the view follows the launch's namespace.
    for d in shown.values():
        topic = d.get("Topic") or d.get("Description Topic")
        if topic:
            assert not topic["Value"].startswith("/"), d["Name"]
    goal_tool = next(t for t in manager["Tools"] if t["Class"].endswith("SetGoal"))
    assert goal_tool["Topic"]["Value"] == topics.GOAL_POSE


def test_a_frame_prefix_reaches_the_fixed_frame_and_the_model():
    yaml = pytest.importorskip("yaml")
    template = RVIZ.read_text(encoding="utf-8")
    assert rviz_config_for(template, "") == template
    document = yaml.safe_load(rviz_config_for(template, "robot1/"))
    assert document["Visualization Manager"]["Global Options"]["Fixed Frame"] == "robot1/odom"
    model = next(
        d for d in document["Visualization Manager"]["Displays"] if d["Name"] == "RobotModel"
    )
    assert model["TF Prefix"] == "robot1"  # RViz adds the "/" between prefix and link
    with pytest.raises(ValueError, match="template"):
        rviz_config_for("Fixed Frame: map\n", "robot1/")


def test_robot_state_publisher_gets_the_urdf_of_the_params():
    values = launch_parameters(load(CONFIG), "sim_driver", "robot1")
    params = robot_state_publisher_parameters(values, values["frame_prefix"])
    assert params["robot_description"] == description_from_params_file(str(CONFIG))
    assert params["frame_prefix"] == "robot1/"
    assert 0.0 < params["publish_frequency"] <= 1000.0  # robot_state_publisher's valid range
    root = ET.fromstring(params["robot_description"])
    assert root.find("link").get("name") == "base_footprint"  # unprefixed: RSP adds it
    check_urdf = shutil.which("check_urdf")
    if check_urdf is None:
        pytest.skip("check_urdf not installed (Debian package liburdfdom-tools)")
    out = subprocess.run(
        [check_urdf, "/dev/stdin"],
        input=params["robot_description"],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert out.returncode == 0, out.stdout + out.stderr


def test_launch_file_declares_robot_description_and_rviz():
    tree = ast.parse(LAUNCH.read_text(encoding="utf-8"))
    declared = {
        node.args[0].value: {kw.arg: kw.value for kw in node.keywords}
        for node in ast.walk(tree)
        if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "DeclareLaunchArgument"
    }
    assert declared["robot_description"]["default_value"].value == "true"
    assert declared["rviz"]["default_value"].value == "false"


def test_package_xml_declares_the_new_exec_depends():
    root = ET.parse(ROOT / "package.xml").getroot()
    depends = {e.text for e in root.iter("exec_depend")}
    assert {"robot_state_publisher", "rviz2"} <= depends


def test_launch_actions_start_rsp_and_rviz_in_the_namespace(tmp_path, monkeypatch):
    """Where launch_ros exists: the launch file's own function builds the two nodes."""
    pytest.importorskip("launch_ros")
    from launch import LaunchContext

    prefix = install(tmp_path)
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(prefix))
    spec = importlib.util.spec_from_file_location("bringup_launch", LAUNCH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    context = LaunchContext()
    context.launch_configurations.update(
        driver="sim",
        namespace="robot1",
        params_file=str(CONFIG),
        frame_prefix="auto",
        use_sim_time="",
        robot_description="true",
        rviz="true",
    )
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

    def installed(package: str) -> bool:
        try:
            get_package_share_directory(package)
        except PackageNotFoundError:
            return False
        return True

    actions = module._visualization(context)
    # What is not installed is not started (the launch logs it) instead of ending the launch.
    assert [(a.node_package, a.node_executable) for a in actions] == [
        (package, package) for package in ("robot_state_publisher", "rviz2") if installed(package)
    ]
    # launch_ros evaluates string parameters as YAML: the URDF must come through as the text.
    from launch_ros.utilities import evaluate_parameters, normalize_parameters

    values = launch_parameters(load(CONFIG), "sim_driver", "robot1")
    expected = robot_state_publisher_parameters(values, "robot1/")
    assert expected["frame_prefix"] == "robot1/"  # namespace:=robot1 → auto prefix
    assert evaluate_parameters(context, normalize_parameters([expected]))[0] == expected
    context.launch_configurations.update(robot_description="false", rviz="false")
    assert module._visualization(context) == []
