"""Running a data set: simulate each run with the direct engine, apply the sensor model, write its bag
through the one recording loop; the runs go to this process, a process pool or Dask
(:mod:`.cluster`), with the resume bookkeeping of :mod:`.campaign`."""

from __future__ import annotations

import json
import sys
import tempfile
from contextlib import closing
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np

from mc_sim_core.errors import ConfigError
from mc_sim_bringup.dataset.config import DatasetConfig, default_base, load_sensor_profile
from mc_sim_bringup.dataset.draws import RunSpec, draw_runs
from mc_sim_bringup.dataset.scenarios import prepare_dir, write_scenario
from mc_sim_bringup.dataset.labels import RECORD_SIGNALS, TRUTH_SIGNALS, RunRecord, labels_row, onset_time, \
    write_labels


def simulate(spec: RunSpec, scenario_path: Path, cfg: DatasetConfig, sensors: dict, *, bag: bool = False,
             overwrite: bool = False, bag_dir: str | Path | None = None) -> RunRecord:
    """Run one scenario file with the direct engine, apply the sensor model, optionally
    write the 1 kHz bag; return the sampled record with the ground-truth times filled in.

    ``bag_dir``: write the bag there instead of the scenario's ``output.bag``, which the
    bag's metadata and the record still name (a campaign's temporary name, renamed when
    the bag is complete: :mod:`.campaign`)."""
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
        target = scn if bag_dir is None else replace(scn, output=replace(scn.output, bag=Path(bag_dir)))
        record_run(target, ArrayStepper(t, full, int(round(1e9 / cfg.sample_rate))), rec, overwrite=overwrite)
        bag_path = str(scn.output.bag)
    keep = {k: full[k] for k in RECORD_SIGNALS + TRUTH_SIGNALS}
    return RunRecord(spec=spec, t=t, signals=keep, bag=bag_path)


def generate(n: int, seed: int, *, out: str | Path | None = None, bags: bool = True, workers: int = 2,
             cfg: DatasetConfig | None = None, base: str | Path | None = None,
             sensors: dict | None = None, overwrite: bool = False, progress: bool = False,
             scheduler: str | None = None, resume: bool = True, keep_signals: bool = True,
             compression: str | None = None) -> list[RunRecord]:
    """Draw, simulate and label ``n`` runs; write labels (and bags) into ``out``.

    Args:
        n: number of runs.
        seed: master seed (the set is a pure function of seed, n, cfg, base, sensors;
            run i of a seed does not depend on n, the executor or the completion order).
        out: output directory; None: a temporary directory (nothing kept, no bags).
        bags: write one rosbag2 bag per run (``out/bags/run_NNNN``).
        workers: processes of the local pool (1: in this process); unused with ``scheduler``.
        cfg: generator ranges (default :class:`DatasetConfig`).
        base: base scenario (default ``config/scenarios/example2.yaml``).
        sensors: channel -> CurrentSensorParams (default: profile ``default`` of
            ``config/sensors.yaml``).
        overwrite: start over: forget the runs ``out`` holds and replace their bags, even
            if ``out`` was made with other options.
        progress: a progress bar on stderr (rate in simulated seconds per second, ETA)
            when stderr is a terminal, and a line when an earlier command's runs are reused.
        scheduler: ``tcp://HOST:PORT`` (a running Dask scheduler) or ``local:N`` (a Dask
            LocalCluster of N worker processes): one Dask task per run
            (:mod:`.cluster`); None: the local pool of ``workers``.
        resume: take over the runs of an earlier, interrupted command on ``out`` whose
            completion markers verify (:mod:`.campaign`) instead of computing them again.
        keep_signals: return each run's 1 kHz signals (False: ``t`` and ``signals`` None,
            nothing kept in memory).
        compression: MCAP chunk compression of the bags, ``none``, ``zstd`` or ``lz4``
            (None: the base scenario's ``output.compression``, default none); in each run's
            scenario file, so a run resumed with another compression is redone.

    Returns:
        The runs in index order; a run taken over (``resume``) has ``t`` and ``signals``
        None.

    Raises:
        ConfigError: bad settings, or ``out`` made with other options (names
            ``out/campaign.json`` and the key) unless ``overwrite``.
        WorkerLostError: a worker process died; the complete runs are kept (resume).
    """
    from mc_sim_bringup.dataset.campaign import Campaign, campaign_options
    from mc_sim_bringup.dataset.scenarios import base_files

    cfg = cfg or DatasetConfig()
    cfg.check("dataset config", "dataset")
    if n < 1:
        raise ConfigError("dataset", "n", f"{n!r} runs: expected a whole number >= 1")
    if scheduler is not None:
        from mc_sim_bringup.dataset.cluster import parse_scheduler

        parse_scheduler(scheduler)  # a bad --scheduler fails before anything is written
    if compression is not None:
        from mc_sim_bringup.mcap_bulk import check_compression

        check_compression(compression, "mcap", "dataset", "compression")
    base = Path(base) if base is not None else default_base()
    sensors = load_sensor_profile() if sensors is None else sensors
    specs = draw_runs(cfg, n, seed, base)
    tmp = None
    if out is None:
        tmp = tempfile.TemporaryDirectory(prefix="mc_sim_dataset_")
        root = Path(tmp.name)
        bags = False
    else:
        root = Path(out).resolve()  # workers (Dask: on other hosts) get absolute paths
    try:
        options = campaign_options(n, seed, bags, cfg, base_files(base), sensors)
        with Campaign(root, options, overwrite=overwrite) as camp:
            done, jobs = _plan(camp, specs, base, cfg, sensors, bags, resume and not overwrite, keep_signals,
                               compression)
            if jobs and done and progress:
                print(f"mc-sim dataset: {len(done)} of {n} runs complete in {root} already (resumed), "
                      f"{len(jobs)} to run", file=sys.stderr, flush=True)
            _execute(camp, jobs, done, n, workers, scheduler, progress)
            records = [done[i] for i in range(n)]
            if out is not None:
                write_labels(records, root, cfg, seed, base, sensors)
    finally:
        if tmp is not None:
            tmp.cleanup()
    return records


