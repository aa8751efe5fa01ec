"""Running a data set: simulate each run (MC5: with the direct engine, apply the sensor model,
write its bag through the one recording loop; another machine kind: its generator's
``simulate``, :mod:`.kinds`); the runs go to this process, a process pool or Dask
(:mod:`.cluster`), with the resume bookkeeping of :mod:`.campaign`."""

from __future__ import annotations

import json
import sys
import tempfile
import threading
from contextlib import closing
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np

from mc_sim_core.errors import ConfigError
from mc_sim_bringup.dataset.config import DatasetConfig, load_sensor_profile
from mc_sim_bringup.dataset.draws import RunSpec
from mc_sim_bringup.dataset.labels import RECORD_SIGNALS, TRUTH_SIGNALS, RunRecord, labels_row, onset_time, \
    write_labels


#: ``.rows``: the direct engine's record rows of this thread (RowBuffers), reused run after run
_ROWS = threading.local()

#: relative spindle speed error below which the spindle counts as run up (label ``t_at_speed``)
AT_SPEED_TOL = 0.02


def at_speed_time(t: np.ndarray, omega: np.ndarray, rpm: float, t_start: float) -> float | None:
    """First time at or after ``t_start`` (s) at which the spindle speed ``omega`` (rad/s)
    is within :data:`AT_SPEED_TOL` of ``rpm``; None if never."""
    w = rpm * 2.0 * np.pi / 60.0
    idx = np.flatnonzero((t >= t_start) & (np.abs(omega - w) <= AT_SPEED_TOL * w))
    return float(t[idx[0]]) if idx.size else None


def simulate(spec: RunSpec, scenario_path: Path, cfg: DatasetConfig, sensors: dict, *, bag: bool = False,
             overwrite: bool = False, bag_dir: str | Path | None = None,
             hashes: dict[str, str] | None = None, extra_signals: tuple[str, ...] = ()) -> RunRecord:
    """Run one scenario file with the direct engine, apply the sensor model, optionally
    write the 1 kHz bag; return the sampled record with the ground-truth times filled in.

    ``bag_dir``: write the bag there instead of the scenario's ``output.bag``, which the
    bag's metadata and the record still name (a campaign's temporary name, renamed when
    the bag is complete: :mod:`.campaign`). ``hashes``: filled with the SHA-256 (hex) of
    the bag's files, hashed while they were written (file name -> digest).
    ``extra_signals``: 1 kHz signals kept in the record beyond :data:`RECORD_SIGNALS` and
    :data:`TRUTH_SIGNALS` (e.g. ``spindle.M_M``, ``truth.F_c_1``: a benchmark's SNR)."""
    from mc_sim_bringup.engines.mc5_direct import DirectEngine, RowBuffers, bag_topics, mc5_signals, scenario_events
    from mc_sim_bringup.engines.recording import ArrayStepper, Recording, bag_metadata, record_run
    from mc_sim_bringup.scenario import load_scenario
    from mc_sim_drives.measurement import CHANNELS, CurrentSensor, channel_seed

    scn = load_scenario(scenario_path)
    rows = getattr(_ROWS, "rows", None)
    if rows is None:
        rows = _ROWS.rows = RowBuffers()
    eng = DirectEngine(scn, rows)  # record rows reused run after run: only copies leave this function
    eng.run_to_end()
    rsd, rfd, rout, rh, rnc = eng.rec  # the state rows at the record rate
    decim = int(round(cfg.record_rate / cfg.sample_rate))
    t_rec = np.arange(eng.n_rows) * scn.decimation * scn.dt
    sig = mc5_signals(scn, rsd, rfd, rout, rnc)  # at the record rate: views, no per-tooth truth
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
    # true signals at the sample rate (every decim-th row, named and derived from those rows
    # alone: element by element the same numbers), the data set's own measurements under
    # the channel names
    full = mc5_signals(scn, *(np.array(r[::decim]) for r in (rsd, rfd, rout, rnc)), rh=np.array(rh[::decim]))
    full.update(out)
    t = np.array(t_rec[::decim])
    n = len(t)
    onset = onset_time(spec, t_rec, sig["spindle.phi_SH"], scn.process.y_A0, scn.process.y_W)
    cut = np.flatnonzero(sig["process.M"] > 0)
    t_contact = float(t_rec[cut[0]]) if cut.size else None
    t_speed = at_speed_time(t_rec, sig["spindle.omega_SH"], spec.rpm, spec.t_spindle)
    spec = replace(spec, t_onset=None if onset is None else round(onset, 6), t_first_contact=t_contact,
                   t_cut_end=float(t_rec[cut[-1]]) if cut.size else None,
                   t_at_speed=None if t_speed is None else round(t_speed, 6),
                   feed_in_runup=None if t_contact is None else bool(t_speed is None or t_contact < t_speed))
    bag_path = None
    if bag and scn.output.bag is not None:
        # the resampled, measured rows go through the one recording loop in one chunk
        meta = bag_metadata(scn, "direct", period=repr(1.0 / cfg.sample_rate), sensors=json.dumps(used, sort_keys=True),
                            labels=json.dumps(labels_row(spec), sort_keys=True))
        rec = Recording(topics=bag_topics(scn), metadata=meta, events=scenario_events(scn, 1.0 / cfg.sample_rate),
                        measured=(), sample_rate=cfg.sample_rate, chunk_rows=max(1, n), digest=hashes is not None)
        target = scn if bag_dir is None else replace(scn, output=replace(scn.output, bag=Path(bag_dir)))
        written = record_run(target, ArrayStepper(t, full, int(round(1e9 / cfg.sample_rate))), rec,
                             overwrite=overwrite)
        if hashes is not None:
            hashes.update(written.files)
        bag_path = str(scn.output.bag)
    keep = {k: full[k] for k in RECORD_SIGNALS + TRUTH_SIGNALS + tuple(extra_signals)}
    return RunRecord(spec=spec, t=t, signals=keep, bag=bag_path)


