"""Benchmark: CPU time per tick of every node of the one-process-per-node graph.

Runs the scenario's process graph twice, for 0.2 s of sim time and for the whole
scenario, samples every node process's own CPU counters (user + system, all threads, from
/proc) and prints the difference per tick, so start-up costs cancel. The nodes run from the
environment of the Python that runs this script: to compare two versions side by side,
alternate runs with each environment's Python, e.g.

    for i in 1 2 3; do old/.venv/bin/python benchmarks/cpu_per_tick.py; \\
                       .venv/bin/python benchmarks/cpu_per_tick.py; done

    .venv/bin/python benchmarks/cpu_per_tick.py [--scenario example1] [--passthrough] [--no-recorder]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import re
import tempfile
import threading
import time
from pathlib import Path

from mc_sim_bringup.graph import NODES
from mc_sim_bringup.scenario import load_scenario
from mc_sim_bringup.supervisor import run_processes

ROOT = Path(__file__).resolve().parents[1]
HZ = os.sysconf("SC_CLK_TCK")


def _sample(pattern: re.Pattern, stop: threading.Event, out: dict[tuple[str, str], float]) -> None:
    """Keep the latest CPU seconds of every matching process, by (node, pid)."""
    while not stop.is_set():
        for pid in os.listdir("/proc"):
            if not pid.isdigit():
                continue
            try:
                m = pattern.search(Path(f"/proc/{pid}/cmdline").read_text().replace("\0", " "))
                if m:
                    f = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
                    out[(m.group(1), pid)] = (int(f[11]) + int(f[12])) / HZ
            except OSError:
                pass
        time.sleep(0.01)


def run(scn, domain: int, passthrough: bool, record: bool) -> tuple[float, dict[str, float]]:
    """(wall seconds of the lockstep, CPU seconds per node) of one process-graph run."""
    import sys

    bindir = re.escape(str(Path(sys.prefix) / "bin"))
    pattern = re.compile(rf"{bindir}/({'|'.join(exe for _, exe, _ in NODES.values())})\b")
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    out: dict[tuple[str, str], float] = {}
    stop = threading.Event()
    th = threading.Thread(target=_sample, args=(pattern, stop, out))
    th.start()
    try:
        with tempfile.TemporaryDirectory() as tmp:
            run_processes(scn, bag=Path(tmp) / "bag" if record else None, log_dir=Path(tmp) / "logs",
                          passthrough=passthrough)
            log = (Path(tmp) / "logs" / "sim_clock.log").read_text()
    finally:
        stop.set()
        th.join()
    m = re.search(r"in ([0-9.]+) s wall", log)
    assert m, log
    per: dict[str, float] = {}
    for (name, _), cpu in out.items():
        per[name] = per.get(name, 0.0) + cpu
    return float(m.group(1)), per


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="example1", help="built-in scenario name")
    ap.add_argument("--passthrough", action="store_true", help="physics replaced by pass-through (the floor)")
    ap.add_argument("--no-recorder", action="store_true", help="leave the bag recorder out")
    args = ap.parse_args()
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    base = int(os.environ.get("ROS_DOMAIN_ID", "90"))
    scn = load_scenario(ROOT / "config" / "scenarios" / f"{args.scenario}.yaml")
    head = dataclasses.replace(scn, duration=0.2)
    w0, c0 = run(head, base % 200 + 1, args.passthrough, not args.no_recorder)
    w1, c1 = run(scn, (base + 1) % 200 + 1, args.passthrough, not args.no_recorder)
    ticks = round((scn.duration - head.duration) / scn.comm_step)
    total = 0.0
    for name in sorted(c1):
        us = (c1[name] - c0.get(name, 0.0)) / ticks * 1e6
        total += us
        print(f"{name:16s} {us:7.0f} us CPU/tick")
    print(f"{'total':16s} {total:7.0f} us CPU/tick; wall {(w1 - w0) / ticks * 1e6:.0f} us/tick; "
          f"RTF {scn.duration / w1:.2f}x")


if __name__ == "__main__":
    main()
