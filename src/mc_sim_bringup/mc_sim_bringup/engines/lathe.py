"""The lathe of paper B run without ROS: the node graph's coupling, or tight coupling.

The models are exchanged, the coupling is the MC5's (see
:mod:`mc_sim_bringup.engines.mc5_lockstep`). At tick k (time t_k, ticks of ``comm_step``):

* NC: spindle motor speed set point, depth of cut d and feed per revolution f at t_k;
* spindle drive (:class:`~mc_sim_drives.pwm_dc_spindle_drive.PwmDcSpindleDrive`):
  advances t_{k-1} -> t_k with the set point of NC tick k-1 and the cutting torque T_C of
  process tick k-1; publishes its state at t_k;
* turning process (:class:`~mc_sim_process.turning.TurningProcess`, a static map): F_t and
  T_C = r_WP F_t for [t_k, t_{k+1}) from d, f of NC tick k-1 and the spindle speed of tick
  k-1 (it cuts only while the spindle turns forwards). An insert fracture becomes active
  at the first tick with t_k >= its time (:func:`~mc_sim_process.faults.fracture_step`).

:class:`LatheEngine` with ``tight=True`` runs the same scheme with ``comm_step = dt`` (the
process re-evaluated at every integration step: the reference of the coupling error, the
lathe's "direct engine") in one compiled loop, and records every ``output.period``;
otherwise it records every tick and equals the node graph bit for bit. The compiled loop
takes the cutting force of each NC segment from :class:`TurningProcess` itself (a static
map of d and f, evaluated once per segment), so there is one force model, not two. Both
record through the one recording loop (:func:`~mc_sim_bringup.engines.recording.record_run`).
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

from mc_sim_core.errors import ConfigError, SimulationError
from mc_sim_core.jit import kernel
from mc_sim_core.params import as_jit
from mc_sim_core.topics import machine_topics
from mc_sim_drives import pwm_dc_spindle_drive as pwm_drive
from mc_sim_process.faults import fracture_status, fracture_step
from mc_sim_process.timeline import segment_at, setpoint_at
from mc_sim_process.turning import InsertFracture, TurningProcess

from mc_sim_bringup.engines.recording import Events, Recording, RunResult, bag_metadata, measured_channels, \
    record_run, require_tick_period
from mc_sim_bringup.machines.lathe import TurningSetup
from mc_sim_bringup.scenario import Scenario

#: recorded signals of the turning process and the NC, besides ``spindle.<state>``
PROCESS_SIGNALS = ("process.F_t", "process.T_C", "process.load_F_t", "process.load_T_C")
NC_SIGNALS = ("nc.omega_M_set", "nc.d", "nc.f")
#: the lathe's current-sensor channels
MEASURED = ("spindle.I_S",)


@kernel
def _tight_chunk(k0, k1, decim, s, p, dt, sp_k, sp_w, fx_k, fx_x0, fx_v, cut_k, cut_d, cut_f, cut_F, r_WP, k_f,
                 factor, prev, rec_s, rec_p, rec_n):
    """Steps k0 <= k < k1 of the tight loop. ``prev`` = (w_set, segment, omega_S, T_C) of
    step k-1, updated in place. Returns the first non-finite state index + 1, or 0."""
    for k in range(k0, k1):
        w_set, _, _, d, f = setpoint_at(k, dt, sp_k, sp_w, fx_k, fx_x0, fx_v, cut_k, cut_d, cut_f)
        seg = segment_at(k, cut_k)
        if k > 0:
            pwm_drive.step_inline(s, p, prev[0], prev[3], dt)
        F = 0.0
        j = int(prev[1])
        if k > 0 and j >= 0 and prev[2] > 0.0 and cut_F[j] > 0.0:
            F = cut_F[j]
            if k >= k_f:
                F = F * factor
        T = r_WP * F
        if k % decim == 0:
            r = k // decim
            for i in range(s.shape[0]):
                v = s[i]
                if not math.isfinite(v):
                    return i + 1
                rec_s[r, i] = v
            rec_p[r, 0] = F
            rec_p[r, 1] = T
            rec_p[r, 2] = F
            rec_p[r, 3] = T
            rec_n[r, 0] = w_set
            rec_n[r, 1] = d
            rec_n[r, 2] = f
        prev[0] = w_set
        prev[1] = seg
        prev[2] = s[pwm_drive.OMEGA_S]
        prev[3] = T
    return 0


def turning_process(scn: Scenario) -> TurningProcess:
    """The scenario's turning process with its (first) insert fracture, if any."""
    fr = [f for f in scn.timeline.faults if isinstance(f, InsertFracture)]
    if len(fr) > 1:
        raise ConfigError(scn.source, "faults", "at most one insert_fracture per run (the insert is changed after it)")
    return TurningProcess(scn.process.force, scn.process.r_WP, fracture=fr[0] if fr else None, source=scn.source)


