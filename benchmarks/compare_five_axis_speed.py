"""The five-axis engine's step loop at two commits, side by side in one run.

    git worktree add /tmp/mc-sim-before <commit>
    .venv/bin/python benchmarks/compare_five_axis_speed.py /tmp/mc-sim-before [--repeat 5] [--rounds 2]

Each tree's packages are imported from its own ``src/`` (``PYTHONPATH``, one subprocess per
measurement, the rounds alternating between the trees so that a load change on the shared
machine hits both), its own ``config/`` gives S1. Printed per tree and round: the best of
``--repeat`` whole S1 runs of the compiled engine (``--engine direct``, 35 s simulated,
start ramp and final stop included), the step loop's wall time (``RunResult.wall_s``) and
its real-time factor. The first run of a tree also compiles its kernels (numba cache).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("mc_sim_core", "mc_sim_drives", "mc_sim_process", "mc_sim_diag", "mc_sim_bringup")
CHILD = """
import sys
from pathlib import Path
from mc_sim_bringup.engines.five_axis import FiveAxisEngine
from mc_sim_bringup.scenario import load_scenario
scn = load_scenario(Path(sys.argv[1]) / "config" / "scenarios" / "five_axis_s1.yaml")
best = min(FiveAxisEngine(scn, compiled=True).run(bag=False).wall_s for _ in range(int(sys.argv[2])))
print(f"{best:.4f} {scn.duration:g}")
"""


def measure(tree: Path, repeat: int) -> tuple[float, float]:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(str(tree / "src" / p) for p in PACKAGES))
    out = subprocess.run([sys.executable, "-c", CHILD, str(tree), str(repeat)], env=env, capture_output=True,
                         text=True, check=True)
    best, duration = out.stdout.split()
    return float(best), float(duration)


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("before", type=Path, help="a checkout (git worktree) of the commit to compare with")
    ap.add_argument("--repeat", type=int, default=5, help="best of this many whole runs per measurement")
    ap.add_argument("--rounds", type=int, default=2, help="alternating rounds over both trees")
    args = ap.parse_args(argv)
    trees = {"before": args.before.resolve(), "this tree": ROOT}
    print(f"five_axis_s1, compiled engine, step loop of the whole run, best of {args.repeat}; rounds alternate")
    for r in range(args.rounds):
        for label, tree in trees.items():
            best, duration = measure(tree, args.repeat)
            print(f"  round {r + 1} {label:9s} ({tree}): {best:.3f} s for {duration:g} s = {duration / best:6.1f}x real time")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