def _plan(camp: Any, specs: list[RunSpec], base: Path, cfg: DatasetConfig, sensors: dict, bags: bool,
          resume: bool, keep_signals: bool, compression: str | None = None) -> tuple[dict[int, RunRecord], list]:
    """Write every run's scenario; take over the runs whose completion markers verify
    (``resume``), forget the others and make them jobs (longest first)."""
    from mc_sim_bringup.dataset.campaign import Job

    scen_dir = prepare_dir(camp.root, base)
    done: dict[int, RunRecord] = {}
    jobs = []
    for spec in specs:
        bag = str(camp.root / "bags" / f"run_{spec.index:04d}") if bags else None
        path = write_scenario(spec, base, cfg, scen_dir, bag, compression)
        prev = camp.completed(spec, path, bag) if resume else None
        if prev is not None:
            done[spec.index] = prev
            continue
        camp.discard(spec.index, bag)
        jobs.append(Job(spec, str(path), cfg, sensors, bag, str(camp.marker(spec.index)), camp.digest, keep_signals))
    if jobs:
        camp.drop_labels()
    jobs.sort(key=lambda j: -j.spec.duration)  # longest first: the last to finish are short ones
    return done, jobs


def _execute(camp: Any, jobs: list, done: dict[int, RunRecord], n: int, workers: int, scheduler: str | None,
             progress: bool) -> None:
    """Run the jobs (:func:`_map`), filling ``done``; a progress bar in simulated seconds."""
    from mc_sim_bringup.dataset.campaign import WorkerLostError, run_job
    from mc_sim_core.progress import progress as bar_of

    total = sum(j.spec.duration for j in jobs) + sum(r.spec.duration for r in done.values())
    with bar_of(total=round(total, 3), initial=round(sum(r.spec.duration for r in done.values()), 3),
                desc="dataset", unit=" sim-s", quiet=not progress) as bar:
        bar.set_postfix_str(f"{len(done)}/{n} runs", refresh=False)
        try:
            with closing(_map(run_job, jobs, workers, scheduler)) as results:
                for rec in results:
                    if not camp.marker(rec.spec.index).exists():
                        raise ConfigError(str(camp.root), "--out", f"run {rec.spec.index} was made by a worker "
                                          "that writes elsewhere: with --scheduler, --out must be one shared "
                                          "directory under the same absolute path on every worker")
                    done[rec.spec.index] = rec
                    bar.update(rec.spec.duration)
                    bar.set_postfix_str(f"{len(done)}/{n} runs", refresh=False)
        except WorkerLostError as exc:
            raise WorkerLostError(f"{exc}; the {len(done)} of {n} runs complete so far are kept in {camp.root}: "
                                  "run the same command again to resume") from None


def _map(fn: Callable[[Any], RunRecord], jobs: list, workers: int, scheduler: str | None = None) -> Iterator[RunRecord]:
    """``fn(job)`` for every job, yielded in completion order: on Dask (``scheduler``), on
    a pool of ``workers`` spawned processes, or in this process (one worker or one job)."""
    if not jobs:  # everything taken over: no cluster, no pool
        return
    if scheduler is not None:
        from mc_sim_bringup.dataset.cluster import dask_map

        yield from dask_map(fn, jobs, scheduler)
    elif workers <= 1 or len(jobs) <= 1:
        for job in jobs:
            yield fn(job)
    else:
        import multiprocessing as mp
        import os
        from concurrent.futures import ProcessPoolExecutor, as_completed
        from concurrent.futures.process import BrokenProcessPool

        from mc_sim_bringup.dataset.campaign import WorkerLostError

        pool = ProcessPoolExecutor(min(workers, len(jobs)), mp_context=mp.get_context("spawn"),
                                   initializer=_pool_worker_init, initargs=(os.getpid(),))
        try:
            futures = [pool.submit(fn, job) for job in jobs]
            for fut in as_completed(futures):
                try:
                    yield fut.result()
                except BrokenProcessPool:
                    raise WorkerLostError("a worker process died (killed, or out of memory)") from None
        except BaseException:  # an error, Ctrl-C or an early close: stop the runs still going
            for proc in list((getattr(pool, "_processes", None) or {}).values()):
                proc.terminate()
            raise
        finally:
            pool.shutdown(wait=False, cancel_futures=True)


def _pool_worker_init(parent: int) -> None:
    """Pool worker set-up: Ctrl-C is the client's to handle, and (Linux) the worker is
    killed when the client dies, so no orphan keeps writing into the data set."""
    import os
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    if os.getppid() != parent:  # the client died before prctl took effect
        os._exit(1)
