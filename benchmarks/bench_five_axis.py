"""Benchmark: the five-axis machine of paper C, whole runs, side by side in one run.

    .venv/bin/python benchmarks/bench_five_axis.py [--graph-seconds 5] [--repeat 2]

Prints, for scenario S1 (35 s simulated, five axes at 0.1 ms, the whole run with its
start ramp and final stop):

* the compiled engine (``--engine direct``): wall time of its step loop (all ticks of all
  axes, ``RunResult.wall_s``) and of the whole run without and with the bag, as
  real-time factors, and the CPU time of the whole run (best of ``--repeat``);
* the compiled engine on ``five_axis_faults`` (the same path with backlash growing on X
  over a 5 s ramp, one kernel call per tick of it, and a damaged Y side), beside it;
* the engine making the node graph's calls tick by tick in Python (``--engine lockstep``),
  the same numbers;
* the evaluation from the recorded bag: reading it, the forward kinematics and ball bar,
  and the machined surface with its tool marks (about 7,300 tooth instants by 2 planes in
  one revolution);
* the node graph, in one process and one process per node, with full physics and with the
  physics replaced by pass-through (the lockstep floor), each over the first
  ``--graph-seconds`` of S1 only (a whole 35 s run per node process takes minutes on this
  machine: the output says so), best of ``--repeat``.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_graph import in_process, processes  # noqa: E402

from mc_sim_bringup.engines.five_axis import FiveAxisEngine  # noqa: E402
from mc_sim_bringup.machines.five_axis import evaluate  # noqa: E402
from mc_sim_process.five_axis_path import evaluation_window  # noqa: E402
from mc_sim_bringup.scenario import load_scenario  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def engine_row(label: str, scn, compiled: bool, tmp: Path, repeat: int = 1) -> None:
    """Best of ``repeat`` runs without bag (wall time of the step loop and of the whole run,
    CPU time of the whole run: a loaded machine stretches the wall times), one with bag."""
    wall = whole = cpu = float("inf")
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        res = FiveAxisEngine(scn, compiled=compiled).run(bag=False)
        whole, cpu = min(whole, time.perf_counter() - t0), min(cpu, time.process_time() - c0)
        wall = min(wall, res.wall_s)
    scn_b = replace(scn, output=replace(scn.output, bag=tmp / f"bag_{label}"))
    t0 = time.perf_counter()
    res_b = FiveAxisEngine(scn_b, compiled=compiled).run(bag=True, overwrite=True)
    whole_b = time.perf_counter() - t0
    print(f"{label:>28}: step loop {wall:7.3f} s ({scn.duration / wall:7.1f}x real time); whole run "
          f"{whole:6.2f} s ({scn.duration / whole:6.1f}x; CPU {cpu:.3f} s); with bag {whole_b:6.2f} s "
          f"({scn.duration / whole_b:5.1f}x, {res_b.messages} messages, bag writing {res_b.bag_s:.2f} s)", flush=True)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--graph-seconds", type=float, default=5.0, help="0: no node-graph rows")
    ap.add_argument("--repeat", type=int, default=2, help="best of: node-graph rows, compiled engine rows")
    args = ap.parse_args()
    scn = load_scenario(ROOT / "config" / "scenarios" / "five_axis_s1.yaml")
    FiveAxisEngine(replace(scn, duration=0.01), compiled=True).run(bag=False)  # numba's cache loaded
    print(f"five_axis_s1: {scn.duration:g} s simulated, dt {scn.dt * 1e6:g} us, tick {scn.comm_step * 1e3:g} ms "
          "(whole runs, start ramp and final stop included)")
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        engine_row("compiled engine (direct)", scn, True, tmp, args.repeat)
        faulted = load_scenario(ROOT / "config" / "scenarios" / "five_axis_faults.yaml")
        engine_row("compiled, five_axis_faults", faulted, True, tmp, args.repeat)
        engine_row("graph's calls (lockstep)", scn, False, tmp)
        from mc_sim_diag.bagio import read_bag
        from mc_sim_process.five_axis_path import ball_bar
        from mc_sim_process.tool_marks import tool_marks_from_axes
        import numpy as np

        t0 = time.perf_counter()
        data = read_bag(tmp / "bag_compiled engine (direct)")
        t_read = time.perf_counter() - t0
        t = data.t("feed_x.position")
        q = np.column_stack([data[f"feed_{a}.position"] for a in "xyzbc"])
        p = scn.process.path
        w0, w1 = evaluation_window(p, float(t[-1]))
        t0 = time.perf_counter()
        m = (t >= w0) & (t <= w1)
        ball_bar(p, *q[m].T)
        t_bb = time.perf_counter() - t0
        t0 = time.perf_counter()
        marks = tool_marks_from_axes(p, t, q, t_start=w0, t_end=w1)
        t_marks = time.perf_counter() - t0
        t0 = time.perf_counter()
        evaluate(scn, t, {k: data[k] for k in data.signals})
        t_eval = time.perf_counter() - t0
        print(f"{'evaluation from the bag':>28}: read {t_read:.2f} s; FK and ball bar {t_bb:.3f} s; surface and marks "
              f"{t_marks:.2f} s ({marks.t_k.size} tooth instants x 2 planes, window {w0:g}-{w1:.2f} s); "
              f"all of evaluate() {t_eval:.2f} s", flush=True)
    if args.graph_seconds <= 0:
        return 0
    short = replace(scn, duration=args.graph_seconds)
    print(f"node graph over the first {args.graph_seconds:g} s of S1 only (not the whole run), best of "
          f"{args.repeat}; real-time factor = simulated time / wall time of the ticks", flush=True)
    base = int(os.environ.get("ROS_DOMAIN_ID", "77"))
    dom = [base]

    def nxt() -> int:
        dom[0] = dom[0] % 200 + 1
        return dom[0]

    for label, fn in (("in one process", in_process), ("one process per node", processes)):
        full = max(fn(short, False, nxt()) for _ in range(args.repeat))
        floor = max(fn(short, True, nxt()) for _ in range(args.repeat))
        print(f"{label:>28}: physics {full:5.2f}x real time, pass-through (lockstep floor) {floor:5.2f}x, "
              f"ratio {full / floor:.2f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
