"""Benchmark: five-axis data sets (``mc-sim dataset --machine five_axis``) and the
feed-drive detectors on them.

1. Throughput: simulated machine-seconds per wall-second of
   ``mc_sim_bringup.dataset.generate(machine="five_axis")`` with bags (MCAP, the sensor
   model, labels; process-pool start-up included) on ``--workers`` processes, the bags'
   messages and size per simulated hour, and the wall time of reading one run's detector
   topics back (``mc_sim_diag.bagio.read_bag``).
2. The detectors and their baselines (``lost_motion``, ``lost_motion_threshold``,
   ``twin_asymmetry``, ``twin_torque_threshold``) scored on the set by ``mc-sim score``'s
   five-axis evaluation (:func:`mc_sim_diag.axis_scoring.evaluate`, on the signals the
   generator returns: the bags' numbers, checked against the bag on two runs, without the
   minutes of reading every bag back): per fault kind detected / runs, the median delay, axis and side named
   right, the magnitude at which 90 % are detected, and the false alarms per hour of healthy
   motion with the 95 % bound.

The set is kept in ``--out`` (default a temporary folder, removed at the end); give a new
folder for a throughput figure (an existing set with the same options is resumed, not
recomputed, and its wall time is not the generator's).

Run: ``.venv/bin/python benchmarks/bench_five_axis_dataset.py [--n 60] [--seed 1] [--workers 2]``.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

DETECTORS = ("lost_motion", "lost_motion_threshold", "twin_asymmetry", "twin_torque_threshold")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=60)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path)
    ap.add_argument("--config", type=Path, help="YAML with a five_axis_dataset section (default: the defaults)")
    args = ap.parse_args()
    from mc_sim_bringup.dataset import generate
    from mc_sim_bringup.dataset.kinds import dataset_kind
    from mc_sim_diag.bagio import read_bag
    from mc_sim_diag.scoring import score_dataset

    gen = dataset_kind("five_axis")
    cfg = gen.load_config(args.config)
    tmp = None
    out = args.out
    if out is None:
        tmp = tempfile.TemporaryDirectory(prefix="bench_five_axis_")
        out = Path(tmp.name) / "set"
    t0 = time.perf_counter()
    recs = generate(args.n, args.seed, out=out, workers=args.workers, cfg=cfg, machine="five_axis")
    wall = time.perf_counter() - t0
    sim = sum(r.spec.duration for r in recs)
    size = sum(p.stat().st_size for p in (out / "bags").rglob("*.mcap"))
    print(f"five-axis data set: {args.n} runs, {sim:.1f} simulated s ({sim / 3600:.3f} h) in {wall:.1f} s wall on "
          f"{args.workers} workers with bags: {sim / wall:.1f} machine-s per wall-s; bags {size / 1e6:.1f} MB "
          f"({size / 1e6 / (sim / 3600):.0f} MB per simulated hour)")
    longest = max(recs, key=lambda r: r.spec.duration)
    bag = out / "bags" / f"run_{longest.spec.index:04d}"
    t0 = time.perf_counter()
    data = read_bag(bag, topics=["nc/setpoints", "feed/x/joint_states", "feed/y/joint_states", "feed/z/joint_states"])
    n = len(data["feed_x.tau"])
    t_read = time.perf_counter() - t0
    print(f"reading the detector topics of run {longest.spec.index} ({longest.spec.duration:g} s, {n} ticks): "
          f"{t_read:.2f} s wall ({longest.spec.duration / t_read:.0f} machine-s per wall-s)")
    doc = json.loads((out / "labels.json").read_text())
    healthy = sum(r["duration"] for r in doc["runs"] if not r["broken"]) + sum(
        r["t_onset"] for r in doc["runs"] if r["broken"])
    print(f"healthy motion: {healthy:.1f} s ({healthy / 3600:.3f} h); faulty runs: "
          f"{sum(r['broken'] for r in doc['runs'])}")
    from mc_sim_diag import axis_scoring
    from mc_sim_diag.detector import MachineInfo, load_detector_class

    rows = {r["index"]: r for r in doc["runs"]}
    for det in DETECTORS:
        t0 = time.perf_counter()
        cls = load_detector_class(det)
        # the per-run evaluation of `mc-sim score` on the records the generator returned
        # (the bags hold the same numbers; checked on two runs against score_run of the bag)
        results = [axis_scoring.evaluate(cls.create(None, MachineInfo()), r.t, r.signals, axis_scoring.truth_of(
            rows[r.spec.index])) for r in recs]
        for r in recs[:2]:
            from_bag = axis_scoring.score_run(cls, None, out, rows[r.spec.index])
            assert from_bag.alarms == results[r.spec.index].alarms, (det, r.spec.index)
        rep = axis_scoring.build_report(results, det, cls.params_class(), {"path": str(out), "seed": args.seed})
        s = rep["summary"]
        print(f"\n{det}: {s['detected']}/{s['broken']} detected, axis right {s['axis_correct']}/{s['axis_named']}, "
              f"side right {s['side_correct']}/{s['side_named']}, false alarms {s['false_alarms']} in "
              f"{s['healthy_motion_h']:.3f} h = {s['false_alarms_per_h']:.2f} /h (95 % upper "
              f"{s['false_alarms_per_h_upper95']:.3g} /h); scored in {time.perf_counter() - t0:.1f} s")
        print("  fault | runs | detected | median delay s | axis right | side right | magnitude range | 90 % at")
        for k in rep["by_fault"]:
            d = k["delay_s"]["median"]
            m90 = k["magnitude_90"]
            print(f"  {k['fault']} | {k['runs']} | {k['detected']} | {'n/a' if d is None else f'{d:.2f}'} | "
                  f"{k['axis_correct']}/{k['axis_named']} | {k['side_correct']}/{k['side_named']} | "
                  f"{k['magnitude_range'][0]:.3g}-{k['magnitude_range'][1]:.3g} {k['unit']} | "
                  f"{'not reached' if m90 is None else format(m90, '.3g') + ' ' + k['unit'] + ' (' + str(k['magnitude_90_runs']) + ' runs)'}")
        roc = ", ".join(f"λ={x['lambda']:g}: TPR {x['tpr']:.2f} FPR {x['fpr']:.2f}" for x in rep["roc"]
                        if x["lambda"] in (0.5, 1.0, 2.0) and x["tpr"] is not None and x["fpr"] is not None)
        print(f"  ROC {roc}")
    if tmp is not None:
        tmp.cleanup()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
