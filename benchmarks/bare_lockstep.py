"""The issue's calibration loop: one clock node and N participants, 1 ms steps, nothing else.

The clock publishes rosgraph_msgs/Clock, every participant answers with a
geometry_msgs/Vector3Stamped stamped with that time, and the clock publishes the next
step once all answers are in (the same QoS as mc-sim's lockstep: reliable transient-local
writers, best-effort readers). ``run(n, steps)`` starts one OS process per node and
returns steps per second; it puts the node graph's real-time factor in the context of
what the machine gives a bare loop at that moment (``benchmarks/bench_graph.py``).

    .venv/bin/python benchmarks/bare_lockstep.py [participants] [steps]
"""

from __future__ import annotations

import os
import subprocess
import sys
import time

STEP_NS = 1_000_000


def _node(role: str, index: int, n: int, steps: int) -> None:
    import rclpy
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.executors import ExternalShutdownException
    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node
    from rclpy.task import Future
    from rosgraph_msgs.msg import Clock

    from mc_sim_core.ros import LOCKSTEP_QOS, LOCKSTEP_READER_QOS

    rclpy.init()
    done = Future()
    if role == "part":
        node = Node(f"bare_part{index}")
        pub = node.create_publisher(Vector3Stamped, f"bare_out{index}", LOCKSTEP_QOS)
        out = Vector3Stamped()

        def on_clock(msg: Clock) -> None:
            out.header.stamp = msg.clock
            pub.publish(out)

        node.create_subscription(Clock, "/clock", on_clock, LOCKSTEP_READER_QOS)
    else:
        node = Node("bare_clock")
        pub = node.create_publisher(Clock, "/clock", LOCKSTEP_QOS)
        state = {"k": 0, "waiting": n, "t0": 0.0}

        def publish() -> None:
            state["waiting"] = n
            state["sent"] = time.perf_counter()
            pub.publish(_clock_of(state["k"]))

        def on_answer(data: bytes) -> None:
            state["waiting"] -= 1
            if state["waiting"] == 0:
                state["k"] += 1
                if state["k"] == steps:
                    print(f"{steps / (time.perf_counter() - state['t0']):.1f}", flush=True)
                    done.set_result(True)
                    return
                publish()

        for i in range(n):
            node.create_subscription(Vector3Stamped, f"bare_out{i}", on_answer, LOCKSTEP_READER_QOS, raw=True)

        def start() -> None:
            if state["t0"] == 0.0 and all(node.count_publishers(f"bare_out{i}") for i in range(n)) \
                    and node.count_subscribers("/clock") >= n:
                time.sleep(0.5)  # matching completes
                state["t0"] = time.perf_counter()
                publish()
            elif state["t0"] and state["waiting"] and time.perf_counter() - state["sent"] > 0.05:
                pub.publish(_clock_of(state["k"]))  # best-effort reader missed it: again

        node.create_timer(0.02, start)
    ex = EventsExecutor()
    ex.add_node(node)
    try:
        while not done.done() and rclpy.ok():
            ex.spin_until_future_complete(done, timeout_sec=0.5)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def _clock_of(k: int):
    from rosgraph_msgs.msg import Clock

    msg = Clock()
    t = k * STEP_NS
    msg.clock.sec, msg.clock.nanosec = t // 1_000_000_000, t % 1_000_000_000
    return msg


def run(n: int = 3, steps: int = 3000, domain: int | None = None) -> float:
    """Steps per second of the bare loop with ``n`` participants, one process per node."""
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    if domain is not None:
        env["ROS_DOMAIN_ID"] = str(domain)
    cmd = [sys.executable, __file__, "--node"]
    parts = [subprocess.Popen(cmd + ["part", str(i), str(n), str(steps)], env=env) for i in range(n)]
    try:
        out = subprocess.run(cmd + ["clock", "0", str(n), str(steps)], env=env, capture_output=True, text=True,
                             timeout=600, check=True).stdout
    finally:
        for p in parts:
            p.terminate()
        for p in parts:
            p.wait(timeout=10)
    return float(out.strip().splitlines()[-1])


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--node":
        _node(sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), int(sys.argv[5]))
    else:
        n = int(sys.argv[1]) if len(sys.argv) > 1 else 3
        steps = int(sys.argv[2]) if len(sys.argv) > 2 else 3000
        print(f"bare lockstep loop, 1 clock + {n} participants, one process each: {run(n, steps):.0f} steps/s")
