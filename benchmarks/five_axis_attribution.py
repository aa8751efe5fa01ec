"""The five-axis scenarios of paper C side by side (spec C.10, C.11): what each prints.

Run with ``.venv/bin/python benchmarks/five_axis_attribution.py [scenario ...]`` (after
``make install``; default: S1, S1-matched and the five S3 attribution runs, about 20 s of
wall time each). Every run is simulated in full with the five-axis engine (the node
graph's scheme, which the graph equals bit for bit) and judged in its evaluation window,
one revolution from ``t_eval`` (``mc_sim_process.five_axis_path.evaluation_window``;
the 1 s start ramp and the path's final stop are outside it, and the output says so).
Per run: ball-bar dL and normal deviation d_n ranges, the disturbed tool marks of both
planes grouped into clusters of path angle, and the commanded reversal angles of each
axis in the window, so that "glitches only where the axis reverses" can be read off.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from mc_sim_bringup.engines.five_axis import FiveAxisEngine
from mc_sim_bringup.machines.five_axis import angle_clusters, evaluate
from mc_sim_process.five_axis_path import evaluation_window
from mc_sim_bringup.scenario import load_scenario
from mc_sim_process.five_axis_path import commands, reversal_angles

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = ("five_axis_s1", "five_axis_s1_matched", "five_axis_s3_x", "five_axis_s3_y", "five_axis_s3_z",
           "five_axis_s3_b", "five_axis_s3_c")


def main(names: list[str]) -> int:
    for name in names or DEFAULT:
        scn = load_scenario(ROOT / "config" / "scenarios" / f"{name}.yaml")
        t0 = time.perf_counter()
        res = FiveAxisEngine(scn).run(bag=False)
        wall = time.perf_counter() - t0
        ev = evaluate(scn, res.t, res.signals)
        p = scn.process.path
        w0, w1 = evaluation_window(p, float(res.t[-1]))
        cmd = commands(p)
        lo, hi = ev.theta.min(), ev.theta.max()
        revs = []
        for j, a in enumerate("xyzb"):
            th = reversal_angles(cmd.theta, cmd.q[:, j])
            revs.append(f"{a} " + "/".join(f"{np.degrees(v) % 360:.1f}" for v in th if lo <= v <= hi))
        print(f"{name}: {scn.duration:g} s simulated in {wall:.1f} s wall; evaluated {w0:g}-{w1:.2f} s "
              f"(one revolution from t_eval; the start ramp and the final stop left out)")
        print(f"  dL {ev.dL.min() * 1e6:+.2f} .. {ev.dL.max() * 1e6:+.2f} um, d_n {ev.d_n.min() * 1e6:+.2f} .. "
              f"{ev.d_n.max() * 1e6:+.2f} um; commanded reversals (deg): {'; '.join(revs)}")
        for label, prof in (("bottom", ev.marks.bottom), ("upper", ev.marks.upper)):
            bad = np.degrees(prof.psi[prof.disturbed]) % 360
            print(f"  {label}: {prof.psi.size} marks, {prof.n_disturbed} disturbed at (deg) {angle_clusters(bad)}")
        sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
