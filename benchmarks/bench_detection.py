"""Benchmark: tool-breakage detection on randomized MC5 milling runs, with hours of healthy cutting.

Run with ``.venv/bin/python benchmarks/bench_detection.py --breakages 200 --healthy-hours 3``
(after ``make install``). Draws runs with :mod:`mc_sim_bringup.dataset` (seed ``--seed``,
default 2024, not the development seed 12345 on which the detector's [PROP] settings were
tuned): ``--breakages`` broken runs (a random tooth at a random time in the stationary cut)
beside healthy runs, a share of which are the generator's long passes (``long_fraction``,
``long_cut_s``, bounded by ``travel_max_mm``): the smallest long_fraction whose drawn passes
hold ``--healthy-hours`` of cutting. Each run is simulated on ``--workers`` processes and
streamed through the detectors (non-latching, so every alarm counts) by
:func:`mc_sim_diag.scoring.evaluate_run`, the evaluation of ``mc-sim score``; the SNR of a
breakage is :func:`mc_sim_diag.scoring.snr_of_breakage` on the run's arrays (the lost tooth's
mean torque from the simulation's ground truth, no bag written). ``--compare REV`` also runs
the ``BreakageDetector`` of git revision REV (e.g. ``83eefc0``, the detector before the
robust one) on the same runs, side by side.

Prints, per detector: detection within one revolution, delays, tooth named, false alarms
per hour of cutting with the 95 % upper bound; the exposure (cutting hours, long-pass hours,
set-point changes); breakdowns by a_p, spindle speed, noise, radius, material, feed start in
the run-up and z; the SNR curve; every miss, late detection, false alarm and wrong tooth with
its conditions and SNR.
"""

from __future__ import annotations

import argparse
import math
import multiprocessing as mp
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from mc_sim_core.progress import progress
from mc_sim_diag.detector import load_detector_class
from mc_sim_diag.scoring import breakdown, evaluate_run, snr_curve, snr_of_breakage, summarize, truth_from_labels
from mc_sim_bringup.dataset import DatasetConfig, base_info, default_base, draw_run, labels_row, \
    load_sensor_profile, prepare_dir, write_scenario

ROOT = Path(__file__).resolve().parents[1]
MODULE = "src/mc_sim_diag/mc_sim_diag/breakage.py"


# ---------------------------------------------------------------------------------------
# the runs
# ---------------------------------------------------------------------------------------
def cut_estimate_s(sp) -> float:
    """Cutting time of a drawn run before its simulation, s: from the feed start plus the entry
    gap to the exit (else the end), cut short at the breakage."""
    start = sp.t_feed + (-sp.x_A0_mm - sp.radius_mm) / sp.v_mm_s
    end = sp.t_exit if sp.exit else sp.duration
    if sp.broken:
        end = sp.t_break
    return max(0.0, end - start)


def plan(breakages: int, hours: float, seed: int, cfg: DatasetConfig, info: dict) -> tuple[DatasetConfig, list]:
    """Half the runs broken; the smallest long_fraction (steps of 0.01, bisection: the drawn
    cutting time grows with it) whose drawn runs hold ``hours`` of cutting; more runs if even
    long_fraction 1 is not enough."""
    n = 2 * breakages

    def draw(c: DatasetConfig) -> tuple[float, list]:
        specs = [draw_run(c, seed, i, info) for i in range(n)]
        return sum(cut_estimate_s(s) for s in specs) / 3600.0, specs

    while True:
        c = replace(cfg, broken_fraction=breakages / n)
        h1, specs = draw(replace(c, long_fraction=1.0))
        if h1 >= hours:
            lo, hi = 0, 100  # in hundredths; hi always enough
            h0, specs0 = draw(replace(c, long_fraction=0.0))
            if h0 >= hours:
                return replace(c, long_fraction=0.0), specs0
            best = specs
            while hi - lo > 1:
                mid = (lo + hi) // 2
                h, sp = draw(replace(c, long_fraction=mid / 100))
                if h >= hours:
                    hi, best = mid, sp
                else:
                    lo = mid
            return replace(c, long_fraction=hi / 100), best
        n = int(n * 1.5)


