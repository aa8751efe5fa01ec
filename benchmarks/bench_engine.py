"""Benchmark: real-time factor of the direct engine on the built-in scenarios (MC5 and lathe).

The lathe rows run :class:`~mc_sim_bringup.engines.lathe.LatheEngine`: ``lathe_b8`` tight is the
coupling at every 20 us step (the lathe's "direct" engine, a Python loop), ``lathe_b8``
lockstep the node graph's 1 ms coupling without ROS.

Run with ``make bench`` (or ``.venv/bin/python benchmarks/bench_engine.py``). Every figure
is measured in this one run, side by side: the step loop alone (physics), and the whole
run including the rosbag2 (MCAP) bag. Each is the best of ``--repeat`` runs after a
warm-up run (numba compilation is cached on disk and excluded).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from mc_sim_bringup.engines.mc5_direct import DirectEngine
from mc_sim_bringup.engines.lathe import LatheEngine
from mc_sim_bringup.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]


def engine(scn, mode: str):
    """The engine of a scenario: DirectEngine (MC5), LatheEngine tight or lockstep (lathe)."""
    if scn.kind == "lathe":
        return LatheEngine(scn, tight=mode == "tight")
    return DirectEngine(scn)


def measure(name: str, repeat: int, with_bag: bool, mode: str = "direct") -> tuple[float, float, float]:
    """(simulated s, best loop wall s, best total wall s) for one scenario."""
    path = ROOT / "config" / "scenarios" / f"{name}.yaml"
    best_loop, best_total = float("inf"), float("inf")
    duration = 0.0
    for _ in range(repeat):
        with tempfile.TemporaryDirectory() as tmp:
            scn = load_scenario(path, bag=Path(tmp) / "bag")
            duration = scn.duration
            t0 = time.perf_counter()
            res = engine(scn, mode).run(bag=with_bag)
            total = time.perf_counter() - t0
        best_loop = min(best_loop, res.wall_s)
        best_total = min(best_total, total)
    return duration, best_loop, best_total


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    DirectEngine(load_scenario(ROOT / "config/scenarios/example1.yaml")).run(bag=False)  # warm-up / compile
    print("scenario           | dt     | simulated | loop wall | loop RTF | run+bag wall | run+bag RTF | bag cost")
    for name, mode in (("example1", "direct"), ("example2", "direct"), ("lathe_b8", "tight"),
                       ("lathe_b8", "lockstep")):
        scn = load_scenario(ROOT / "config" / "scenarios" / f"{name}.yaml")
        dur, loop, _ = measure(name, args.repeat, with_bag=False, mode=mode)
        _, loop_b, total_b = measure(name, args.repeat, with_bag=True, mode=mode)
        label = f"{name} {mode}"
        print(f"{label:18s} | {scn.dt * 1e6:4.0f}us | {dur:7.2f} s | {loop:7.4f} s | {dur / loop:7.1f}x | "
              f"{total_b:10.3f} s | {dur / total_b:10.1f}x | {total_b / loop_b:6.1f}x loop")


if __name__ == "__main__":
    main()
