"""``mc-sim dataset``: the command-line front end of the generator."""

from __future__ import annotations

import argparse
import signal
import sys
from dataclasses import fields, replace
from pathlib import Path
from typing import Any

from mc_sim_core.errors import ConfigError
from mc_sim_core.params import check_value
from mc_sim_bringup.dataset.config import DatasetConfig, load_sensor_profile
from mc_sim_bringup.dataset.running import generate


def add_arguments(ap: argparse.ArgumentParser) -> None:
    """The options of ``mc-sim dataset`` / ``python -m mc_sim_bringup.dataset``."""
    ap.add_argument("--machine", default="mc5", help="machine kind whose generator draws the runs: mc5 (milling, "
                    "tool breakage; the default), lathe (turning, insert fracture) or five_axis (feed-drive axis "
                    "faults); any registered kind with a data-set generator")
    ap.add_argument("--n", type=int, default=20, help="number of runs (default 20; half healthy, half broken)")
    ap.add_argument("--seed", type=int, default=0, help="master seed (default 0)")
    ap.add_argument("--out", type=Path, default=Path("runs/dataset"), help="output directory (default runs/dataset)")
    ap.add_argument("--no-bags", action="store_true", help="labels and scenario files only, no rosbag2 bags")
    ap.add_argument("--workers", type=int, default=2, help="worker processes of the local pool (default 2; "
                    "not used with --scheduler)")
    ap.add_argument("--scheduler", metavar="tcp://HOST:PORT|local:N",
                    help="run on Dask distributed, one task per run: a running scheduler, or a LocalCluster of N "
                    "worker processes on loopback; --out must be shared by every worker (same absolute path)")
    ap.add_argument("--config", type=Path, help="YAML with the generator's section: 'dataset:' (mc5, e.g. "
                    "config/diagnosis.yaml), 'lathe_dataset:' (lathe) or 'five_axis_dataset:' (five_axis)")
    ap.add_argument("--base", type=Path, help="base scenario (default config/scenarios/example2.yaml; lathe: "
                    "lathe_b8.yaml; five_axis: five_axis_s1_matched.yaml)")
    ap.add_argument("--sensors", type=Path, help="sensor file (default config/sensors.yaml)")
    ap.add_argument("--profile", help="sensor profile in the sensor file (default: 'default', lathe: 'lathe', "
                    "five_axis: 'five_axis'; 'noise-free' for none)")
    ap.add_argument("--overwrite", action="store_true", help="start over: forget the runs in --out (also one made "
                    "with other options) and replace their bags; without it the same command resumes an "
                    "interrupted data set, skipping its complete runs")
    ap.add_argument("--quiet", action="store_true", help="no progress bar (there is none when stderr is not a "
                    "terminal)")
    ap.add_argument("--test-fraction", type=float, help="share of the runs in the test split, in [0, 1] "
                    "(default: the config's test_fraction, 0.2); the split does not change the runs")
    ap.add_argument("--compression", metavar="{none,zstd,lz4}",
                    help="MCAP chunk compression of the bags (default: the base scenario's output.compression, none)")


def cmd_dataset(args: argparse.Namespace) -> int:
    """Run the generator from parsed arguments; prints a one-line summary per run."""
    if args.n < 1:
        raise ConfigError("--n", "", f"{args.n} runs: expected a whole number >= 1")
    if args.workers < 1:
        raise ConfigError("--workers", "", f"{args.workers}: expected a whole number >= 1")
    from mc_sim_bringup.dataset.kinds import dataset_kind

    gen = dataset_kind(args.machine)
    cfg = gen.load_config(args.config)
    if args.test_fraction is not None:
        cfg = with_test_fraction(cfg, args.test_fraction)
    sensors = load_sensor_profile(args.sensors, args.profile or gen.default_profile)
    # Ctrl-C interrupts the campaign (resumable) also when the shell started it with SIGINT
    # ignored (a background job of a script), as the nodes do
    signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        recs = generate(args.n, args.seed, out=args.out, bags=not args.no_bags, workers=args.workers, cfg=cfg,
                        base=args.base, sensors=sensors, overwrite=args.overwrite, progress=not args.quiet,
                        scheduler=args.scheduler, keep_signals=False, compression=args.compression,
                        machine=args.machine)
    except KeyboardInterrupt:
        print(f"mc-sim dataset: interrupted; the complete runs are kept in {args.out}: run the same command "
              "again to resume", file=sys.stderr)
        raise
    n_b = sum(r.spec.broken for r in recs)
    print(f"{len(recs)} runs ({len(recs) - n_b} healthy, {n_b} broken) in {args.out}: labels.csv, labels.json"
          + ("" if args.no_bags else ", bags/"))
    return 0


def with_test_fraction(cfg: DatasetConfig, value: float, source: str = "--test-fraction") -> DatasetConfig:
    """``cfg`` (any generator's config) with another test fraction, range-checked
    (ConfigError naming ``source``)."""
    meta = {f.name: f for f in fields(type(cfg))}["test_fraction"].metadata
    return replace(cfg, test_fraction=check_value(value, meta, source, ""))


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``dataset`` to an ``argparse`` sub-parser set (as ``mc-sim dataset``)."""
    p = subparsers.add_parser("dataset", help="generate a labelled fault data set (runs, labels, bags): MC5 tool breakage, "
                              "--machine lathe: insert fracture, --machine five_axis: axis faults",
                              description=_package_doc())
    add_arguments(p)
    p.set_defaults(fn=cmd_dataset)
    return p


def _package_doc() -> str:
    from mc_sim_bringup import dataset

    return (dataset.__doc__ or "").split("\n\n")[0]
