"""The paper's contrast (spec C.11.8, paper C Figs. 9-11): S1 against S1-matched, whole runs.

Run with ``.venv/bin/python benchmarks/five_axis_contrast.py [--figures DIR] [--stick R]``
(after ``make install``; about 10 s). Every run is simulated in full with the compiled
five-axis engine (the node graph's numbers). Printed per run:

* the ball-bar range (max - min of dL) in the evaluation window (one revolution from
  ``t_eval``, ``mc_sim_process.five_axis_path.evaluation_window``);
* over the **whole run** (start ramp and final stop included): the largest |d_n - d_n of the
  ideal-axis run| (the ideal run: equal gains, no friction, no compensator, whose lag every
  run shares) and, at every commanded reversal of X, Y, Z and B, the largest departure of
  that difference in the 0.5 s after the reversal from its mean over the 0.1 s before;
* the disturbed tool marks of both profile planes in the evaluation window;
* C.11.7 on X: S3_x's reversal steps and their 63 % times, friction feed-forward on and off;
* step-size convergence: the largest change of d_n over the whole S1 run when dt is halved.

``--stick R`` adds the same runs with the peak stick ``R`` times the Coulomb friction on
every axis (the machine file has 1.0, paper C's Coulomb friction; spec §0's default is 1.3),
to show what a breakaway peak would contribute.
``--figures DIR`` writes side by side (paper Figs. 10 and 11): the ball-bar traces of S1 and
S1-matched (polar, 5 um/div) and the machined surface's radial deviation and tool marks
around every reversal, as ``five_axis_contrast_ball_bar.png`` and
``five_axis_contrast_tool_marks.png``.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from mc_sim_bringup.engines.five_axis import FiveAxisEngine
from mc_sim_bringup.machines.five_axis import evaluate
from mc_sim_bringup.scenario import load_scenario
from mc_sim_drives.five_axis_params import static_deflections
from mc_sim_process.five_axis_path import ball_bar, commands, reversal_angles

ROOT = Path(__file__).resolve().parents[1]
AXES = ("x", "y", "z", "b", "c")
#: friction, compensators and friction feed-forward off: the ideal axes of spec C.11.6
IDEAL = {
    "x": {"f_b": 0.0, "f_t": 0.0, "B_c": 0.0, "tau_fc": 0.0},
    "y": {"f_b1": 0.0, "f_b2": 0.0, "f_t1": 0.0, "f_t2": 0.0, "B_c1": 0.0, "B_c2": 0.0, "tau_fc1": 0.0, "tau_fc2": 0.0},
    "z": {"f_b1": 0.0, "f_b2": 0.0, "f_t1": 0.0, "f_t2": 0.0, "B_c1": 0.0, "B_c2": 0.0, "tau_fc1": 0.0, "tau_fc2": 0.0},
    "b": {"f": 0.0, "B_c": 0.0, "tau_fc": 0.0},
    "c": {"f": 0.0, "B_c": 0.0, "tau_fc": 0.0},
}


def run(tmp: Path, name: str, axes: dict | None = None, stick: float | None = None,
        dt: float | None = None) -> tuple[Any, Any, Any, np.ndarray]:
    """A whole built-in run: (scenario, result, evaluation, d_n over the whole run)."""
    data = yaml.safe_load((ROOT / "config" / "scenarios" / f"{name}.yaml").read_text())
    data["machine"] = str(ROOT / "config" / "machines" / "five_axis.yaml")
    if dt is not None:
        data["dt"] = dt
    data["process"]["path"] = str(ROOT / "config" / "five_axis" / "cone_frustum.yaml")
    over = dict(data.get("axes") or {}) if axes is None else dict(axes)
    if stick is not None:
        over = {a: {**over.get(a, {}), "stick_ratio": stick} for a in AXES}
    data["axes"] = over
    path = tmp / f"{name}_{len(list(tmp.iterdir()))}.yaml"
    path.write_text(yaml.safe_dump(data))
    scn = load_scenario(path)
    res = FiveAxisEngine(scn, compiled=True).run(bag=False)
    ref = static_deflections(scn.machine.axes)
    q = np.column_stack([res.signals[f"feed_{a}.position"] - ref[a] for a in AXES])
    return scn, res, evaluate(scn, res.t, res.signals), ball_bar(scn.process.path, *q.T).d_n


def departures(scn: Any, t: np.ndarray, dev: np.ndarray) -> dict[str, list[tuple[float, float]]]:
    """Per axis, (path angle deg, departure m) at each commanded reversal with 0.5 s after it."""
    cmd = commands(scn.process.path)
    out = {}
    for j, a in enumerate(AXES[:4]):
        rows = []
        q = cmd.q[:, j]
        for t_r, th in zip(reversal_angles(cmd.t, q), reversal_angles(cmd.theta, q)):
            if t_r + 0.5 <= t[-1]:
                level = dev[(t >= t_r - 0.1) & (t < t_r)].mean()
                rows.append((math.degrees(th) % 360, float(np.max(np.abs(dev[(t >= t_r) & (t <= t_r + 0.5)] - level)))))
        out[a] = rows
    return out


def report(label: str, scn: Any, res: Any, ev: Any, dev: np.ndarray) -> None:
    print(f"{label}: ball-bar range {np.ptp(ev.dL) * 1e6:.2f} um (evaluation window); whole run: max |d_n - ideal| "
          f"{np.max(np.abs(dev)) * 1e6:.2f} um; disturbed marks {ev.marks.n_disturbed} "
          f"({ev.marks.bottom.n_disturbed} bottom + {ev.marks.upper.n_disturbed} upper)")
    for a, rows in departures(scn, res.t, dev).items():
        print(f"    {a} reversals: " + ", ".join(f"{th:5.1f} deg {d * 1e6:4.2f} um" for th, d in rows))


def settling(tmp: Path, stick: float | None) -> None:
    """C.11.7 on X: the d_n step at each X reversal of S3_x against the ideal run and its 63 %
    time from the commanded reversal, with the friction feed-forward on and off."""
    _, res0, _, ideal = run(tmp, "five_axis_s1", IDEAL, stick)
    s3 = yaml.safe_load((ROOT / "config" / "scenarios" / "five_axis_s3_x.yaml").read_text())["axes"]
    for label, axes in (("feed-forward on", s3), ("feed-forward off", {**s3, "x": {"tau_fc": 0.0}})):
        scn, res, _, d_n = run(tmp, "five_axis_s3_x", axes, stick)
        dev, t = d_n - ideal, res.t
        cmd = commands(scn.process.path)
        rows = []
        for t_r in reversal_angles(cmd.t, cmd.q[:, 0]):
            if t_r + 0.45 > t[-1]:
                continue
            k = int(np.searchsorted(t, t_r))
            before, after = dev[k - 100:k].mean(), dev[k + 300:k + 450].mean()
            frac = (dev[k:k + 450] - before) / (after - before)
            rows.append(f"{(after - before) * 1e6:+.2f} um, 63 % after {t[k + np.flatnonzero(frac >= 1 - math.exp(-1))[0]] - t_r:.3f} s")
        tag = "" if stick is None else f", stick_ratio {stick:g}"
        print(f"  S3_x X reversal steps ({label}{tag}; 1/K_pp = {1 / scn.machine.axes['x'].K_pp:.4f} s): " + "; ".join(rows))


def dt_halving(tmp: Path) -> None:
    """The largest change of d_n over the whole S1 run when dt is halved, twice."""
    out = []
    for dt in (1e-4, 5e-5, 2.5e-5):
        _, res, _, d_n = run(tmp, "five_axis_s1", None, None, dt)
        out.append((res.t, d_n))
    for (t, a), (_, b), step in ((out[0], out[1], "0.1 -> 0.05 ms"), (out[1], out[2], "0.05 -> 0.025 ms")):
        i = int(np.argmax(np.abs(a - b)))
        print(f"  S1 whole run, dt {step}: largest change of d_n {np.abs(a - b)[i] * 1e6:.3f} um at t = {t[i]:.2f} s, "
              f"rms {np.sqrt(np.mean((a - b) ** 2)) * 1e6:.4f} um")


def figures(out: Path, runs: dict[str, tuple]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    out.mkdir(parents=True, exist_ok=True)
    fig = Figure(figsize=(12.0, 6.4), dpi=110, layout="constrained")
    base = 25.0
    for i, name in enumerate(("S1", "S1-matched")):
        scn, res, ev, _ = runs[name]
        ax = fig.add_subplot(1, 2, i + 1, projection="polar")
        ax.plot(ev.theta, base + ev.dL * 1e6, color="C0", lw=0.8, label="dL = L - R_TCP")
        ax.plot(np.linspace(0, 2 * math.pi, 361), np.full(361, base), color="0.5", lw=0.6, ls="--", label="nominal")
        ax.set_ylim(0.0, base + 20.0)
        ticks = np.arange(0.0, base + 21.0, 5.0)
        ax.set_yticks(ticks)
        ax.set_yticklabels([f"{v - base:+.0f}" for v in ticks])
        cmd = commands(scn.process.path)
        for j, a in enumerate("xyzb"):
            for th in reversal_angles(cmd.theta, cmd.q[:, j]):
                ax.plot([th, th], [0.0, base + 20.0], color=f"C{j + 4}", lw=0.6, ls=":")
                ax.text(th, base + 21.5, a.upper(), color=f"C{j + 4}", fontsize=8, ha="center")
        ax.set_title(f"{name}: ball bar, 5 um/div, range {np.ptp(ev.dL) * 1e6:.2f} um", fontsize=10)
        ax.legend(loc="lower left", fontsize=8)
    fig.suptitle("Ball-bar trace over one revolution (paper C Fig. 10): mis-set compensators (S1) against the "
                 "original setting", fontsize=11)
    fig.savefig(out / "five_axis_contrast_ball_bar.png")

    scn, res, _, _ = runs["S1"]
    cmd = commands(scn.process.path)
    revs = [(a, math.degrees(th) % 360) for j, a in enumerate("xyzb") for th in reversal_angles(cmd.theta, cmd.q[:, j])]
    revs = sorted({(a, round(th, 1)) for a, th in revs}, key=lambda r: (r[0], r[1]))
    fig = Figure(figsize=(16.0, 6.0), dpi=110, layout="constrained")
    axs = fig.subplots(2, len(revs), sharey=True, squeeze=False)
    for row, name in enumerate(("S1", "S1-matched")):
        marks = runs[name][2].marks.bottom
        psi = np.degrees(marks.psi) % 360
        for col, (a, th) in enumerate(revs):
            ax = axs[row, col]
            d = (psi - th + 180.0) % 360.0 - 180.0
            m = (d <= 1.0) & (d >= -6.0)
            ax.plot(d[m], marks.deviation[m] * 1e6, color="C0", lw=0.7)
            bad = m & marks.disturbed
            ax.plot(d[bad], marks.deviation[bad] * 1e6, "o", ms=2.5, color="C3")
            ax.set_xlim(1.0, -6.0)
            ax.set_title(f"{name}\n{a.upper()} at {th:.1f} deg: {int(bad.sum())} disturbed", fontsize=8)
            if col == 0:
                ax.set_ylabel("surface deviation r_s - rho_nom (um)")
            if row == 1:
                ax.set_xlabel("psi - theta_rev (deg)", fontsize=8)
    fig.suptitle("Machined surface (bottom plane) at every reversal (paper C Fig. 11): the envelope's radial "
                 "deviation at the tool marks, disturbed marks red, cut from left to right", fontsize=11)
    fig.savefig(out / "five_axis_contrast_tool_marks.png")
    print(f"figures: {out / 'five_axis_contrast_ball_bar.png'}, {out / 'five_axis_contrast_tool_marks.png'}")


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--figures", type=Path, help="write the side-by-side figures into this folder")
    ap.add_argument("--stick", type=float, help="also with this peak stick / Coulomb ratio on every axis (e.g. 1.3)")
    args = ap.parse_args(argv)
    import tempfile

    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        print("five-axis cone frustum, 35 s each, compiled engine; whole runs unless a line says otherwise")
        for stick in (None, args.stick) if args.stick else (None,):
            tag = "" if stick is None else f" (stick_ratio {stick:g})"
            _, _, _, ideal = run(tmp, "five_axis_s1", IDEAL, stick)
            runs = {}
            for label, name in (("S1", "five_axis_s1"), ("S1-matched", "five_axis_s1_matched")):
                scn, res, ev, d_n = run(tmp, name, None, stick)
                runs[label] = (scn, res, ev, d_n - ideal)
                report(label + tag, scn, res, ev, d_n - ideal)
            if stick is None and args.figures is not None:
                figures(args.figures, runs)
            settling(tmp, stick)
        dt_halving(tmp)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
