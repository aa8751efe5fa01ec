"""The lathe of paper B run without ROS: the node graph's coupling, or tight coupling.

The models are exchanged, the coupling is the MC5's (see :mod:`mc_sim_bringup.lockstep`).
At tick k (time t_k, ticks of ``comm_step``):

* NC: spindle motor speed set point, depth of cut d and feed per revolution f at t_k;
* spindle drive (:class:`~mc_sim_drives.pwm_dc_spindle_drive.PwmDcSpindleDrive`):
  advances t_{k-1} -> t_k with the set point of NC tick k-1 and the cutting torque T_C of
  process tick k-1; publishes its state at t_k;
* turning process (:class:`~mc_sim_process.turning.TurningProcess`, a static map): F_t and
  T_C = r_WP F_t for [t_k, t_{k+1}) from d, f of NC tick k-1 and the spindle speed of tick
  k-1 (it cuts only while the spindle turns forwards). An insert fracture becomes active
  at the first tick with t_k >= its time.

:class:`LatheEngine` with ``tight=True`` runs the same scheme with ``comm_step = dt`` (the
process re-evaluated at every integration step: the reference of the coupling error, the
lathe's "direct engine") in one compiled loop, and records every ``output.period``;
otherwise it records every tick and equals the node graph bit for bit. The compiled loop
takes the cutting force of each NC segment from :class:`TurningProcess` itself (a static
map of d and f, evaluated once per segment), so there is one force model, not two.
"""

from __future__ import annotations

import math
import time

import numpy as np

from mc_sim_core.errors import ConfigError, SimulationError
from mc_sim_core.jit import kernel
from mc_sim_drives import pwm_dc_spindle_drive as pd
from mc_sim_process.faults import fracture_status
from mc_sim_process.turning import InsertFracture, TurningProcess
from mc_sim_core.topics import machine_topics

from mc_sim_bringup.engine import Measurements, RunResult, as_measured, bag_metadata
from mc_sim_bringup.scenario import Scenario, TurningSetup

#: recorded signals of the turning process and the NC, besides ``spindle.<state>``
PROCESS_SIGNALS = ("process.F_t", "process.T_C", "process.load_F_t", "process.load_T_C")
NC_SIGNALS = ("nc.omega_M_set", "nc.d", "nc.f")
MEASURED = ("spindle.I_S",)


