"""Benchmark: tool-breakage detection on randomized MC5 milling runs.

Run with ``.venv/bin/python benchmarks/bench_detection.py`` (after ``make install``).
Generates ``--n`` runs (default 200; half healthy, half with a breakage of a random tooth
at a random time in the stationary cut) with :mod:`mc_sim_bringup.dataset` on ``--workers``
processes (default 2), runs :class:`mc_sim_diag.breakage.BreakageDetector` over each
run's 1 kHz measured signals (non-latching, so every alarm counts), and prints:

* detection rate; detections within one spindle revolution;
* detection delay in tooth passes and in spindle revolutions (median, max), counted
  in spindle angle from the onset ``t_onset``: the start of the first pass that the
  broken tooth misses completely (it enters its engagement arc); a tooth that breaks
  inside the arc also loses the rest of that pass, and a detection during that partial
  pass counts as delay 0 (listed separately). For information also from the breakage
  time itself (which includes up to one revolution until the tooth comes round);
* false alarms (alarms in healthy runs, and alarms before the breakage in broken runs)
  per hour of cutting (first contact to the end of the cut, or to the breakage);
* the conditions of every miss, late detection and false alarm; the tooth estimate.

Targets: every breakage detected within one revolution, median delay <= 2 tooth passes,
no false alarm. The default seed (2024) is not the development seed (12345) on which
the detector's [PROP] thresholds were tuned.
"""

from __future__ import annotations

import argparse
import math
import multiprocessing as mp
import sys
import time
from dataclasses import replace

import numpy as np

from mc_sim_diag.breakage import BreakageDetectorParams, detect
from mc_sim_bringup.dataset import DatasetConfig, RunRecord, generate, load_sensor_profile


def evaluate(rec: RunRecord, params: BreakageDetectorParams) -> dict:
    """Detector outcome of one run: events, detection, delays, false alarms, cut time."""
    sp = rec.spec
    events = detect(rec.t, rec.signals, sp.z, params)
    phi = rec.signals["spindle.phi_SH"]

    def angle(t: float) -> float:
        return float(np.interp(t, rec.t, phi))

    t_end_ok = sp.t_break if sp.broken else math.inf
    false = [e for e in events if e.t < t_end_ok]
    out = {"spec": sp, "events": events, "false": false, "detected": None}
    c0 = sp.t_first_contact if sp.t_first_contact is not None else sp.t_feed
    c1 = sp.t_cut_end if sp.t_cut_end is not None else sp.duration
    out["cut_s"] = max(0.0, min(c1, t_end_ok) - c0)
    if sp.broken:
        hits = [e for e in events if e.t >= sp.t_break]
        if hits:
            e = hits[0]
            raw = (angle(e.t) - angle(sp.t_onset)) / (2 * math.pi)
            rev_on = max(0.0, raw)
            rev_b = (angle(e.t) - angle(sp.t_break)) / (2 * math.pi)
            out["detected"] = {"event": e, "rev": rev_on, "passes": rev_on * sp.z, "rev_from_break": rev_b,
                               "passes_from_break": rev_b * sp.z, "tooth_ok": e.tooth == sp.tooth,
                               "partial": raw < 0}
    return out


def _eval_job(job):
    rec, params = job
    return evaluate(rec, params)


def conditions(sp) -> str:
    s = (f"run {sp.index:3d}: z={sp.z} n={sp.rpm:6.1f} rpm f_z={sp.fz_mm:.3f} mm a_p={sp.a_p_mm:.2f} mm "
         f"f_tooth={sp.tooth_freq:5.1f} Hz runout_max={max(sp.runout_um):4.1f} um noise x{sp.noise_scale:.2f}")
    if sp.change != "none":
        s += f" {sp.change} x{sp.change_factor:.3f} at {sp.t_change:.3f} s"
    if sp.exit:
        s += f" exit at {sp.t_exit:.3f} s"
    if sp.broken:
        s += f" | tooth {sp.tooth} breaks at {sp.t_break:.4f} s (onset {sp.t_onset:.4f} s)"
    return s


