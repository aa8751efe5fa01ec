"""Benchmark: insert-fracture detection on a lathe data set of ``mc-sim dataset --machine lathe``,
scored with the evaluation of ``mc-sim score`` (spec part B).

Run with (after ``make install``)::

    .venv/bin/python benchmarks/bench_lathe_detection.py [--runs 40] [--seed 2025] [--workers 2] \
        [--long-fraction 0.45] [--long-s 120] [--out DIR] [--param k_J=0.124 ...]

(``--param`` changes a detector setting, e.g. to check the robustness to an inertia error.)

It is a call of the data-set generator and the scorer: :func:`mc_sim_bringup.dataset.generate`
with ``machine="lathe"`` draws and simulates the runs (the lathe's lockstep engine, bags with
the measured spindle current; the draws of :mod:`mc_sim_bringup.dataset.lathe`: speed
600-1400 rpm, depth 0.5-3 mm, feed 0.1-0.5 mm/rev, one depth, feed or speed change in three of
four runs, noise x0.5-2, every second run an insert fracture in the cut with force factor
1.15-1.6 or, in a tenth of them, 0), into ``--out`` (default: a temporary directory, removed)
or reusing a set made there before (the same command resumes it); then every run is scored
with :func:`mc_sim_diag.scoring.score_run` (``mc-sim score``'s, the
:class:`~mc_sim_diag.fracture.FractureDetector` not latched, so every alarm counts) on a
pool of ``--workers``. ``--long-fraction L`` makes that share of the healthy runs long passes
of ``--long-s`` seconds with a change every 2-8 s (at 400 runs, 0.45 gives about 90 long passes,
3 hours of healthy cutting).

Printed beside ``mc-sim score``'s summary: fractures inside a blind window of the detector
(within settle + 2 windows + learn time of the entry or a set-point change), detection outside
them, the force-factor estimate, the direction, the largest healthy score, the runs whose
drive cannot hold the programmed speed (voltage limit of the spec B.7 drive, "droop"), and
the conditions of every miss and false alarm.

Until commit bbaa49b this script simulated its runs in its own loop (``lathe_sim.py``, kept for
``src/mc_sim_diag/test/test_fracture.py``: an entry ramp, speeds up to 1500 rpm); the blocks of
docs/benchmarks.md printed by that version say so.
"""

from __future__ import annotations

import argparse
import math
import multiprocessing as mp
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from mc_sim_core.progress import progress


def spec_of(row: dict) -> dict:
    """The run in the terms of the report: conditions from its label row."""
    from mc_sim_bringup.dataset.lathe import parse_changes

    return {"index": row["index"], "rpm": row["rpm"], "d": row["d_mm"], "f": row["f_mm"],
            "noise": row["noise_scale"], "t_on": row["t_first_contact"], "t_off": row["t_cut_end"],
            "changes": parse_changes(row["changes"]), "long": bool(row["long"]),
            "fracture": (row["t_break"], row["force_factor"]) if row["broken"] else None}


def evaluate(job: tuple[str, dict, dict]):
    """Score one run of the set (``score_run``, the evaluation of ``mc-sim score``) and add
    the benchmark's extras in ``result.info``: the run's conditions, the scoring's CPU time,
    the speed droop (from the bag) and whether the fracture lies in a blind window."""
    from mc_sim_diag.bagio import read_bag
    from mc_sim_diag.detector import load_detector_class, params_from_mapping, without_latch
    from mc_sim_diag.scoring import bag_of, score_run

    root, row, overrides = job
    cls = load_detector_class("insert_fracture")
    params = without_latch(params_from_mapping(cls, overrides, "--param", "fracture_detector"))
    t0 = time.process_time()
    out = score_run(cls, params, Path(root), row, snr=False)
    sp = spec_of(row)
    info = {"spec": sp, "wall": time.process_time() - t0}
    data = read_bag(bag_of(Path(root), row), topics=["spindle/joint_states", "nc/setpoints"])
    t, w, w_set = data.t("spindle.omega_S"), data["spindle.omega_S"], data["nc.omega_M_set"] * 0.5
    m = (t >= sp["t_on"] + 0.2) & (t < sp["t_off"])
    info["droop"] = float(np.max((w_set[m] - w[m]) / w_set[m])) if m.any() else 0.0
    if sp["fracture"]:
        p = params
        marks = [(sp["t_on"], p.settle_load_s)]
        marks += [(t_ch, p.settle_speed_s if kind == "speed" else p.settle_load_s) for t_ch, kind, _ in sp["changes"]]
        info["blind"] = any(0.0 <= sp["fracture"][0] - tm < st + 2 * p.window_s + p.learn_min_s for tm, st in marks)
    out.info = info
    return out


