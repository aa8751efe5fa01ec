"""Running a data set: simulate each run with the direct engine, apply the sensor model, write its bag
through the one recording loop, on a process pool."""

from __future__ import annotations

import json
import sys
import tempfile
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np

from mc_sim_core.errors import ConfigError
from mc_sim_bringup.dataset.config import DatasetConfig, default_base, load_sensor_profile
from mc_sim_bringup.dataset.draws import RunSpec, draw_runs
from mc_sim_bringup.dataset.scenarios import prepare_dir, write_scenario
from mc_sim_bringup.dataset.labels import RECORD_SIGNALS, TRUTH_SIGNALS, RunRecord, labels_row, onset_time, \
    write_labels


def simulate(spec: RunSpec, scenario_path: Path, cfg: DatasetConfig, sensors: dict, *, bag: bool = False,
             overwrite: bool = False) -> RunRecord:
    """Run one scenario file with the direct engine, apply the sensor model, optionally
    write the 1 kHz bag; return the sampled record with the ground-truth times filled in."""
    from mc_sim_bringup.engines.mc5_direct import DirectEngine, bag_topics, scenario_events
    from mc_sim_bringup.engines.recording import ArrayStepper, Recording, bag_metadata, record_run
    from mc_sim_bringup.scenario import load_scenario
    from mc_sim_drives.measurement import CHANNELS, CurrentSensor, channel_seed

    scn = load_scenario(scenario_path)
    res = DirectEngine(scn).run(bag=False)
    decim = int(round(cfg.record_rate / cfg.sample_rate))
    sig = res.signals
    n = (len(res.t) - 1) // decim + 1
    idx = np.arange(n) * decim
    out: dict[str, np.ndarray] = {}
    used = {}
    for c, ch in enumerate(CHANNELS):
        p = sensors.get(ch)
        if p is None:
            continue
        p = replace(p, noise_rms=p.noise_rms * spec.noise_scale, sample_rate=cfg.sample_rate)
        s = CurrentSensor(p, cfg.record_rate, channel_seed(spec.sensor_seed, c), source=str(scenario_path), key=ch)
        out[ch] = s.decimate(s.measure_array(sig[ch]))
        used[ch] = {**asdict(p), "seed": s.seed, "input_rate": cfg.record_rate}
    # true signals at the sample rate, the data set's own measurements under the channel names
    # (not the base scenario's sensor outputs ``*_meas``)
    full = {k: v[idx] for k, v in sig.items() if not k.endswith("_meas")}
    full.update(out)
    t = res.t[idx]
    onset = onset_time(spec, res.t, sig["spindle.phi_SH"], scn.process.y_A0, scn.process.y_W)
    cut = np.flatnonzero(sig["process.M"] > 0)
    spec = replace(spec, t_onset=None if onset is None else round(onset, 6),
                   t_first_contact=float(res.t[cut[0]]) if cut.size else None,
                   t_cut_end=float(res.t[cut[-1]]) if cut.size else None)
    bag_path = None
    if bag and scn.output.bag is not None:
        # the resampled, measured rows go through the one recording loop in one chunk
        meta = bag_metadata(scn, "direct", period=repr(1.0 / cfg.sample_rate), sensors=json.dumps(used, sort_keys=True),
                            labels=json.dumps(labels_row(spec), sort_keys=True))
        rec = Recording(topics=bag_topics(scn), metadata=meta, events=scenario_events(scn, 1.0 / cfg.sample_rate),
                        measured=(), sample_rate=cfg.sample_rate, chunk_rows=max(1, n))
        record_run(scn, ArrayStepper(t, full, int(round(1e9 / cfg.sample_rate))), rec, overwrite=overwrite)
        bag_path = str(scn.output.bag)
    keep = {k: full[k] for k in RECORD_SIGNALS + TRUTH_SIGNALS}
    return RunRecord(spec=spec, t=t, signals=keep, bag=bag_path)


def _worker(job: tuple) -> RunRecord:
    spec, path, cfg, sensors, bag, overwrite = job
    return simulate(spec, Path(path), cfg, sensors, bag=bag, overwrite=overwrite)


def generate(n: int, seed: int, *, out: str | Path | None = None, bags: bool = True, workers: int = 2,
             cfg: DatasetConfig | None = None, base: str | Path | None = None,
             sensors: dict | None = None, overwrite: bool = False, progress: bool = False) -> list[RunRecord]:
    """Draw, simulate and label ``n`` runs; write labels (and bags) into ``out``.

    Args:
        n: number of runs.
        seed: master seed (the set is a pure function of seed, n, cfg, base, sensors).
        out: output directory; None: a temporary directory (nothing kept, no bags).
        bags: write one rosbag2 bag per run (``out/bags/run_NNNN``).
        workers: processes (1: in this process).
        cfg: generator ranges (default :class:`DatasetConfig`).
        base: base scenario (default ``config/scenarios/example2.yaml``).
        sensors: channel -> CurrentSensorParams (default: profile ``default`` of
            ``config/sensors.yaml``).
        overwrite: replace existing bags.

    Returns:
        The runs in index order.
    """
    cfg = cfg or DatasetConfig()
    cfg.check("dataset config", "dataset")
    if n < 1:
        raise ConfigError("dataset", "n", f"{n!r} runs: expected a whole number >= 1")
    base = Path(base) if base is not None else default_base()
    sensors = load_sensor_profile() if sensors is None else sensors
    specs = draw_runs(cfg, n, seed, base)
    tmp = None
    if out is None:
        tmp = tempfile.TemporaryDirectory(prefix="mc_sim_dataset_")
        root = Path(tmp.name)
        bags = False
    else:
        root = Path(out)
    try:
        scen_dir = prepare_dir(root, base)
        jobs = []
        for spec in specs:
            bag = str((root / "bags" / f"run_{spec.index:04d}").resolve()) if bags else None
            path = write_scenario(spec, base, cfg, scen_dir, bag)
            jobs.append((spec, str(path), cfg, sensors, bags, overwrite))
        records = _map(_worker, jobs, workers, progress)
    finally:
        if tmp is not None:
            tmp.cleanup()
    if out is not None:
        write_labels(records, root, cfg, seed, base, sensors)
    return records


def _map(fn, jobs: list, workers: int, progress: bool) -> list:
    if workers <= 1 or len(jobs) <= 1:
        res = []
        for i, j in enumerate(jobs):
            res.append(fn(j))
            if progress and ((i + 1) % 20 == 0 or i + 1 == len(jobs)):
                print(f"{i + 1}/{len(jobs)} runs", file=sys.stderr, flush=True)
    else:
        import multiprocessing as mp

        ctx = mp.get_context("spawn")
        res = []
        with ctx.Pool(min(workers, len(jobs))) as pool:
            for i, r in enumerate(pool.imap(fn, jobs, chunksize=1)):
                res.append(r)
                if progress and ((i + 1) % 20 == 0 or i + 1 == len(jobs)):
                    print(f"{i + 1}/{len(jobs)} runs", file=sys.stderr, flush=True)
    return res
