"""The cone-frustum test of paper C as a G-code program against the analytic S1 path.

Writes the program (``mc_sim_nc.cone_frustum.cone_frustum_program``: G43.4, G93, one
block per 0.5 deg), runs it through the interpreter and the offline interpolator at 1 ms,
makes joints of the set points with the tool-centre-point kinematics
(``mc_sim_nc.kinematics``) and compares them with ``five_axis_path.commands``: at the same
path angle over the whole path, and in time over the S1 evaluation window (one revolution
from t_eval). Prints max and rms per axis, the TCP deviation in W (forward kinematics),
the lag and the bounds derived from the block length (docs/programs.md quotes the output).

    .venv/bin/python benchmarks/five_axis_program.py [--block-deg 0.5] [--decimals 4]

The NC's limits (there are none in the machine file yet; the integration reads them from
there): X, Y, Z 100 / 80 / 60 mm/s and 1500 / 1200 / 1000 mm/s^2, B 30 deg/s and
300 deg/s^2, C 60 deg/s and 600 deg/s^2 (the NC tests' values, src/mc_sim_nc/test/conftest.py);
with G43.4 they apply to the programmed coordinates.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np

from mc_sim_nc.cone_frustum import evaluate_program, junction_limited, path_blocks
from mc_sim_nc.interpolator import InterpolatorConfig
from mc_sim_nc.path import AxisLimits
from mc_sim_process.five_axis_path import JOINTS, load_cone_frustum

ROOT = Path(__file__).resolve().parents[1]
LIMITS = (AxisLimits(v_max=100.0, a_max=1500.0, rapid=250.0), AxisLimits(v_max=80.0, a_max=1200.0, rapid=200.0),
          AxisLimits(v_max=60.0, a_max=1000.0, rapid=150.0), AxisLimits(v_max=30.0, a_max=300.0, rapid=60.0),
          AxisLimits(v_max=60.0, a_max=600.0, rapid=120.0))
CONFIG = InterpolatorConfig(LIMITS, rotary=(False, False, False, True, True), period=1e-3)


def _row(name: str, values, bound=None) -> str:
    # x, y, z in um; b, c in urad
    cells = " ".join(f"{v * 1e6:9.3f}" for v in values)
    out = f"  {name:<22}{cells}"
    if bound is not None:
        out += "   bound " + " ".join(f"{v * 1e6:.3f}" for v in bound)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--block-deg", type=float, default=0.5)
    ap.add_argument("--decimals", type=int, default=4)
    args = ap.parse_args()
    p = load_cone_frustum(ROOT / "config" / "five_axis" / "cone_frustum.yaml")
    t0 = time.process_time()
    ev = evaluate_program(p, CONFIG, args.block_deg, args.decimals)
    cpu = time.process_time() - t0
    c, b = ev.comparison, ev.bound
    n_blocks = len(path_blocks(ev.blocks))
    print(f"cone frustum program: {n_blocks} path blocks of {args.block_deg:g} deg, {args.decimals} decimals; "
          f"program {ev.trajectory.duration:.4f} s ({len(ev.trajectory.t)} set points at "
          f"{CONFIG.period * 1e3:g} ms), analytic path {p.duration:.4f} s; CPU {cpu:.2f} s")
    print(f"chord error of the blocks R (1 - cos(h)) = {p.R_TCP * (1 - math.cos(math.radians(args.block_deg) / 2)) * 1e6:.4f} um")
    head = " ".join(f"{j:>9}" for j in JOINTS)
    print(f"\nat the same path angle, whole path ({c.ticks} ticks); x y z in um, b c in urad")
    print(f"  {'':<22}{head}")
    print(_row("max |q - IK(theta)|", c.joints_max, b.joints))
    print(_row("rms", c.joints_rms))
    print(f"  TCP deviation in W (FK): max {c.tcp_max * 1e6:.4f} um, rms {c.tcp_rms * 1e6:.4f} um "
          f"(bound {b.tcp * 1e6:.4f} um); |d_n| max {c.d_n_max * 1e6:.4f} um; tool axis max {c.tool_max * 1e6:.3f} urad")
    lo, hi = c.window
    if junction_limited(ev.blocks, CONFIG):
        print("\nthe NC slows down at some junctions of the path (velocity step > a_max T): the lag grows "
              "along the path, the comparison in time below does not apply")
    print(f"\nin time, S1 window {lo:g} .. {hi:.4f} s (one revolution)")
    print(f"  lag of the program behind commands(p): {c.lag * 1e3:.4f} ms (spread {c.lag_spread * 1e6:.2f} us), "
          f"derived from the NC's acceleration at the ramp's feed steps {c.lag_derived * 1e3:.4f} ms "
          f"(largest difference {c.lag_error * 1e6:.2f} us, bound {b.timing * 1e6:.2f} us)")
    print(f"  {'':<22}{head}")
    print(_row("max |q(t) - q(t - lag)|", c.time_max, b.time_joints))
    print(_row("rms", c.time_rms))
    print(f"  TCP deviation in W at the same time: max {c.time_tcp_max * 1e6:.4f} um (bound {b.time_tcp * 1e6:.4f} um)")
    print(_row("max, lag left in", c.raw_max))
    print(_row("rates max (um/s, urad/s)", c.rate_max))


if __name__ == "__main__":
    main()
