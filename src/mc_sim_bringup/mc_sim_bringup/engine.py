"""The direct engine: the MC5 spindle drive, x feed drive and milling process coupled in
one compiled loop (no ROS), producing sampled signals and a rosbag2 bag.

Coupling at step k (time t_k = k dt), the same for every step:

1. set points and fault events of step k are applied (timeline tables);
2. the milling process takes the spindle angle phi_SH(t_k) and table travel x_T(t_k) and
   gives F_x, F_y, F_z and the spindle load torque M at t_k;
3. if k is a sampling step, all states at t_k are recorded;
4. both drives advance to t_{k+1} with M(t_k) and F_x(t_k) held over the step.

The loop runs in chunks of simulated time; after each chunk the samples go to the bag, so
a run that stops (numerical blow-up, Ctrl-C) leaves a readable bag of everything before.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mc_sim_core import __version__ as core_version
from mc_sim_core.errors import SimulationError
from mc_sim_core.jit import kernel
from mc_sim_core.machines import machine_kind
from mc_sim_core.params import as_jit
from mc_sim_drives import dc_spindle_drive as sd
from mc_sim_drives import pmsm_feed_drive as fd
from mc_sim_process import milling as ml
from mc_sim_process.faults import breakage_status, runout_status
from mc_sim_core.topics import TOPICS, Topic, teeth_topic

from mc_sim_bringup.scenario import Scenario

PROCESS_OUT = ("Fx", "Fy", "Fz", "M")
PASS_COLS = ("t", "tooth", "fz_max", "h_max", "Fc_max")
_MODELS = ("spindle", "feed_x", "process")


@kernel
def _run_chunk(k0, k1, n_steps, dt, decim, s_sd, buf_sd, p_sd, s_fd, p_fd, xb, teeth, p_ml, out,
               sp_k, sp_w, fx_k, fx_x0, fx_v, brk_k, brk_tooth,
               rec_sd, rec_fd, rec_out, rec_h, rec_nc, passes, n_pass):
    """Steps k0 <= k < k1. Returns (status, k): status 0 ok, else 1000*model + state + 1."""
    z = teeth.shape[0]
    for k in range(k0, k1):
        # 1. set points and faults of step k
        w_set = 0.0
        for i in range(sp_k.shape[0]):
            if sp_k[i] <= k:
                w_set = sp_w[i]
        x_set = 0.0
        v_set = 0.0
        for i in range(fx_k.shape[0]):
            if fx_k[i] <= k:
                v_set = fx_v[i]
                x_set = fx_x0[i] + fx_v[i] * (k - fx_k[i]) * dt
        for i in range(brk_k.shape[0]):
            if brk_k[i] == k:
                teeth[brk_tooth[i], ml.COL_BROKEN] = 1.0
        # 2. process at t_k
        done = ml.step(xb, teeth, p_ml, s_sd[sd.PHI_SH], s_fd[fd.X_T], out)
        if done > 0:
            n_pass[0] = min(ml.log_passes(teeth, passes, n_pass[0], k * dt, s_fd[fd.X_T] + p_ml.x_A0),
                            passes.shape[0])
        # 3. record
        if k % decim == 0:
            r = k // decim
            for i in range(s_sd.shape[0]):
                v = s_sd[i]
                if not math.isfinite(v):
                    return 1000 * 0 + i + 1, k
                rec_sd[r, i] = v
            for i in range(s_fd.shape[0]):
                v = s_fd[i]
                if not math.isfinite(v):
                    return 1000 * 1 + i + 1, k
                rec_fd[r, i] = v
            for i in range(4):
                v = out[i]
                if not math.isfinite(v):
                    return 1000 * 2 + i + 1, k
                rec_out[r, i] = v
            for i in range(z):
                rec_h[r, i] = teeth[i, ml.COL_H]
            rec_nc[r, 0] = w_set
            rec_nc[r, 1] = x_set
            rec_nc[r, 2] = v_set
        # 4. drives to t_{k+1}
        if k < n_steps:
            sd.step_inline(s_sd, buf_sd, p_sd, w_set, out[3], dt)
            fd.step_inline(s_fd, p_fd, x_set, out[0], dt)
    return 0, k1


@dataclass
class RunResult:
    """Sampled signals and ground truth of one run.

    Attributes:
        t: sample times, s, shape (n,).
        signals: ``<model>.<name>`` -> array (n,), SI units (see the README topic table);
            ``spindle.I_A`` and ``feed_x.I_MF`` are the true currents, ``*_meas`` what the
            current sensors measure (what the bag carries; equal if noise-free).
        h: per-tooth chip thickness h_i in m, shape (n, z).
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
    #: what a result read back from a bag lacks, one line per topic with missing ticks
    #: (``topic /x: 1639 of 1701 ticks, missing 1505-1569 (...)``); empty when complete
    gaps: tuple[str, ...] = ()

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall second of the step loop."""
        return self.scenario.duration / self.wall_s if self.wall_s > 0 else math.inf


class DirectEngine:
    """Runs one scenario with all models in one compiled loop.

    Args:
        scenario: a validated scenario.
    """

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        scn = scenario
        m = scn.machine
        self.p_sd = as_jit(m.spindle)
        self.p_fd = as_jit(m.feed_x)
        self.s_sd, self.buf_sd = sd.initial_state(m.spindle, scn.dt)
        self.s_fd = fd.initial_state(m.feed_x)
        self.xb, self.teeth = ml.initial_state(scn.process, phi0=float(self.s_sd[sd.PHI_SH]),
                                               x_T0=float(self.s_fd[fd.X_T]))
        self.p_ml = ml.kernel_params(scn.process)
        self.out = np.zeros(4)
        ratio = m.spindle.i_B * m.spindle.i_G
        self.tables = scn.timeline.tables(scn.dt, ratio)
        z = len(scn.process.radii)
        max_rpm = max((s.rpm for s in scn.timeline.spindle), default=0.0)
        self.passes = np.zeros((int(z * max_rpm / 60 * 1.3 * scn.duration) + 4 * z + 16, ml.N_PASS_COLS))
        self.n_pass = np.zeros(1, dtype=np.int64)

    def run(self, *, bag: bool = True, chunk_s: float = 0.1, overwrite: bool = False) -> RunResult:
        """Run to the end; record samples; write the bag if ``bag``.

        Raises:
            SimulationError: a state became NaN/inf; the bag holds every sample before it.
        """
        from mc_sim_bringup.bag import BagSink

        scn = self.scenario
        n_steps, decim = scn.n_steps, scn.decimation
        n_samp = n_steps // decim + 1
        z = self.teeth.shape[0]
        rec_sd = np.zeros((n_samp, self.s_sd.shape[0]))
        rec_fd = np.zeros((n_samp, self.s_fd.shape[0]))
        rec_out = np.zeros((n_samp, 4))
        rec_h = np.zeros((n_samp, z))
        rec_nc = np.zeros((n_samp, 3))
        sink = None
        if bag and scn.output.bag is not None:
            sink = BagSink(scn.output.bag, scn.output.storage, scn.namespace, bag_metadata(scn), overwrite=overwrite,
                           topics=bag_topics(scn), events=True)
        events = scenario_events(scn, scn.output.period)
        meas = Measurements(scn, 1.0 / scn.output.period)
        tb = self.tables
        chunk = max(1, int(round(chunk_s / scn.dt / decim))) * decim
        wall = 0.0
        bag_s = 0.0
        written = 0
        error: SimulationError | None = None
        k = 0
        args = (self.s_sd, self.buf_sd, self.p_sd, self.s_fd, self.p_fd, self.xb, self.teeth, self.p_ml, self.out,
                tb["sp_k"], tb["sp_w"], tb["fx_k"], tb["fx_x0"], tb["fx_v"], tb["brk_k"], tb["brk_tooth"],
                rec_sd, rec_fd, rec_out, rec_h, rec_nc, self.passes, self.n_pass)
        _run_chunk(0, 0, n_steps, scn.dt, decim, *args)  # load (or compile) the kernel outside the timing
        try:
            while k <= n_steps:
                k1 = min(k + chunk, n_steps + 1)
                t0 = time.perf_counter()
                status, kf = _run_chunk(k, k1, n_steps, scn.dt, decim, *args)
                wall += time.perf_counter() - t0
                k_end = kf if status else k1
                n_done = (k_end - 1) // decim + 1 if k_end > 0 else 0
                if sink is not None and n_done > written:
                    t0 = time.perf_counter()
                    sig = _signals(scn, rec_sd[written:n_done], rec_fd[written:n_done],
                                   rec_out[written:n_done], rec_nc[written:n_done], rh=rec_h[written:n_done])
                    stamps = np.arange(written, n_done, dtype=np.int64) * decim * round(scn.dt * 1e9)
                    write_events_until(sink, events, int(stamps[-1]) + 1)
                    sink.write(stamps, as_measured({**sig, **meas.apply(sig)}))
                    bag_s += time.perf_counter() - t0
                written = n_done
                if status:
                    model = _MODELS[status // 1000]
                    idx = status % 1000 - 1
                    names = {"spindle": sd.STATE_NAMES, "feed_x": fd.STATE_NAMES, "process": PROCESS_OUT}[model]
                    state = self.s_sd if model == "spindle" else self.s_fd if model == "feed_x" else self.out
                    error = SimulationError(model, names[idx], kf * scn.dt, float(state[idx]))
                    break
                k = k1
        finally:
            if sink is not None:
                sink.close()
        n = written
        sig = _signals(scn, rec_sd[:n], rec_fd[:n], rec_out[:n], rec_nc[:n], rh=rec_h[:n])
        sig.update(Measurements(scn, 1.0 / scn.output.period).apply(sig))
        result = RunResult(
            scenario=scn,
            t=np.arange(n) * decim * scn.dt,
            signals=sig,
            h=rec_h[:n].copy(),
            passes=self.passes[: self.n_pass[0], : len(PASS_COLS)].copy(),
            bag=sink.path if sink is not None else None,
            wall_s=wall,
            bag_s=bag_s,
            messages=sink.count if sink is not None else 0,
            error=error,
        )
        if error is not None:
            raise error
        return result


def _signals(scn: Scenario, rsd: np.ndarray, rfd: np.ndarray, rout: np.ndarray, rnc: np.ndarray,
             rload: np.ndarray | None = None, rh: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Named signals from recorded state matrices; ``rload`` is the applied (mean) load, or
    None for the tight loop, which applies the instantaneous forces over each step; ``rh``
    the per-tooth chip thickness (ground truth ``truth.h_i`` and ``truth.F_c_i``)."""
    sig: dict[str, np.ndarray] = {}
    if rh is not None:
        fc = ml.cutting_forces(scn.process, rh)
        for i in range(rh.shape[1]):
            sig[f"truth.h_{i + 1}"] = rh[:, i]
            sig[f"truth.F_c_{i + 1}"] = fc[:, i]
    for i, name in enumerate(sd.STATE_NAMES):
        sig[f"spindle.{name}"] = rsd[:, i]
    for i, name in enumerate(fd.STATE_NAMES):
        sig[f"feed_x.{name}"] = rfd[:, i]
    for i, name in enumerate(PROCESS_OUT):
        sig[f"process.{name}"] = rout[:, i]
    for i, name in enumerate(PROCESS_OUT):
        sig[f"process.load_{name}"] = rout[:, i] if rload is None else rload[:, i]
    sig["spindle.M_drive_SH"] = scn.machine.spindle.i_G * rsd[:, sd.M_G]
    sig["feed_x.M_MF"] = scn.machine.feed_x.k_T * rfd[:, fd.I_MF]
    sig["nc.omega_M_set"] = rnc[:, 0]
    sig["nc.x_set"] = rnc[:, 1]
    sig["nc.v_set"] = rnc[:, 2]
    return sig


