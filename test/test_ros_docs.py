"""The ROS guide's topic and parameter tables are exactly what the code's tables generate."""

from __future__ import annotations

from pathlib import Path

from omni_base.nodes.plumbing import driver_parameters as dp
from omni_base.nodes.plumbing import parameter_spec as ps
from omni_base.nodes.plumbing import ros_docs, topics

DOC = Path(__file__).resolve().parents[1] / ros_docs.DEFAULT_DOC


def test_ros_doc_tables_match_the_code():
    text = DOC.read_text(encoding="utf-8")
    assert ros_docs.render(text) == text, (
        "run: python -m omni_base.nodes.plumbing.ros_docs docs/ros.md"
    )


def test_every_declared_parameter_and_topic_is_documented():
    text = DOC.read_text(encoding="utf-8")
    for spec in ps.CONTROLLER_NODE_PARAMS + ps.SIM_DRIVER_NODE_PARAMS + dp.DRIVER_NODE_PARAMS:
        assert f"| `{spec.name}` |" in text, spec.name
    for topic in topics.TOPICS:
        assert f"| `{topic.name}` | `{topic.msg_type}` |" in text, topic.name