_W: SimpleNamespace | None = None


def _init(state: dict) -> None:
    global _W
    _W = SimpleNamespace(**state)
    _W.detectors = {}
    for name, (spec, overrides) in state["detectors"].items():
        cls = load_detector_class(spec, "bench_detection", "--compare")
        _W.detectors[name] = (cls, replace(cls.params_class(), **overrides))


def _job(job: tuple) -> tuple:
    """Simulate one run (the signals the detectors and the SNR need kept), evaluate every detector."""
    from mc_sim_bringup.dataset import running

    sp, path = job
    w = _W
    extra = ("spindle.M_M",) + tuple(f"truth.F_c_{i + 1}" for i in range(sp.z))
    rec = running.simulate(sp, Path(path), w.cfg, w.sensors, extra_signals=extra)  # the SNR's ground truth
    row = labels_row(rec.spec)
    snr = None
    if rec.spec.broken:
        sens = w.sensors["spindle.I_A"]
        sig = rec.signals
        F_c = np.stack([sig[f"truth.F_c_{i + 1}"] for i in range(sp.z)], axis=1)
        snr = snr_of_breakage(row, rec.t, F_c, rec.t, sig["spindle.I_A"], sig["spindle.M_M"], w.ratio,
                              sens.noise_rms * rec.spec.noise_scale, sens.lsb, w.cfg.sample_rate)
    truth = truth_from_labels(row, snr)
    out = {}
    for name, (cls, params) in w.detectors.items():
        res = evaluate_run(cls(params, sp.z, w.ratio), rec.t, rec.signals, truth)
        res.events = []  # not needed, keeps the result small
        out[name] = res
    return rec.spec, out


# ---------------------------------------------------------------------------------------
# printing
# ---------------------------------------------------------------------------------------
def conditions(sp, snr: float | None = None) -> str:
    s = (f"run {sp.index:3d}: z={sp.z} n={sp.rpm:6.1f} rpm f_z={sp.fz_mm:.3f} mm a_p={sp.a_p_mm:.2f} mm "
         f"r={sp.radius_mm:4.1f} mm {sp.material} f_tooth={sp.tooth_freq:5.1f} Hz runout_max={max(sp.runout_um):4.1f} "
         f"um noise x{sp.noise_scale:.2f}")
    if sp.feed_in_runup:
        s += " feed in run-up"
    if sp.long:
        s += " long pass"
    if sp.change != "none":
        s += f" {sp.change} x{sp.change_factor:.3f} at {sp.t_change:.3f} s"
    if sp.exit:
        s += f" exit at {sp.t_exit:.3f} s"
    if sp.broken:
        s += f" | tooth {sp.tooth} breaks at {sp.t_break:.4f} s (onset {sp.t_onset:.4f} s)"
    if snr is not None:
        s += f" SNR {20 * math.log10(snr):.1f} dB" if snr > 0 else " SNR n/a"
    return s


def exposure(specs: list, results: list) -> None:
    cut_h = sum(r.cut_s for r in results) / 3600.0
    long_h = sum(r.cut_s for sp, r in zip(specs, results) if sp.long) / 3600.0
    healthy_h = sum(r.cut_s for sp, r in zip(specs, results) if not sp.broken) / 3600.0
    ch = {k: sum(1 for sp in specs if sp.change == k) for k in ("speed", "feed")}
    print(f"runs: {len(specs)} ({sum(sp.broken for sp in specs)} broken, {sum(not sp.broken for sp in specs)} healthy, "
          f"{sum(sp.long for sp in specs)} of them long passes); feed start in the spindle run-up: "
          f"{sum(bool(sp.feed_in_runup) for sp in specs)} runs")
    print(f"cutting monitored: {cut_h:.3f} h (healthy runs {healthy_h:.3f} h, long passes {long_h:.3f} h); "
          f"set-point changes: {ch['speed'] + ch['feed']} ({ch['speed']} spindle speed, {ch['feed']} feed)")


