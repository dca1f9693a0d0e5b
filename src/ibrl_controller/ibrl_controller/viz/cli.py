"""`ibrl rerun <bag> [-o out.rrd] [--open | --serve]`: a bag as a Rerun recording."""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

# rerun and rosbags are imported inside the verb, so `ibrl` starts fast for other verbs.
TRAIL_EVERY = 10


def port(text: str) -> int:
    """A TCP port number (argparse type: a bad one is a one-line error, exit 2)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: not a port number") from None
    if not 1 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"{value}: a port is in 1-65535")
    return value


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "rerun",
        help="convert a bag to a Rerun recording (.rrd), optionally open or serve it",
        description="Convert a rosbag2 bag of the stack's topics to a Rerun recording with the "
        "default layout (road, per-step plots, trials, learner and planner statistics).",
    )
    p.add_argument("bag", type=Path, help="rosbag2 bag folder (metadata.yaml + .mcap)")
    p.add_argument("-o", "--output", type=Path, help="output .rrd (default: <bag>.rrd)")
    view = p.add_mutually_exclusive_group()
    view.add_argument(
        "--open",
        action="store_true",
        help="open the recording in the native viewer (needs a display)",
    )
    view.add_argument(
        "--serve",
        action="store_true",
        help="serve the web viewer on 127.0.0.1 and print its URL (Ctrl-C stops)",
    )
    p.add_argument("--web-port", type=port, default=None, help="web viewer port (default: free)")
    p.add_argument("--grpc-port", type=port, default=None, help="gRPC port (default: free)")
    p.add_argument(
        "--trail-every",
        type=int,
        default=TRAIL_EVERY,
        help="steps between trail rows (default: %(default)s)",
    )
    p.set_defaults(func=run)


def default_output(bag: Path) -> Path:
    return bag.with_name(bag.name + ".rrd")


def run(args: argparse.Namespace) -> int:
    from ibrl_controller.viz.convert import convert_bag
    from ibrl_controller.viz.drive import DriveStyle

    if not args.bag.exists():
        print(f"ibrl rerun: no bag at {args.bag}", file=sys.stderr)
        return 2
    out = args.output or default_output(args.bag)
    try:
        report = convert_bag(args.bag, out, style=DriveStyle(trail_every=args.trail_every))
    except (ValueError, RuntimeError) as exc:
        print(f"ibrl rerun: {exc}", file=sys.stderr)
        return 2
    for note in report.notes():
        print(f"note: {note}", file=sys.stderr)
    total = report.read_s + report.write_s
    print(f"wrote {out} ({report.messages} messages in {total:.2f} s)")
    if args.open:
        return _open_native(out)
    if args.serve:
        return _serve(out, args.web_port, args.grpc_port)
    return 0


def _open_native(rrd: Path) -> int:
    from ibrl_controller.viz.live import has_display, rerun_executable

    if not has_display():
        print(
            "note: no display (DISPLAY/WAYLAND_DISPLAY unset), not opening the native "
            f"viewer; use --serve, or open it elsewhere: rerun {rrd}",
            file=sys.stderr,
        )
        return 0
    subprocess.Popen([rerun_executable(), str(rrd)], start_new_session=True)
    return 0


def _serve(rrd: Path, web_port: int | None, grpc_port: int | None) -> int:
    from ibrl_controller.viz.live import start_web_server

    proc, url, _ = start_web_server(web_port, grpc_port, rrd=rrd)
    print(f"Rerun web viewer (127.0.0.1 only): {url}", flush=True)
    print("Ctrl-C stops the server.", flush=True)
    try:
        while proc.poll() is None:
            time.sleep(0.5)
    except KeyboardInterrupt:
        pass
    finally:
        if proc.poll() is None:
            proc.terminate()
            proc.wait(timeout=5)
    return 0
