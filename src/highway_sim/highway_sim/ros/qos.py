"""The QoS profiles of the project's topics (docs/architecture.md, 'Topics')."""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

# every per-step topic: reliable with a deep queue, so a loaded subscriber drops nothing
STATE_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
# /sim/road: a viewer that joins late still gets the last road
LATCHED_QOS = QoSProfile(
    depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
)


def adapted_qos(reliability: str, durability: str, depth: int) -> QoSProfile:
    """A keep-last profile from rosbag2's policy names ('reliable' | 'best_effort',
    'transient_local' | 'volatile'), as the recorder and the player match publishers."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE
        if reliability == "reliable"
        else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL
        if durability == "transient_local"
        else DurabilityPolicy.VOLATILE,
    )
