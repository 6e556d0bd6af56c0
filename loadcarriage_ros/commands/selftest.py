"""`loadcarriage selftest`: publish and receive every message type of the package over DDS."""

from __future__ import annotations

import argparse

HELP = "start rclpy, publish and receive each of the package's message types, report"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--count", type=int, default=3, help="messages per type (default 3)")
    parser.add_argument("--timeout", type=float, default=20.0,
                        help="seconds to wait for discovery and delivery (default 20)")


def run(args: argparse.Namespace) -> int:
    from ..core.errors import ConfigError
    from ..ros.selftest import run_selftest

    if args.count < 1:
        raise ConfigError(f"selftest --count: {args.count}, expected an integer >= 1")
    if not args.timeout > 0:
        raise ConfigError(f"selftest --timeout: {args.timeout}, expected seconds > 0")
    results = run_selftest(count=args.count, timeout=args.timeout)
    bad = [r.type_name for r in results if not r.ok]
    total = sum(r.intact for r in results)
    if bad:
        print(f"selftest: FAILED for {len(bad)} of {len(results)} types: {', '.join(bad)}")
        return 1
    print(f"selftest: OK, {total} messages of {len(results)} types published and received intact")
    return 0
