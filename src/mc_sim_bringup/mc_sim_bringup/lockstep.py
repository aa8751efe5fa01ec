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
calls in one Python loop, so the node graph and this engine give identical numbers.
"""

from __future__ import annotations

import time

import numpy as np

from mc_sim_core.errors import SimulationError
from mc_sim_drives.dc_spindle_drive import DcSpindleDrive
from mc_sim_drives import dc_spindle_drive as sd
from mc_sim_drives import pmsm_feed_drive as fd
from mc_sim_drives.pmsm_feed_drive import PmsmFeedDrive
from mc_sim_process.faults import breakage_schedule
from mc_sim_process.milling import MillingProcess

from mc_sim_bringup.engine import PROCESS_OUT, Measurements, RunResult, _signals, as_measured, bag_metadata, \
    bag_topics, scenario_events, write_events_until
from mc_sim_bringup.scenario import Scenario


class LockstepEngine:
    """Runs a scenario with the node graph's coupling (see the module docstring)."""

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scn = scenario
        self.spindle = DcSpindleDrive(scn.machine.spindle, scn.dt)
        self.feed = PmsmFeedDrive(scn.machine.feed_x, scn.dt)
        self.process = MillingProcess(scn.process)
        self.tables = scn.timeline.tables(scn.dt, scn.machine.spindle.i_B * scn.machine.spindle.i_G)
        self.breaks = breakage_schedule(scn.timeline.faults, scn.dt, scn.substeps)

    def run(self, *, bag: bool = True, overwrite: bool = False, chunk_ticks: int = 100) -> RunResult:
        """Run all ticks; record every tick; write the bag in chunks.

        Raises:
            SimulationError: a state became NaN/inf; the bag holds every tick before it.
        """
        from mc_sim_bringup.bag import BagSink

        scn = self.scenario
        if abs(scn.output.period - scn.comm_step) > 1e-12:
            from mc_sim_core.errors import ConfigError

            raise ConfigError(scn.source, "output.period",
                              f"a lockstep run records every communication step: must equal comm_step = {scn.comm_step:g} s")
        n, dt, tc = scn.substeps, scn.dt, scn.comm_step
        K = scn.n_ticks
        z = len(scn.process.radii)
        rsd = np.zeros((K + 1, sd.N_STATES))
        rfd = np.zeros((K + 1, fd.N_STATES))
        rout = np.zeros((K + 1, 4))
        rload = np.zeros((K + 1, 4))
        rh = np.zeros((K + 1, z))
        rnc = np.zeros((K + 1, 3))
        sink = None
        if bag and scn.output.bag is not None:
            meta = bag_metadata(scn)
            meta["mc_sim.engine"] = "lockstep"
            meta["mc_sim.comm_step"] = repr(tc)
            sink = BagSink(scn.output.bag, scn.output.storage, scn.namespace, meta, overwrite=overwrite,
                           topics=bag_topics(scn), events=True)
        events = scenario_events(scn, tc)
        meas = Measurements(scn, 1.0 / tc)
        wall = bag_s = 0.0
        written = 0
        error: SimulationError | None = None
        sp_prev = load_prev = None
        kin_prev = (0.0, 0.0, 0.0, 0.0)  # phi_SH, omega_SH, x_T, v_T before tick 0: at rest
        try:
            for k in range(K + 1):
                t0 = time.perf_counter()
                sp = scn.timeline.setpoint_at_step(self.tables, k * n, dt)
                if k > 0:
                    self.spindle.advance(n, sp_prev[0], load_prev[3])
                    self.feed.advance_ramp(n, sp_prev[1] - sp_prev[2] * dt, sp_prev[2], load_prev[0])
                first, mean = self.process.advance_tick(k, n, kin_prev, tc, dt, self.breaks.get(k, ()))
                s_sd, s_fd = self.spindle.state, self.feed.state
                rsd[k], rfd[k], rout[k], rload[k], rh[k] = s_sd, s_fd, first, mean, self.process.first_h
                rnc[k] = sp
                sp_prev, load_prev = sp, mean
                kin_prev = (s_sd[sd.PHI_SH], s_sd[sd.OMEGA_SH], s_fd[fd.X_T], s_fd[fd.V_T])
                wall += time.perf_counter() - t0
                error = _nonfinite(rsd[k], rfd[k], rout[k], k * tc)
                last = error is not None or k == K
                if sink is not None and (last or (k + 1) % chunk_ticks == 0):
                    t1 = time.perf_counter()
                    hi = k if error is not None else k + 1
                    sig = _signals(scn, rsd[written:hi], rfd[written:hi], rout[written:hi], rnc[written:hi],
                                   rload[written:hi], rh[written:hi])
                    stamps = np.arange(written, hi, dtype=np.int64) * round(tc * 1e9)
                    if hi > written:
                        write_events_until(sink, events, int(stamps[-1]) + 1)
                    sink.write(stamps, as_measured({**sig, **meas.apply(sig)}))
                    written = hi
                    bag_s += time.perf_counter() - t1
                if error is not None:
                    break
        finally:
            if sink is not None:
                sink.close()
        m = k if error is not None else K + 1
        sig = _signals(scn, rsd[:m], rfd[:m], rout[:m], rnc[:m], rload[:m], rh[:m])
        sig.update(Measurements(scn, 1.0 / tc).apply(sig))
        res = RunResult(scenario=scn, t=np.arange(m) * tc, signals=sig,
                        h=rh[:m].copy(), passes=self.process.pass_log[:, :5].copy(),
                        bag=sink.path if sink is not None else None, wall_s=wall, bag_s=bag_s,
                        messages=sink.count if sink is not None else 0, error=error)
        if error is not None:
            raise error
        return res


def _nonfinite(s_sd: np.ndarray, s_fd: np.ndarray, out: np.ndarray, t: float) -> SimulationError | None:
    for model, names, arr in (("spindle", sd.STATE_NAMES, s_sd), ("feed_x", fd.STATE_NAMES, s_fd),
                              ("process", PROCESS_OUT, out)):
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            return SimulationError(model, names[int(bad[0])], t, float(arr[bad[0]]))
    return None
