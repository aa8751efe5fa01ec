"""What the sensors of the five-axis machine see of its faults (docs/five_axis.md, "Faults").

    .venv/bin/python benchmarks/five_axis_faults.py

Runs ``five_axis_s1_matched`` (the healthy machine) and ``five_axis_faults`` (the same with
mechanical backlash on X growing from 0 to 20 um between 5 and 10 s, and side 2 of the Y
twin drive damaged from 15 s on) whole, with the compiled engine, and prints per reversal
of X and Y inside the evaluation window:

* the reversal step of the table (the run summary's: the change of the following error's
  residual across the reversal, :func:`mc_sim_bringup.machines.five_axis.reversal_steps`)
  and the same step seen by the semi-closed encoder, the motor angle k theta_m (the
  residual of command - k theta_m), healthy -> faulted;
* the motor torque: its largest change against the healthy run from 50 ms before to 0.5 s
  after the reversal, and over the 2 s before it; on a twin drive the torque difference
  tau_2 - tau_1 before and after the reversal;

and for Y in steady motion after the damage (16 s to 0.5 s before its second reversal):
the torque difference times the direction of motion against k (d_t1 / d_t2) (f_t2 - f_t1),
and how far the motor encoders and the table centre are from the healthy run.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

from mc_sim_bringup.engines.five_axis import FiveAxisEngine
from mc_sim_bringup.machines.five_axis import reversal_steps
from mc_sim_process.five_axis_path import evaluation_window
from mc_sim_bringup.scenario import load_scenario
from mc_sim_process.five_axis_path import commands, reversal_angles

ROOT = Path(__file__).resolve().parents[1]


def run(name: str):
    scn = load_scenario(ROOT / "config" / "scenarios" / f"{name}.yaml")
    return scn, FiveAxisEngine(scn, compiled=True).run(bag=False)


def encoder_steps(scn, res, axis: str, motor: str) -> list[float]:
    """Reversal steps (m) of the semi-closed encoder ``motor`` (``theta_m``, ``theta_m1``, ...)."""
    k = scn.machine.axes[axis].lead / (2 * math.pi)
    sig = {**res.signals, f"feed_{axis}.following_error":
           res.signals[f"feed_{axis}.command"] - k * res.signals[f"feed_{axis}.{motor}"]}
    return [st for _, st in reversal_steps(scn, res.t, sig, axis)]


def main() -> int:
    scn0, ok = run("five_axis_s1_matched")
    scn, bad = run("five_axis_faults")
    t = ok.t
    print(f"{scn.name} against {scn0.name}, {scn.duration:g} s each, compiled engine; faults:")
    for f in scn.timeline.faults:
        print(f"  {f.kind} on {f.axis}{f' side {f.side}' if f.side else ''}: "
              f"{', '.join(f'{k} = {v:g}' for k, v in f.values)} from {f.t:g} s"
              + (f" over {f.ramp:g} s" if f.ramp else " (step)"))
    cmd = commands(scn.process.path)
    for axis, motors, taus in (("x", ("theta_m",), ("tau",)), ("y", ("theta_m1", "theta_m2"), ("tau_1", "tau_2"))):
        table = [[st for _, st in reversal_steps(s, r.t, r.signals, axis)] for s, r in ((scn0, ok), (scn, bad))]
        enc = {m: [encoder_steps(s, r, axis, m) for s, r in ((scn0, ok), (scn, bad))] for m in motors}
        angles = [th for th, _ in reversal_steps(scn, bad.t, bad.signals, axis)]
        w0, w1 = evaluation_window(scn.process.path, float(t[-1]))  # the reversals reversal_steps judges
        times = [t_r for t_r in reversal_angles(cmd.t, cmd.q[:, "xyzbc".index(axis)]) if w0 + 0.1 <= t_r <= w1 - 0.45]
        for i, (th, t_r) in enumerate(zip(angles, times)):
            near = (t > t_r - 0.05) & (t < t_r + 0.5)
            before = (t > t_r - 2.0) & (t < t_r - 0.5)
            dtau = max(float(np.max(np.abs(bad.signals[f"feed_{axis}.{n}"] - ok.signals[f"feed_{axis}.{n}"])[near]))
                       for n in taus)
            dtau0 = max(float(np.max(np.abs(bad.signals[f"feed_{axis}.{n}"] - ok.signals[f"feed_{axis}.{n}"])[before]))
                        for n in taus)
            line = (f"{axis.upper()} reversal at {th:5.1f} deg ({t_r:5.2f} s): table step {table[0][i] * 1e6:+6.2f} -> "
                    f"{table[1][i] * 1e6:+6.2f} um; encoder step "
                    + ", ".join(f"{m} {enc[m][0][i] * 1e6:+6.2f} -> {enc[m][1][i] * 1e6:+6.2f} um" for m in motors)
                    + f"; motor torque change {dtau:.3f} N·m (2 s before the reversal {dtau0:.1e})")
            if len(taus) == 2:
                d = bad.signals[f"feed_{axis}.tau_2"] - bad.signals[f"feed_{axis}.tau_1"]
                line += (f"; tau_2 - tau_1 {np.mean(d[(t > t_r - 1.0) & (t < t_r - 0.1)]):+.3f} -> "
                         f"{np.mean(d[(t > t_r + 0.3) & (t < t_r + 1.0)]):+.3f} N·m")
            print(line)
    y = scn.machine.axes["y"]
    k = y.lead / (2 * math.pi)
    t_rev = reversal_angles(cmd.t, cmd.q[:, 1])[1]
    v = ok.signals["nc.y_rate"]
    m = (t > 16.0) & (t < t_rev - 0.5) & (np.abs(v) > 1e-3)
    damage = next(f for f in scn.timeline.faults if f.kind == "twin_side_damage")
    pred = k * y.d_t1 / y.d_t2 * (dict(damage.values)["f_t"] - y.f_t1)  # side 2 damaged
    for label, r in (("healthy", ok), ("damaged", bad)):
        d = (r.signals["feed_y.tau_2"] - r.signals["feed_y.tau_1"])[m] * np.sign(v[m])
        print(f"Y steady motion 16-{t_rev - 0.5:.1f} s, {label}: (tau_2 - tau_1) sgn(v) {d.mean():+.4f} N·m "
              f"(spread {np.ptp(d):.1e}); k (d_t1 / d_t2) (f_t2 - f_t1) with the damage: {pred:.4f} N·m")
    encs = [float(np.max(np.abs(k * (bad.signals[f"feed_y.theta_m{j}"] - ok.signals[f"feed_y.theta_m{j}"])[m])))
            for j in (1, 2)]
    lag = ((ok.signals["feed_y.position"] - bad.signals["feed_y.position"]) * np.sign(v))[m]  # > 0: behind
    print(f"Y steady motion after the damage: motor encoders within {max(encs):.1e} m of the healthy run "
          f"(at the table), the table centre {lag.min() * 1e6:.2f} .. {lag.max() * 1e6:.2f} um further behind")
    return 0


if __name__ == "__main__":
    sys.exit(main())