def generate(n: int, seed: int, *, out: str | Path | None = None, bags: bool = True, workers: int = 2,
             cfg: DatasetConfig | None = None, base: str | Path | None = None,
             sensors: dict | None = None, overwrite: bool = False, progress: bool = False,
             scheduler: str | None = None, resume: bool = True, keep_signals: bool = True,
             compression: str | None = None, machine: str = "mc5") -> list[RunRecord]:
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
        machine: the machine kind (registry name) whose data-set generator draws and
            simulates the runs (:mod:`.kinds`; ``mc5`` milling, ``lathe`` turning). ``cfg``
            and ``sensors`` are that generator's.

    Returns:
        The runs in index order; a run taken over (``resume``) has ``t`` and ``signals``
        None.

    Raises:
        ConfigError: bad settings, or ``out`` made with other options (names
            ``out/campaign.json`` and the key) unless ``overwrite``.
        WorkerLostError: a worker process died; the complete runs are kept (resume).
    """
    from mc_sim_bringup.dataset.campaign import Campaign, campaign_options
    from mc_sim_bringup.dataset.kinds import dataset_kind

    gen = dataset_kind(machine, "dataset", "machine")
    cfg = cfg or gen.config_class()
    cfg.check("dataset config", gen.config_section)
    if n < 1:
        raise ConfigError("dataset", "n", f"{n!r} runs: expected a whole number >= 1")
    if scheduler is not None:
        from mc_sim_bringup.dataset.cluster import parse_scheduler

        parse_scheduler(scheduler)  # a bad --scheduler fails before anything is written
    if compression is not None:
        from mc_sim_bringup.mcap_bulk import check_compression

        check_compression(compression, "mcap", "dataset", "compression")
    base = Path(base) if base is not None else gen.default_base()
    sensors = load_sensor_profile(None, gen.default_profile) if sensors is None else sensors
    specs = gen.draw_runs(cfg, n, seed, base)
    tmp = None
    if out is None:
        tmp = tempfile.TemporaryDirectory(prefix="mc_sim_dataset_")
        root = Path(tmp.name)
        bags = False
    else:
        root = Path(out).resolve()  # workers (Dask: on other hosts) get absolute paths
    try:
        options = {**campaign_options(n, seed, bags, cfg, gen.base_files(base), sensors), **gen.campaign_extra}
        with Campaign(root, options, overwrite=overwrite, gen=gen) as camp:
            done, jobs = _plan(camp, specs, base, cfg, sensors, bags, resume and not overwrite, keep_signals,
                               compression, gen)
            if jobs and done and progress:
                print(f"mc-sim dataset: {len(done)} of {n} runs complete in {root} already (resumed), "
                      f"{len(jobs)} to run", file=sys.stderr, flush=True)
            _execute(camp, jobs, done, n, workers, scheduler, progress)
            records = [done[i] for i in range(n)]
            if out is not None:
                write_labels(records, root, cfg, seed, base, sensors, gen=gen)
    finally:
        if tmp is not None:
            tmp.cleanup()
    return records


def _plan(camp: Any, specs: list, base: Path, cfg: Any, sensors: dict, bags: bool,
          resume: bool, keep_signals: bool, compression: str | None, gen: Any) -> tuple[dict[int, RunRecord], list]:
    """Write every run's scenario; take over the runs whose completion markers verify
    (``resume``), forget the others and make them jobs (longest first)."""
    from mc_sim_bringup.dataset.campaign import Job

    scen_dir = gen.prepare_dir(camp.root, base)
    done: dict[int, RunRecord] = {}
    jobs = []
    for spec in specs:
        bag = str(camp.root / "bags" / f"run_{spec.index:04d}") if bags else None
        path = gen.write_scenario(spec, base, cfg, scen_dir, bag, compression)
        prev = camp.completed(spec, path, bag) if resume else None
        if prev is not None:
            done[spec.index] = prev
            continue
        camp.discard(spec.index, bag)
        jobs.append(Job(spec, str(path), cfg, sensors, bag, str(camp.marker(spec.index)), camp.digest, keep_signals,
                        gen.machine))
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
    # the pool's workers start before the bar (whose monitor thread a fork must not copy)
    with closing(_map(run_job, jobs, workers, scheduler, worker_closes=camp.lock_fds())) as results, \
            bar_of(total=round(total, 3), initial=round(sum(r.spec.duration for r in done.values()), 3),
                   desc="dataset", unit=" sim-s", quiet=not progress) as bar:
        bar.set_postfix_str(f"{len(done)}/{n} runs", refresh=False)
        try:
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


def _map(fn: Callable[[Any], RunRecord], jobs: list, workers: int, scheduler: str | None = None,
         worker_closes: tuple[int, ...] = ()) -> Iterator[RunRecord]:
    """``fn(job)`` for every job, yielded in completion order: on Dask (``scheduler``), on
    a pool of ``workers`` processes (:class:`_Pool`, started at once), or in this process
    (one worker or one job). ``worker_closes``: descriptors of this process that pool workers
    forked from it close (the campaign's lock). The iterator has ``close()``."""
    if not jobs:  # everything taken over: no cluster, no pool
        return (rec for rec in ())
    if scheduler is not None:
        from mc_sim_bringup.dataset.cluster import dask_map

        return dask_map(fn, jobs, scheduler)
    if workers <= 1 or len(jobs) <= 1:
        return (fn(job) for job in jobs)
    return _Pool(fn, jobs, min(workers, len(jobs)), worker_closes)


def fork_is_safe() -> bool:
    """Whether pool workers may be forked from this process: Linux, rclpy not imported
    (its middleware threads and sockets must not be copied), and no other thread running
    (a lock held by one would stay held in the child)."""
    _stop_idle_tqdm_monitor()
    return sys.platform.startswith("linux") and "rclpy" not in sys.modules and threading.active_count() == 1


def _stop_idle_tqdm_monitor() -> None:
    """Stop (join) tqdm's monitor thread when no bar is open: tqdm leaves it running for
    up to 10 s after a disabled bar (a quiet one), idle."""
    std = sys.modules.get("tqdm.std")
    if std is None:
        return
    cls = std.tqdm
    with cls.get_lock():
        mon = getattr(cls, "monitor", None)
        if mon is None or cls._instances:
            return
        cls.monitor = None
    mon.exit()


def warm_up(job: Any) -> None:
    """Import what a run needs and load its compiled kernels in this process (the direct
    engine's step loop, the current sensor's block), so that pool workers forked from it
    start warm instead of importing and loading them each (about a second of CPU)."""
    from mc_sim_bringup import bag  # noqa: F401 (imported for the workers)
    from mc_sim_bringup.dataset import campaign  # noqa: F401
    from mc_sim_bringup.engines import recording  # noqa: F401
    from mc_sim_bringup.engines.mc5_direct import DirectEngine
    from mc_sim_bringup.scenario import load_scenario
    from mc_sim_drives.measurement import CurrentSensor

    DirectEngine(load_scenario(job.scenario))._kernel(0, 0)  # no step: loads the cached machine code
    cfg = job.cfg
    for p in job.sensors.values():
        CurrentSensor(replace(p, sample_rate=cfg.sample_rate), cfg.record_rate, 0).measure_array(np.zeros(16))


class _Pool:
    """The jobs on a process pool, results in completion order (an iterator with
    ``close``). Workers are forked from this process, warmed first (:func:`warm_up`), when
    :func:`fork_is_safe`; else spawned (each imports everything anew). A worker that dies
    raises :class:`~.campaign.WorkerLostError`; an error, Ctrl-C or an early ``close``
    stops the runs still going."""

    def __init__(self, fn: Callable[[Any], RunRecord], jobs: list, workers: int,
                 worker_closes: tuple[int, ...]) -> None:
        import multiprocessing as mp
        import os
        from concurrent.futures import ProcessPoolExecutor, as_completed

        method = "spawn"
        if fork_is_safe():
            try:
                from mc_sim_bringup.dataset.kinds import dataset_kind

                dataset_kind(jobs[0].machine).warm_up(jobs[0])
            except Exception:  # noqa: BLE001 - the worker that runs the job reports its error
                pass
            if fork_is_safe():  # still (the warm-up started no thread)
                method = "fork"
        self.method = method
        self.pool = ProcessPoolExecutor(workers, mp_context=mp.get_context(method), initializer=_pool_worker_init,
                                        initargs=(os.getpid(), worker_closes if method == "fork" else ()))
        try:
            self.futures = [self.pool.submit(fn, job) for job in jobs]  # a fork pool starts its workers here
        except BaseException:
            self.close()
            raise
        self._done = as_completed(self.futures)
        self._left = len(self.futures)

    def __iter__(self) -> "_Pool":
        return self

    def __next__(self) -> RunRecord:
        from concurrent.futures.process import BrokenProcessPool

        from mc_sim_bringup.dataset.campaign import WorkerLostError

        if self._left == 0:
            raise StopIteration
        try:
            fut = next(self._done)
            self._left -= 1
            try:
                return fut.result()
            except BrokenProcessPool:
                raise WorkerLostError("a worker process died (killed, or out of memory)") from None
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        """Stop the pool; terminate the workers if runs are still going."""
        pool, self.pool = getattr(self, "pool", None), None
        if pool is None:
            return
        if getattr(self, "_left", 1):
            for proc in list((getattr(pool, "_processes", None) or {}).values()):
                proc.terminate()
        pool.shutdown(wait=False, cancel_futures=True)


def _pool_worker_init(parent: int, close_fds: tuple[int, ...] = ()) -> None:
    """Pool worker set-up: Ctrl-C is the client's to handle, and (Linux) the worker is
    killed when the client dies, so no orphan keeps writing into the data set; a forked
    worker closes the client's descriptors ``close_fds`` (its copy of the campaign's lock
    would hold the lock after the client released it)."""
    import os
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    for fd in close_fds:
        try:
            os.close(fd)
        except OSError:
            pass
    if sys.platform.startswith("linux"):
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    if os.getppid() != parent:  # the client died before prctl took effect
        os._exit(1)
