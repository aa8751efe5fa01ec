"""Benchmark: insert-fracture detection on randomized lathe runs (spec part B).

Run with (source trees first on the path, or after ``make install``)::

    PYTHONPATH=src/mc_sim_core:src/mc_sim_drives:src/mc_sim_process:src/mc_sim_diag \\
        .venv/bin/python benchmarks/bench_lathe_detection.py [--runs 40] [--seed 2025] [--workers 2] \
        [--param k_J=0.124 ...]

(``--param`` changes a detector setting, e.g. to check the robustness to an inertia error.)

Each run (closed loop of :mod:`lathe_sim`: drive at 20 us, turning process coupled per 1 ms,
spindle current measured at 1 kHz) draws, with a fixed seed:

* spindle speed 600 .. 1500 rpm (set at 0 s), depth of cut 0.5 .. 3 mm, feed 0.1 .. 0.5 mm/rev;
* entry at 1.0 .. 1.2 s (the actual depth ramps in over 0 .. 20 ms, a chamfer), cut length
  2.0 .. 2.5 s, exit, end 0.3 s later;
* one NC set-point change during the cut (depth, feed, speed or none, equally likely; new
  value drawn from the same range, at least 15 % away) at a random time at least 0.3 s from
  the entry and the exit;
* sensor noise 0.05 A rms times a scale 0.5 .. 2;
* half of the runs (a random half) with an insert fracture at a uniformly random time in the
  cut (entry .. exit - 50 ms; blind windows included), force factor uniform in [1.15, 1.6],
  or 0 (the tool stops cutting) for 10 % of the faulty runs.

``--healthy-hours H`` adds long healthy runs until their cutting time reaches ``H`` hours, so
that the false-alarm rate is bounded below 1 per hour (0 alarms in 3 h: 95 % upper bound
1.0 /h). Each long run is one continuous pass of ``--long-s`` seconds (default 120 s: a
600 mm shaft at 5 mm/s), entry and exit as above, with a set-point change (depth, feed or
speed, equally likely, drawn as above) every 2 .. 8 s: a stepped shaft roughed in one pass.
Their draws come from their own generator (seed ``seed + 1_000_003``), so the short runs of
a given ``--runs`` and ``--seed`` are the same with or without them.

The detector (:class:`mc_sim_diag.fracture.FractureDetector`, default settings, not latched
so every alarm counts) sees only the measured current, the encoder speed and the NC set
points. Printed: detection rate, delay (ms and spindle revolutions, from the fracture
time), false alarms (any alarm in a healthy run, alarms before the fracture in a faulty
one) per hour of cutting, the force-factor estimate, and the conditions of every miss and
false alarm. Runs in which the drive cannot hold the programmed speed (voltage limit of the
spec B.7 drive: above ~1250 rpm under load, or a heavy cut) are flagged "droop".
"""

from __future__ import annotations

import argparse
import math
import multiprocessing as mp
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import lathe_sim  # noqa: E402
from mc_sim_core.progress import progress  # noqa: E402

D_RANGE = (0.5, 3.0)
F_RANGE = (0.1, 0.5)
RPM_RANGE = (600.0, 1500.0)
#: NC program key of each kind of set-point change
KEY = {"depth": "d", "feed": "f", "speed": "rpm"}


def _other(rng: np.random.Generator, lo: float, hi: float, cur: float) -> float:
    while True:
        v = float(rng.uniform(lo, hi))
        if abs(v - cur) >= 0.15 * cur:
            return v


