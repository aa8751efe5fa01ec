"""The MC5's direct engine: spindle drive, x feed drive and milling process coupled in
one compiled loop (no ROS), the reference of the coupling error.

Coupling at step k (time t_k = k dt), the same for every step:

1. set points and fault events of step k are applied (timeline tables);
2. the milling process takes the spindle angle phi_SH(t_k) and table travel x_T(t_k) and
   gives F_x, F_y, F_z and the spindle load torque M at t_k;
3. if k is a sampling step, all states at t_k are recorded;
4. both drives advance to t_{k+1} with M(t_k) and F_x(t_k) held over the step.

The loop runs in chunks of simulated time through the one recording loop
(:func:`~mc_sim_bringup.engines.recording.record_run`): after each chunk the samples go to
the bag, so a run that stops (numerical blow-up, Ctrl-C) leaves a readable bag.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

from mc_sim_core.errors import SimulationError
from mc_sim_core.jit import kernel
from mc_sim_core.params import as_jit
from mc_sim_core.topics import TOPICS, Topic, teeth_topic
from mc_sim_drives import dc_spindle_drive as spindle_drive
from mc_sim_drives import pmsm_feed_drive as feed_drive
from mc_sim_process import milling
from mc_sim_core.steps import step_index
from mc_sim_process.faults import breakage_status, runout_status
from mc_sim_process.timeline import setpoint_at_inline

from mc_sim_bringup.engines.recording import Events, Recording, RunResult, bag_metadata, measured_channels, \
    record_run
from mc_sim_bringup.scenario import Scenario

#: outputs of the milling process at a step: forces (N) and spindle load torque (N m)
PROCESS_OUT = ("Fx", "Fy", "Fz", "M")
#: columns of :attr:`RunResult.passes`
PASS_COLS = ("t", "tooth", "fz_max", "h_max", "Fc_max")
MODELS = ("spindle", "feed_x", "process")


@kernel
def _run_chunk(k0, k1, n_steps, dt, decim, s_sd, buf_sd, p_sd, s_fd, p_fd, xb, teeth, p_ml, out,
               sp_k, sp_w, fx_k, fx_x0, fx_v, cut_k, cut_d, cut_f, brk_k, brk_tooth,
               rec_sd, rec_fd, rec_out, rec_h, rec_nc, passes, n_pass):
    """Steps k0 <= k < k1. Returns (status, k): status 0 ok, else 1000*model + state + 1."""
    z = teeth.shape[0]
    for k in range(k0, k1):
        # 1. set points and faults of step k
        w_set, x_set, v_set, _, _ = setpoint_at_inline(k, dt, sp_k, sp_w, fx_k, fx_x0, fx_v, cut_k, cut_d, cut_f)
        for i in range(brk_k.shape[0]):
            if brk_k[i] == k:
                teeth[brk_tooth[i], milling.COL_BROKEN] = 1.0
        # 2. process at t_k
        done = milling.step_inline(xb, teeth, p_ml, s_sd[spindle_drive.PHI_SH], s_fd[feed_drive.X_T], out)
        if done > 0:
            x_A = s_fd[feed_drive.X_T] + p_ml.x_A0
            n_pass[0] = min(milling.log_passes(teeth, passes, n_pass[0], k * dt, x_A), passes.shape[0])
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
                rec_h[r, i] = teeth[i, milling.COL_H]
            rec_nc[r, 0] = w_set
            rec_nc[r, 1] = x_set
            rec_nc[r, 2] = v_set
        # 4. drives to t_{k+1}
        if k < n_steps:
            spindle_drive.step_inline(s_sd, buf_sd, p_sd, w_set, out[3], dt)
            feed_drive.step_inline(s_fd, p_fd, x_set, out[0], dt)
    return 0, k1


class RowBuffers:
    """Record-row arrays reused by the runs one after the other in one process (a data
    set's worker): no fresh memory, so no page faults, per run. The arrays of a run are
    valid until the next run takes them; rows past the last recorded one hold an earlier
    run's numbers (the engine reads only recorded rows)."""

    def __init__(self) -> None:
        self._arrays: dict[int, np.ndarray] = {}

    def take(self, i: int, n: int, width: int) -> np.ndarray:
        """Array ``i`` as ``n`` rows of ``width`` float64 (C-contiguous)."""
        a = self._arrays.get(i)
        if a is None or a.shape[0] < n or a.shape[1] != width:
            a = self._arrays[i] = np.zeros((n, width))
        return a[:n]


class DirectEngine:
    """Runs one MC5 scenario with all models in one compiled loop.

    Args:
        scenario: a validated scenario of kind ``mc5``.
        rows: reuse these record-row arrays (:class:`RowBuffers`: valid until the next
            run with them) instead of new ones.
    """

    def __init__(self, scenario: Scenario, rows: "RowBuffers | None" = None) -> None:
        self.scenario = scn = scenario
        m = scn.machine
        self.p_sd = as_jit(m.spindle)
        self.p_fd = as_jit(m.feed_x)
        self.s_sd, self.buf_sd = spindle_drive.initial_state(m.spindle, scn.dt)
        self.s_fd = feed_drive.initial_state(m.feed_x)
        self.xb, self.teeth = milling.initial_state(scn.process, phi0=float(self.s_sd[spindle_drive.PHI_SH]),
                                                    x_T0=float(self.s_fd[feed_drive.X_T]))
        self.p_ml = milling.kernel_params(scn.process)
        self.out = np.zeros(4)
        self.tables = scn.timeline.tables(scn.dt, m.spindle.i_B * m.spindle.i_G)
        z = len(scn.process.radii)
        max_rpm = max((s.rpm for s in scn.timeline.spindle), default=0.0)
        self.passes = np.zeros((int(z * max_rpm / 60 * 1.3 * scn.duration) + 4 * z + 16, milling.N_PASS_COLS))
        self.n_pass = np.zeros(1, dtype=np.int64)
        self.n_rows = scn.n_steps // scn.decimation + 1
        self.period_ns = scn.decimation * round(scn.dt * 1e9)
        widths = (self.s_sd.shape[0], self.s_fd.shape[0], 4, z, 3)
        new = rows.take if rows is not None else (lambda i, n, w: np.zeros((n, w)))
        self.rec = tuple(new(i, self.n_rows, w) for i, w in enumerate(widths))
        self._k = 0

    def run(self, *, bag: bool = True, chunk_s: float = 0.1, overwrite: bool = False) -> RunResult:
        """Run to the end; record samples; write the bag if ``bag``.

        Raises:
            SimulationError: a state became NaN/inf; the bag holds every sample before it.
        """
        scn = self.scenario
        self._kernel(0, 0)  # load (or compile) the kernel outside the timing
        rec = Recording(topics=bag_topics(scn), metadata=bag_metadata(scn, "direct") if bag else {},
                        events=scenario_events(scn, scn.output.period), measured=measured_channels(scn),
                        sample_rate=1.0 / scn.output.period,
                        chunk_rows=max(1, int(round(chunk_s / scn.dt / scn.decimation))))
        return record_run(scn, self, rec, bag=bag, overwrite=overwrite)

    def run_to_end(self) -> None:
        """Every step in one kernel call, no bag and no :class:`RunResult`: the recorded
        state rows stay in :attr:`rec` (spindle, feed, process outputs, chip thickness,
        set points; the numbers of :meth:`run`, which steps the same loop chunk by chunk).

        Raises:
            SimulationError: a state became NaN/inf.
        """
        _, error = self.advance(self.n_rows)
        if error is not None:
            raise error

    def _kernel(self, k0: int, k1: int) -> tuple[int, int]:
        scn, tb = self.scenario, self.tables
        return _run_chunk(k0, k1, scn.n_steps, scn.dt, scn.decimation, self.s_sd, self.buf_sd, self.p_sd, self.s_fd,
                          self.p_fd, self.xb, self.teeth, self.p_ml, self.out, tb["sp_k"], tb["sp_w"], tb["fx_k"],
                          tb["fx_x0"], tb["fx_v"], tb["cut_k"], tb["cut_d"], tb["cut_f"], tb["brk_k"], tb["brk_tooth"], *self.rec, self.passes, self.n_pass)

    def advance(self, hi: int) -> tuple[int, SimulationError | None]:
        """Steps up to the one of row ``hi`` (exclusive); see :class:`~.recording.Stepper`."""
        scn = self.scenario
        decim = scn.decimation
        k1 = min(hi * decim, scn.n_steps + 1)
        status, kf = self._kernel(self._k, k1)
        k_end = kf if status else k1
        self._k = k1
        done = (k_end - 1) // decim + 1 if k_end > 0 else 0
        if not status:
            return done, None
        model = MODELS[status // 1000]
        idx = status % 1000 - 1
        names = {"spindle": spindle_drive.STATE_NAMES, "feed_x": feed_drive.STATE_NAMES, "process": PROCESS_OUT}[model]
        state = self.s_sd if model == "spindle" else self.s_fd if model == "feed_x" else self.out
        return done, SimulationError(model, names[idx], kf * scn.dt, float(state[idx]))

    def signals(self, lo: int, hi: int) -> dict[str, np.ndarray]:
        rsd, rfd, rout, rh, rnc = (r[lo:hi] for r in self.rec)
        return mc5_signals(self.scenario, rsd, rfd, rout, rnc, rh=rh)

    def extra(self, n: int) -> dict[str, Any]:
        scn = self.scenario
        return {"t": np.arange(n) * scn.decimation * scn.dt, "h": self.rec[3][:n].copy(),
                "passes": self.passes[: self.n_pass[0], : len(PASS_COLS)].copy()}


def mc5_signals(scn: Scenario, rsd: np.ndarray, rfd: np.ndarray, rout: np.ndarray, rnc: np.ndarray,
                rload: np.ndarray | None = None, rh: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Named signals from recorded state matrices; ``rload`` is the applied (mean) load, or
    None for the tight loop, which applies the instantaneous forces over each step; ``rh``
    the per-tooth chip thickness (ground truth ``truth.h_i`` and ``truth.F_c_i``)."""
    sig: dict[str, np.ndarray] = {}
    if rh is not None:
        fc = milling.cutting_forces(scn.process, rh)
        for i in range(rh.shape[1]):
            sig[f"truth.h_{i + 1}"] = rh[:, i]
            sig[f"truth.F_c_{i + 1}"] = fc[:, i]
    for i, name in enumerate(spindle_drive.STATE_NAMES):
        sig[f"spindle.{name}"] = rsd[:, i]
    for i, name in enumerate(feed_drive.STATE_NAMES):
        sig[f"feed_x.{name}"] = rfd[:, i]
    for i, name in enumerate(PROCESS_OUT):
        sig[f"process.{name}"] = rout[:, i]
    for i, name in enumerate(PROCESS_OUT):
        sig[f"process.load_{name}"] = rout[:, i] if rload is None else rload[:, i]
    sig["spindle.M_drive_SH"] = scn.machine.spindle.i_G * rsd[:, spindle_drive.M_G]
    sig["feed_x.M_MF"] = scn.machine.feed_x.k_T * rfd[:, feed_drive.I_MF]
    sig["nc.omega_M_set"] = rnc[:, 0]
    sig["nc.x_set"] = rnc[:, 1]
    sig["nc.v_set"] = rnc[:, 2]
    return sig


def bag_topics(scn: Scenario) -> tuple[Topic, ...]:
    """Per-sample topics of an MC5 bag: the machine's table plus the ground truth."""
    return (*TOPICS, teeth_topic(len(scn.process.radii)))


def scenario_events(scn: Scenario, period: float) -> Events:
    """Ground-truth events of the scenario's faults as (stamp ns, statuses): run-out per
    tooth at 0, each breakage stamped with the sample (period ``period`` s) whose interval
    holds the step at which it takes effect (the node graph's tick)."""
    decim = int(round(period / scn.dt))
    per_ns = int(round(period * 1e9))
    out: dict[int, list] = {0: [runout_status(scn.process.radii)]}
    for f in scn.timeline.faults:
        out.setdefault((step_index(f.t, scn.dt) // decim) * per_ns, []).append(breakage_status(f, scn.dt))
    return sorted(out.items())


def milling_metadata(scn: Scenario) -> str:
    """``mc_sim.material`` of a milling bag: the material's name and Kienzle constants."""
    return json.dumps({"name": scn.material_name, **scn.process.material.__dict__})
