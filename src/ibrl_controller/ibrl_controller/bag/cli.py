"""`ibrl bag ...` verbs: info, recover, play, record (registered by ibrl_controller.cli).

ROS is imported only by the verbs that need it (play, record), so `ibrl --help`, `info` and
`recover` stay fast and work without a ROS graph.
"""

from __future__ import annotations

import argparse
import json
import sys


def register(subparsers) -> None:
    bag = subparsers.add_parser(
        "bag",
        help="record, inspect, recover and replay bags",
        description="Record, inspect, recover and replay rosbag2 MCAP bags (docs/recording.md).",
    )
    verbs = bag.add_subparsers(dest="bag_verb", metavar="BAG_VERB")
    bag.set_defaults(func=lambda _args: (bag.print_help(), 2)[1])

    info = verbs.add_parser("info", help="topics, counts, rates and trial summary of a bag")
    info.add_argument("bag", help="bag folder or .mcap file")
    info.add_argument("--json", action="store_true", help="machine-readable output")
    info.set_defaults(func=_info)

    recover = verbs.add_parser(
        "recover", help="repair a bag whose recorder was killed (truncated .mcap)"
    )
    recover.add_argument("bag", help="bag folder")
    recover.add_argument(
        "--no-backup", action="store_true", help="do not keep damaged originals as *.damaged"
    )
    recover.set_defaults(func=_recover)

    from ibrl_controller.bag.player_node import add_play_arguments

    play = verbs.add_parser("play", help="publish a bag back onto its topics")
    add_play_arguments(play)
    play.set_defaults(func=_play)

    redrive = verbs.add_parser(
        "redrive", help="feed a bag's states into a checkpoint's controller, compare commands"
    )
    redrive.add_argument("bag", help="bag folder")
    redrive.add_argument("checkpoint", help="learner checkpoint (learner.npz)")
    redrive.add_argument("--config", default="", help="controller parameter file "
                         "(default config/ibrl_controller.yaml)")  # fmt: skip
    redrive.set_defaults(func=_redrive)

    record = verbs.add_parser(
        "record", help="record topics into bags/<prefix>_<time>/ until Ctrl-C"
    )
    record.add_argument("topics", nargs="*", help="topics to record (default: all)")
    record.add_argument("--regex", nargs="+", default=[], help="record topics matching these")
    record.add_argument("--exclude", nargs="+", default=[], help="do not record these (regex)")
    record.add_argument("-o", "--output-dir", help="folder for bags (default bags/)")
    record.add_argument("--name", help="bag folder name (default <prefix>_YYYYmmdd_HHMMSS)")
    record.add_argument("--params-file", help="parameters file (e.g. config/recorder.yaml)")
    record.add_argument("--use-sim-time", action="store_true", help="stamp with /clock time")
    record.set_defaults(func=_record)


def _redrive(args: argparse.Namespace) -> int:
    from ibrl_controller.bag.reader import BagError
    from ibrl_controller.bag.redrive import redrive
    from ibrl_controller.controller import ControllerCore, load_controller_config
    from ibrl_controller.learner import CheckpointError, IBRLLearner
    from ibrl_controller.stack_cli import DEFAULT_CONTROLLER_CONFIG

    try:
        config = load_controller_config(args.config or DEFAULT_CONTROLLER_CONFIG,
                                        {"mode": "evaluate"})  # fmt: skip
        core = ControllerCore(config, IBRLLearner.load(args.checkpoint))
        report = redrive(args.bag, core)
    except (BagError, CheckpointError, ValueError, OSError) as exc:
        print(f"ibrl bag redrive: {exc}", file=sys.stderr)
        return 2
    print(f"re-drive of {args.bag} with {args.checkpoint}: command minus recorded command")
    print(report.text())
    return 0


def _info(args: argparse.Namespace) -> int:
    from ibrl_controller.bag.info import bag_info, format_info
    from ibrl_controller.bag.reader import BagError

    try:
        info = bag_info(args.bag)
    except BagError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(info.as_dict(), indent=2) if args.json else format_info(info))
    return 0


def _recover(args: argparse.Namespace) -> int:
    from ibrl_controller.bag.reader import BagError
    from ibrl_controller.bag.recover import recover_bag

    try:
        report = recover_bag(args.bag, keep_backup=not args.no_backup)
    except BagError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(report.text())
    if not report.repaired:
        print("nothing to repair: every file is intact (metadata.yaml rewritten)")
    return 0


def _play(args: argparse.Namespace) -> int:
    from ibrl_controller.bag.player_node import play

    return play(args)


def _record(args: argparse.Namespace) -> int:
    from ibrl_controller.bag.recorder_node import run

    def strings(values: list[str]) -> str:
        return "[" + ",".join(json.dumps(v) for v in values) + "]"

    ros = ["--ros-args"]
    if args.params_file:
        ros += ["--params-file", args.params_file]
    for name, value in (
        ("topics", strings(args.topics) if args.topics else None),
        ("regex", strings(args.regex) if args.regex else None),
        ("exclude", strings(args.exclude) if args.exclude else None),
        ("output_dir", args.output_dir),
        ("bag_name", args.name),
        ("use_sim_time", "true" if args.use_sim_time else None),
    ):
        if value is not None:
            ros += ["-p", f"{name}:={value}"]
    return run(["ibrl-bag-record", *ros] if len(ros) > 1 else ["ibrl-bag-record"])
