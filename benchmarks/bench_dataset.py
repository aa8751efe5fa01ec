"""Benchmark: data-set throughput, simulated machine-seconds per wall-second of
``mc_sim_bringup.dataset.generate`` (process pool start-up, drawing, scenario files, physics,
sensor model, labels and bags included), without bags and with bags per MCAP chunk
compression, for 1 and 2 worker processes, and the bags' size per simulated hour.

Every row is measured in this one run, side by side: the configurations run in turn
(``--repeat`` rounds, best wall time of each kept), on the same ``--n`` runs of seed
``--seed``, so that the load of other processes on the machine affects the rows alike.
``cpu`` is the CPU time of this process and its workers (user + system), ``machine-s/cpu-s``
the throughput per CPU second, which other processes' load changes much less than the
wall-clock figure. The row ``per-message`` (1 worker) writes the same bags one message at
a time through rosbags' record layout (``fast_write``, the writer before bulk MCAP),
for the ratio bulk / per-message.

Run: ``.venv/bin/python benchmarks/bench_dataset.py [--n 100] [--repeat 1]``.
"""

from __future__ import annotations

import argparse
import resource
import shutil
import tempfile
import time
from pathlib import Path


def cpu_s() -> float:
    """User + system CPU seconds of this process and its reaped children."""
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def reap_workers(timeout: float = 60.0) -> None:
    """Wait until the pool's worker processes have exited and are reaped (generate() does
    not wait for them), so that their CPU time is in ``RUSAGE_CHILDREN``."""
    import multiprocessing as mp

    end = time.perf_counter() + timeout
    while mp.active_children() and time.perf_counter() < end:
        time.sleep(0.01)


def bag_bytes(root: Path) -> int:
    """Bytes of every file under ``root/bags``."""
    bags = root / "bags"
    return sum(p.stat().st_size for p in bags.rglob("*") if p.is_file()) if bags.exists() else 0


def run(n: int, seed: int, workers: int, bags: bool, compression: str, per_message: bool, tmp: Path
        ) -> tuple[float, float, float, int]:
    """(simulated s, wall s, cpu s, bag bytes) of one generate() call."""
    import mc_sim_bringup.bag as bag_mod
    from mc_sim_bringup.dataset import generate

    out = tmp / "set"
    shutil.rmtree(out, ignore_errors=True)
    supports = bag_mod.supports
    if per_message:
        bag_mod.supports = lambda writer: False  # BagSink falls back to one fast_write per message
    try:
        c0, t0 = cpu_s(), time.perf_counter()
        recs = generate(n, seed, out=out, bags=bags, workers=workers,
                        compression=compression if bags else None)
        wall = time.perf_counter() - t0
        reap_workers()
        cpu = cpu_s() - c0
    finally:
        bag_mod.supports = supports
    return sum(r.spec.duration for r in recs), wall, cpu, bag_bytes(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=20, help="runs per configuration (default 20)")
    ap.add_argument("--seed", type=int, default=0, help="master seed (default 0)")
    ap.add_argument("--repeat", type=int, default=1, help="rounds over all configurations, best kept (default 1)")
    args = ap.parse_args()
    configs = [(w, False, "none", False) for w in (1, 2)]
    configs += [(w, True, c, False) for w in (1, 2) for c in ("none", "zstd", "lz4")]
    configs.insert(2, (1, True, "none", True))
    best: dict[tuple, tuple[float, float, float, int]] = {}
    with tempfile.TemporaryDirectory(prefix="bench_dataset_") as tmp:
        from mc_sim_bringup.dataset import generate

        generate(1, args.seed + 1, out=Path(tmp) / "warm", bags=True, workers=1)  # numba cache, imports
        for _ in range(args.repeat):
            for cfg in configs:
                r = run(args.n, args.seed, *cfg, Path(tmp))
                if cfg not in best or r[1] < best[cfg][1]:
                    best[cfg] = r
    print(f"mc-sim dataset throughput: {args.n} runs of seed {args.seed}, best of {args.repeat}, side by side")
    print(f"{'workers':>7} | {'bags':<19} | {'simulated':>9} | {'wall':>7} | {'machine-s/s':>11} | {'cpu':>7} | "
          f"{'machine-s/cpu-s':>15} | {'MB/sim-hour':>11}")
    for cfg in configs:
        w, bags, comp, per_msg = cfg
        sim, wall, cpu, size = best[cfg]
        what = ("per-message, none" if per_msg else f"bulk, {comp}") if bags else "no bags"
        mb_h = f"{size / sim * 3600 / 1e6:11.0f}" if bags else f"{'-':>11}"
        print(f"{w:>7} | {what:<19} | {sim:7.1f} s | {wall:5.1f} s | {sim / wall:11.1f} | {cpu:5.1f} s | "
              f"{sim / cpu:15.1f} | {mb_h}")


if __name__ == "__main__":
    main()
