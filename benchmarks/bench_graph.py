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

    .venv/bin/python benchmarks/bench_graph.py [--repeat 2] [--scenario example1]
"""

from __future__ import annotations

import argparse
import os
import re
import tempfile
from pathlib import Path

from mc_sim_bringup.graph import InProcessGraph
from mc_sim_bringup.scenario import load_scenario
from mc_sim_bringup.supervisor import run_processes

ROOT = Path(__file__).resolve().parents[1]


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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--scenario", action="append", help="built-in scenario name (default: example1)")
    args = ap.parse_args()
    base = int(os.environ.get("ROS_DOMAIN_ID", "77"))
    domain = [base]

    def next_domain() -> int:
        domain[0] = domain[0] % 200 + 1
        return domain[0]

    from bare_lockstep import run as bare_loop

    print(f"calibration: bare lockstep loop, 1 clock + 3 participants, 1 ms steps: "
          f"{bare_loop(3, 3000, next_domain()):.0f} steps/s")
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


if __name__ == "__main__":
    main()