def event(r):
    """The detector's own event (FractureEvent, step refined) of a detected run."""
    return r.events[r.detected["index"]]


def conditions(r) -> str:
    sp = r.info["spec"]
    s = (f"run {sp['index']:3d}: n={sp['rpm']:6.1f} rpm d={sp['d']:.2f} mm f={sp['f']:.3f} mm/rev "
         f"noise x{sp['noise']:.2f} cut {sp['t_on']:.3f}..{sp['t_off']:.3f} s")
    if len(sp["changes"]) > 1:
        s += f", {len(sp['changes'])} set-point changes (long healthy run)"
    elif sp["changes"]:
        t_ch, kind, new = sp["changes"][0]
        unit = {"depth": "mm", "feed": "mm/rev", "speed": "rpm"}[kind]
        s += f", {kind} -> {new:.3f} {unit} at {t_ch:.3f} s"
    if r.info["droop"] > 0.02:
        s += f", droop {r.info['droop']:.0%}"
    if sp["fracture"]:
        s += f" | fracture x{sp['fracture'][1]:.2f} at {sp['fracture'][0]:.3f} s"
        if r.info.get("blind"):
            s += " (in a blind window)"
    return s


def report(results: list, wall: tuple[float, float], workers: int) -> None:
    from mc_sim_diag.scoring import stats, summarize

    s = summarize(results)
    faulty = [r for r in results if r.truth.broken]
    det = [r for r in faulty if r.detected is not None]
    miss = [r for r in faulty if r.detected is None]
    fa = [(r, ev) for r in results for ev, a in zip(r.events, r.alarms)
          if a.t < (r.truth.t_fault if r.truth.broken else math.inf)]
    n_f = s["broken"]
    det_s = sum(r.info["wall"] for r in results)
    print(f"\nInsert-fracture detection benchmark (lathe, spec B): {s['runs']} runs "
          f"({s['healthy']} healthy, {n_f} with a fracture)")
    print(f"wall {wall[0] + wall[1]:.1f} s on {workers} workers (data set {wall[0]:.1f} s, scoring {wall[1]:.1f} s; "
          f"detection {det_s:.1f} s CPU)\n")
    print("| metric | value |")
    print("|---|---|")
    print(f"| detection rate | {s['detected']}/{n_f} = {s['detected'] / max(n_f, 1):.1%} |")
    n_blind = sum(bool(r.info.get("blind")) for r in faulty)
    n_blind_det = sum(bool(r.info.get("blind")) for r in det)
    print(f"| fractures inside a blind window (entry / set-point change) | {n_blind} ({n_blind_det} detected) |")
    out_blind = [r for r in det if not r.info.get("blind")]
    n_ob = sum(not r.info.get("blind") for r in faulty)
    print(f"| detection rate outside the blind windows | {len(out_blind)}/{n_ob} |")

    def stat(d: dict, fmt: str, scale: float = 1.0) -> str:
        return f"{d['median'] * scale:{fmt}} / {d['max'] * scale:{fmt}}" if d["median"] is not None else "n/a"

    print(f"| delay from the fracture, ms (median / max) | {stat(s['delay_from_fault_s'], '.1f', 1e3)} |")
    print(f"| delay, spindle revolutions (median / max) | {stat(s['delay_from_fault_rev'], '.3f')} |")
    ob = stats([r.detected["delay_from_fault_s"] for r in out_blind])
    print(f"| delay outside the blind windows, ms (median / max) | {stat(ob, '.1f', 1e3)} |")
    steps = [r for r in det if event(r).check == "step"]
    err = np.array([event(r).factor_est - r.info["spec"]["fracture"][1] for r in steps])
    if err.size:
        print(f"| force factor estimate error (step alarms; median abs / max abs) | "
              f"{np.median(np.abs(err)):.3f} / {np.abs(err).max():.3f} |")
    dirs_ok = sum((event(r).direction == "up") == (r.info["spec"]["fracture"][1] > 1) for r in det)
    print(f"| direction correct | {dirs_ok}/{len(det)} |")
    print(f"| deciding check | {', '.join(f'{k}: {v}' for k, v in s['deciding_channel'].items())} |")
    print(f"| false alarms | {s['false_alarms']} in {s['false_alarm_runs']} runs |")
    print(f"| cutting time monitored | {s['cutting_s']:.1f} s = {s['cutting_h']:.4f} h |")
    long = [r for r in results if r.info["spec"]["long"]]
    if long:
        print(f"| of which long healthy runs | {len(long)} runs, {sum(r.cut_s for r in long) / 3600.0:.4f} h, "
              f"{sum(len(r.info['spec']['changes']) for r in long)} set-point changes |")
    print(f"| false alarms per hour of cutting | {s['false_alarms_per_h']:.1f} /h (95 % upper bound "
          f"{s['false_alarms_per_h_upper95']:.3g} /h) |")
    top = max(results, key=lambda r: r.healthy_max if r.healthy_max == r.healthy_max else -1.0)
    print(f"| largest healthy score (alarm at 1) | {top.healthy_max:.2f} (run {top.truth.index}) |")
    n_droop = sum(r.info["droop"] > 0.02 for r in results)
    print(f"| runs with speed droop > 2 % (drive at its voltage limit) | {n_droop}/{len(results)} |")
    if miss:
        print("\nMisses:")
        for r in miss:
            print("  " + conditions(r))
    if fa:
        print("\nFalse alarms:")
        for r, e in fa:
            print(f"  {conditions(r)} -> alarm at {e.t:.3f} s ({e.check}, {e.direction}, step {e.step_A:+.3f} A, "
                  f"threshold {e.threshold_A:.3f} A, score {e.score:+.2f})")
    print("\nDetections:")
    for r in det:
        d = r.detected
        e = event(r)
        print(f"  {conditions(r)} -> {d['delay_from_fault_s'] * 1e3:5.1f} ms = {d['rev_from_fault']:.3f} rev, "
              f"{e.check} {e.direction}, factor est. {e.factor_est:.2f}")


