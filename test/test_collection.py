"""No test module may skip or fail at import time (the Jazzy `colcon test` trap).

launch_testing installs a pytest plugin whose ``pytest_pycollect_makemodule`` hook imports every
test module to look for ``generate_test_description``; a ``pytest.skip`` (``importorskip``)
raised there aborts the collection of the whole ``test/`` directory, and ``colcon test`` then
reports one skipped test. This test runs the suite's collection under a plugin that does the
same, on a Python where ROS 2, rosbags and matplotlib cannot be imported (a Jazzy machine with
only the package.xml dependencies has no rosbags or matplotlib), and asserts that every test is
still collected.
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

HIDDEN = (
    "rclpy",
    "launch",
    "launch_ros",
    "launch_testing",
    "launch_testing_ros",
    "ament_index_python",
    "rosbags",
    "matplotlib",
    "geometry_msgs",
    "nav_msgs",
    "sensor_msgs",
    "std_msgs",
    "std_srvs",
    "diagnostic_msgs",
    "tf2_ros",
    "tf2_msgs",
)


def _collect(tmp_path: Path, plugin: str | None) -> tuple[set[str], str]:
    """The node ids pytest collects from test/, and its output."""
    env = dict(os.environ)
    args = [sys.executable, "-m", "pytest", "--collect-only", "-q", "-o", "addopts="]
    # launch_testing's own plugins (on a Jazzy machine) turn a launch test into one item and
    # import the hidden packages: off in both runs; the importing plugin stands in for them.
    args += ["-p", "no:cacheprovider", "-p", "no:launch_testing", "-p", "no:launch_ros"]
    if plugin is not None:
        (tmp_path / "importing_plugin.py").write_text(plugin)
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(tmp_path), env.get("PYTHONPATH")]))
        args += ["-p", "importing_plugin"]
    run = subprocess.run(
        [*args, str(TEST_DIR)],
        cwd=TEST_DIR.parent,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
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
