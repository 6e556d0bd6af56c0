"""The `loadcarriage` console entry point: one argparse subcommand per module listed in
``loadcarriage_ros.commands.COMMANDS`` (see that module for how to add one)."""

from __future__ import annotations

import argparse
import importlib
import sys
from typing import Sequence

from . import __version__
from .commands import COMMANDS
from .core.errors import LoadCarriageError


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with every registered subcommand."""
    parser = argparse.ArgumentParser(
        prog="loadcarriage",
        description="Load-carriage biomechanics (Ren, Jones & Howard 2005) on ROS 2 Jazzy.")
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", title="commands")
    sub.required = True
    for name, module_name in COMMANDS:
        module = importlib.import_module(f"{__package__}.commands.{module_name}")
        p = sub.add_parser(name, help=module.HELP, description=module.HELP)
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Parse ``argv`` (default sys.argv[1:]), run the subcommand, return its exit status.
    User errors (LoadCarriageError) print one line on stderr and return 2."""
    args = build_parser().parse_args(argv)
    try:
        return int(args._run(args) or 0)
    except LoadCarriageError as exc:
        print(f"loadcarriage {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
