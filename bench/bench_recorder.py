"""Benchmark: does the recorder keep up with the stack's traffic, with zero drops?

Publishes synthetic stack traffic from a separate process (sample messages of each stack type,
pre-serialized: per step /clock, /vehicle/state, /lane/geometry, /vehicle/command, /sim/reward,
/ibrl/transition; every 100 steps /ibrl/stats and /ibrl/planner/stats; a latched /sim/road
once; a /sim/trial_result every 500 steps) at a set step rate, records it with recorder_node
(another process), stops the recorder with SIGTERM and compares published with recorded counts.

    .venv/bin/python bench/bench_recorder.py                      # 10, 300, 1000 steps/s, 5 s each
    .venv/bin/python bench/bench_recorder.py --rates 2000 --seconds 10

Prints one row per rate: offered and achieved message rates, drops, bag size, MB per minute.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "test"))

PER_STEP = [
    ("/clock", "rosgraph_msgs/msg/Clock"),
    ("/vehicle/state", "ibrl_msgs/msg/VehicleState"),
    ("/lane/geometry", "ibrl_msgs/msg/LaneGeometry"),
    ("/vehicle/command", "ibrl_msgs/msg/VehicleCommand"),
    ("/sim/reward", "ibrl_msgs/msg/Reward"),
    ("/ibrl/transition", "ibrl_msgs/msg/Transition"),
]
EVERY_100 = [
    ("/ibrl/stats", "ibrl_msgs/msg/LearnerStats"),
    ("/ibrl/planner/stats", "ibrl_msgs/msg/PlannerStats"),
]
TRIAL = ("/sim/trial_result", "ibrl_msgs/msg/TrialResult")
ROAD = ("/sim/road", "std_msgs/msg/Float64MultiArray")  # stand-in for the latched road


def publish(rate: float, seconds: float) -> None:
    """Child process: publish the traffic, print the counts as JSON."""
    import rclpy
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.serialization import serialize_message

    from ibrl_controller.bag.recorder_node import message_class
    from msg_samples import sample

    rclpy.init()
    node = rclpy.create_node("bench_publisher")
    reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    latched = QoSProfile(
        depth=1,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )
    pubs, payload = {}, {}  # payload: 97 different pre-serialized samples per topic
    for topic, type_name in [*PER_STEP, *EVERY_100, TRIAL, ROAD]:
        cls = message_class(type_name)
        qos = latched if topic == ROAD[0] else reliable
        pubs[topic] = node.create_publisher(cls, topic, qos)
        if type_name.startswith("ibrl_msgs"):
            payload[topic] = [serialize_message(sample(cls, k)) for k in range(97)]
        elif topic == "/clock":
            payload[topic] = [serialize_message(cls())]
        else:
            payload[topic] = [serialize_message(cls(data=[float(i) for i in range(2000)]))]
    counts = dict.fromkeys(pubs, 0)
    sent_bytes = 0
    deadline = time.monotonic() + 20
    while any(p.get_subscription_count() == 0 for p in pubs.values()):
        if time.monotonic() > deadline:
            raise SystemExit("recorder did not subscribe to every topic within 20 s")
        time.sleep(0.05)
    time.sleep(0.3)  # let the recorder's subscriptions finish matching

    def send(topic: str) -> None:
        nonlocal sent_bytes
        options = payload[topic]
        data = options[counts[topic] % len(options)]
        pubs[topic].publish(data)
        counts[topic] += 1
        sent_bytes += len(data)

    send(ROAD[0])
    steps = int(rate * seconds)
    start = time.monotonic()
    for step in range(steps):
        due = start + step / rate
        delay = due - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        for topic, _ in PER_STEP:
            send(topic)
        if step % 100 == 0:
            for topic, _ in EVERY_100:
                send(topic)
        if step % 500 == 499:
            send(TRIAL[0])
    elapsed = time.monotonic() - start
    time.sleep(0.5)  # reliable delivery of the tail
    print(json.dumps({"counts": counts, "elapsed": elapsed, "bytes": sent_bytes}), flush=True)
    node.destroy_node()
    rclpy.shutdown()


def run_rate(rate: float, seconds: float, workdir: Path, env: dict) -> dict:
    from ibrl_controller.bag.reader import open_bag

    bag = workdir / f"bench_{int(rate)}"
    recorder = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "ibrl_controller.bag.recorder_node",
            "--ros-args",
            "-p",
            f"bag_name:={bag}",
            "-p",
            "discovery_period_s:=0.1",
        ],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        out = subprocess.run(
            [sys.executable, __file__, "--publish", str(rate), "--seconds", str(seconds)],
            env=env,
            capture_output=True,
            text=True,
            timeout=seconds + 60,
        )
        if out.returncode != 0:
            raise SystemExit(f"publisher failed:\n{out.stdout}\n{out.stderr}")
        published = json.loads(out.stdout.strip().splitlines()[-1])
    finally:
        recorder.send_signal(signal.SIGTERM)
        try:
            recorder.wait(timeout=20)
        except subprocess.TimeoutExpired:
            recorder.kill()
    with open_bag(bag) as reader:
        recorded = {name: t.message_count for name, t in reader.topics.items()}
        size = sum(f.stat().st_size for f in reader.files)
    drops = {t: n - recorded.get(t, 0) for t, n in published["counts"].items()}
    total = sum(published["counts"].values())
    return {
        "rate": rate,
        "seconds": published["elapsed"],
        "offered_msgs_per_s": total / published["elapsed"],
        "published": total,
        "recorded": sum(recorded.get(t, 0) for t in published["counts"]),
        "dropped": sum(max(0, d) for d in drops.values()),
        "drops": {t: d for t, d in drops.items() if d},
        "cdr_mb": published["bytes"] / 1e6,
        "bag_mb": size / 1e6,
        "mb_per_min": size / 1e6 / published["elapsed"] * 60,
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rates", type=float, nargs="+", default=[10, 300, 1000])
    parser.add_argument("--seconds", type=float, default=5.0, help="publishing time per rate")
    parser.add_argument("--publish", type=float, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.publish:
        publish(args.publish, args.seconds)
        return 0
    import ros_harness

    ros_harness.isolate_process()
    env = ros_harness.ros_env()
    rows = []
    with tempfile.TemporaryDirectory(prefix="ibrl-bench-rec-") as tmp:
        for rate in args.rates:
            row = run_rate(rate, args.seconds, Path(tmp), env)
            rows.append(row)
            print(json.dumps(row), flush=True)
    print()
    print(
        f"{'steps/s':>8} {'msg/s':>8} {'published':>10} {'recorded':>9} {'dropped':>8} "
        f"{'bag MB':>7} {'MB/min':>7}"
    )
    for r in rows:
        print(
            f"{r['rate']:>8.0f} {r['offered_msgs_per_s']:>8.0f} {r['published']:>10} "
            f"{r['recorded']:>9} {r['dropped']:>8} {r['bag_mb']:>7.2f} {r['mb_per_min']:>7.2f}"
        )
    best = max(rows, key=lambda r: r["published"])
    steps = best["rate"] * best["seconds"]
    per_step = best["bag_mb"] * 1e6 / steps
    raw_per_step = best["cdr_mb"] * 1e6 / steps
    clean = [r["offered_msgs_per_s"] for r in rows if not r["dropped"]]
    if clean:
        print(f"\nzero-drop throughput: up to {max(clean):.0f} msg/s")
    print(
        f"per step ({best['rate']:.0f} steps/s run): {raw_per_step:.0f} bytes of CDR, "
        f"{per_step:.0f} bytes in the bag -> {per_step * 600 / 1e6:.3f} MB per minute of "
        f"driving at 10 Hz ({raw_per_step * 600 / 1e6:.3f} MB uncompressed)"
    )
    return 1 if any(r["dropped"] for r in rows) else 0


if __name__ == "__main__":
    os.environ.setdefault("RCUTILS_COLORIZED_OUTPUT", "0")
    sys.exit(main())