@kernel
def _tight_chunk(k0, k1, decim, s, p, dt, sp_k, sp_w, cut_k, cut_F, r_WP, k_f, factor, prev, rec_s, rec_p, rec_n,
                 cut_d, cut_f):
    """Steps k0 <= k < k1 of the tight loop. ``prev`` = (w_set, segment, omega_S, T_C) of
    step k-1, updated in place. Returns the first non-finite state index + 1, or 0."""
    for k in range(k0, k1):
        w_set = 0.0
        for i in range(sp_k.shape[0]):
            if sp_k[i] <= k:
                w_set = sp_w[i]
        seg = -1
        for i in range(cut_k.shape[0]):
            if cut_k[i] <= k:
                seg = i
        if k > 0:
            pd.step_inline(s, p, prev[0], prev[3], dt)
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
            rec_n[r, 1] = cut_d[seg] if seg >= 0 else 0.0
            rec_n[r, 2] = cut_f[seg] if seg >= 0 else 0.0
        prev[0] = w_set
        prev[1] = seg
        prev[2] = s[pd.OMEGA_S]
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
        self.drive = pd.PwmDcSpindleDrive(scn.machine.spindle, scn.dt, scn.source, "dt")
        self.process = turning_process(scn)
        self.ratio = scn.machine.motor_per_spindle
        self.tables = scn.timeline.tables(scn.dt, self.ratio)

    def run(self, *, bag: bool = True, overwrite: bool = False, chunk_s: float = 0.1) -> RunResult:
        """Run to the end; write the bag in chunks (a failed run leaves a readable bag).

        Raises:
            SimulationError: a state became NaN/inf; the bag holds every sample before it.
        """
        from mc_sim_bringup.bag import BagSink

        scn = self.scenario
        if self.tight:
            return _run_tight_impl(self, bag, overwrite, chunk_s)
        dt = scn.dt
        n = scn.substeps
        tc = n * dt
        K = int(round(scn.duration / tc))
        rec_every = 1  # every tick, as the graph's recorder
        if abs(scn.output.period - scn.comm_step) > 1e-12:
            raise ConfigError(scn.source, "output.period", "a lockstep run records every communication step: must "
                              f"equal comm_step = {scn.comm_step:g} s")
        n_rec = K // rec_every + 1
        rs = np.zeros((n_rec, pd.N_STATES))
        rp = np.zeros((n_rec, 4))
        rn = np.zeros((n_rec, 3))
        sink = None
        if bag and scn.output.bag is not None:
            meta = bag_metadata(scn)
            meta["mc_sim.engine"] = "lockstep"
            meta["mc_sim.comm_step"] = repr(tc)
            sink = BagSink(scn.output.bag, scn.output.storage, scn.namespace, meta, overwrite=overwrite,
                           topics=machine_topics(scn.kind), events=True)
        meas = Measurements(scn, 1.0 / scn.output.period, MEASURED)
        drive, proc = self.drive, self.process
        sp = drive.state
        w_prev = d_prev = f_prev = 0.0
        omega_prev = 0.0
        load_prev = 0.0
        chunk = max(1, int(round(chunk_s / (tc * rec_every))))
        written = 0
        wall = bag_s = 0.0
        error: SimulationError | None = None
        r = 0
        try:
            for k in range(K + 1):
                t0 = time.perf_counter()
                t_k = k * round(tc * 1e9) / 1e9  # the graph's tick time t_ns / 1e9
                tt = k * n * dt  # same float as the graph's tick time
                w_set = scn.timeline.setpoint_at_step(self.tables, k * n, dt)[0]
                d, f = scn.timeline.cut_at(tt)
                if k > 0:
                    drive.advance(n, w_prev, load_prev)
                active = proc.fault_active
                F_t, T_C = proc.evaluate(d_prev, f_prev, omega_prev, t_k) if k > 0 else (0.0, 0.0)
                if sink is not None and proc.fault_active and not active:
                    sink.write_events(int(round(t_k * 1e9)), [fracture_status(t_k, proc.force_factor)])
                if k % rec_every == 0:
                    r = k // rec_every
                    rs[r] = sp
                    rp[r] = (F_t, T_C, F_t, T_C)
                    rn[r] = (w_set, d, f)
                w_prev, d_prev, f_prev, omega_prev, load_prev = w_set, d, f, sp[pd.OMEGA_S], T_C
                wall += time.perf_counter() - t0
                bad = drive.finite_check()
                if bad is not None:
                    error = SimulationError("spindle", bad, t_k, drive.value(bad))
                last = error is not None or k == K
                if sink is not None and (last or (r + 1 - written) >= chunk) and k % rec_every == 0:
                    hi = r if error is not None else r + 1
                    if hi > written:
                        t1 = time.perf_counter()
                        sig = _signals(rs[written:hi], rp[written:hi], rn[written:hi])
                        stamps = np.arange(written, hi, dtype=np.int64) * int(round(rec_every * tc * 1e9))
                        sink.write(stamps, as_measured({**sig, **meas.apply(sig)}))
                        written = hi
                        bag_s += time.perf_counter() - t1
                if error is not None:
                    break
        finally:
            if sink is not None:
                sink.close()
        m = r if error is not None else n_rec
        sig = _signals(rs[:m], rp[:m], rn[:m])
        sig.update(Measurements(scn, 1.0 / scn.output.period, MEASURED).apply(sig))
        res = RunResult(scenario=scn, t=np.arange(m) * rec_every * tc, signals=sig, h=np.zeros((m, 0)),
                        passes=np.zeros((0, 5)), bag=sink.path if sink is not None else None, wall_s=wall,
                        bag_s=bag_s, messages=sink.count if sink is not None else 0, error=error)
        if error is not None:
            raise error
        return res


