"""The one recording run loop of every engine and the data-set generator.

An engine supplies a :class:`Stepper` (its models and coupling: fill record rows, name
its signals); :func:`record_run` does the rest the same way for all of them: open the bag
sink with the run's metadata, advance chunk by chunk, apply the sensor model, write the
ground-truth events before the samples they precede, close the bag in ``finally`` (a run
that stops early leaves a readable bag of every row before) and build the
:class:`RunResult`. A numerical blow-up raises :class:`SimulationError` after the bag
holds every finite row.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, Sequence

import numpy as np

from mc_sim_core import __version__ as core_version
from mc_sim_core.errors import SimulationError
from mc_sim_core.machines import machine_kind
from mc_sim_core.topics import Topic

from mc_sim_bringup.scenario import Scenario

#: ground-truth events: (stamp ns, statuses), ascending in stamp
Events = list[tuple[int, list]]


@dataclass
class RunResult:
    """Sampled signals and ground truth of one run.

    Attributes:
        t: sample times, s, shape (n,).
        signals: ``<model>.<name>`` -> array (n,), SI units (see docs/topics.md);
            true values, and ``<channel>_meas`` for what each current sensor measures
            (what the bag carries; equal if noise-free).
        h: per-tooth chip thickness h_i in m, shape (n, z) (z = 0 without teeth).
        passes: one row per completed tooth pass: t_exit (s), tooth (1-based), f_z max (m),
            h max (m), F_c max (N); shape (m, 5).
        bag: bag directory, or None.
        wall_s: wall-clock seconds of the step loop (bag writing excluded).
        bag_s: wall-clock seconds spent writing the bag.
    """

    scenario: Scenario
    t: np.ndarray
    signals: dict[str, np.ndarray]
    h: np.ndarray
    passes: np.ndarray
    bag: Path | None = None
    wall_s: float = 0.0
    bag_s: float = 0.0
    messages: int = 0
    error: SimulationError | None = field(default=None, repr=False)
    #: file name -> hex SHA-256 of the bag's files (when :attr:`Recording.digest`)
    files: dict[str, str] = field(default_factory=dict)
    #: what a result read back from a bag lacks, one line per topic with missing ticks
    #: (``topic /x: 1639 of 1701 ticks, missing 1505-1569 (...)``); empty when complete
    gaps: tuple[str, ...] = ()

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall second of the step loop."""
        return self.scenario.duration / self.wall_s if self.wall_s > 0 else math.inf


class Stepper(Protocol):
    """An engine's models and coupling, as :func:`record_run` drives them.

    Rows are the recorded samples (stamp ``row * period_ns``); a complete run has
    ``n_rows`` of them.
    """

    n_rows: int
    period_ns: int

    def advance(self, hi: int) -> tuple[int, SimulationError | None]:
        """Run until rows ``[0, hi)`` are recorded; return the rows recorded and the error
        that stopped the run early (None if it did not)."""

    def signals(self, lo: int, hi: int) -> dict[str, np.ndarray]:
        """True signals of rows ``[lo, hi)``: ``<model>.<name>`` -> array (hi - lo,)."""

    def extra(self, n: int) -> dict[str, Any]:
        """``t``, ``h`` and ``passes`` of the :class:`RunResult` after ``n`` rows."""


@dataclass(frozen=True)
class Recording:
    """What a run writes besides its samples: where, with which topics, metadata and
    ground-truth events, and which channels the current sensors measure."""

    topics: tuple[Topic, ...]
    metadata: dict[str, str]
    events: Events
    measured: tuple[str, ...]
    sample_rate: float  #: Hz, the rate the current sensors sample at (1 / row period)
    chunk_rows: int = 100
    digest: bool = False  #: keep the SHA-256 of the bag's files (:attr:`RunResult.files`)


def record_run(scn: Scenario, stepper: Stepper, rec: Recording, *, bag: bool = True,
               overwrite: bool = False) -> RunResult:
    """Run ``stepper`` to the end (or its error), recording as module docstring says.

    Raises:
        SimulationError: a state became NaN/inf; the bag holds every row before it.
    """
    from mc_sim_bringup.bag import BagSink

    sink = None
    if bag and scn.output.bag is not None:
        sink = BagSink(scn.output.bag, scn.output.storage, scn.namespace, rec.metadata, overwrite=overwrite,
                       topics=rec.topics, events=True, compression=scn.output.compression, digest=rec.digest)
    rate = rec.sample_rate
    meas = Measurements(scn, rate, rec.measured)
    events = list(rec.events)
    wall = bag_s = 0.0
    written = 0
    error: SimulationError | None = None
    try:
        while written < stepper.n_rows:
            hi = min(written + rec.chunk_rows, stepper.n_rows)
            t0 = time.perf_counter()
            done, error = stepper.advance(hi)
            wall += time.perf_counter() - t0
            if sink is not None and done > written:
                t0 = time.perf_counter()
                sig = stepper.signals(written, done)
                stamps = np.arange(written, done, dtype=np.int64) * stepper.period_ns
                write_events_until(sink, events, int(stamps[-1]) + 1)
                sink.write(stamps, as_measured({**sig, **meas.apply(sig)}))
                bag_s += time.perf_counter() - t0
            written = done
            if error is not None:
                break
    finally:
        if sink is not None:
            sink.close()
    sig = stepper.signals(0, written)
    sig.update(Measurements(scn, rate, rec.measured).apply(sig))
    result = RunResult(scenario=scn, signals=sig,
                       bag=sink.path if sink is not None else None, wall_s=wall, bag_s=bag_s,
                       messages=sink.count if sink is not None else 0, error=error,
                       files=sink.sha256 if sink is not None else {}, **stepper.extra(written))
    if error is not None:
        raise error
    return result


