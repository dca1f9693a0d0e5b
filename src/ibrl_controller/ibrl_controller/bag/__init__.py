"""Bags: MCAP recording, inspection, recovery and replay in rosbag2's format.

The pure parts (definitions, writer, reader, info, recover, player) import no ROS, so bags can
be written, read and repaired headless; the nodes (recorder_node, player_node) are thin rclpy
shells around them. See docs/recording.md.
"""

from ibrl_controller.bag.reader import BagError, BagMessage, BagReader, BagTopic, open_bag
from ibrl_controller.bag.writer import BagWriter, TopicInfo, WriterConfig

__all__ = [
    "BagError",
    "BagMessage",
    "BagReader",
    "BagTopic",
    "BagWriter",
    "TopicInfo",
    "WriterConfig",
    "open_bag",
]
