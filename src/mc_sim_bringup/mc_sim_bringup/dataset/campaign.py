"""Campaign bookkeeping that makes ``mc-sim dataset`` resumable.

A data set directory ``<out>`` holds, beside ``scenarios/``, ``bags/`` and ``labels.*``:

* ``campaign.json``: the options the directory is being made with (mc-sim version and
  generator format, seed, n, bags, base scenario path and the SHA-256 of the base, machine
  and materials files, generator config but its test fraction, sensor profile). A command with other options refuses with a
  ConfigError naming this file and the first differing key, unless ``--overwrite``,
  which starts over.
* ``complete/run_NNNN.json``: the completion marker, written by the worker (atomically,
  last) once run NNNN is complete: the run's label row, the campaign digest, and the
  SHA-256 of its scenario file and of every file of its bag.
* ``bags/.partial/<token>/run_NNNN/``: a bag being written (``<token>``: a random name,
  one per worker process and thread). When it is closed it is renamed to
  ``bags/run_NNNN`` (one ``rename`` on one file system: atomic), then the marker is
  written. A bag under its final name is therefore complete.
* ``.lock``: an advisory lock held by the client while it runs; a second command on the
  same directory refuses.

A restart (the same command again) skips every run whose marker verifies (same campaign,
the run drawn the same, scenario and bag checksums equal) and redoes every other run from
scratch; ``bags/.partial`` is emptied first. The client writes the labels from the
markers' rows once all runs are complete, so the labels never list a bag that is not, and
a restart rebuilds them without recomputing anything.
"""

from __future__ import annotations

import errno
import hashlib
import json
import os
import shutil
import sys
import threading
import uuid
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Any

from mc_sim_core.errors import ConfigError, McSimError
from mc_sim_bringup.dataset.config import DatasetConfig
from mc_sim_bringup.dataset.draws import RunSpec
from mc_sim_bringup.dataset.labels import RunRecord

CAMPAIGN_FILE = "campaign.json"
MARKER_DIR = "complete"
PARTIAL_DIR = ".partial"
LOCK_FILE = ".lock"


class WorkerLostError(McSimError):
    """A worker process died (killed, out of memory) while it ran a run of the campaign."""


