"""ROS 2 Jazzy message types without ROS: the rosbags typestore, loaded at first use.

launch_testing's pytest plugin imports every test module while collecting, and a skip raised
then ends the collection of the whole directory. So nothing here touches rosbags at import: the
first call inside a test loads it, and where rosbags is missing that test alone skips.
"""

from __future__ import annotations

from functools import cache
from typing import Any

import numpy as np
import pytest

from omni_base.nodes.plumbing import conversions as cv


@cache
def _typestore() -> Any:
    typesys = pytest.importorskip(
        "rosbags.typesys", reason="rosbags (Jazzy message definitions without ROS) not installed"
    )
    return typesys.get_typestore(typesys.Stores.ROS2_JAZZY)


@cache
def kit() -> cv.MessageKit:
    """A conversions.MessageKit of the Jazzy types; skips the calling test without rosbags."""
    return cv.MessageKit(
        types=_typestore().types, float64_sequence=lambda v: np.asarray(v, dtype=np.float64)
    )


def over_dds(msg: Any) -> Any:
    """Serialize to CDR and back, as a message crossing DDS would be."""
    store = _typestore()
    return store.deserialize_cdr(store.serialize_cdr(msg, msg.__msgtype__), msg.__msgtype__)
