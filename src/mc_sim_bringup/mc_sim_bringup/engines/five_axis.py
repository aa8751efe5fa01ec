"""The five-axis machine of paper C run without ROS: the node graph's scheme in one loop.

At tick k (time t_k, ticks of ``comm_step`` = the path's interpolation period T_ipo):

* NC (:class:`~mc_sim_process.five_axis_path.PathProgram`): the IK point q_k of the path
  at t_k and the secant rate v_k to the next one, for x, y, z, b, c;
* every axis advances t_{k-1} -> t_k following the linear hold q_{k-1} + v_{k-1} (t -
  t_{k-1}) of NC tick k-1 (so the reference at t is the IK's linear interpolation at t:
  no command delay); it publishes its state at t_k;
* the ground truth: the forward kinematics of the actual positions minus each axis's
  static deflection at the start (Z's sag: the machine is referenced at rest, spec C.7).

The axes are not coupled (no cutting force, spec C.2), so the graph's Jacobi scheme adds
no coupling error, and each axis can run a whole chunk of ticks alone: ``direct``
(:class:`FiveAxisEngine` with ``compiled=True``) runs each axis's ticks in one compiled
kernel (``follow_hold`` of its model), ``lockstep`` makes the graph's calls tick by tick
in Python. Both give the same numbers bit for bit, and the node graph equals them. Every
axis starts at rest in static equilibrium at q_0. The scenario's axis faults change an
axis's parameters between ticks (:class:`~mc_sim_process.axis_faults.AxisFaultSchedule`,
as ``feed_axes`` does): the compiled kernel is cut where they change, the lockstep calls
take them before the tick; their ground-truth events are recorded at the ticks they start.
Records every tick through the one recording loop
(:func:`~mc_sim_bringup.engines.recording.record_run`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mc_sim_core.errors import SimulationError
from mc_sim_core.topics import FIVE_AXIS_JOINTS, FIVE_AXIS_TOPICS
from mc_sim_drives.five_axis_params import MODELS
from mc_sim_process.axis_faults import AxisFaultSchedule, fault_schedules
from mc_sim_process.five_axis_path import PathProgram, truth_signals

from mc_sim_bringup.engines.recording import Events, Recording, RunResult, bag_metadata, measured_channels, \
    record_run, require_tick_period
from mc_sim_bringup.machines.five_axis import model_name
from mc_sim_bringup.scenario import Scenario


class FiveAxisEngine:
    """Runs a five-axis scenario (see the module docstring).

    Args:
        scenario: a validated scenario of kind ``five_axis``.
        compiled: each axis's ticks in one compiled kernel per chunk (the ``direct``
            engine) instead of the graph's calls tick by tick; same numbers.
    """

    def __init__(self, scenario: Scenario, *, compiled: bool = False) -> None:
        self.scenario = scn = scenario
        self.compiled = compiled
        self.program = PathProgram(scn.process.path)
        self.drives = {}
        self.modules = {}
        for a in FIVE_AXIS_JOINTS:
            params = scn.machine.axes[a]
            entry = MODELS[model_name(params)]
            self.drives[a] = entry.model(params, scn.dt, scn.source, "dt", q0=self.program.start[a],
                                         s0=self.program.start_direction[a])
            self.modules[a] = entry.module
        #: static deflections at the start (Z's sag), removed before the forward kinematics (C.7)
        self.reference = {a: d.static_deflection for a, d in self.drives.items()}
        self.n_rows = scn.n_ticks + 1
        self.period_ns = round(scn.comm_step * 1e9)
        self.schedules = fault_schedules(scn.timeline.faults, scn.machine.axes, self.period_ns)
        self.names = list(self._row(0).keys())
        self._k = 0
        self._sp_prev: dict[str, float] | None = None
        if compiled:
            hold = self.program.hold
            rows = np.minimum(np.arange(self.n_rows), hold.position.shape[0] - 1)
            self.pos = {a: np.ascontiguousarray(hold.position[rows, j]) for j, a in enumerate(FIVE_AXIS_JOINTS)}
            self.vel = {a: np.ascontiguousarray(hold.velocity[rows, j]) for j, a in enumerate(FIVE_AXIS_JOINTS)}
            self.states = {a: np.zeros((self.n_rows, d.state.shape[0])) for a, d in self.drives.items()}
            for a, d in self.drives.items():  # load (or compile) the kernels outside the timing
                self.modules[a].follow_hold(d.state.copy(), d.p, 0, 0, scn.substeps, scn.dt, self.pos[a],
                                            self.vel[a], self.states[a])
        else:
            self.rec = np.zeros((self.n_rows, len(self.names)))

    def _row(self, k: int) -> dict[str, float]:
        """NC set points of tick k, every axis's signals and the ground truth at t_k."""
        values = self.program.values(k)
        for a, drive in self.drives.items():
            values.update(self.modules[a].axis_signals(f"feed_{a}", drive.state, drive.params))
        q = [np.array([values[f"feed_{a}.position"] - self.reference[a]]) for a in FIVE_AXIS_JOINTS]
        values.update({name: float(v[0]) for name, v in truth_signals(self.scenario.process.path, *q).items()})
        return values

    def run(self, *, bag: bool = True, overwrite: bool = False, chunk_ticks: int = 1000) -> RunResult:
        """Run all ticks; record every tick; write the bag in chunks of ``chunk_ticks``.

        Raises:
            SimulationError: a state became NaN/inf; the bag holds every tick before it.
        """
        scn = self.scenario
        require_tick_period(scn)
        rec = Recording(topics=FIVE_AXIS_TOPICS, metadata=bag_metadata(scn, "lockstep", comm_step=repr(scn.comm_step)),
                        events=fault_events(self.schedules, self.period_ns), measured=measured_channels(scn),
                        sample_rate=1.0 / scn.comm_step, chunk_rows=chunk_ticks)
        return record_run(scn, self, rec, bag=bag, overwrite=overwrite)

    def advance(self, hi: int) -> tuple[int, SimulationError | None]:
        """Ticks up to ``hi`` (exclusive); see :class:`~.recording.Stepper`."""
        return self._advance_compiled(hi) if self.compiled else self._advance_ticks(hi)

    def _advance_compiled(self, hi: int) -> tuple[int, SimulationError | None]:
        scn = self.scenario
        first_bad, error = hi, None
        for a, drive in self.drives.items():
            sched = self.schedules.get(a)
            parts = sched.segments(self._k, hi) if sched is not None else [(self._k, hi, drive.p)]
            bad = 0
            for k0, k1, p in parts:  # the parameters are constant over each part
                bad = self.modules[a].follow_hold(drive.state, p, k0, k1, scn.substeps, scn.dt, self.pos[a],
                                                  self.vel[a], self.states[a])
                if bad:
                    break
            if bad and bad - 1 < first_bad:
                k = bad - 1
                i = int(np.flatnonzero(~np.isfinite(drive.state))[0])
                first_bad = k
                error = SimulationError(f"feed_{a}", drive.STATE_NAMES[i], k * scn.comm_step, float(drive.state[i]))
        self._k = first_bad if error is not None else max(self._k, hi)
        return first_bad, error

    def _advance_ticks(self, hi: int) -> tuple[int, SimulationError | None]:
        scn = self.scenario
        n, dt = scn.substeps, scn.dt
        for k in range(self._k, hi):
            if k > 0:
                sp = self._sp_prev
                for a, drive in self.drives.items():
                    sched = self.schedules.get(a)
                    p = sched.update(k - 1) if sched is not None else None
                    if p is not None:
                        drive.set_kernel_params(p)
                    v = sp[f"nc.{a}_rate"]
                    drive.advance_ramp(n, sp[f"nc.{a}_set"] - v * dt, v, 0.0)
            row = self._row(k)
            self._sp_prev = row
            vals = np.fromiter((row[name] for name in self.names), float, len(self.names))
            bad = np.flatnonzero(~np.isfinite(vals))
            if bad.size:
                name = self.names[int(bad[0])]
                self._k = k
                model, _, state = name.partition(".")
                return k, SimulationError(model, state, k * scn.comm_step, float(vals[bad[0]]))
            self.rec[k] = vals
        self._k = max(self._k, hi)
        return hi, None

    def signals(self, lo: int, hi: int) -> dict[str, np.ndarray]:
        if not self.compiled:
            return {name: self.rec[lo:hi, i] for i, name in enumerate(self.names)}
        out: dict[str, np.ndarray] = {}
        for a in FIVE_AXIS_JOINTS:
            out[f"nc.{a}_set"] = self.pos[a][lo:hi]
        for a in FIVE_AXIS_JOINTS:
            out[f"nc.{a}_rate"] = self.vel[a][lo:hi]
        for a, drive in self.drives.items():
            out.update(self.modules[a].axis_signals(f"feed_{a}", self.states[a][lo:hi], drive.params))
        out.update(truth_signals(self.scenario.process.path,
                                 *(out[f"feed_{a}.position"] - self.reference[a] for a in FIVE_AXIS_JOINTS)))
        return {name: np.asarray(out[name], dtype=float) for name in self.names}

    def extra(self, n: int) -> dict[str, Any]:
        return {"t": np.arange(n) * self.scenario.comm_step, "h": np.zeros((n, 0)), "passes": np.zeros((0, 5))}


def fault_events(schedules: dict[str, AxisFaultSchedule], period_ns: int) -> Events:
    """Ground-truth events of the axis faults as (stamp ns, statuses), one message per tick a
    fault starts at, axes in kinematic order (what ``feed_axes`` publishes)."""
    ticks = sorted({i for s in schedules.values() for i in s.event_ticks()})
    return [(i * period_ns, [st for a in FIVE_AXIS_JOINTS if a in schedules for st in schedules[a].statuses_at(i)])
            for i in ticks]


def five_axis_engine(scn: Scenario, name: str) -> tuple[FiveAxisEngine, str]:
    """The five-axis engine ``direct`` (each axis compiled over a chunk) or ``lockstep``
    (the graph's calls tick by tick); the same numbers (the axes are not coupled)."""
    if name == "direct":
        return FiveAxisEngine(scn, compiled=True), "five-axis engine, compiled per axis (the graph's numbers)"
    return FiveAxisEngine(scn), "five-axis engine, the node graph's calls tick by tick (no ROS)"