def report(name: str, specs: list, results: list) -> None:
    s = summarize(results)
    by_i = {sp.index: sp for sp in specs}
    broken = [r for r in results if r.truth.broken]
    det = [r for r in broken if r.detected is not None]
    miss = [r for r in broken if r.detected is None]
    late = [r for r in det if not r.within_1_rev]
    fa = [(r, e) for r in results for e in r.false]

    def stat(key: str) -> str:
        d = s[key]
        return f"{d['median']:.2f} / {d['p95']:.2f} / {d['max']:.2f}" if d["median"] is not None else "n/a"

    n_b = s["broken"]
    print(f"\n### {name}\n")
    print("| metric | value | target |")
    print("|---|---|---|")
    print(f"| detected within 1 spindle revolution of the onset | {s['detected_within_1_rev']}/{n_b} | all |")
    print(f"| detected at all | {s['detected']}/{n_b} | |")
    print(f"| delay, tooth passes from onset (median / p95 / max) | {stat('delay_passes')} | median <= 2 |")
    print(f"| delay, revolutions from onset (median / p95 / max) | {stat('delay_rev')} | max <= 1 |")
    print(f"| delay, s from onset (median / p95 / max) | {stat('delay_s')} | |")
    print(f"| detected already in the partially missed pass (delay 0) | {s['partial']}/{s['detected']} | (info) |")
    print(f"| tooth named right | {s['tooth_correct']}/{s['tooth_named']} | all |")
    print(f"| false alarms | {s['false_alarms']} in {s['false_alarm_runs']} runs | 0 |")
    print(f"| cutting time monitored | {s['cutting_h']:.3f} h | >= 3 h |")
    print(f"| false alarms per hour of cutting | {s['false_alarms_per_h']:.2f} /h (95 % upper bound "
          f"{s['false_alarms_per_h_upper95']:.2f} /h) | < 1 /h |")
    print(f"| deciding channel | {', '.join(f'{k}: {v}' for k, v in s['deciding_channel'].items())} | (info) |")
    edges = {"a_p_mm": [0.3, 0.8, 1.5, 3.0], "rpm": [400, 900, 1400, 1900, 2400],
             "noise_scale": [0.0, 0.5, 1.0, 1.5, 2.0], "radius_mm": [16, 24, 32, 40]}
    for key in ("a_p_mm", "rpm", "noise_scale", "radius_mm", "material", "feed_in_runup", "z", "change"):
        rows = breakdown(results, key, edges.get(key))
        print(f"\nby {key}: " + "; ".join(f"{g['group']}: {g['detected_within_1_rev']}/{g['broken']} within 1 rev, "
                                          f"tooth {g['tooth_correct']}/{g['tooth_named']}, FA {g['false_alarms']} in "
                                          f"{g['cutting_h']:.2f} h" for g in rows))
    print("\nSNR curve (detected within 1 revolution / breakages per SNR bin of the lost tooth's current step): "
          + "; ".join(f"{b['snr_db']} dB: {b['detected_within_1_rev']}/{b['runs']}" for b in snr_curve(results)))
    if miss:
        print("\nMisses:")
        for r in miss:
            print("  " + conditions(by_i[r.truth.index], r.truth.snr) + f" (max score in the window "
                  f"{r.window_max:.2f})")
    if late:
        print("\nDetected later than one revolution after the onset:")
        for r in late:
            d = r.detected
            print(f"  {conditions(by_i[r.truth.index], r.truth.snr)} -> {d['rev']:.2f} rev ({d['passes']:.1f} passes)")
    if fa:
        print("\nFalse alarms:")
        for r, e in fa:
            print(f"  {conditions(by_i[r.truth.index])} -> alarm at {e.t:.4f} s, tooth {e.tooth}, {e.channel}, "
                  f"score {e.score:.2f}")
    wrong = [r for r in det if r.detected["tooth_ok"] is False]
    if wrong:
        print("\nWrong tooth (true -> named):")
        for r in wrong:
            sp = by_i[r.truth.index]
            print(f"  run {sp.index:3d}: z={sp.z} n={sp.rpm:.0f} rpm r={sp.radius_mm:.1f} mm tooth {sp.tooth} -> "
                  f"{r.detected['alarm'].tooth}")


