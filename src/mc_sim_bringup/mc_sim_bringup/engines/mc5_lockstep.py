"""The lockstep engine: the node graph's coupling scheme, run without ROS.

Every participant of the node graph works on communication steps ("ticks") of
``comm_step`` s (default 1 ms, ``substeps`` = comm_step / dt integration steps). At tick k
(time t_k) each participant computes its tick-k outputs from the other participants'
tick k-1 outputs only (a Jacobi scheme, so the order in which nodes run never matters):

* NC set points: the timeline at t_k (a function of time only).
* spindle drive: advances t_{k-1} -> t_k with the motor speed set point of NC tick k-1 and
  the spindle load torque ``process/load`` of tick k-1; publishes its state at t_k.
* feed axis: advances t_{k-1} -> t_k following the ramp x_set(k-1) + v_set(k-1) (t - t_{k-1})
  with the load F_x of tick k-1; publishes its state at t_k.
* cutting process: with the spindle angle/speed and table position/velocity of tick k-1
  (and those of tick k-2, which it kept) it commits the border line over [t_{k-2}, t_{k-1})
  on the actual motion between the two states (corrector), then predicts the interval
  [t_k, t_{k+1}), one tick ahead of the drives, from there on the kinematics extrapolated
  with their acceleration (predictor, undone afterwards: a prediction never removes
  material); it publishes the instantaneous forces at t_k (``process/wrench``) and their
  mean over the interval (``process/load``), which the drives apply over [t_k, t_{k+1}]
  at tick k+1.

At tick 0 nothing advances: each participant publishes its initial state (the process
computes [t_0, t_1) from the machine at rest). :class:`LockstepEngine` runs exactly these
calls in one Python loop, so the node graph and this engine give identical numbers; it
records every tick through the one recording loop
(:func:`~mc_sim_bringup.engines.recording.record_run`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mc_sim_core.errors import SimulationError
from mc_sim_drives import dc_spindle_drive as spindle_drive
from mc_sim_drives import pmsm_feed_drive as feed_drive
from mc_sim_drives.dc_spindle_drive import DcSpindleDrive
from mc_sim_drives.pmsm_feed_drive import PmsmFeedDrive
from mc_sim_process.faults import breakage_schedule
from mc_sim_process.milling import MillingProcess

from mc_sim_bringup.engines.mc5_direct import PROCESS_OUT, bag_topics, mc5_signals, scenario_events
from mc_sim_bringup.engines.recording import Recording, RunResult, bag_metadata, measured_channels, record_run, \
    require_tick_period
from mc_sim_bringup.scenario import Scenario


class LockstepEngine:
    """Runs an MC5 scenario with the node graph's coupling (see the module docstring)."""

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scn = scenario
        self.spindle = DcSpindleDrive(scn.machine.spindle, scn.dt)
        self.feed = PmsmFeedDrive(scn.machine.feed_x, scn.dt)
        self.process = MillingProcess(scn.process)
        self.tables = scn.timeline.tables(scn.dt, scn.machine.spindle.i_B * scn.machine.spindle.i_G)
        self.breaks = breakage_schedule(scn.timeline.faults, scn.dt, scn.substeps)
        self.n_rows = scn.n_ticks + 1
        self.period_ns = round(scn.comm_step * 1e9)
        z = len(scn.process.radii)
        n = self.n_rows
        #: recorded rows: spindle state, feed state, process first-step output, mean load, h_i, NC
        self.rec = (np.zeros((n, spindle_drive.N_STATES)), np.zeros((n, feed_drive.N_STATES)), np.zeros((n, 4)),
                    np.zeros((n, 4)), np.zeros((n, z)), np.zeros((n, 3)))
        self._k = 0
        self._sp_prev = self._load_prev = None
        self._kin_prev = (0.0, 0.0, 0.0, 0.0)  # phi_SH, omega_SH, x_T, v_T before tick 0: at rest

    def run(self, *, bag: bool = True, overwrite: bool = False, chunk_ticks: int = 100) -> RunResult:
        """Run all ticks; record every tick; write the bag in chunks of ``chunk_ticks``.

        Raises:
            SimulationError: a state became NaN/inf; the bag holds every tick before it.
        """
        scn = self.scenario
        require_tick_period(scn)
        rec = Recording(topics=bag_topics(scn), metadata=bag_metadata(scn, "lockstep", comm_step=repr(scn.comm_step)),
                        events=scenario_events(scn, scn.comm_step), measured=measured_channels(scn),
                        sample_rate=1.0 / scn.comm_step, chunk_rows=chunk_ticks)
        return record_run(scn, self, rec, bag=bag, overwrite=overwrite)

    def advance(self, hi: int) -> tuple[int, SimulationError | None]:
        """Ticks up to ``hi`` (exclusive); see :class:`~.recording.Stepper`."""
        scn = self.scenario
        n, dt, tc = scn.substeps, scn.dt, scn.comm_step
        rsd, rfd, rout, rload, rh, rnc = self.rec
        for k in range(self._k, hi):
            sp = scn.timeline.setpoint_at_step(self.tables, k * n, dt)[:3]
            if k > 0:
                self.spindle.advance(n, self._sp_prev[0], self._load_prev[3])
                self.feed.advance_ramp(n, self._sp_prev[1] - self._sp_prev[2] * dt, self._sp_prev[2],
                                       self._load_prev[0])
            first, mean = self.process.advance_tick(k, n, self._kin_prev, tc, dt, self.breaks.get(k, ()))
            s_sd, s_fd = self.spindle.state, self.feed.state
            rsd[k], rfd[k], rout[k], rload[k], rh[k] = s_sd, s_fd, first, mean, self.process.first_h
            rnc[k] = sp
            self._sp_prev, self._load_prev = sp, mean
            self._kin_prev = (s_sd[spindle_drive.PHI_SH], s_sd[spindle_drive.OMEGA_SH], s_fd[feed_drive.X_T],
                              s_fd[feed_drive.V_T])
            error = _nonfinite(rsd[k], rfd[k], rout[k], k * tc)
            if error is not None:
                self._k = k
                return k, error
        self._k = hi
        return hi, None

    def signals(self, lo: int, hi: int) -> dict[str, np.ndarray]:
        rsd, rfd, rout, rload, rh, rnc = (r[lo:hi] for r in self.rec)
        return mc5_signals(self.scenario, rsd, rfd, rout, rnc, rload, rh)

    def extra(self, n: int) -> dict[str, Any]:
        return {"t": np.arange(n) * self.scenario.comm_step, "h": self.rec[4][:n].copy(),
                "passes": self.process.pass_log[:, :5].copy()}


def _nonfinite(s_sd: np.ndarray, s_fd: np.ndarray, out: np.ndarray, t: float) -> SimulationError | None:
    for model, names, arr in (("spindle", spindle_drive.STATE_NAMES, s_sd), ("feed_x", feed_drive.STATE_NAMES, s_fd),
                              ("process", PROCESS_OUT, out)):
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            return SimulationError(model, names[int(bad[0])], t, float(arr[bad[0]]))
    return None
