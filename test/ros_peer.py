"""Receiving side of test_messages.py's cross-process test (run as a separate process).

    python test/ros_peer.py SPEC_JSON

SPEC_JSON: {"timeout": s, "topics": [{"type": "pkg/msg/Name", "topic": "/x", "count": n}, ...]}.
Subscribes to every topic (reliable, transient local), and for each message received prints one
JSON line {"type", "topic", "index", "fields": to_plain(msg), "cdr": hex of its serialization},
and, from a second (raw=True) subscription, {"type", "topic", "raw": hex of the DDS payload}.
Exits 0 once every topic delivered its count, 3 on time-out.
"""

import json
import sys
import time


def main() -> int:
    spec = json.loads(sys.argv[1])
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.serialization import serialize_message

    from loadcarriage_ros.ros.selftest_samples import message_class, to_plain

    rclpy.init()
    node = rclpy.create_node("loadcarriage_test_peer")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    got = {t["topic"]: 0 for t in spec["topics"]}
    raw_got = dict(got)
    for t in spec["topics"]:
        qos = QoSProfile(depth=max(10, t["count"]), reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)

        def on_msg(msg, t=t):
            line = {"type": t["type"], "topic": t["topic"], "index": got[t["topic"]],
                    "fields": to_plain(msg), "cdr": serialize_message(msg).hex()}
            got[t["topic"]] += 1
            print(json.dumps(line), flush=True)

        def on_raw(data, t=t):
            raw_got[t["topic"]] += 1
            print(json.dumps({"type": t["type"], "topic": t["topic"], "raw": bytes(data).hex()}),
                  flush=True)

        node.create_subscription(message_class(t["type"]), t["topic"], on_msg, qos)
        node.create_subscription(message_class(t["type"]), t["topic"], on_raw, qos, raw=True)
    deadline = time.monotonic() + spec["timeout"]
    want = {t["topic"]: t["count"] for t in spec["topics"]}
    while time.monotonic() < deadline and any(
            got[k] < want[k] or raw_got[k] < want[k] for k in want):
        executor.spin_once(timeout_sec=0.05)
    done = all(got[k] >= want[k] and raw_got[k] >= want[k] for k in want)
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()
    if not done:
        print(json.dumps({"timeout": {k: f"{got[k]}+{raw_got[k]}/{want[k]}" for k in want}}),
              flush=True)
    return 0 if done else 3


if __name__ == "__main__":
    sys.exit(main())
