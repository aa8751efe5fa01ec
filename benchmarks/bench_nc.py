"""Benchmark of the NC core: interpret and interpolate a generated 100,000-block contour.

The contour is a closed curve r(phi) = 40 + 5 sin(7 phi) mm in G17 traced by G1 blocks of
about 0.2 mm at F 1200 mm/min (exact stop, G61, by default; ``--blend`` runs it in G64
with 0.01 mm), on MC5-like limits.  Prints the wall time of tokenizing + interpreting
and of the offline interpolation (and the CPU time of both, less affected by other load
on a shared machine) beside the program's simulated duration.  The target of
issue 23 is below 2 s for both together.

    .venv/bin/python benchmarks/bench_nc.py [--blocks 100000] [--blend]
"""

from __future__ import annotations

import argparse
import math
import time

from mc_sim_nc.interpolator import InterpolatorConfig, interpolate
from mc_sim_nc.interpreter import NcSetup, interpret
from mc_sim_nc.path import AxisLimits


def contour_program(blocks: int, blend: bool) -> str:
    """A G-code program of ``blocks`` G1 blocks around a wavy circle, plus a short header."""
    lines = ["%", "O0001 (generated contour)", "G21 G90 G17 G54" + (" G64 P0.01" if blend else " G61"),
             "S1000 M3", "G0 X45 Y0 Z5", "G1 Z-1 F300", "F1200"]
    for k in range(1, blocks + 1):
        phi = 2 * math.pi * k / blocks * 20
        r = 40 + 5 * math.sin(7 * phi)
        lines.append(f"N{k} X{r * math.cos(phi):.4f} Y{r * math.sin(phi):.4f}")
    lines += ["G0 Z5", "M5", "M30", "%"]
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--blocks", type=int, default=100_000)
    parser.add_argument("--blend", action="store_true", help="run the contour in G64 P0.01")
    args = parser.parse_args()
    text = contour_program(args.blocks, args.blend)
    limits = (AxisLimits(v_max=100.0, a_max=2000.0, rapid=200.0),) * 3
    config = InterpolatorConfig(limits, period=1e-3)
    t0, c0 = time.perf_counter(), time.process_time()
    blocks = interpret(text, "fanuc_mill", NcSetup())
    t1, c1 = time.perf_counter(), time.process_time()
    trajectory = interpolate(blocks, config)
    t2, c2 = time.perf_counter(), time.process_time()
    print(f"{args.blocks} contour blocks ({'G64 P0.01' if args.blend else 'G61 exact stop'}): "
          f"interpret {t1 - t0:.3f} s + interpolate {t2 - t1:.3f} s = {t2 - t0:.3f} s wall "
          f"({c2 - c0:.3f} s CPU) for {trajectory.duration:.1f} s of program time "
          f"({len(trajectory.t)} set points of 1 ms)")


if __name__ == "__main__":
    main()
