"""Benchmark: data-set throughput, simulated machine-seconds per wall-second of
``mc_sim_bringup.dataset.generate`` (process pool start-up, drawing, scenario files, physics,
sensor model, labels and bags included), without bags and with bags per MCAP chunk
compression, for 1 and 2 worker processes, and the bags' size per simulated hour; with
``--baseline PYTHON`` the same beside the mc-sim installed for another interpreter (the
venv of an earlier commit: before / after in one run).

Every row is measured in this one run, side by side: the configurations run in turn
(``--repeat`` rounds; of each row the round with the best wall time is kept), on the same
``--n`` runs of seed ``--seed``, so that the load of other processes on the machine affects
the rows alike. Each code version runs in a measuring process of its own (``--serve``),
warmed by one data set of one run before the first row (imports, compiled kernels loaded:
what a long-lived caller has), and the two versions alternate row by row. The ``CLI`` rows
time the whole command ``mc-sim dataset`` in a new process instead (its interpreter start,
imports and kernel loading included). ``cpu`` is the CPU time of the measuring process and
its workers (user + system), ``machine-s/cpu-s`` the throughput per CPU second, which other
processes' load changes much less than the wall-clock figure. The row ``per-message``
(1 worker) writes the same bags one message at a time through rosbags' record layout
(``fast_write``, the writer before bulk MCAP), for the ratio bulk / per-message.

Run: ``.venv/bin/python benchmarks/bench_dataset.py [--n 100] [--repeat 1] [--baseline PY]``.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

#: (workers, bags, compression, per-message, cli) of every row, in print order
CONFIGS = [(1, False, "none", False, False), (2, False, "none", False, False), (1, True, "none", True, False)]
CONFIGS += [(w, True, c, False, False) for w in (1, 2) for c in ("none", "zstd", "lz4")]
CONFIGS += [(2, False, "none", False, True), (2, True, "none", False, True)]


def cpu_s(children_only: bool = False) -> float:
    """User + system CPU seconds of this process and its reaped children."""
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return (0.0 if children_only else own.ru_utime + own.ru_stime) + kids.ru_utime + kids.ru_stime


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


def run_cli(python: str, n: int, seed: int, workers: int, bags: bool, tmp: Path) -> tuple[float, float, float, int]:
    """(simulated s, wall s, cpu s, bag bytes) of one ``mc-sim dataset`` (the entry point
    beside ``python``)."""
    out = tmp / "cli"
    shutil.rmtree(out, ignore_errors=True)
    cmd = [str(Path(python).parent / "mc-sim"), "dataset", "--n", str(n), "--seed", str(seed), "--out", str(out),
           "--workers", str(workers), "--quiet", *([] if bags else ["--no-bags"])]
    c0, t0 = cpu_s(children_only=True), time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    cpu = cpu_s(children_only=True) - c0
    sim = sum(row["duration"] for row in json.loads((out / "labels.json").read_text())["runs"])
    return sim, wall, cpu, bag_bytes(out)


def serve() -> None:
    """Measuring process: warm up, then one JSON request per stdin line -> one JSON line."""
    from mc_sim_bringup.dataset import generate

    with tempfile.TemporaryDirectory(prefix="bench_dataset_") as tmp:
        generate(1, 1, out=Path(tmp) / "warm", bags=True, workers=1)  # imports, kernels
        print(json.dumps({"ready": True}), flush=True)
        for line in sys.stdin:
            req = json.loads(line)
            if req["cli"]:
                r = run_cli(sys.executable, req["n"], req["seed"], req["workers"], req["bags"], Path(tmp))
            else:
                r = run(req["n"], req["seed"], req["workers"], req["bags"], req["compression"], req["per_message"],
                        Path(tmp))
            print(json.dumps(r), flush=True)


class Server:
    """A measuring process (:func:`serve`) of the mc-sim installed for ``python``."""

    def __init__(self, python: str) -> None:
        env = {**os.environ, "PYTHONNOUSERSITE": "1"}
        self.proc = subprocess.Popen([python, __file__, "--serve"], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     text=True, env=env)
        assert json.loads(self.proc.stdout.readline())["ready"]

    def measure(self, n: int, seed: int, cfg: tuple) -> tuple[float, float, float, int]:
        w, bags, comp, per_msg, cli = cfg
        self.proc.stdin.write(json.dumps({"n": n, "seed": seed, "workers": w, "bags": bags, "compression": comp,
                                          "per_message": per_msg, "cli": cli}) + "\n")
        self.proc.stdin.flush()
        return tuple(json.loads(self.proc.stdout.readline()))

    def close(self) -> None:
        self.proc.stdin.close()
        self.proc.wait(timeout=60)


def label(cfg: tuple) -> str:
    w, bags, comp, per_msg, cli = cfg
    what = ("per-message, none" if per_msg else f"bulk, {comp}") if bags else "no bags"
    return f"CLI, {what}" if cli else what


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=20, help="runs per configuration (default 20)")
    ap.add_argument("--seed", type=int, default=0, help="master seed (default 0)")
    ap.add_argument("--repeat", type=int, default=1, help="rounds over all configurations, best kept (default 1)")
    ap.add_argument("--baseline", metavar="PYTHON", help="interpreter of the code to compare with (before)")
    ap.add_argument("--serve", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.serve:
        serve()
        return
    versions = {"after": Server(sys.executable)}
    if args.baseline:
        versions = {"before": Server(args.baseline), **versions}
    best: dict[tuple, tuple[float, float, float, int]] = {}
    try:
        for _ in range(args.repeat):
            for cfg in CONFIGS:
                got = {name: server.measure(args.n, args.seed, cfg) for name, server in versions.items()}
                if len({round(r[0], 6) for r in got.values()}) > 1:  # at the first row, not after the whole run
                    sys.exit(f"bench_dataset: --baseline {args.baseline} draws other runs than this tree (simulated "
                             f"{got['before'][0]:.1f} s against {got['after'][0]:.1f} s for the same --n and "
                             "--seed: another generator format), so the two cannot be compared side by side")
                for name, r in got.items():
                    if (name, cfg) not in best or r[1] < best[name, cfg][1]:
                        best[name, cfg] = r
    finally:
        for server in versions.values():
            server.close()
    print(f"mc-sim dataset throughput: {args.n} runs of seed {args.seed}, best of {args.repeat}, side by side"
          + (f"; before: {args.baseline}" if args.baseline else ""))
    print(f"{'workers':>7} | {'bags':<24} | {'simulated':>9} | "
          + (f"{'before':>7} | {'machine-s/s':>11} | {'cpu':>7} | {'machine-s/cpu-s':>15} | " if args.baseline
             else "")
          + f"{'wall':>7} | {'machine-s/s':>11} | {'cpu':>7} | {'machine-s/cpu-s':>15} | {'MB/sim-hour':>11}")
    for cfg in CONFIGS:
        sim, wall, cpu, size = best["after", cfg]
        mb_h = f"{size / sim * 3600 / 1e6:11.0f}" if cfg[1] else f"{'-':>11}"
        before = ""
        if args.baseline:
            b_sim, b_wall, b_cpu = best["before", cfg][:3]
            before = f"{b_wall:5.1f} s | {b_sim / b_wall:11.1f} | {b_cpu:5.1f} s | {b_sim / b_cpu:15.1f} | "
        print(f"{cfg[0]:>7} | {label(cfg):<24} | {sim:7.1f} s | {before}{wall:5.1f} s | {sim / wall:11.1f} | "
              f"{cpu:5.1f} s | {sim / cpu:15.1f} | {mb_h}")


if __name__ == "__main__":
    main()
