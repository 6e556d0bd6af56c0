"""`loadcarriage selftest`: start rclpy, publish and receive every message type of the package
(and the standard types the graph uses for the pack wrench and health) over real DDS, check that
each arrives intact field by field, and say what happened.

The stand-in main job until the processing graph exists (`make run`).
"""

from __future__ import annotations

import math
import os
import random
import re
import time
from dataclasses import dataclass, field
from typing import Any, Callable

STANDARD_TYPES = ("geometry_msgs/WrenchStamped", "diagnostic_msgs/DiagnosticArray")


@dataclass
class TypeResult:
    """What happened to one message type."""

    type_name: str
    topic: str
    sent: int = 0
    received: int = 0
    intact: int = 0
    cdr_bytes: int = 0
    problems: list[str] = field(default_factory=list)
    first_latency_ms: float = math.nan

    @property
    def ok(self) -> bool:
        return self.sent > 0 and self.intact == self.sent and not self.problems


def _snake(name: str) -> str:
    return re.sub(r"(?<!^)(?=[A-Z])", "_", name).lower()


def build_samples(count: int, seed: int = 0) -> dict[str, list[Any]]:
    """``count`` filled messages of each type, keyed ``pkg/msg/Name``. The first GroundReaction
    carries ``ds_progress = NaN`` (its documented value outside double support)."""
    from .selftest_samples import fill_message, message_class, package_message_types

    rng = random.Random(seed)
    samples: dict[str, list[Any]] = {}
    for name, cls in package_message_types().items():
        samples[f"loadcarriage_ros/msg/{name}"] = [fill_message(cls, rng) for _ in range(count)]
    for std in STANDARD_TYPES:
        pkg, name = std.split("/")
        samples[f"{pkg}/msg/{name}"] = [fill_message(message_class(std), rng) for _ in range(count)]
    for m in samples.get("loadcarriage_ros/msg/GroundReaction", [])[:1]:
        m.ds_progress = math.nan
    return samples


def run_selftest(count: int = 3, timeout: float = 20.0, topic_prefix: str | None = None,
                 out: Callable[[str], None] = print) -> list[TypeResult]:
    """Publish ``count`` messages of every type on its own topic and receive them in the same
    process through DDS (SingleThreadedExecutor); compare each field by field.
    Returns one TypeResult per type; prints a line per type through ``out``."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.serialization import serialize_message

    from .selftest_samples import diff_messages

    prefix = topic_prefix or f"/loadcarriage/selftest_{os.getpid()}"
    qos = QoSProfile(depth=max(10, count), reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
    samples = build_samples(count)
    results: dict[str, TypeResult] = {}
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node(f"loadcarriage_selftest_{os.getpid()}", context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        out(f"selftest: rclpy up, node {node.get_fully_qualified_name()}, "
            f"ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '0 (unset)')}, "
            f"ROS_AUTOMATIC_DISCOVERY_RANGE={os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE', 'unset')}, "
            f"rmw={rclpy.get_rmw_implementation_identifier()}")
        publishers = {}
        sent_at: dict[str, float] = {}
        for tname, msgs in samples.items():
            cls = type(msgs[0])
            topic = f"{prefix}/{_snake(tname.split('/')[-1])}"
            res = TypeResult(tname, topic, cdr_bytes=len(serialize_message(msgs[0])))
            results[tname] = res

            def on_msg(msg: Any, res: TypeResult = res, expected: list[Any] = msgs) -> None:
                i = res.received
                res.received += 1
                if i == 0 and res.type_name in sent_at:
                    res.first_latency_ms = (time.monotonic() - sent_at[res.type_name]) * 1e3
                if i >= len(expected):
                    res.problems.append(f"unexpected extra message #{i}")
                    return
                diffs = diff_messages(expected[i], msg)
                if diffs:
                    res.problems.append(f"message #{i}: " + "; ".join(diffs[:5]))
                else:
                    res.intact += 1

            node.create_subscription(cls, topic, on_msg, qos)
            publishers[tname] = node.create_publisher(cls, topic, qos)

        deadline = time.monotonic() + timeout
        # Wait until every publisher sees its subscription (DDS discovery), then publish.
        while time.monotonic() < deadline and any(
                p.get_subscription_count() < 1 for p in publishers.values()):
            executor.spin_once(timeout_sec=0.02)
        for tname, pub in publishers.items():
            sent_at[tname] = time.monotonic()
            for msg in samples[tname]:
                pub.publish(msg)
                results[tname].sent += 1
        while time.monotonic() < deadline and any(
                r.received < r.sent for r in results.values()):
            executor.spin_once(timeout_sec=0.05)
        executor.remove_node(node)
        executor.shutdown()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)

    for res in results.values():
        if res.received < res.sent:
            res.problems.append(f"received {res.received} of {res.sent} within {timeout:g} s")
        status = "OK  " if res.ok else "FAIL"
        lat = "" if math.isnan(res.first_latency_ms) else f", first after {res.first_latency_ms:.1f} ms"
        out(f"  {status} {res.type_name:42s} on {res.topic}: sent {res.sent}, received "
            f"{res.received}, intact {res.intact} ({res.cdr_bytes} B CDR{lat})")
        for problem in res.problems:
            out(f"       {problem}")
    return list(results.values())