def _run_tight_impl(eng: "LatheEngine", bag: bool, overwrite: bool, chunk_s: float) -> RunResult:
    from mc_sim_bringup.bag import BagSink
    from mc_sim_bringup.engine import write_events_until

    scn = eng.scenario
    dt, decim = scn.dt, scn.decimation
    K = scn.n_steps
    n_rec = K // decim + 1
    tb = _tight_tables(scn, eng.process)
    s = eng.drive.state
    rs, rp, rn = np.zeros((n_rec, pd.N_STATES)), np.zeros((n_rec, 4)), np.zeros((n_rec, 3))
    prev = np.array([0.0, -1.0, 0.0, 0.0])
    args = (decim, s, tb["p"], dt, tb["sp_k"], tb["sp_w"], tb["cut_k"], tb["cut_F"], scn.process.r_WP, tb["k_f"],
            tb["factor"], prev, rs, rp, rn, tb["cut_d"], tb["cut_f"])
    _tight_chunk(0, 0, *args)  # load (or compile) outside the timing
    sink = None
    events: list = []
    if bag and scn.output.bag is not None:
        meta = bag_metadata(scn)
        meta["mc_sim.engine"] = "lathe_tight"
        sink = BagSink(scn.output.bag, scn.output.storage, scn.namespace, meta, overwrite=overwrite,
                       topics=machine_topics(scn.kind), events=True)
        if tb["k_f"] <= K:
            t_f = int(tb["k_f"]) * round(dt * 1e9)
            events = [((int(tb["k_f"]) // decim) * decim * round(dt * 1e9), [fracture_status(t_f / 1e9, tb["factor"])])]
    meas = Measurements(scn, 1.0 / scn.output.period, MEASURED)
    chunk = max(1, int(round(chunk_s / dt / decim))) * decim
    wall = bag_s = 0.0
    written = 0
    error = None
    k = 0
    try:
        while k <= K:
            k1 = min(k + chunk, K + 1)
            t0 = time.perf_counter()
            bad = _tight_chunk(k, k1, *args)
            wall += time.perf_counter() - t0
            done = (k1 - 1) // decim + 1
            if bad:
                error = SimulationError("spindle", pd.STATE_NAMES[bad - 1], k1 * dt, float("nan"))
                done = int(np.argmax(~np.isfinite(rs).all(axis=1) | (np.arange(n_rec) >= done)))
            if sink is not None and done > written:
                t1 = time.perf_counter()
                sig = _signals(rs[written:done], rp[written:done], rn[written:done])
                stamps = np.arange(written, done, dtype=np.int64) * decim * round(dt * 1e9)
                write_events_until(sink, events, int(stamps[-1]) + 1)
                sink.write(stamps, as_measured({**sig, **meas.apply(sig)}))
                bag_s += time.perf_counter() - t1
            written = done
            if error is not None:
                break
            k = k1
    finally:
        if sink is not None:
            sink.close()
    sig = _signals(rs[:written], rp[:written], rn[:written])
    sig.update(Measurements(scn, 1.0 / scn.output.period, MEASURED).apply(sig))
    res = RunResult(scenario=scn, t=np.arange(written) * decim * dt, signals=sig, h=np.zeros((written, 0)),
                    passes=np.zeros((0, 5)), bag=sink.path if sink is not None else None, wall_s=wall, bag_s=bag_s,
                    messages=sink.count if sink is not None else 0, error=error)
    if error is not None:
        raise error
    return res


def _tight_tables(scn: Scenario, proc: TurningProcess) -> dict:
    """Step tables of the compiled tight loop: set points, per-segment force, fault step."""
    from mc_sim_bringup.timeline import step_index
    from mc_sim_core.params import as_jit

    dt = scn.dt
    tl = scn.timeline
    tables = tl.tables(dt, scn.machine.motor_per_spindle)
    cut_k = np.array([step_index(c.t, dt) for c in tl.cut], dtype=np.int64)
    # the force of each segment from the process model itself (static map; warns once, or refuses)
    cut_F = np.array([proc.evaluate(c.depth, c.feed, 1.0, -1.0).F_t for c in tl.cut], dtype=np.float64)
    k_f, factor = np.int64(2**62), 1.0
    if proc.fracture is not None:
        ns = int(round(dt * 1e9))
        k = max(0, int(math.floor(proc.fracture.t * 1e9 / ns)) - 1)
        while k * ns / 1e9 < proc.fracture.t:  # the first step whose time reaches the fault (as evaluate())
            k += 1
        k_f, factor = np.int64(k), float(proc.fracture.force_factor)
    return dict(sp_k=tables["sp_k"], sp_w=tables["sp_w"], cut_k=cut_k, cut_F=cut_F, k_f=k_f, factor=factor,
                cut_d=np.array([c.depth for c in tl.cut] or [0.0]), cut_f=np.array([c.feed for c in tl.cut] or [0.0]),
                p=as_jit(scn.machine.spindle))


def _signals(rs: np.ndarray, rp: np.ndarray, rn: np.ndarray) -> dict[str, np.ndarray]:
    sig = {f"spindle.{name}": rs[:, i] for i, name in enumerate(pd.STATE_NAMES)}
    sig.update({name: rp[:, i] for i, name in enumerate(PROCESS_SIGNALS)})
    sig.update({name: rn[:, i] for i, name in enumerate(NC_SIGNALS)})
    return sig


def lathe_engine(scn: Scenario, name: str) -> tuple[LatheEngine, str]:
    """The lathe's engine ``direct`` (tight coupling) or ``lockstep`` (the graph's, no ROS), and its label."""
    tight = name == "direct"
    return LatheEngine(scn, tight=tight), "lathe engine, " + ("tight coupling (every step)" if tight
                                                              else "node-graph coupling, no ROS")