def main(argv: list[str] | None = None) -> int:
    from mc_sim_bringup.dataset import generate
    from mc_sim_bringup.dataset.lathe import LatheDatasetConfig

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=40, help="runs (default 40; every second one with a fracture)")
    ap.add_argument("--seed", type=int, default=2025, help="master seed of the data set (default 2025)")
    ap.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    ap.add_argument("--long-fraction", type=float, default=0.0,
                    help="share of the healthy runs that are long passes (default 0)")
    ap.add_argument("--long-s", type=float, default=120.0, help="cut length of a long pass, s (default 120)")
    ap.add_argument("--out", type=Path, help="data set directory (default: a temporary one, removed at the end)")
    ap.add_argument("--param", action="append", default=[], metavar="KEY=VALUE",
                    help="detector setting other than the default (repeatable), e.g. settle_load_s=0.04")
    ap.add_argument("--quiet", action="store_true", help="no progress bar (none either when stderr is no terminal)")
    args = ap.parse_args(argv)
    overrides = {}
    for kv in args.param:
        k, _, v = kv.partition("=")
        overrides[k.strip()] = float(v)
    cfg = LatheDatasetConfig(long_fraction=args.long_fraction, long_cut_s=args.long_s)
    tmp = tempfile.TemporaryDirectory(prefix="bench_lathe_") if args.out is None else None
    root = Path(tmp.name) / "set" if tmp is not None else args.out
    try:
        t0 = time.perf_counter()
        generate(args.runs, args.seed, out=root, bags=True, workers=args.workers, cfg=cfg, machine="lathe",
                 progress=not args.quiet, keep_signals=False)
        t1 = time.perf_counter()
        import json

        rows = json.loads((root / "labels.json").read_text())["runs"]
        jobs = [(str(root), row, overrides) for row in sorted(rows, key=lambda r: -r["duration"])]
        bar = dict(total=len(jobs), desc="score", unit="run", quiet=args.quiet)
        if args.workers > 1:
            with mp.get_context("spawn").Pool(args.workers) as pool:
                results = list(progress(pool.imap_unordered(evaluate, jobs, chunksize=1), **bar))
        else:
            results = [evaluate(j) for j in progress(jobs, **bar)]
        wall = (t1 - t0, time.perf_counter() - t1)
    finally:
        if tmp is not None:
            tmp.cleanup()
    results.sort(key=lambda r: r.truth.index)
    if overrides:
        print("detector settings other than the default: " + ", ".join(f"{k} = {v:g}" for k, v in overrides.items()))
    report(results, wall, args.workers)
    return 0


if __name__ == "__main__":
    sys.exit(main())