def make_specs(n: int, seed: int) -> list[dict]:
    rng = np.random.default_rng(seed)
    faulty = set(rng.permutation(n)[: n // 2].tolist())
    specs = []
    for i in range(n):
        rpm = float(rng.uniform(*RPM_RANGE))
        d = float(rng.uniform(*D_RANGE))
        f = float(rng.uniform(*F_RANGE))
        t_on = float(rng.uniform(1.0, 1.2))
        t_off = t_on + float(rng.uniform(2.0, 2.5))
        kind = ["depth", "feed", "speed", "none"][int(rng.integers(4))]
        t_ch = float(rng.uniform(t_on + 0.3, t_off - 0.3))
        new = {"depth": _other(rng, *D_RANGE, d), "feed": _other(rng, *F_RANGE, f),
               "speed": _other(rng, *RPM_RANGE, rpm), "none": math.nan}[kind]
        noise = float(rng.uniform(0.5, 2.0))
        ramp = float(rng.uniform(0.0, 0.02))
        frac = None
        if i in faulty:
            t_fr = float(rng.uniform(t_on, t_off - 0.05))
            factor = 0.0 if rng.random() < 0.1 else float(rng.uniform(1.15, 1.6))
            frac = (round(t_fr, 6), factor)
        changes = [] if kind == "none" else [(t_ch, kind, new)]
        specs.append({"index": i, "rpm": rpm, "d": d, "f": f, "t_on": t_on, "t_off": t_off,
                      "changes": changes, "noise": noise, "ramp": ramp,
                      "fracture": frac, "seed": seed * 1000 + i})
    return specs


#: seed offset of the long healthy runs' own generator
LONG_SEED_OFFSET = 1_000_003


def make_long_specs(hours: float, long_s: float, seed: int, first_index: int) -> list[dict]:
    """Long healthy runs (one pass of ``long_s`` s each with a set-point change every 2 .. 8 s)
    until their cutting time reaches ``hours``; indices from ``first_index``."""
    rng = np.random.default_rng(seed + LONG_SEED_OFFSET)
    n = math.ceil(hours * 3600.0 / long_s - 1e-9)
    ranges = {"depth": D_RANGE, "feed": F_RANGE, "speed": RPM_RANGE}
    specs = []
    for j in range(n):
        cur = {"rpm": float(rng.uniform(*RPM_RANGE)), "d": float(rng.uniform(*D_RANGE)),
               "f": float(rng.uniform(*F_RANGE))}
        start = dict(cur)
        t_on = float(rng.uniform(1.0, 1.2))
        t_off = t_on + long_s
        changes = []
        t = t_on + float(rng.uniform(2.0, 8.0))
        while t < t_off - 0.3:
            kind = ["depth", "feed", "speed"][int(rng.integers(3))]
            new = _other(rng, *ranges[kind], cur[KEY[kind]])
            cur[KEY[kind]] = new
            changes.append((t, kind, new))
            t += float(rng.uniform(2.0, 8.0))
        i = first_index + j
        specs.append({"index": i, "rpm": start["rpm"], "d": start["d"], "f": start["f"],
                      "t_on": t_on, "t_off": t_off,
                      "changes": changes, "noise": float(rng.uniform(0.5, 2.0)),
                      "ramp": float(rng.uniform(0.0, 0.02)), "fracture": None, "seed": seed * 1000 + i,
                      "long": True})
    return specs


def lathe_run(sp: dict) -> lathe_sim.LatheRun:
    ch = [(0.0, {"rpm": sp["rpm"], "f": sp["f"]}), (sp["t_on"], {"d": sp["d"]}), (sp["t_off"], {"d": 0.0})]
    for t_ch, kind, new in sp["changes"]:
        ch.append((t_ch, {KEY[kind]: new}))
    prog = lathe_sim.program(ch)
    # round the NC times to the 1 ms tick (the NC works on its interpolation clock)
    prog = tuple((round(b[0], 3), *b[1:]) for b in prog)
    return lathe_sim.LatheRun(prog, duration=round(sp["t_off"] + 0.3, 3), fracture=sp["fracture"],
                              noise_rms=0.05 * sp["noise"], seed=sp["seed"], entry_ramp_s=sp["ramp"])


def evaluate(job: tuple[dict, dict]):
    """Simulate one run and score the detector on it with :func:`mc_sim_diag.scoring.evaluate_run`
    (the evaluation of ``mc-sim score``); the benchmark's own extras (healthy score margin,
    speed droop, blind windows) go into ``result.info``."""
    from mc_sim_diag.fracture import FractureDetector, load_params
    from mc_sim_diag.scoring import RunTruth, evaluate_run

    sp, overrides = job
    t0 = time.perf_counter()
    res = lathe_sim.simulate(lathe_run(sp))
    t1 = time.perf_counter()
    params = replace(load_params({**overrides}), latch=False)
    det = FractureDetector(params, trace=True)
    t_on, t_off = round(sp["t_on"], 3), round(sp["t_off"], 3)
    frac = sp["fracture"]
    truth = RunTruth(index=sp["index"], broken=bool(frac), t_fault=frac[0] if frac else None,
                     t_onset=frac[0] if frac else None, tooth=None, z=1, t_cut_start=t_on, t_cut_end=t_off)
    out = evaluate_run(det, res["t"], res["signals"], truth)
    t2 = time.perf_counter()
    t = res["t"]
    sig = res["signals"]
    w = sig["spindle.omega_S"]
    t_end_ok = frac[0] if frac else math.inf
    info = {"spec": sp, "wall": (t1 - t0, t2 - t1)}
    # margin: largest |score| while healthy (alarm at 1), with its time
    healthy = [(abs(r["score"]), r["t"]) for r in det.trace if r["t"] < t_end_ok]
    info["max_score"] = max(healthy) if healthy else (0.0, math.nan)
    # speed droop: largest shortfall of the spindle speed below its set point in the cut
    w_set = sig["nc.omega_M_set"] * 0.5
    m = (t >= t_on + 0.2) & (t < t_off)
    info["droop"] = float(np.max((w_set[m] - w[m]) / w_set[m])) if m.any() else 0.0
    if frac:
        # blind windows: within settle + 2 windows + learn_min after the entry or a set-point change
        p = params
        marks = [(t_on, p.settle_load_s)]
        for t_ch, kind, _ in sp["changes"]:
            marks.append((round(t_ch, 3), p.settle_speed_s if kind == "speed" else p.settle_load_s))
        info["blind"] = any(0.0 <= frac[0] - tm < st + 2 * p.window_s + p.learn_min_s for tm, st in marks)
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


def report(results: list, wall: float, workers: int) -> None:
    from mc_sim_diag.scoring import stats, summarize

    s = summarize(results)
    faulty = [r for r in results if r.truth.broken]
    det = [r for r in faulty if r.detected is not None]
    miss = [r for r in faulty if r.detected is None]
    fa = [(r, ev) for r in results for ev, a in zip(r.events, r.alarms)
          if a.t < (r.truth.t_fault if r.truth.broken else math.inf)]
    n_f = s["broken"]
    sim_s = sum(r.info["wall"][0] for r in results)
    det_s = sum(r.info["wall"][1] for r in results)
    print(f"\nInsert-fracture detection benchmark (lathe, spec B): {s['runs']} runs "
          f"({s['healthy']} healthy, {n_f} with a fracture)")
    print(f"wall {wall:.1f} s on {workers} workers (simulation {sim_s:.1f} s, detection {det_s:.1f} s CPU)\n")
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
    long = [r for r in results if r.info["spec"].get("long")]
    if long:
        print(f"| of which long healthy runs | {len(long)} runs, {sum(r.cut_s for r in long) / 3600.0:.4f} h, "
              f"{sum(len(r.info['spec']['changes']) for r in long)} set-point changes |")
    print(f"| false alarms per hour of cutting | {s['false_alarms_per_h']:.1f} /h (95 % upper bound "
          f"{s['false_alarms_per_h_upper95']:.3g} /h) |")
    top = max(results, key=lambda r: r.info["max_score"][0])
    print(f"| largest healthy score (alarm at 1) | {top.info['max_score'][0]:.2f} (run {top.truth.index}, "
          f"t = {top.info['max_score'][1]:.3f} s) |")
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
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=40, help="runs (default 40)")
    ap.add_argument("--seed", type=int, default=2025, help="seed (default 2025)")
    ap.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    ap.add_argument("--healthy-hours", type=float, default=0.0,
                    help="add long healthy runs until their cutting time reaches this many hours (default 0)")
    ap.add_argument("--long-s", type=float, default=120.0, help="cut length of a long healthy run, s (default 120)")
    ap.add_argument("--param", action="append", default=[], metavar="KEY=VALUE",
                    help="detector setting other than the default (repeatable), e.g. settle_load_s=0.04")
    ap.add_argument("--quiet", action="store_true", help="no progress bar (none either when stderr is no terminal)")
    args = ap.parse_args(argv)
    overrides = {}
    for kv in args.param:
        k, _, v = kv.partition("=")
        overrides[k.strip()] = float(v)
    if args.healthy_hours < 0 or args.long_s < 5.0:
        ap.error("--healthy-hours must be >= 0 and --long-s >= 5")
    specs = make_specs(args.runs, args.seed)
    if args.healthy_hours > 0:
        specs += make_long_specs(args.healthy_hours, args.long_s, args.seed, len(specs))
    # the long runs first, so that the pool ends on short ones
    specs = [(s, overrides) for s in sorted(specs, key=lambda s: not s.get("long", False))]
    t0 = time.perf_counter()
    bar = dict(total=len(specs), desc="lathe runs", unit="run", quiet=args.quiet)
    if args.workers > 1:
        with mp.get_context("spawn").Pool(args.workers) as pool:
            results = list(progress(pool.imap(evaluate, specs, chunksize=1), **bar))
    else:
        results = [evaluate(s) for s in progress(specs, **bar)]
    results.sort(key=lambda r: r.truth.index)
    if overrides:
        print("detector settings other than the default: " + ", ".join(f"{k} = {v:g}" for k, v in overrides.items()))
    report(results, time.perf_counter() - t0, args.workers)
    return 0


if __name__ == "__main__":
    sys.exit(main())
