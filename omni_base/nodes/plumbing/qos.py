"""QoSSpec (plain data, ``omni_base.nodes.plumbing.topics``) → rclpy QoSProfile, overridable by
parameters.

Each endpoint gets a fresh profile: rclpy's QoS override machinery writes into the profile it is
given (rclpy/rclpy/qos_overriding_options.py, ``_declare_qos_parameters``).
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.qos_overriding_options import QoSOverridingOptions

from omni_base.nodes.plumbing.topics import QosSpec


def profile(spec: QosSpec) -> QoSProfile:
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=spec.depth,
        reliability=ReliabilityPolicy.RELIABLE if spec.reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=(
            DurabilityPolicy.TRANSIENT_LOCAL if spec.transient_local else DurabilityPolicy.VOLATILE
        ),
    )


def overridable() -> QoSOverridingOptions:
    """Lets a params file set ``qos_overrides./odom.subscription.reliability`` and friends."""
    return QoSOverridingOptions.with_default_policies()
