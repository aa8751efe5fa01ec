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
import multiprocessing as mp
import sys
import time
from dataclasses import replace


from mc_sim_diag.breakage import BreakageDetector, BreakageDetectorParams
from mc_sim_diag.scoring import evaluate_run, summarize, truth_from_labels
from mc_sim_bringup.dataset import DatasetConfig, RunRecord, generate, labels_row, load_sensor_profile
from mc_sim_core.progress import progress


def evaluate(rec: RunRecord, params: BreakageDetectorParams):
    """Detector outcome of one run (:func:`mc_sim_diag.scoring.evaluate_run`, the evaluation
    of ``mc-sim score``): alarms, detection and delays, false alarms, cut time."""
    sp = rec.spec
    res = evaluate_run(BreakageDetector(params, sp.z, 1.5), rec.t, rec.signals, truth_from_labels(labels_row(sp)))
    res.info = sp
    return res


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


def report(results: list, wall: dict) -> int:
    s = summarize(results)
    broken = [r for r in results if r.truth.broken]
    det = [r for r in broken if r.detected is not None]
    miss = [r for r in broken if r.detected is None]
    late = [r for r in det if not r.within_1_rev]
    fa = [(r, e) for r in results for e in r.false]

    def stat(key: str) -> str:
        d = s[key]
        return f"{d['median']:6.2f} | {d['max']:6.2f}" if d["median"] is not None else "   n/a |    n/a"

    n_b = s["broken"]
    print(f"\nTool-breakage detection benchmark: {s['runs']} runs ({s['healthy']} healthy, {n_b} broken)")
    print(f"generation {wall['gen']:.1f} s, detection {wall['det']:.1f} s on {wall['workers']} workers\n")
    print("| metric | value | target |")
    print("|---|---|---|")
    print(f"| detection rate | {s['detected']}/{n_b} = {s['detected'] / max(n_b, 1):.1%} | 100 % |")
    print(f"| detected within 1 spindle revolution of the onset | {s['detected_within_1_rev']}/{n_b} | all |")
    print(f"| delay, tooth passes from onset (median / max) | {stat('delay_passes')} | median <= 2 |")
    print(f"| delay, revolutions from onset (median / max) | {stat('delay_rev')} | max <= 1 |")
    print(f"| delay, tooth passes from breakage time (median / max) | {stat('delay_from_fault_passes')} | (info) |")
    print(f"| delay, revolutions from breakage time (median / max) | {stat('delay_from_fault_rev')} | (info) |")
    print(f"| detected already in the partially missed pass (delay 0) | {s['partial']}/{s['detected']} | (info) |")
    print(f"| estimated tooth correct | {s['tooth_correct']}/{s['detected']} | (info) |")
    print(f"| false alarms | {s['false_alarms']} in {s['false_alarm_runs']} runs | 0 |")
    cut_h = s["cutting_h"]
    print(f"| cutting time monitored | {s['cutting_s']:.1f} s = {cut_h:.4f} h | |")
    print(f"| false alarms per hour of cutting | {s['false_alarms_per_h']:.1f} /h (95 % upper bound "
          f"{s['false_alarms_per_h_upper95']:.0f} /h) | 0 |")
    print(f"| deciding channel | {', '.join(f'{k}: {v}' for k, v in s['deciding_channel'].items())} | (info) |")
    if miss:
        print("\nMisses:")
        for r in miss:
            print("  " + conditions(r.info))
    if late:
        print("\nDetected later than one revolution after the onset:")
        for r in late:
            d = r.detected
            print(f"  {conditions(r.info)} -> {d['rev']:.2f} rev ({d['passes']:.1f} passes)")
    if fa:
        print("\nFalse alarms:")
        for r, e in fa:
            print(f"  {conditions(r.info)} -> alarm at {e.t:.4f} s, tooth {e.tooth}, {e.channel}, score {e.score:.2f}")
    wrong = [r for r in det if not r.detected["tooth_ok"]]
    if wrong:
        print("\nWrong tooth estimate (true -> estimated):")
        for r in wrong:
            sp = r.info
            print(f"  run {sp.index:3d}: z={sp.z} tooth {sp.tooth} -> {r.detected['alarm'].tooth}")
    ok = not miss and not late and not fa and (not det or s["delay_passes"]["median"] <= 2)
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
    ap.add_argument("--quiet", action="store_true", help="no progress bars (none either when stderr is no terminal)")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    recs = generate(args.n, args.seed, out=args.out, bags=False, workers=args.workers, cfg=replace(DatasetConfig(), stationary_min_s=args.stationary_s),
                    sensors=load_sensor_profile(None, args.profile), progress=not args.quiet,
                    resume=False)  # the detection needs every run's signals
    t1 = time.perf_counter()
    params = replace(BreakageDetectorParams(), latch=False)
    jobs = [(r, params) for r in recs]
    bar = dict(total=len(jobs), desc="detection", unit="run", quiet=args.quiet)
    if args.workers > 1:
        with mp.get_context("spawn").Pool(args.workers) as pool:
            results = list(progress(pool.imap(_eval_job, jobs, chunksize=4), **bar))
    else:
        results = [_eval_job(j) for j in progress(jobs, **bar)]
    t2 = time.perf_counter()
    return report(results, {"gen": t1 - t0, "det": t2 - t1, "workers": args.workers})


if __name__ == "__main__":
    sys.exit(main())
