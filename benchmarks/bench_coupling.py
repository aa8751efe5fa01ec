"""Benchmark: the cost of splitting the machine into lockstep nodes.

Compares the lockstep engine (the node graph's coupling at the default communication step,
identical to the node graph by test) with the direct engine's tight coupling (models
coupled at every 20 us integration step), both at the default step, and prints the RMS
deviation of armature current, spindle speed, table position and spindle torque (plus
feed current and F_x) in the stationary windows of Examples 1 and 2, relative to each
signal's RMS. Target: under 2 %. The lathe rows compare the LatheEngine's node-graph
coupling with its coupling at every step, for motor current, spindle speed, belt torque
and cutting torque, in windows of the B.8 cut. ``--comm-step S`` runs the MC5 rows at
another communication step (both engines record every S; the current sensors sample at
1/S, their anti-alias cut-off at most 0.4/S); the lathe rows stay at the default.

    .venv/bin/python benchmarks/bench_coupling.py [--comm-step 0.002]
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np

from mc_sim_bringup.engine import DirectEngine
from mc_sim_bringup.lathe import LatheEngine
from mc_sim_bringup.lockstep import LockstepEngine
from mc_sim_bringup.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
WINDOWS = {"example1": [(0.92, 1.1), (1.25, 1.4), (1.62, 1.7)], "example2": [(0.75, 1.0), (1.1, 1.4)]}
SIGNALS = ("spindle.I_A", "spindle.omega_SH", "feed_x.x_T", "process.M", "feed_x.I_MF", "process.Fx")
LATHE_WINDOWS = [(1.5, 2.0), (2.5, 3.0)]  # stationary: the target applies
LATHE_TRANSIENTS = [(1.0, 1.2), (2.0, 2.2)]  # 200 ms after a load step (information)
LATHE_SIGNALS = ("spindle.I_S", "spindle.omega_S", "spindle.T_SD", "process.T_C")


def lathe_deviations() -> dict[tuple[float, float], dict[str, float]]:
    """The same for the lathe (B.8 timeline): lockstep vs coupling at every step."""
    scn = load_scenario(ROOT / "config" / "scenarios" / "lathe_b8.yaml")
    tight = LatheEngine(scn, tight=True).run(bag=False)
    split = LatheEngine(scn).run(bag=False)
    out = {}
    for w in LATHE_WINDOWS + LATHE_TRANSIENTS:
        m = (tight.t >= w[0]) & (tight.t < w[1])
        out[w] = {}
        for sig in LATHE_SIGNALS:
            a, b = tight.signals[sig][m], split.signals[sig][m]
            out[w][sig] = float(np.sqrt(np.mean((a - b) ** 2)) / np.sqrt(np.mean(a**2)))
    return out


def at_comm_step(scn, step: float):
    """``scn`` with communication step and record period ``step`` s, the current sensors
    sampling at 1/step with their cut-off below its Nyquist frequency."""
    sensors = {k: dataclasses.replace(v, sample_rate=1.0 / step, cutoff_hz=min(v.cutoff_hz, 0.4 / step))
               for k, v in scn.sensors.items()}
    return dataclasses.replace(scn, comm_step=step, output=dataclasses.replace(scn.output, period=step),
                               sensors=sensors)


def deviations(name: str, comm_step: float | None = None) -> dict[tuple[float, float], dict[str, float]]:
    """{window: {signal: RMS deviation / RMS of the tight-coupling signal}}."""
    scn = load_scenario(ROOT / "config" / "scenarios" / f"{name}.yaml")
    if comm_step is not None:
        scn = at_comm_step(scn, comm_step)
    tight = DirectEngine(scn).run(bag=False)
    split = LockstepEngine(scn).run(bag=False)
    assert np.allclose(tight.t, split.t)
    out = {}
    for w in WINDOWS[name]:
        m = (tight.t >= w[0]) & (tight.t < w[1])
        out[w] = {}
        for sig in SIGNALS:
            a, b = tight.signals[sig][m], split.signals[sig][m]
            out[w][sig] = float(np.sqrt(np.mean((a - b) ** 2)) / np.sqrt(np.mean(a**2)))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--comm-step", type=float, help="communication step of the MC5 rows [s] (default: the scenario's)")
    args = ap.parse_args()
    if args.comm_step is not None:
        print(f"MC5 rows at a communication step of {args.comm_step:g} s")
    print("scenario | window s    | " + " | ".join(f"{s:>16s}" for s in SIGNALS))
    worst = 0.0
    for name in WINDOWS:
        for w, devs in deviations(name, args.comm_step).items():
            worst = max(worst, *devs.values())
            print(f"{name:8s} | {w[0]:4.2f}-{w[1]:4.2f} | " + " | ".join(f"{100 * devs[s]:15.3f}%" for s in SIGNALS))
    print("lathe_b8 | window s    | " + " | ".join(f"{s:>16s}" for s in LATHE_SIGNALS))
    transient = 0.0
    for w, devs in lathe_deviations().items():
        step = w in LATHE_TRANSIENTS
        if step:
            transient = max(transient, *devs.values())
        else:
            worst = max(worst, *devs.values())
        print(f"lathe_b8 | {w[0]:4.2f}-{w[1]:4.2f}{'*' if step else ' '}| "
              + " | ".join(f"{100 * devs[s]:15.3f}%" for s in LATHE_SIGNALS))
    print(f"worst RMS deviation in the stationary windows: {100 * worst:.3f} % (target < 2 %)")
    print(f"* lathe load-step transients (information): worst {100 * transient:.3f} %: the cut set point reaches "
          "the drive two ticks (2 ms) later than with coupling at every step (NC -> process -> drive)")


if __name__ == "__main__":
    main()
