"""player_node: publish a bag back onto its topics with the recorded timing.

    ros2 run ibrl_controller player_node BAG [--rate R] [--start-offset S] [--topics T ...]
                                             [--loop] [--clock [HZ]] [--delay S]
    ibrl bag play BAG ...        (the same, from the project's CLI)

Messages are published as the recorded CDR bytes (no deserialisation) by publishers of the
real message class (imported from the type name), with QoS adapted to what the recorded
publishers offered (a latched topic is replayed latched). With --clock the bag time is
published on /clock so nodes with use_sim_time follow the bag. SIGINT/SIGTERM stops.
"""

from __future__ import annotations

import argparse
import sys
import threading
import time

from ibrl_controller.bag.player import CLOCK_TOPIC, PlayConfig, Player
from ibrl_controller.bag.qos import adapted_policies
from ibrl_controller.bag.reader import BagError, BagReader


def add_play_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    parser.add_argument("bag", help="bag folder (or one .mcap file)")
    parser.add_argument("--rate", type=float, default=1.0, help="speed factor (default 1)")
    parser.add_argument(
        "--start-offset", type=float, default=0.0, help="skip the first S seconds of the bag"
    )
    parser.add_argument("--topics", nargs="+", help="play only these topics")
    parser.add_argument("--loop", action="store_true", help="restart at the end, until stopped")
    parser.add_argument(
        "--clock",
        type=float,
        nargs="?",
        const=100.0,
        default=None,
        metavar="HZ",
        help="publish the bag time on /clock at HZ (default 100)",
    )
    parser.add_argument(
        "--wait-for-subscribers",
        type=float,
        nargs="?",
        const=10.0,
        default=None,
        metavar="TIMEOUT",
        help="before playing, wait (at most TIMEOUT s, default 10) until every played topic "
        "has a subscriber",
    )
    parser.add_argument(
        "--delay",
        type=float,
        default=0.5,
        help="seconds to wait after creating the publishers, so subscribers discover them "
        "(default 0.5)",
    )
    return parser


def build_parser(prog: str = "player_node") -> argparse.ArgumentParser:
    return add_play_arguments(
        argparse.ArgumentParser(prog=prog, description="Replay a rosbag2 MCAP bag.")
    )


def wait_for_subscribers(pubs: dict, timeout: float, stop: threading.Event) -> bool:
    """Wait until every publisher has a subscriber (discovery can take seconds on a loaded
    machine); False, with a warning, when `timeout` passes first."""
    deadline = time.monotonic() + timeout
    while not all(p.get_subscription_count() for p in pubs.values()):
        if time.monotonic() > deadline or stop.wait(0.01):
            lonely = [name for name, p in pubs.items() if not p.get_subscription_count()]
            print(
                f"player: no subscriber yet on {', '.join(lonely)}; playing anyway", file=sys.stderr
            )
            return False
    return True


def _qos_for(topic):
    from highway_sim.ros import adapted_qos

    reliability, durability = adapted_policies(topic.offered_qos_profiles)
    latched = durability == "transient_local"
    depths = [int(p.get("depth", 0) or 0) for p in topic.offered_qos_profiles]
    return adapted_qos(reliability, durability, max([1, *depths]) if latched else 1000)


def play(args: argparse.Namespace, ros_args: list[str] | None = None) -> int:
    """Play a bag as the CLI/node arguments say; returns an exit code."""
    import rclpy
    from rosgraph_msgs.msg import Clock

    from highway_sim.ros import RosProcess
    from ibrl_controller.bag.recorder_node import message_class

    try:
        config = PlayConfig(
            rate=args.rate,
            start_offset=args.start_offset,
            topics=tuple(args.topics) if args.topics else None,
            loop=args.loop,
            clock=args.clock is not None,
            clock_hz=args.clock or 100.0,
        )
        bag = BagReader(args.bag)
    except (BagError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    try:  # publishing is the player's own loop: no executor
        process = RosProcess(ros_args, executor=None, restore_signals=True)
    except ValueError as exc:
        bag.close()
        print(f"error: {exc}", file=sys.stderr)
        return 2
    stop = process.stop
    try:
        (node,) = process.add(rclpy.create_node("player", context=process.context))
        pubs = {}

        def publish(msg) -> None:
            pubs[msg.topic].publish(msg.data if isinstance(msg.data, bytes) else bytes(msg.data))

        clock_pub = None

        def publish_clock(ns: int) -> None:
            clock_msg = Clock()
            clock_msg.clock.sec, clock_msg.clock.nanosec = divmod(ns, 1_000_000_000)
            clock_pub.publish(clock_msg)

        try:
            player = Player(bag, config, publish, publish_clock if config.clock else None)
        except ValueError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        for name in player.topics:
            topic = bag.topics[name]
            try:
                cls = message_class(topic.type)
            except (ImportError, AttributeError, ValueError) as exc:
                print(
                    f"error: cannot publish {name}: no Python type {topic.type} ({exc})",
                    file=sys.stderr,
                )
                return 2
            pubs[name] = node.create_publisher(cls, name, _qos_for(topic))
        if config.clock:
            clock_pub = node.create_publisher(Clock, CLOCK_TOPIC, 10)
            if CLOCK_TOPIC in bag.topics:
                print(
                    "player: --clock given, so the recorded /clock is not replayed", file=sys.stderr
                )
        if args.wait_for_subscribers is not None:
            wait_for_subscribers(pubs, args.wait_for_subscribers, stop)
        if args.delay > 0 and stop.wait(args.delay):
            return 0
        stats = player.run(stop)
        time.sleep(0.05)  # let the middleware hand out the last samples before teardown
        print(
            f"player: published {stats.published} messages on {len(stats.counts)} topics "
            f"in {stats.wall_time:.2f} s ({stats.loops} passes"
            + (", interrupted)" if stats.interrupted else ")"),
            flush=True,
        )
        return 0
    finally:
        bag.close()
        process.close()


def main(argv: list[str] | None = None) -> int:
    from rclpy.utilities import remove_ros_args

    argv = sys.argv if argv is None else argv
    args = build_parser().parse_args(remove_ros_args(argv)[1:])
    return play(args, ros_args=argv)


if __name__ == "__main__":
    sys.exit(main())
