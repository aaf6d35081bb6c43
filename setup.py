"""ament_python package setup; also installable with plain ``pip install``."""

import sys
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "omni_base"
# colcon (ament_python) runs `setup.py install` or `develop` with the console scripts in
# lib/omni_base for `ros2 run`, off PATH; it puts the package's bin/ on PATH, so omni-base-sim
# goes there too and the documented `omni-base-sim ...` works in a sourced workspace. colcon
# reads data_files first from a `--dry-run` (and with --symlink-install links exactly those into
# its build folder), so every run but a wheel build lists it. pip builds a wheel (its console
# script is on PATH already) and gets no second copy.
WHEEL_BUILDS = {"bdist_wheel", "editable_wheel"}
ON_PATH = [] if WHEEL_BUILDS & set(sys.argv) else [("bin", ["scripts/omni-base-sim"])]

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE, f"{PACKAGE}.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/launch", glob("launch/*.launch.py")),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
        (f"share/{PACKAGE}/rviz", glob("rviz/*.rviz")),
        *ON_PATH,
    ],
    python_requires=">=3.10",
    # PyYAML reads params files (--params FILE, the launch file): python3-yaml in package.xml.
    install_requires=["setuptools", "numpy>=1.26", "pyserial>=3.5", "pyyaml"],
    extras_require={
        "test": ["pytest", "hypothesis", "rosbags", "ruff"],
        "plot": ["matplotlib"],
    },
    zip_safe=True,
    maintainer="omni_base maintainers",
    maintainer_email="maintainers@omni-base.invalid",
    description="Kinematics, control, odometry, simulation and drivers for a kiwi-drive base.",
    license="Apache-2.0",
    entry_points={
        # Through entry.py: a Ctrl-C while a program still imports rclpy exits 130, quietly.
        "console_scripts": [
            "omni-base-sim = omni_base.nodes.plumbing.entry:omni_base_sim",
            "controller = omni_base.nodes.plumbing.entry:controller",
            "sim_driver = omni_base.nodes.plumbing.entry:sim_driver",
            "driver = omni_base.nodes.plumbing.entry:driver",
            "board_emulator = omni_base.nodes.plumbing.entry:board_emulator",
            "board_check = omni_base.nodes.plumbing.entry:board_check",
            "tune = omni_base.nodes.plumbing.entry:tune",
            "send_goal = omni_base.nodes.plumbing.entry:send_goal",
            "send_trajectory = omni_base.nodes.plumbing.entry:send_trajectory",
            "record_run = omni_base.nodes.plumbing.entry:record_run",
            "calibrate = omni_base.nodes.plumbing.entry:calibrate",
        ],
    },
)
