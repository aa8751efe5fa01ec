"""Benchmark: real-time factor of the ROS 2 node graph, next to its lockstep floor.

For Example 1 (and optionally Example 2) it runs, in this one run and side by side:
(a) the in-process harness (all nodes, one process, one EventsExecutor) with full physics
and with the physics replaced by pass-through (the lockstep floor), and (b) one OS process
per node, again with physics and pass-through. The real-time factor is simulated time /
wall time from the first to the last /clock tick, as sim_clock measures it (start-up of
the processes excluded). Each figure is the best of --repeat runs. The recorder runs too,
except in the "no recorder" row, which shows what the recorder process costs. The
"rclpy clock sub" row is the process graph with rclpy's own TimeSource ``/clock``
subscription in every node (``share_clock: false``), the configuration before mc-sim fed
the sim-time clock from the lockstep subscription. The "reliable lockstep readers" row is
the process graph with reliable /clock, input and watch subscriptions
(``lockstep_qos: reliable``), the configuration before they became best effort. Before
and after the rows it prints the issue's calibration, a bare lockstep loop of one clock
and three participants in separate processes (``benchmarks/bare_lockstep.py``), which
shows how fast the machine is at that moment (it varies by 2x or more within minutes).
It counts the graph's message deliveries per tick (one message reaching one
subscription), and it ends with --pairs back-to-back pairs of the calibration loop and the
recorded process graph, each RTF scaled to the issue's calibration of 1,500 steps/s
(RTF x 1500 / loop): the one figure that can be compared across runs on this VM.

    .venv/bin/python benchmarks/bench_graph.py [--repeat 2] [--scenario example1] [--pairs 5]
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import tempfile
from pathlib import Path

from mc_sim_bringup.graph import InProcessGraph
from mc_sim_bringup.scenario import load_scenario
from mc_sim_bringup.supervisor import run_processes

ROOT = Path(__file__).resolve().parents[1]
#: the issue's calibration: the bare loop across processes, steps/s
CALIBRATION = 1500.0


def in_process(scn, passthrough: bool, domain: int) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        with InProcessGraph(scn, bag=Path(tmp) / "bag", passthrough=passthrough, domain_id=domain) as g:
            res = g.run(wall_limit=600)
    assert res.exit_code == 0, res.error
    return scn.duration / res.wall_s


def processes(scn, passthrough: bool, domain: int, record: bool = True, share_clock: bool = True,
              lockstep_qos: str = "best_effort") -> float:
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    with tempfile.TemporaryDirectory() as tmp:
        res = run_processes(scn, bag=Path(tmp) / "bag" if record else None, log_dir=Path(tmp) / "logs",
                            passthrough=passthrough, share_clock=share_clock, lockstep_qos=lockstep_qos)
        log = (Path(tmp) / "logs" / "sim_clock.log").read_text()
    m = re.search(r"in ([0-9.]+) s wall", log)
    assert m, log
    return scn.duration / float(m.group(1))


#: topics that are not published once per tick (name endings)
NOT_PER_TICK = ("parameter_events", "events", "/progress", "/ready", "/diagnostics")


def deliveries_per_tick(scn, domain: int) -> tuple[int, int]:
    """(lockstep, recorder): message deliveries per tick of the recorded graph, counted from
    its nodes' publishers and subscriptions (a delivery is one message reaching one
    subscription; event topics and the recorder's progress are left out)."""
    with tempfile.TemporaryDirectory() as tmp:
        with InProcessGraph(scn, bag=Path(tmp) / "bag", domain_id=domain) as g:
            readers: dict[str, list[str]] = {}
            topics: set[str] = set()
            for name, node in g.nodes.items():
                for n in (node, getattr(node, "sink", None)):
                    if n is None:
                        continue
                    for sub in n.subscriptions:
                        readers.setdefault(sub.topic_name, []).append(name)
                    topics.update(pub.topic_name for pub in n.publishers)
    per_tick = [t for t in topics if not t.endswith(NOT_PER_TICK)]
    got = [r for t in per_tick for r in readers.get(t, [])]
    return sum(r != "bag_recorder" for r in got), sum(r == "bag_recorder" for r in got)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--scenario", action="append", help="built-in scenario name (default: example1)")
    ap.add_argument("--pairs", type=int, default=5, help="calibration/graph pairs per scenario (0: none)")
    args = ap.parse_args()
    base = int(os.environ.get("ROS_DOMAIN_ID", "77"))
    domain = [base]

    def next_domain() -> int:
        domain[0] = domain[0] % 200 + 1
        return domain[0]

    from bare_lockstep import run as bare_loop

    bare = bare_loop(3, 3000, next_domain())
    print(f"calibration: bare lockstep loop, 1 clock + 3 participants, 1 ms steps: {bare:.0f} steps/s "
          f"(6 deliveries per step)")
    for name in args.scenario or ["example1"]:
        scn = load_scenario(ROOT / "config" / "scenarios" / f"{name}.yaml")
        lock, rec = deliveries_per_tick(scn, next_domain())
        print(f"{name}: {lock + rec} deliveries per tick ({lock} lockstep, {rec} to the recorder)")
    print("scenario | mode                       | physics RTF | floor RTF | physics / floor")
    for name in args.scenario or ["example1"]:
        scn = load_scenario(ROOT / "config" / "scenarios" / f"{name}.yaml")
        def unrecorded(scn, passthrough, domain):
            return processes(scn, passthrough, domain, record=False)

        def own_clock_sub(scn, passthrough, domain):
            return processes(scn, passthrough, domain, share_clock=False)

        def reliable(scn, passthrough, domain):
            return processes(scn, passthrough, domain, lockstep_qos="reliable")

        for label, fn in (("in-process", in_process), ("process per node", processes),
                          ("  ... no recorder", unrecorded), ("  ... reliable lockstep readers", reliable),
                          ("  ... rclpy clock sub", own_clock_sub)):
            phys = max(fn(scn, False, next_domain()) for _ in range(args.repeat))
            floor = max(fn(scn, True, next_domain()) for _ in range(args.repeat))
            print(f"{name:8s} | {label:26s} | {phys:10.2f}x | {floor:8.2f}x | {phys / floor:14.2f}", flush=True)
    print(f"calibration again: {bare_loop(3, 3000, next_domain()):.0f} steps/s")
    if args.pairs:
        # The machine's speed drifts between rows; pairs measured back to back, scaled to
        # the calibration (1,500 steps/s across processes), compare across runs.
        print(f"pairs: calibration loop, then the process graph (physics, recorder); RTF scaled to "
              f"{CALIBRATION:.0f} steps/s = RTF x {CALIBRATION:.0f} / loop")
    for name in (args.scenario or ["example1"]) if args.pairs else []:
        scn = load_scenario(ROOT / "config" / "scenarios" / f"{name}.yaml")
        scaled = []
        for _ in range(args.pairs):
            loop = bare_loop(3, 3000, next_domain())
            rtf = processes(scn, False, next_domain())
            scaled.append(rtf * CALIBRATION / loop)
            print(f"{name:8s} | loop {loop:5.0f} steps/s | RTF {rtf:5.2f}x | scaled {scaled[-1]:5.2f}x", flush=True)
        print(f"{name:8s} | median scaled RTF {statistics.median(scaled):.2f}x (min {min(scaled):.2f}x, "
              f"max {max(scaled):.2f}x)")


if __name__ == "__main__":
    main()