class ArrayStepper:
    """Rows computed beforehand (``t`` s, shape (n,); ``signals`` -> arrays (n,), already
    measured), replayed through :func:`record_run` so that their bag is written by the
    same loop: the data-set generator's resampled runs."""

    def __init__(self, t: np.ndarray, signals: dict[str, np.ndarray], period_ns: int) -> None:
        self.t, self._signals, self.period_ns = t, signals, period_ns
        self.n_rows = len(t)

    def advance(self, hi: int) -> tuple[int, SimulationError | None]:
        return hi, None

    def signals(self, lo: int, hi: int) -> dict[str, np.ndarray]:
        return {k: v[lo:hi] for k, v in self._signals.items()}

    def extra(self, n: int) -> dict[str, Any]:
        return {"t": self.t[:n], "h": np.zeros((n, 0)), "passes": np.zeros((0, 5))}


class Measurements:
    """The scenario's current sensors (``scn.sensors``), fed sequentially at ``rate`` Hz.

    :meth:`apply` takes consecutive chunks of true signals and returns the measured ones:
    ``<channel>_meas`` for each of ``channels`` (the true value where the channel is
    noise-free). Chunks give the same numbers as one call (the sensors keep their state).
    """

    def __init__(self, scn: Scenario, rate: float, channels: Sequence[str]) -> None:
        from mc_sim_drives.measurement import make_sensor

        self.channels = tuple(channels)
        self.sensors = {ch: make_sensor(p, rate, scn.sensor_seed, ch, source=scn.source, key="sensors")
                        for ch, p in scn.sensors.items()}

    def apply(self, sig: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        out = {}
        for ch in self.channels:
            s = self.sensors.get(ch)
            out[f"{ch}_meas"] = s.measure_array(sig[ch]) if s is not None else sig[ch]
        return out


def measured_channels(scn: Scenario) -> tuple[str, ...]:
    """The channels the scenario's machine kind measures with current sensors."""
    return tuple(machine_kind(scn.kind).hook("measured"))


def as_measured(sig: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Signals as the bag carries them: the measured channels under their table names."""
    return {**sig, **{k[:-5]: v for k, v in sig.items() if k.endswith("_meas")}}


def write_events_until(sink: Any, events: Events, t_ns: int) -> None:
    """Write (and remove) the events stamped before ``t_ns`` (ns) to a BagSink."""
    while events and events[0][0] < t_ns:
        sink.write_events(*events.pop(0))


def bag_metadata(scn: Scenario, engine: str, **extra: str) -> dict[str, str]:
    """Custom metadata making a bag self-describing (scenario, machine, version, engine);
    ``extra`` adds or replaces ``mc_sim.<key>`` entries."""
    from mc_sim_core.yamlio import load_yaml_shared

    meta = {
        "mc_sim.version": core_version,
        "mc_sim.engine": engine,
        "mc_sim.scenario_file": scn.source,
        "mc_sim.scenario": json.dumps(scn.raw, sort_keys=True),
        "mc_sim.machine": json.dumps(load_yaml_shared(scn.machine.source), sort_keys=True),
        "mc_sim.kind": scn.kind,
        "mc_sim.material": machine_kind(scn.kind).hook("process_metadata")(scn),
        "mc_sim.sensors": json.dumps({"seed": scn.sensor_seed,
                                      **{ch: p.__dict__ for ch, p in scn.sensors.items()}}, sort_keys=True),
        "mc_sim.dt": repr(scn.dt),
        "mc_sim.period": repr(scn.output.period),
    }
    meta.update({f"mc_sim.{k}": v for k, v in extra.items()})
    return meta


def require_tick_period(scn: Scenario) -> None:
    """A lockstep run records every communication step: ``output.period`` must equal it."""
    if abs(scn.output.period - scn.comm_step) > 1e-12:
        from mc_sim_core.errors import ConfigError

        raise ConfigError(scn.source, "output.period",
                          f"a lockstep run records every communication step: must equal comm_step = {scn.comm_step:g} s")
