"""The generated parts of the ROS guide (topic and parameter tables), from the code's own tables.

``python -m omni_base.nodes.plumbing.ros_docs`` rewrites the blocks between the markers in
``docs/ros.md`` (or in the file given as its argument); test/test_ros_docs.py fails when the guide
differs from what this would write.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

from omni_base.nodes.plumbing import driver_parameters as dp
from omni_base.nodes.plumbing import heading_parameters as hp
from omni_base.nodes.plumbing import parameter_spec as ps
from omni_base.nodes.plumbing import topics

SECTIONS = {
    "topics": lambda: topics.markdown_table(),
    "parameters-shared": lambda: ps.markdown_table(ps.SHARED_PARAMS),
    "parameters-controller": lambda: ps.markdown_table(ps.CONTROLLER_PARAMS),
    "parameters-driver-output": lambda: ps.markdown_table(ps.ODOMETRY_OUTPUT_PARAMS),
    "parameters-heading": lambda: ps.markdown_table(hp.HEADING_PARAMS),
    "parameters-sim-driver": lambda: ps.markdown_table(ps.SIM_DRIVER_PARAMS),
    "parameters-sim-imu": lambda: ps.markdown_table(hp.SIM_IMU_PARAMS),
    "parameters-driver": lambda: ps.markdown_table(dp.DRIVER_PARAMS),
}


def _block(name: str) -> re.Pattern[str]:
    return re.compile(
        rf"(<!-- generated:{name} -->\n)(?:.*?\n)?(<!-- end:{name} -->)", flags=re.DOTALL
    )


def render(text: str) -> str:
    for name, table in SECTIONS.items():
        pattern = _block(name)
        if not pattern.search(text):
            raise ValueError(f"marker block '{name}' missing")
        body = table()
        text = pattern.sub(lambda m, body=body: m.group(1) + body + "\n" + m.group(2), text)
    return text


DEFAULT_DOC = Path("docs") / "ros.md"
"""The guide holding the tables, relative to the repository root."""


def main(argv: list[str] | None = None) -> int:
    path = Path((argv or sys.argv[1:] or [str(DEFAULT_DOC)])[0])
    path.write_text(render(path.read_text(encoding="utf-8")), encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