def report(results: list[dict], wall: dict) -> int:
    broken = [r for r in results if r["spec"].broken]
    healthy = [r for r in results if not r["spec"].broken]
    det = [r for r in broken if r["detected"] is not None]
    miss = [r for r in broken if r["detected"] is None]
    rev = np.array([r["detected"]["rev"] for r in det])
    pas = np.array([r["detected"]["passes"] for r in det])
    rev_b = np.array([r["detected"]["rev_from_break"] for r in det])
    pas_b = np.array([r["detected"]["passes_from_break"] for r in det])
    late = [r for r in det if r["detected"]["rev"] > 1.0]
    tooth_ok = sum(r["detected"]["tooth_ok"] for r in det)
    fa = [(r, e) for r in results for e in r["false"]]
    cut_h = sum(r["cut_s"] for r in results) / 3600.0
    fa_runs = {id(r) for r, _ in fa}

    def stat(a: np.ndarray) -> str:
        return f"{np.median(a):6.2f} | {a.max():6.2f}" if a.size else "   n/a |    n/a"

    n_b = len(broken)
    print(f"\nTool-breakage detection benchmark: {len(results)} runs ({len(healthy)} healthy, {n_b} broken)")
    print(f"generation {wall['gen']:.1f} s, detection {wall['det']:.1f} s on {wall['workers']} workers\n")
    print("| metric | value | target |")
    print("|---|---|---|")
    print(f"| detection rate | {len(det)}/{n_b} = {len(det) / max(n_b, 1):.1%} | 100 % |")
    print(f"| detected within 1 spindle revolution of the onset | {len(det) - len(late)}/{n_b} | all |")
    print(f"| delay, tooth passes from onset (median / max) | {stat(pas)} | median <= 2 |")
    print(f"| delay, revolutions from onset (median / max) | {stat(rev)} | max <= 1 |")
    print(f"| delay, tooth passes from breakage time (median / max) | {stat(pas_b)} | (info) |")
    print(f"| delay, revolutions from breakage time (median / max) | {stat(rev_b)} | (info) |")
    n_part = sum(r["detected"]["partial"] for r in det)
    print(f"| detected already in the partially missed pass (delay 0) | {n_part}/{len(det)} | (info) |")
    print(f"| estimated tooth correct | {tooth_ok}/{len(det)} | (info) |")
    print(f"| false alarms | {len(fa)} in {len(fa_runs)} runs | 0 |")
    print(f"| cutting time monitored | {cut_h * 3600:.1f} s = {cut_h:.4f} h | |")
    rate = len(fa) / cut_h if cut_h > 0 else math.nan
    bound = 3.0 / cut_h if cut_h > 0 else math.nan
    print(f"| false alarms per hour of cutting | {rate:.1f} /h (95 % upper bound {bound:.0f} /h) | 0 |")
    chans = {}
    for r in det:
        chans[r["detected"]["event"].channel] = chans.get(r["detected"]["event"].channel, 0) + 1
    print(f"| deciding channel | {', '.join(f'{k}: {v}' for k, v in sorted(chans.items()))} | (info) |")
    if miss:
        print("\nMisses:")
        for r in miss:
            print("  " + conditions(r["spec"]))
    if late:
        print("\nDetected later than one revolution after the onset:")
        for r in late:
            d = r["detected"]
            print(f"  {conditions(r['spec'])} -> {d['rev']:.2f} rev ({d['passes']:.1f} passes)")
    if fa:
        print("\nFalse alarms:")
        for r, e in fa:
            print(f"  {conditions(r['spec'])} -> alarm at {e.t:.4f} s, tooth {e.tooth}, {e.channel}, score {e.score:.2f}")
    wrong = [r for r in det if not r["detected"]["tooth_ok"]]
    if wrong:
        print("\nWrong tooth estimate (true -> estimated):")
        for r in wrong:
            sp = r["spec"]
            print(f"  run {sp.index:3d}: z={sp.z} tooth {sp.tooth} -> {r['detected']['event'].tooth}")
    ok = not miss and not late and not fa and (pas.size == 0 or np.median(pas) <= 2)
    print("\nall targets met" if ok else "\nTARGETS NOT MET")
    return 0 if ok else 1


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=200, help="runs (default 200)")
    ap.add_argument("--seed", type=int, default=2024, help="data-set seed (default 2024)")
    ap.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    ap.add_argument("--out", default=None, help="also keep the data set (labels, scenarios) in this directory")
    ap.add_argument("--stationary-s", type=float, default=1.0,
                    help="shortest stationary phase per run, s (default 1.0: more cutting time for the false-alarm "
                         "rate than the data-set default 0.25)")
    ap.add_argument("--profile", default="default", help="sensor profile of config/sensors.yaml (default "
                    "'default'; 'noise-free')")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    recs = generate(args.n, args.seed, out=args.out, bags=False, workers=args.workers, cfg=replace(DatasetConfig(), stationary_min_s=args.stationary_s),
                    sensors=load_sensor_profile(None, args.profile), progress=True)
    t1 = time.perf_counter()
    params = replace(BreakageDetectorParams(), latch=False)
    jobs = [(r, params) for r in recs]
    if args.workers > 1:
        with mp.get_context("spawn").Pool(args.workers) as pool:
            results = pool.map(_eval_job, jobs, chunksize=4)
    else:
        results = [_eval_job(j) for j in jobs]
    t2 = time.perf_counter()
    return report(results, {"gen": t1 - t0, "det": t2 - t1, "workers": args.workers})


if __name__ == "__main__":
    sys.exit(main())