def sha256(path: Path) -> str:
    """Hex SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def campaign_options(n: int, seed: int, bags: bool, cfg: DatasetConfig, files: dict[str, Path],
                     sensors: dict) -> dict[str, Any]:
    """What a data set directory is made with (``campaign.json``); ``files`` from
    :func:`~mc_sim_bringup.dataset.scenarios.base_files`. Everything the runs depend on;
    not the test fraction (the split is the labels' business: a complete set can be
    relabelled with another one)."""
    from mc_sim_core import __version__
    from mc_sim_bringup.dataset.labels import GENERATOR_FORMAT

    config = {k: v for k, v in asdict(cfg).items() if k != "test_fraction"}
    return {"generator": "mc_sim_bringup.dataset", "version": __version__, "generator_format": GENERATOR_FORMAT,
            "seed": int(seed), "n": int(n), "bags": bool(bags), "base": str(files["base"].resolve()),
            "sha256": {k: sha256(p) for k, p in files.items()}, "config": config,
            "sensors": {ch: asdict(p) for ch, p in sorted(sensors.items())}}


def _flat(d: Any, prefix: str = "") -> dict[str, Any]:
    if isinstance(d, dict):
        out: dict[str, Any] = {}
        for k, v in d.items():
            out.update(_flat(v, f"{prefix}.{k}" if prefix else str(k)))
        return out
    return {prefix: d}


def _write_json(path: Path, doc: Any) -> None:
    """Write ``doc`` as JSON through a temporary file and a rename: readers see the old
    file or the whole new one."""
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex}.tmp")
    tmp.write_text(json.dumps(doc, indent=1, sort_keys=True) + "\n")
    os.replace(tmp, path)


def spec_from_row(row: dict, spec_class: type = RunSpec) -> Any:
    """The run spec (``spec_class``, default the MC5's RunSpec) of a label row (lists back
    to tuples)."""
    return spec_class(**{f.name: tuple(row[f.name]) if isinstance(row[f.name], list) else row[f.name]
                         for f in fields(spec_class)})


class Campaign:
    """The bookkeeping of one data set directory for one command (a context manager:
    takes the lock, checks or writes ``campaign.json``, empties ``bags/.partial``)."""

    def __init__(self, root: Path, options: dict[str, Any], *, overwrite: bool = False, gen: Any = None) -> None:
        if gen is None:
            from mc_sim_bringup.dataset.kinds import MC5 as gen
        self.gen = gen  # the machine kind's data-set generator (:mod:`.kinds`)
        self.root = Path(root)
        self.options = options
        self.overwrite = overwrite
        self.digest = hashlib.sha256(json.dumps(options, sort_keys=True).encode()).hexdigest()
        self._lock: Any = None

    @property
    def file(self) -> Path:
        return self.root / CAMPAIGN_FILE

    def marker(self, index: int) -> Path:
        """Completion marker of run ``index``."""
        return self.root / MARKER_DIR / f"run_{index:04d}.json"

    def __enter__(self) -> "Campaign":
        self.root.mkdir(parents=True, exist_ok=True)
        self._take_lock()
        try:
            self._check_options()
        except BaseException:
            self._release()
            raise
        shutil.rmtree(self.root / "bags" / PARTIAL_DIR, ignore_errors=True)
        (self.root / MARKER_DIR).mkdir(exist_ok=True)
        return self

    def __exit__(self, *exc: Any) -> None:
        if exc[0] is None:  # every run complete: no partial bag can be left
            shutil.rmtree(self.root / "bags" / PARTIAL_DIR, ignore_errors=True)
        self._release()

    def lock_fds(self) -> tuple[int, ...]:
        """The descriptor of the held lock (empty if none): pool workers forked while
        the lock is held close their copy."""
        return (self._lock.fileno(),) if self._lock is not None else ()

    def _take_lock(self) -> None:
        if sys.platform == "win32":  # pragma: no cover - advisory lock on POSIX only
            return
        import fcntl

        fh = open(self.root / LOCK_FILE, "a+")
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.close()
            raise ConfigError(str(self.root), "--out", "another `mc-sim dataset` is writing into this directory "
                              f"(it holds {LOCK_FILE}); wait for it or choose another --out") from None
        self._lock = fh

    def _release(self) -> None:
        if self._lock is not None:
            self._lock.close()  # closing the file drops the flock
            self._lock = None

    def _check_options(self) -> None:
        old = None
        if self.file.exists():
            try:
                old = json.loads(self.file.read_text())
            except ValueError as exc:
                if not self.overwrite:
                    raise ConfigError(str(self.file), "", f"not readable as JSON ({exc}); pass --overwrite to "
                                      "start over") from None
        elif not self.overwrite:
            stale = sorted(p.name for p in (self.root / "bags").glob("run_*") if p.is_dir())
            if stale:
                raise ConfigError(str(self.root / "bags" / stale[0]), "output.bag",
                                  f"bag directory exists already ({len(stale)} bags, no {CAMPAIGN_FILE}: not made "
                                  "by this version or another command); choose another --out or pass --overwrite")
        if old is not None and not self.overwrite:
            new_f, old_f = _flat(self.options), _flat(old)
            for key in list(new_f) + [k for k in old_f if k not in new_f]:
                if new_f.get(key) != old_f.get(key):
                    raise ConfigError(str(self.file), key, f"this directory is being made with {old_f.get(key)!r}, "
                                      f"this command gives {new_f.get(key)!r}: rerun with the options it was made "
                                      "with to resume, choose another --out, or pass --overwrite to start over")
            return
        if self.overwrite:
            shutil.rmtree(self.root / MARKER_DIR, ignore_errors=True)
            for name in ("labels.csv", "labels.json"):
                (self.root / name).unlink(missing_ok=True)
        _write_json(self.file, self.options)

    def completed(self, spec: RunSpec, scenario: Path, bag: str | None) -> RunRecord | None:
        """The record of run ``spec.index`` from its marker, if that verifies (campaign,
        drawn conditions, scenario and bag checksums); else None. ``t`` and ``signals``
        of the record are None (not recomputed)."""
        try:
            doc = json.loads(self.marker(spec.index).read_text())
            row = doc["labels"]
            done = spec_from_row(row, self.gen.spec_class)
        except (OSError, ValueError, KeyError, TypeError):
            return None
        if (doc.get("campaign") != self.digest or replace(done, **{k: None for k in self.gen.simulated}) != spec
                or row.get("bag") != bag or doc.get("scenario") != sha256(scenario)):
            return None
        if bag is not None and not _files_match(Path(bag), doc.get("files")):
            return None
        return RunRecord(spec=done, t=None, signals=None, bag=bag)

    def discard(self, index: int, bag: str | None) -> None:
        """Forget run ``index`` before it is redone: its marker, and a bag under its final
        name (from a commit that was cut short, or an earlier campaign of this directory)."""
        self.marker(index).unlink(missing_ok=True)
        if bag is not None and Path(bag).exists():
            remove_bag(Path(bag))

    def drop_labels(self) -> None:
        """Remove the label files while runs are missing (rewritten when all are complete)."""
        for name in ("labels.csv", "labels.json"):
            (self.root / name).unlink(missing_ok=True)


def is_bag_file(name: str) -> bool:
    """A file name rosbag2 writes into a bag directory (metadata, MCAP or SQLite storage,
    a temporary file of the writer)."""
    return name == "metadata.yaml" or name.endswith((".mcap", ".tmp")) or ".db3" in name


#: what ``mc-sim plot`` writes into a bag directory by default: figures of that bag
PLOTS_DIR = "plots"


def _files_match(bag: Path, files: Any) -> bool:
    """The bag's rosbag2 files are those of the marker, byte for byte. Other entries (the
    ``plots/`` of ``mc-sim plot``, a user's notes) are not the bag's and are ignored: the
    reader ignores them too."""
    if not isinstance(files, dict) or not files or not bag.is_dir():
        return False
    if sorted(p.name for p in bag.iterdir() if is_bag_file(p.name) and not p.is_dir()) != sorted(files):
        return False
    return all(sha256(bag / name) == digest for name, digest in files.items())


def _plots_only(path: Path) -> bool:
    return path.name == PLOTS_DIR and path.is_dir() and all(q.is_file() and q.suffix == ".png"
                                                            for q in path.iterdir())


def remove_bag(path: Path) -> None:
    """Delete a bag directory that is to be redone: its rosbag2 files and the figures
    ``mc-sim plot`` wrote into it (``plots/`` holding PNG files only: they show the old
    bag). Anything else is refused (a ConfigError naming it), so no file of a user goes."""
    odd = [p.name for p in path.iterdir() if not (is_bag_file(p.name) and not p.is_dir()) and not _plots_only(p)]
    if odd:
        raise ConfigError(str(path), "output.bag", f"this bag is to be redone (it is not the one its completion "
                          f"marker names), but it holds {odd[0]}, which is not a rosbag2 file nor mc-sim plot's "
                          "figures; refusing to delete it: move it away and run the command again")
    shutil.rmtree(path)


@dataclass(frozen=True)
class Job:
    """One run as a task: what :func:`run_job` needs (picklable; paths as strings)."""

    spec: Any  # the kind's run spec (RunSpec for the MC5)
    scenario: str
    cfg: Any  # the kind's generator config
    sensors: dict
    bag: str | None  # final bag directory, or None (no bag)
    marker: str
    digest: str
    keep_signals: bool = True
    machine: str = "mc5"  # whose data-set generator simulates it (:mod:`.kinds`)


def run_job(job: Job) -> RunRecord:
    """Simulate one run, commit its bag (rename) and write its completion marker; the
    worker function of every executor (in-process, process pool, Dask)."""
    from mc_sim_bringup.dataset.kinds import dataset_kind

    gen = dataset_kind(job.machine)
    partial = None
    if job.bag is not None:
        final = Path(job.bag)
        partial = final.parent / PARTIAL_DIR / _worker_token() / final.name
    try:
        hashes: dict[str, str] = {}  # hashed while written
        rec = gen.simulate(job.spec, Path(job.scenario), job.cfg, job.sensors, bag=job.bag is not None,
                           bag_dir=partial, hashes=hashes)
        files = {}
        if partial is not None:
            files = {p.name: hashes.get(p.name) or sha256(p) for p in sorted(partial.iterdir())}
            _commit(partial, final)
        _write_json(Path(job.marker), {"index": job.spec.index, "campaign": job.digest,
                                       "labels": gen.labels_row(rec.spec, rec.bag),
                                       "scenario": sha256(Path(job.scenario)),
                                       "files": files})
    finally:
        if partial is not None and partial.exists():  # cut short: not committed
            shutil.rmtree(partial, ignore_errors=True)
    if not job.keep_signals:
        rec = replace(rec, t=None, signals=None)
    return rec


_TOKEN = threading.local()


def _worker_token() -> str:
    """The name of this worker's (process and thread) directory under ``bags/.partial``:
    random, made once per worker and kept for all its runs (one directory operation less
    per run than a directory per run; the client empties ``bags/.partial``)."""
    token = getattr(_TOKEN, "value", None)
    if token is None or token[0] != os.getpid():  # none yet, or inherited through a fork
        token = _TOKEN.value = (os.getpid(), uuid.uuid4().hex)
    return token[1]


def _commit(partial: Path, final: Path) -> None:
    """Move a closed bag to its final name (replacing a stale one)."""
    if final.exists():
        remove_bag(final)
    try:
        os.rename(partial, final)
    except OSError as exc:
        # another attempt of the same run (a task Dask ran twice) got there first: its
        # bag is the same (the run is a function of seed and index), keep it
        if exc.errno not in (errno.EEXIST, errno.ENOTEMPTY) or not (final / "metadata.yaml").exists():
            raise