class LatheEngine:
    """Runs a lathe scenario (see the module docstring).

    Args:
        scenario: a validated scenario of kind ``lathe``.
        tight: couple at every integration step (reference) instead of every ``comm_step``.
    """

    def __init__(self, scenario: Scenario, *, tight: bool = False) -> None:
        if not isinstance(scenario.process, TurningSetup):
            raise ConfigError(scenario.source, "machine", f"LatheEngine needs a lathe scenario, got {scenario.kind}")
        self.scenario = scn = scenario
        self.tight = tight
        self.drive = pwm_drive.PwmDcSpindleDrive(scn.machine.spindle, scn.dt, scn.source, "dt")
        self.process = turning_process(scn)
        self.ratio = scn.machine.motor_per_spindle
        self.tables = scn.timeline.tables(scn.dt, self.ratio)
        if tight:
            self.n_rows = scn.n_steps // scn.decimation + 1
            self.period_ns = scn.decimation * round(scn.dt * 1e9)
            self.tight_tables = _tight_tables(scn, self.process)
            self._prev = np.array([0.0, -1.0, 0.0, 0.0])
        else:
            self.n_rows = int(round(scn.duration / scn.comm_step)) + 1
            self.period_ns = round(scn.comm_step * 1e9)
            self._prev_tick = (0.0, 0.0, 0.0, 0.0, 0.0)  # w_set, d, f, omega_S, T_C of tick k-1
        n = self.n_rows
        #: recorded rows: spindle state, process (F_t, T_C, load F_t, load T_C), NC (w_set, d, f)
        self.rec = (np.zeros((n, pwm_drive.N_STATES)), np.zeros((n, 4)), np.zeros((n, 3)))
        self._k = 0

    def run(self, *, bag: bool = True, overwrite: bool = False, chunk_s: float = 0.1) -> RunResult:
        """Run to the end; write the bag in chunks (a failed run leaves a readable bag).

        Raises:
            SimulationError: a state became NaN/inf; the bag holds every sample before it.
        """
        scn = self.scenario
        if self.tight:
            self._kernel(0, 0)  # load (or compile) outside the timing
            meta = bag_metadata(scn, "lathe_tight")
            chunk_rows = max(1, int(round(chunk_s / scn.dt / scn.decimation)))
        else:
            require_tick_period(scn)
            meta = bag_metadata(scn, "lockstep", comm_step=repr(scn.comm_step))
            chunk_rows = max(1, int(round(chunk_s / scn.comm_step)))
        rec = Recording(topics=machine_topics(scn.kind), metadata=meta, events=self.events(),
                        measured=measured_channels(scn), sample_rate=1.0 / scn.output.period,
                        chunk_rows=chunk_rows)
        return record_run(scn, self, rec, bag=bag, overwrite=overwrite)

    def events(self) -> Events:
        """The insert fracture's ground-truth event, stamped with the row whose interval
        holds the step (tight) or tick (lockstep, from tick 1 on) at which it takes effect."""
        scn, frac = self.scenario, self.process.fracture
        if frac is None:
            return []
        step_ns = round(scn.dt * 1e9) if self.tight else self.period_ns
        k = fracture_step(frac.t, step_ns, first=0 if self.tight else 1)
        last = scn.n_steps if self.tight else self.n_rows - 1
        if k > last:
            return []
        decim = scn.decimation if self.tight else 1
        return [((k // decim) * self.period_ns, [fracture_status(k * step_ns / 1e9, frac.force_factor)])]

    def _kernel(self, k0: int, k1: int) -> int:
        scn, tb = self.scenario, self.tight_tables
        return _tight_chunk(k0, k1, scn.decimation, self.drive.state, tb["p"], scn.dt, tb["sp_k"], tb["sp_w"],
                            tb["fx_k"], tb["fx_x0"], tb["fx_v"], tb["cut_k"], tb["cut_d"], tb["cut_f"], tb["cut_F"],
                            scn.process.r_WP, tb["k_f"], tb["factor"], self._prev, *self.rec)

    def advance(self, hi: int) -> tuple[int, SimulationError | None]:
        """Rows up to ``hi`` (exclusive); see :class:`~.recording.Stepper`."""
        return self._advance_tight(hi) if self.tight else self._advance_ticks(hi)

    def _advance_tight(self, hi: int) -> tuple[int, SimulationError | None]:
        scn = self.scenario
        decim = scn.decimation
        k1 = min(hi * decim, scn.n_steps + 1)
        bad = self._kernel(self._k, k1)
        self._k = k1
        done = (k1 - 1) // decim + 1
        if not bad:
            return done, None
        rs = self.rec[0]
        done = int(np.argmax(~np.isfinite(rs).all(axis=1) | (np.arange(self.n_rows) >= done)))
        return done, SimulationError("spindle", pwm_drive.STATE_NAMES[bad - 1], k1 * scn.dt, float("nan"))

    def _advance_ticks(self, hi: int) -> tuple[int, SimulationError | None]:
        scn = self.scenario
        dt, n = scn.dt, scn.substeps
        tc_ns = self.period_ns
        drive, proc = self.drive, self.process
        rs, rp, rn = self.rec
        w_prev, d_prev, f_prev, omega_prev, load_prev = self._prev_tick
        for k in range(self._k, hi):
            t_k = k * tc_ns / 1e9  # the graph's tick time t_ns / 1e9
            w_set, _, _, d, f = scn.timeline.setpoint_at_step(self.tables, k * n, dt)
            if k > 0:
                drive.advance(n, w_prev, load_prev)
            F_t, T_C = proc.evaluate(d_prev, f_prev, omega_prev, t_k) if k > 0 else (0.0, 0.0)
            rs[k] = drive.state
            rp[k] = (F_t, T_C, F_t, T_C)
            rn[k] = (w_set, d, f)
            w_prev, d_prev, f_prev, omega_prev, load_prev = w_set, d, f, drive.state[pwm_drive.OMEGA_S], T_C
            bad = drive.finite_check()
            if bad is not None:
                self._k = k
                return k, SimulationError("spindle", bad, t_k, drive.value(bad))
        self._prev_tick = (w_prev, d_prev, f_prev, omega_prev, load_prev)
        self._k = hi
        return hi, None

    def signals(self, lo: int, hi: int) -> dict[str, np.ndarray]:
        rs, rp, rn = (r[lo:hi] for r in self.rec)
        sig = {f"spindle.{name}": rs[:, i] for i, name in enumerate(pwm_drive.STATE_NAMES)}
        sig.update({name: rp[:, i] for i, name in enumerate(PROCESS_SIGNALS)})
        sig.update({name: rn[:, i] for i, name in enumerate(NC_SIGNALS)})
        return sig

    def extra(self, n: int) -> dict[str, Any]:
        scn = self.scenario
        t = np.arange(n) * scn.decimation * scn.dt if self.tight else np.arange(n) * scn.comm_step
        return {"t": t, "h": np.zeros((n, 0)), "passes": np.zeros((0, 5))}


def _tight_tables(scn: Scenario, proc: TurningProcess) -> dict:
    """Step tables of the compiled tight loop: set points, per-segment force, fault step."""
    dt = scn.dt
    tl = scn.timeline
    tables = tl.tables(dt, scn.machine.motor_per_spindle)
    # the force of each segment from the process model itself (static map; warns once, or refuses)
    cut_F = np.array([proc.evaluate(c.depth, c.feed, 1.0, -1.0).F_t for c in tl.cut], dtype=np.float64)
    k_f, factor = np.int64(2**62), 1.0
    if proc.fracture is not None:
        k_f = np.int64(fracture_step(proc.fracture.t, int(round(dt * 1e9))))
        factor = float(proc.fracture.force_factor)
    return dict(**tables, cut_F=cut_F, k_f=k_f, factor=factor, p=as_jit(scn.machine.spindle))


def turning_metadata(scn: Scenario) -> str:
    """``mc_sim.material`` of a turning bag: the force model and the workpiece radius."""
    return json.dumps({"force_model": scn.process.force_model, **scn.process.force.__dict__, "r_WP": scn.process.r_WP})


def lathe_engine(scn: Scenario, name: str) -> tuple[LatheEngine, str]:
    """The lathe's engine ``direct`` (tight coupling) or ``lockstep`` (the graph's, no ROS), and its label."""
    tight = name == "direct"
    return LatheEngine(scn, tight=tight), "lathe engine, " + ("tight coupling (every step)" if tight
                                                              else "node-graph coupling, no ROS")
