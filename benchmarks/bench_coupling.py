"""Benchmark: the cost of splitting the machine into lockstep nodes, over the WHOLE run.

Compares the lockstep engine (the node graph's coupling, identical to the node graph by
test) with the direct engine's tight coupling (models coupled at every 20 us integration
step), both at the default step, on every recorded tick of Examples 1 and 2 (start-up,
entry, set-point steps and breakage included: no window is left out). Per signal (armature
current, spindle speed, table position, spindle torque, feed current, F_x) it prints

* ``whole run``: the RMS deviation over all ticks, relative to the signal's RMS over the run;
* ``worst 50 ms``: the largest RMS deviation in one of the consecutive 50 ms windows that
  tile the run, relative to the same whole-run RMS (its start time in brackets);
* ``max |dev|``: the largest deviation at one tick, relative to the same whole-run RMS.

Torque check: the largest |M_graph - M_direct| at one tick relative to the mean torque of
the direct engine in a stationary window of the cut (target: below 20 %). Target of the
RMS rows: below 2 % on every signal. The lathe rows compare the LatheEngine's node-graph
coupling with its coupling at every step, for motor current, spindle speed, belt torque
and cutting torque (torque check on T_C), the same way over the whole B.8 run.
``--comm-step S`` runs the MC5 rows at another communication step (both engines record
every S; the current sensors sample at 1/S, their anti-alias cut-off at most 0.4/S); the
lathe rows stay at the default.

    .venv/bin/python benchmarks/bench_coupling.py [--comm-step 0.002]
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np

from mc_sim_bringup.engines.mc5_direct import DirectEngine
from mc_sim_bringup.engines.lathe import LatheEngine
from mc_sim_bringup.engines.mc5_lockstep import LockstepEngine
from mc_sim_bringup.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
MC5 = ("example1", "example2")
SIGNALS = ("spindle.I_A", "spindle.omega_SH", "feed_x.x_T", "process.M", "feed_x.I_MF", "process.Fx")
LATHE_SIGNALS = ("spindle.I_S", "spindle.omega_S", "spindle.T_SD", "process.T_C")
#: stationary window of the cut (s) whose mean direct-engine torque scales the torque check
STATIONARY = {"example1": (0.92, 1.1), "example2": (0.75, 1.0), "lathe_b8": (1.5, 2.0)}
TORQUE = {"example1": "process.M", "example2": "process.M", "lathe_b8": "process.T_C"}
WINDOW = 0.05  # s, the tiles of the worst-window row
RMS_TARGET, TORQUE_TARGET = 0.02, 0.20


def at_comm_step(scn, step: float):
    """``scn`` with communication step and record period ``step`` s, the current sensors
    sampling at 1/step with their cut-off below its Nyquist frequency."""
    sensors = {k: dataclasses.replace(v, sample_rate=1.0 / step, cutoff_hz=min(v.cutoff_hz, 0.4 / step))
               for k, v in scn.sensors.items()}
    return dataclasses.replace(scn, comm_step=step, output=dataclasses.replace(scn.output, period=step),
                               sensors=sensors)


def compare(name: str, t: np.ndarray, tight: dict, split: dict, signals: tuple[str, ...]) -> dict:
    """Whole-run, worst-window and instantaneous deviations of every signal, and the torque check."""
    res: dict = {"signals": {}}
    tiles = np.floor(t / WINDOW + 1e-9).astype(int)
    for sig in signals:
        a, b = tight[sig], split[sig]
        d = b - a
        rms = float(np.sqrt(np.mean(a**2)))
        whole = float(np.sqrt(np.mean(d**2))) / rms
        worst, w0 = 0.0, 0.0
        for i in np.unique(tiles):
            m = tiles == i
            v = float(np.sqrt(np.mean(d[m] ** 2))) / rms
            if v > worst:
                worst, w0 = v, i * WINDOW
        k = int(np.argmax(np.abs(d)))
        res["signals"][sig] = (whole, worst, w0, float(abs(d[k])) / rms, float(t[k]))
    lo, hi = STATIONARY[name]
    a, b = tight[TORQUE[name]], split[TORQUE[name]]
    mean = float(np.mean(a[(t >= lo - 1e-9) & (t < hi - 1e-9)]))
    k = int(np.argmax(np.abs(b - a)))
    res["torque"] = (float(abs(b[k] - a[k])) / mean, float(t[k]), float(a[k]), float(b[k]), mean)
    return res


def mc5(name: str, comm_step: float | None = None) -> dict:
    scn = load_scenario(ROOT / "config" / "scenarios" / f"{name}.yaml")
    if comm_step is not None:
        scn = at_comm_step(scn, comm_step)
    tight = DirectEngine(scn).run(bag=False)
    split = LockstepEngine(scn).run(bag=False)
    assert np.allclose(tight.t, split.t)
    return compare(name, tight.t, tight.signals, split.signals, SIGNALS)


def lathe() -> dict:
    scn = load_scenario(ROOT / "config" / "scenarios" / "lathe_b8.yaml")
    tight = LatheEngine(scn, tight=True).run(bag=False)
    split = LatheEngine(scn).run(bag=False)
    assert np.allclose(tight.t, split.t)
    return compare("lathe_b8", tight.t, tight.signals, split.signals, LATHE_SIGNALS)


def report(name: str, t_end: float, res: dict, signals: tuple[str, ...]) -> tuple[float, float]:
    print(f"{name:8s} 0-{t_end:.2f} s | " + " | ".join(f"{s:>19s}" for s in signals))
    rows = (("whole run   ", lambda v: f"{100 * v[0]:18.3f}%"),
            ("worst 50 ms ", lambda v: f"{100 * v[1]:8.3f}% [{v[2]:4.2f} s]"),
            ("max |dev|   ", lambda v: f"{100 * v[3]:8.3f}% [{v[4]:5.3f}s]"))
    for label, fmt in rows:
        print(f"{name:8s} {label}| " + " | ".join(fmt(res['signals'][s]) for s in signals))
    rel, tk, a, b, mean = res["torque"]
    lo, hi = STATIONARY[name]
    print(f"{name:8s} torque check: max |{TORQUE[name]} graph - direct| = {100 * rel:.2f} % of the stationary mean "
          f"{mean:.3f} ({lo:g}-{hi:g} s), at t = {tk:.3f} s ({b:.3f} vs {a:.3f})")
    return max(v[0] for v in res["signals"].values()), rel


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--comm-step", type=float, help="communication step of the MC5 rows [s] (default: the scenario's)")
    args = ap.parse_args()
    if args.comm_step is not None:
        print(f"MC5 rows at a communication step of {args.comm_step:g} s")
    print("every tick of every run is compared (no window left out); deviations relative to each signal's "
          "RMS over the whole run")
    worst_rms = worst_torque = 0.0
    for name in MC5:
        scn = load_scenario(ROOT / "config" / "scenarios" / f"{name}.yaml")
        w, tq = report(name, scn.duration, mc5(name, args.comm_step), SIGNALS)
        worst_rms, worst_torque = max(worst_rms, w), max(worst_torque, tq)
    w, tq = report("lathe_b8", 4.0, lathe(), LATHE_SIGNALS)
    worst_rms, worst_torque = max(worst_rms, w), max(worst_torque, tq)
    ok = worst_rms < RMS_TARGET and worst_torque < TORQUE_TARGET
    print(f"worst whole-run RMS deviation: {100 * worst_rms:.3f} % (target < {100 * RMS_TARGET:g} %); "
          f"worst torque tick: {100 * worst_torque:.2f} % of the stationary mean (target < {100 * TORQUE_TARGET:g} %)"
          f": {'met' if ok else 'NOT met'}")


if __name__ == "__main__":
    main()
