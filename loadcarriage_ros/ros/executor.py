"""The executor every process of the graph uses.

``rclpy.experimental.EventsExecutor`` (the fastest measured here, see
../shared/notes/ros2-jazzy-from-pypi.md) is always spun with a timeout (``spin_once(timeout_sec=)``
in a loop): its ``spin()`` without a timeout busy-loops and ignores SIGTERM. Set
``LOADCARRIAGE_EXECUTOR=single`` for ``SingleThreadedExecutor``. ``MultiThreadedExecutor`` is
never used (it collapses to a few messages per second with subscriptions on these wheels).
"""

from __future__ import annotations

import os


def make_executor():
    kind = os.environ.get("LOADCARRIAGE_EXECUTOR", "events")
    if kind == "single":
        from rclpy.executors import SingleThreadedExecutor
        return SingleThreadedExecutor()
    if kind != "events":
        from ..core.errors import ConfigError
        raise ConfigError(f"LOADCARRIAGE_EXECUTOR={kind!r}: expected 'events' or 'single'")
    from rclpy.experimental import EventsExecutor
    return EventsExecutor()
