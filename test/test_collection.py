"""No test module may skip or fail at import time (the Jazzy `colcon test` trap).

launch_testing installs a pytest plugin whose ``pytest_pycollect_makemodule`` hook imports every
test module to look for ``generate_test_description``; a ``pytest.skip`` (``importorskip``)
raised there aborts the collection of the whole ``test/`` directory, and ``colcon test`` then
reports one skipped test. This test runs the suite's collection under a plugin that does the
same, on a Python where ROS 2, rosbags and matplotlib cannot be imported (a Jazzy machine with
only the package.xml dependencies has no rosbags or matplotlib), and asserts that every test is
still collected.

On a Jazzy machine launch_testing, launch_pytest, launch_testing_ros and ament's linters each
register a ``pytest11`` entry point, and pytest loads every one of them at start-up; with their
packages hidden those imports fail before anything is collected. So the inner runs switch
entry-point loading off (``PYTEST_DISABLE_PLUGIN_AUTOLOAD``) and load by module name only the
plugins the suite needs. A fake installed distribution with such an entry point, whose module
imports a hidden package, puts this machine in the same situation, and a run the old way shows
that it does.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

TEST_DIR = Path(__file__).resolve().parent

# What the hook does, for the trap: import the module itself, letting any exception out.
IMPORTING_PLUGIN = '''
import importlib.util
import sys

HIDDEN = {hidden!r}


class Hidden:
    """Wraps a meta-path finder so the hidden top-level packages look not installed."""

    def __init__(self, finder):
        self._finder = finder

    def find_spec(self, name, path=None, target=None):
        if name.partition(".")[0] in HIDDEN:
            return None
        return self._finder.find_spec(name, path, target)

    def __getattr__(self, attribute):
        return getattr(self._finder, attribute)


sys.meta_path[:] = [Hidden(finder) for finder in sys.meta_path]
for name in [m for m in sys.modules if m.partition(".")[0] in HIDDEN]:
    del sys.modules[name]


def pytest_pycollect_makemodule(module_path, parent):
    if module_path.name.startswith("test_"):
        spec = importlib.util.spec_from_file_location("_imported_" + module_path.stem, module_path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = module
        spec.loader.exec_module(module)
    return None
'''

# A stand-in for a ROS package installed the usual way (launch_pytest, say): a package, and a
# distribution whose pytest11 entry point names a module that imports it. Entry-point and
# module names differ, as launch_testing_ros's (``launch_ros``) do; neither is a name the old
# ``-p no:...`` list knew.
FAKE_PACKAGE = "omni_fake_ros"
FAKE_PLUGIN_MODULE = "omni_fake_ros_pytest_plugin"
FAKE_ENTRY_POINT = "omni_fake_launch"

HIDDEN = (
    "rclpy",
    "launch",
    "launch_ros",
    "launch_pytest",
    "launch_testing",
    "launch_testing_ros",
    "ament_index_python",
    "rosbags",
    "matplotlib",
    "action_msgs",
    "builtin_interfaces",
    "diagnostic_msgs",
    "geometry_msgs",
    "nav2_msgs",
    "nav_msgs",
    "rcl_interfaces",
    "rosgraph_msgs",
    "sensor_msgs",
    "std_msgs",
    "std_srvs",
    "tf2_msgs",
    "tf2_ros",
    FAKE_PACKAGE,
)

# The only plugin the suite needs that comes by entry point (hypothesis's), by module name.
SUITE_PLUGINS = ("_hypothesis_pytestplugin",)


def _install_fake_ros_distribution(site: Path) -> None:
    """Install into ``site`` a package and a distribution registering a plugin that imports it."""
    (site / FAKE_PACKAGE).mkdir(parents=True)
    (site / FAKE_PACKAGE / "__init__.py").write_text("")
    (site / f"{FAKE_PLUGIN_MODULE}.py").write_text(f"import {FAKE_PACKAGE}  # noqa: F401\n")
    dist_info = site / "omni_fake_ros-1.0.dist-info"
    dist_info.mkdir()
    metadata = "Metadata-Version: 2.1\nName: omni-fake-ros\nVersion: 1.0\n"
    (dist_info / "METADATA").write_text(metadata)
    (dist_info / "entry_points.txt").write_text(
        f"[pytest11]\n{FAKE_ENTRY_POINT} = {FAKE_PLUGIN_MODULE}\n"
    )


def _run_collection(
    tmp_path: Path, plugin: str | None, *, autoload: bool
) -> subprocess.CompletedProcess[str]:
    """pytest --collect-only of test/, with the fake ROS distribution installed.

    ``autoload=False`` is how the suite runs it (entry points off, the suite's plugins named);
    ``autoload=True`` is the old way (every installed entry point loaded, two named off).
    """
    site = tmp_path / "site"
    if not site.exists():
        _install_fake_ros_distribution(site)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTEST_PLUGINS", "PYTEST_ADDOPTS")}
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(site), env.get("PYTHONPATH")]))
    args = [sys.executable, "-m", "pytest", "--collect-only", "-q", "-o", "addopts="]
    args += ["-p", "no:cacheprovider"]
    if autoload:
        env.pop("PYTEST_DISABLE_PLUGIN_AUTOLOAD", None)
        args += ["-p", "no:launch_testing", "-p", "no:launch_ros"]
    else:
        env["PYTEST_DISABLE_PLUGIN_AUTOLOAD"] = "1"
        for name in SUITE_PLUGINS:
            args += ["-p", name]
    if plugin is not None:
        (site / "importing_plugin.py").write_text(plugin)
        args += ["-p", "importing_plugin"]
    return subprocess.run(
        [*args, str(TEST_DIR)],
        cwd=TEST_DIR.parent,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )


def _collect(tmp_path: Path, plugin: str | None) -> tuple[set[str], str]:
    """The node ids pytest collects from test/, and its output."""
    run = _run_collection(tmp_path, plugin, autoload=False)
    output = run.stdout + run.stderr
    assert run.returncode == 0, output[-3000:]
    return {line for line in run.stdout.splitlines() if "::" in line}, output


def test_every_test_is_collected_when_modules_are_imported_by_a_hook_without_ros(
    tmp_path: Path,
) -> None:
    plain, _ = _collect(tmp_path, None)
    hooked, output = _collect(tmp_path, IMPORTING_PLUGIN.format(hidden=HIDDEN))
    assert len(plain) > 300
    assert hooked == plain, f"lost under the hook: {sorted(plain - hooked)[:10]}\n{output[-3000:]}"


def test_the_fake_ros_distribution_breaks_a_run_that_loads_entry_points(tmp_path: Path) -> None:
    """The fake puts this machine where Jazzy is: loading its entry point under the hook fails.

    Without this the test above could pass only because nothing here registers a plugin.
    """
    run = _run_collection(tmp_path, IMPORTING_PLUGIN.format(hidden=HIDDEN), autoload=True)
    output = run.stdout + run.stderr
    assert run.returncode != 0, output[-3000:]
    assert f"No module named '{FAKE_PACKAGE}'" in output, output[-3000:]