class Measurements:
    """The scenario's current sensors (``scn.sensors``), fed sequentially at ``rate`` Hz.

    :meth:`apply` takes consecutive chunks of true signals and returns the measured ones:
    ``<channel>_meas`` for each measured channel (the true value where the channel is
    noise-free). Chunks give the same numbers as one call (the sensors keep their state).
    """

    def __init__(self, scn: Scenario, rate: float, channels: tuple[str, ...] | None = None) -> None:
        from mc_sim_drives.measurement import CHANNELS, make_sensor

        self.channels = channels if channels is not None else CHANNELS  # default: the MC5's
        self.sensors = {ch: make_sensor(p, rate, scn.sensor_seed, ch, source=scn.source, key="sensors")
                        for ch, p in scn.sensors.items()}

    def apply(self, sig: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        out = {}
        for ch in self.channels:
            s = self.sensors.get(ch)
            out[f"{ch}_meas"] = s.measure_array(sig[ch]) if s is not None else sig[ch]
        return out


def as_measured(sig: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Signals as the bag carries them: the measured channels under their table names."""
    return {**sig, **{k[:-5]: v for k, v in sig.items() if k.endswith("_meas")}}


def bag_topics(scn: Scenario) -> tuple[Topic, ...]:
    """Per-sample topics of a scenario's bag: the machine's table plus the ground truth."""
    return (*TOPICS, teeth_topic(len(scn.process.radii)))


def scenario_events(scn: Scenario, period: float) -> list[tuple[int, list]]:
    """Ground-truth events of the scenario's faults as (stamp ns, statuses): run-out per
    tooth at 0, each breakage stamped with the sample (period ``period`` s) whose interval
    holds the step at which it takes effect (the node graph's tick)."""
    decim = int(round(period / scn.dt))
    per_ns = int(round(period * 1e9))
    out: dict[int, list] = {0: [runout_status(scn.process.radii)]}
    for f in scn.timeline.faults:
        k = int(math.ceil(f.t / scn.dt - 1e-9))
        out.setdefault((k // decim) * per_ns, []).append(breakage_status(f, scn.dt))
    return sorted(out.items())


def write_events_until(sink, events: list, t_ns: int) -> None:
    """Write (and remove) the events stamped before ``t_ns`` (ns) to a BagSink."""
    while events and events[0][0] < t_ns:
        sink.write_events(*events.pop(0))


def bag_metadata(scn: Scenario) -> dict[str, str]:
    """Custom metadata making a bag self-describing (scenario, machine, version)."""
    from mc_sim_core.yamlio import load_yaml

    return {
        "mc_sim.version": core_version,
        "mc_sim.engine": "direct",
        "mc_sim.scenario_file": scn.source,
        "mc_sim.scenario": json.dumps(scn.raw, sort_keys=True),
        "mc_sim.machine": json.dumps(load_yaml(scn.machine.source), sort_keys=True),
        "mc_sim.kind": scn.kind,
        "mc_sim.material": machine_kind(scn.kind).hook("process_metadata")(scn),
        "mc_sim.sensors": json.dumps({"seed": scn.sensor_seed,
                                      **{ch: p.__dict__ for ch, p in scn.sensors.items()}}, sort_keys=True),
        "mc_sim.dt": repr(scn.dt),
        "mc_sim.period": repr(scn.output.period),
    }


def milling_metadata(scn: Scenario) -> str:
    """``mc_sim.material`` of a milling bag: the material's name and Kienzle constants."""
    return json.dumps({"name": scn.material_name, **scn.process.material.__dict__})


def turning_metadata(scn: Scenario) -> str:
    """``mc_sim.material`` of a turning bag: the force model and the workpiece radius."""
    return json.dumps({"force_model": scn.process.force_model, **scn.process.force.__dict__, "r_WP": scn.process.r_WP})


def mc5_engine(scn: Scenario, name: str) -> tuple[Any, str]:
    """The MC5's engine ``direct`` (tight coupling) or ``lockstep`` (the graph's, no ROS), and its label."""
    if name == "direct":
        return DirectEngine(scn), "direct engine (tight coupling)"
    from mc_sim_bringup.lockstep import LockstepEngine

    return LockstepEngine(scn), "lockstep engine (node-graph coupling, no ROS)"