def source_of(rev: str, tmp: Path) -> str:
    """The breakage module of git revision ``rev`` written to a file in ``tmp``."""
    text = subprocess.run(["git", "-C", str(ROOT), "show", f"{rev}:{MODULE}"], check=True, capture_output=True,
                          text=True).stdout
    path = tmp / f"breakage_{rev}.py"
    path.write_text(text)
    return str(path)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--breakages", type=int, default=200, help="broken runs (default 200)")
    ap.add_argument("--healthy-hours", type=float, default=3.0,
                    help="hours of cutting to observe (long healthy passes make them up; default 3)")
    ap.add_argument("--seed", type=int, default=2024, help="data-set seed (default 2024)")
    ap.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    ap.add_argument("--compare", default=None, metavar="REV",
                    help="also run the BreakageDetector of this git revision (e.g. 83eefc0) on the same runs")
    ap.add_argument("--profile", default="default", help="sensor profile of config/sensors.yaml (default 'default')")
    ap.add_argument("--quiet", action="store_true", help="no progress bar (none either when stderr is no terminal)")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    base = default_base()
    info = base_info(base)
    cfg, specs = plan(args.breakages, args.healthy_hours, args.seed, DatasetConfig(), info)
    sensors = load_sensor_profile(None, args.profile)
    ratio = float(info["ratio"])  # i_B i_G of the base scenario's main drive
    with tempfile.TemporaryDirectory(prefix="bench_detection_") as tmp:
        tmp = Path(tmp)
        detectors = {"BreakageDetector (this tree)": ("tooth_breakage", {"latch": False})}
        if args.compare:
            detectors[f"BreakageDetector of {args.compare}"] = (f"{source_of(args.compare, tmp)}:BreakageDetector",
                                                                {"latch": False})
        scen_dir = prepare_dir(tmp, base)
        jobs = [(sp, str(write_scenario(sp, base, cfg, scen_dir))) for sp in specs]
        jobs.sort(key=lambda j: -j[0].duration)  # longest first
        print(f"seed {args.seed}: {len(specs)} runs, broken_fraction {cfg.broken_fraction:.3f}, long_fraction "
              f"{cfg.long_fraction:.2f} (estimated cutting {sum(cut_estimate_s(s) for s in specs) / 3600:.3f} h, "
              f"{sum(s.duration for s in specs) / 3600:.3f} h simulated)", flush=True)
        state = {"cfg": cfg, "sensors": sensors, "ratio": ratio, "detectors": detectors}
        done: dict[int, tuple] = {}
        bar = dict(total=round(sum(s.duration for s in specs), 1), desc="simulate + detect", unit=" sim-s",
                   quiet=args.quiet)
        with progress(**bar) as pb:
            if args.workers > 1:
                with ProcessPoolExecutor(args.workers, mp_context=mp.get_context("spawn"), initializer=_init,
                                         initargs=(state,)) as pool:
                    futs = [pool.submit(_job, j) for j in jobs]
                    for f in as_completed(futs):
                        sp, res = f.result()
                        done[sp.index] = (sp, res)
                        pb.update(sp.duration)
            else:
                _init(state)
                for j in jobs:
                    sp, res = _job(j)
                    done[sp.index] = (sp, res)
                    pb.update(sp.duration)
    wall = time.perf_counter() - t0
    specs = [done[i][0] for i in sorted(done)]
    print(f"\nTool-breakage detection benchmark, seed {args.seed}: {wall:.0f} s wall on {args.workers} workers\n")
    names = list(detectors)
    exposure(specs, [done[i][1][names[0]] for i in sorted(done)])
    for name in names:
        report(name, specs, [done[i][1][name] for i in sorted(done)])
    if len(names) > 1:
        a, b = ([summarize([done[i][1][n] for i in sorted(done)]) for n in names])
        print(f"\nside by side ({names[0]} | {names[1]}): within 1 rev {a['detected_within_1_rev']} | "
              f"{b['detected_within_1_rev']} of {a['broken']}; tooth right {a['tooth_correct']}/{a['tooth_named']} | "
              f"{b['tooth_correct']}/{b['tooth_named']}; false alarms {a['false_alarms']} | {b['false_alarms']} in "
              f"{a['cutting_h']:.3f} h")
    return 0


if __name__ == "__main__":
    sys.exit(main())
