"""`ibrl`: the project's command line, one entry point with verbs (in the style of `ros2`).

Each area of the project adds its verbs in its own module through `register(subparsers)`,
so this file stays a dispatcher. Verbs:

    ibrl demo | run | train | eval      the stack, headless training, evaluation
    ibrl bag info | play | recover | redrive
    ibrl rerun                          bag -> Rerun recording
"""

from __future__ import annotations

import argparse
import importlib
import sys

# Modules that contribute verbs; each defines register(subparsers). Missing ones are skipped
# only while the project is being built up: a module that fails to import for any other
# reason is an error.
VERB_MODULES = [
    "ibrl_controller.stack_cli",
    "ibrl_controller.bag.cli",
    "ibrl_controller.viz.cli",
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ibrl",
        description="Instance-based RL vehicle controller: run the stack, train, evaluate, "
        "record, replay and visualise.",
    )
    subparsers = parser.add_subparsers(dest="verb", metavar="VERB")
    for name in VERB_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name and name.startswith(exc.name):
                continue
            raise
        module.register(subparsers)
    return parser


def expected_errors() -> tuple[type[BaseException], ...]:
    """What a user's input can cause (a bad value, a missing or damaged file): one line and
    exit status 2. Anything else is a bug and keeps its traceback."""
    import yaml

    from ibrl_controller.bag.reader import BagError
    from ibrl_controller.learner.checkpoint import CheckpointError
    from ibrl_controller.learner.config import ConfigError
    from ibrl_controller.ros_isolation import DomainError

    return (ConfigError, CheckpointError, DomainError, BagError, FileNotFoundError,
            IsADirectoryError, yaml.YAMLError)  # fmt: skip


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0 if args.verb is None else 2
    try:
        return int(args.func(args) or 0)
    except expected_errors() as exc:  # a bad value or file, named in the message
        print(f"ibrl {args.verb}: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
