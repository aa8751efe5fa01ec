"""The table-tilting B/C five-axis machining center of paper C as machine kind ``five_axis``.

What the registry entry (:mod:`mc_sim_core.machines`) names for this machine besides its
models (:mod:`mc_sim_drives.ballscrew_axis`, ``twin_drive_axis``, ``direct_drive_axis``,
:mod:`mc_sim_process.five_axis_path`, :mod:`mc_sim_process.tool_marks`) and its engine
(:mod:`mc_sim_bringup.engines.five_axis`):

* the machine file (``config/machines/five_axis.yaml``): ``axes`` with one mapping per
  axis x, y, z, b, c (:func:`mc_sim_drives.five_axis_params.parse_five_axis_axes`);
* the scenario: ``process`` names a path preset (``path``, default ``cone_frustum``:
  ``config/five_axis/cone_frustum.yaml``) and overrides any of its keys except
  ``T_ipo`` and ``dt_servo``, which are the scenario's ``comm_step`` and ``dt``; the
  scenario's own key ``axes`` overrides axis parameters per axis (S1-matched, S3);
  ``faults`` lists axis faults (:mod:`mc_sim_process.axis_faults`: backlash growth,
  friction and compensator changes, a damaged twin side, imbalance, servo mismatch);
* the node graph: ``nc_program`` playing the path (``program: cone_frustum``),
  ``feed_axes`` hosting the five axes, each with its model and starting in static
  equilibrium at the first IK point, with the scenario's faults (its ``timeline``
  parameter) and their ground-truth events, sim_clock and the recorder; with diagnosis
  the ``tool_diagnosis`` node running the feed drives' ``lost_motion`` detector; no spindle drive (the
  spindle turns at its nominal speed, spec C.8) and no cutting process (forces are
  negligible in paper C and not coupled, spec C.2);
* the evaluation of a run (:func:`evaluate`): forward kinematics of the actual axis
  positions, the ball bar and the TCP deviation along the surface normal (spec C.7), the
  machined surface's tool marks (spec C.8), and the summary rows.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mc_sim_core.errors import ConfigError, McSimError
from mc_sim_core.params import from_mapping
from mc_sim_core.topics import EVENTS_TOPIC, FIVE_AXIS_JOINTS, FIVE_AXIS_TOPICS
from mc_sim_core.yamlio import check_keys, load_yaml, require_mapping
from mc_sim_drives.five_axis_params import MODELS, parse_five_axis_axes, static_deflections
from mc_sim_process.axis_faults import KINDS as AXIS_FAULT_KINDS, check_fault_step, fault_schedules
from mc_sim_process.faults import parse_faults
from mc_sim_process.five_axis_path import FiveAxisParams, PathProgram, evaluation_window
from mc_sim_process.timeline import Timeline, to_parameter

from mc_sim_bringup.graph import add_recorder, fields_of
from mc_sim_bringup.scenario import Machine, Scenario, finish_scenario, resolve_ref

#: the channels a scenario's ``sensors`` profile may model (the engines apply it; the node
#: graph has no sensor model and refuses a noisy profile): the feed motors' torques (ideal
#: current loops, so the torque is the measured current times K_T) and the screw axes'
#: motor encoders; without ``sensors`` they are the true values, bit for bit
from mc_sim_drives.measurement import FIVE_AXIS_CHANNELS as MEASURED  # noqa: E402
#: path parameters a scenario may not set: they are its comm_step and dt
RUN_KEYS = ("T_ipo", "dt_servo")
#: participant -> the topic it publishes last in every tick (watched by sim_clock)
WATCHED = {"nc_program": "nc/setpoints", "feed_axes": f"feed/{FIVE_AXIS_JOINTS[-1]}/joint_states"}


@dataclass(frozen=True)
class PathSetup:
    """The process section of a five-axis scenario: the path followed (spec C.2-C.4)."""

    path: FiveAxisParams
    preset: str  #: the preset file's name (``cone_frustum``) or its path


def load_five_axis_machine(data: dict, src: str, path: Path) -> Machine:
    """The five-axis machine file: ``axes`` (x, y, z, b, c), optional ``machine``, ``description``."""
    check_keys(data, src, "", {"axes"}, {"machine", "description"})
    return Machine(name=str(data.get("machine", path.stem)), source=src, spindle=None, feed_x=None,
                   kind="five_axis", axes=parse_five_axis_axes(data["axes"], src))


def model_name(params: Any) -> str:
    """The axis-model name (``feed_axes``' ``models`` entry) of one axis's parameters."""
    return next(name for name, entry in MODELS.items() if type(params) is entry.params)


def _axis_overrides(machine: Machine, data: Any, src: str) -> dict[str, Any]:
    """The machine's axes with the scenario's ``axes`` overrides applied and validated."""
    over = require_mapping(data if data is not None else {}, src, "axes")
    out = dict(machine.axes)
    for a, section in over.items():
        if a not in out:
            raise ConfigError(src, f"axes.{a}", f"unknown axis; allowed axes: {', '.join(out)}")
        section = require_mapping(section, src, f"axes.{a}")
        fields = {f.name for f in dataclasses.fields(out[a])}
        for key in section:
            if key not in fields:
                raise ConfigError(src, f"axes.{a}.{key}", f"unknown key of axis model {model_name(out[a])}; allowed "
                                  f"keys here: {', '.join(sorted(fields))}")
        merged = {**dataclasses.asdict(out[a]), **section}
        out[a] = from_mapping(type(out[a]), merged, src, f"axes.{a}")
    return out


def load_five_axis_scenario(path: Path, data: dict, machine: Machine, proc: dict, name: str, namespace: str,
                            duration: float, dt: float, bag: Any, storage: str | None) -> Scenario:
    """The five-axis part of :func:`~mc_sim_bringup.scenario.load_scenario` (spec C)."""
    src = str(path)
    if data.get("setpoints"):
        raise ConfigError(src, "setpoints", "the five-axis machine follows its path program (process.path): no "
                          "setpoints (allowed keys: process, axes, faults)")
    fields = [f.name for f in dataclasses.fields(FiveAxisParams)]
    check_keys(proc, src, "process", set(), {"path", *[f for f in fields if f not in RUN_KEYS]})
    ref = proc.pop("path", "cone_frustum")
    if not isinstance(ref, str):
        raise ConfigError(src, "process.path", f"expected a path preset name or file, got {ref!r}")
    preset = resolve_ref(ref, path.parent, "five_axis", src, "process.path")
    base = dict(require_mapping(load_yaml(preset), str(preset), ""))
    comm_step = data.get("comm_step", 1.0e-3)
    merged = {**base, **proc, "T_ipo": comm_step, "dt_servo": dt}
    params = FiveAxisParams.from_config(merged, src, "process")
    axes = _axis_overrides(machine, data.get("axes"), src)
    for a, p in axes.items():
        MODELS[model_name(p)].model.check_step(p, dt, src, "dt")
    try:
        PathProgram(params)  # the IK of the whole path, refused outside the B range
    except McSimError as exc:
        raise ConfigError(src, "process", f"{exc}") from None
    faults = parse_faults(data.get("faults"), src, duration, 0, "faults", AXIS_FAULT_KINDS, axes)
    schedules = fault_schedules(faults, axes, round(comm_step * 1e9))
    for i, f in enumerate(faults):  # the parameters a fault reaches must suit dt too
        check_fault_step(MODELS[model_name(axes[f.axis])].model.check_step, schedules[f.axis].reached(f), dt, src,
                         f"faults[{i}]", f)
    machine = dataclasses.replace(machine, axes=axes)
    return finish_scenario(path, data, name, namespace, duration, dt, machine, PathSetup(params, ref), "",
                           Timeline((), (), faults), bag, storage)


def describe_five_axis(scn: Scenario) -> str:
    """``mc-sim check``'s phrase: the path and its length."""
    p = scn.process.path
    return f"cone frustum {p.n_rev:g} rev, R_TCP {p.R_TCP * 1e3:g} mm, F {p.F * 6e4:g} mm/min"


def path_metadata(scn: Scenario) -> str:
    """``mc_sim.material`` of a five-axis bag: the path parameters (no cutting process) and
    ``reference``, each axis's static deflection at the start (m or rad), which the
    evaluation of the recorded positions removes (spec C.7)."""
    return json.dumps({"path": scn.process.preset, **dataclasses.asdict(scn.process.path),
                       "reference": static_deflections(scn.machine.axes)}, sort_keys=True)


def no_spindle_speed(params: Any) -> tuple[float, str]:
    """The spindle is not modelled (it turns at its nominal speed): no speed limit to check."""
    return math.inf, "no spindle drive modelled"


def no_spindle_ratio(params: Any) -> float:
    """No spindle drive: motor speed / spindle speed is 1 by definition."""
    return 1.0


def five_axis_parameters(scn: Scenario, common: dict[str, Any], *, bag: Path | None, timeout: float,
                         real_time_factor: float, autostart: bool, diagnosis: bool) -> dict[str, dict[str, Any]]:
    """The five-axis graph: nc_program (the path), feed_axes (x, y, z, b, c), sim_clock."""
    noisy = [ch for ch, sp in scn.sensors.items() if not sp.is_noise_free]
    if noisy:
        raise ConfigError(scn.source, "sensors", f"the five-axis node graph has no sensor model (channels "
                          f"{', '.join(noisy)}): run this scenario with --engine direct or lockstep, or without "
                          "sensors")
    p = scn.process.path
    program = PathProgram(p)
    feed: dict[str, Any] = {**common, "axes": list(FIVE_AXIS_JOINTS),
                            "models": [model_name(scn.machine.axes[a]) for a in FIVE_AXIS_JOINTS], "load_axes": [],
                            "kinematics": "cone_frustum", **fields_of(p, "path"),
                            "timeline": to_parameter(scn.timeline), "ground_truth": True}
    for a in FIVE_AXIS_JOINTS:
        feed.update(fields_of(scn.machine.axes[a], f"feed_{a}"))
        feed[f"feed_{a}.start"] = program.start[a]
        feed[f"feed_{a}.start_direction"] = program.start_direction[a]
    out: dict[str, dict[str, Any]] = {
        "nc_program": {**common, "kind": scn.kind, "program": "cone_frustum", **fields_of(p, "path")},
        "feed_axes": feed,
        "sim_clock": {"comm_step": scn.comm_step, "end_time": scn.duration, "participants": list(WATCHED.values()),
                      "timeout": timeout, "real_time_factor": real_time_factor, "autostart": autostart,
                      "lockstep_qos": common["lockstep_qos"]},
    }
    if diagnosis:  # the feed drives' lost-motion detector (detector_kind twin_asymmetry: the twin drives)
        out["tool_diagnosis"] = {"use_sim_time": True, "detector_kind": "lost_motion"}
    if bag is not None:
        add_recorder(scn, out, bag, [tp.name for tp in FIVE_AXIS_TOPICS] + [EVENTS_TOPIC, "/clock"]
                     + (["/diagnostics"] if diagnosis else []), common["share_clock"])
    return out


# --- evaluation of a run (spec C.7, C.8) -----------------------------------------------------
@dataclass(frozen=True)
class Evaluation:
    """What the paper evaluates, from the actual axis positions after ``t_eval``.

    Attributes:
        t: sample times (s), shape (n,); theta: TCP angle about z_W (rad, unwrapped).
        dL: ball-bar deviation L - R_TCP (m); d_n: TCP deviation along the surface normal (m).
        marks: :class:`mc_sim_process.tool_marks.ToolMarks` of the window (None if too short).
        following: axis -> largest |following error| in the window (m or rad).
    """

    t: np.ndarray
    theta: np.ndarray
    dL: np.ndarray
    d_n: np.ndarray
    marks: Any
    following: dict[str, float]


def evaluate(scn: Scenario, t: np.ndarray, signals: dict[str, np.ndarray]) -> Evaluation:
    """Ball bar, normal deviation, tool marks and following errors of a run's signals
    (``feed_<a>.position`` and ``feed_<a>.following_error``) in
    :func:`~mc_sim_process.five_axis_path.evaluation_window`, from the actual positions
    minus each axis's static deflection at the start (Z's sag: the machine referenced at
    rest, spec C.7)."""
    from mc_sim_process.five_axis_path import ball_bar
    from mc_sim_process.tool_marks import tool_marks_from_axes

    p = scn.process.path
    ref = static_deflections(scn.machine.axes)  # the machine is referenced at rest (spec C.7)
    q = np.column_stack([signals[f"feed_{a}.position"] - ref[a] for a in FIVE_AXIS_JOINTS])
    t0, t1 = evaluation_window(p, float(t[-1]) if t.size else 0.0)
    m = (t >= t0) & (t <= t1)
    bb = ball_bar(p, *q[m].T)
    marks = None
    if m.sum() > 2 and t1 - t0 > 4 * p.tooth_period:
        marks = tool_marks_from_axes(p, t, q, t_start=t0, t_end=t1)
    following = {a: float(np.max(np.abs(signals[f"feed_{a}.following_error"][m]))) if m.any() else float("nan")
                 for a in FIVE_AXIS_JOINTS}
    return Evaluation(t[m], bb.theta, bb.dL, bb.d_n, marks, following)


def angle_clusters(deg: np.ndarray, gap: float = 1.0) -> str:
    """Angles (deg) grouped into ranges no more than ``gap`` apart: ``66.6-67.3, 316.2-318.3``."""
    out: list[list[float]] = []
    for v in np.sort(deg):
        if out and v - out[-1][1] < gap:
            out[-1][1] = v
        else:
            out.append([v, v])
    return ", ".join(f"{lo:.1f}-{hi:.1f}" for lo, hi in out) or "none"


#: the nonlinear parts of an axis model, zeroed for the linear reference of :func:`reversal_steps`
NONLINEAR_FIELDS = ("f_b", "f_t", "f", "B_c", "tau_fc", "b_m", "f_b1", "f_b2", "f_t1", "f_t2", "B_c1", "B_c2",
                    "tau_fc1", "tau_fc2", "b_m1", "b_m2")
#: the averaging windows of a reversal step (s, from the commanded reversal): before, and after it settled
STEP_BEFORE = (-0.1, 0.0)
STEP_AFTER = (0.3, 0.45)


def linear_following_error(scn: Scenario, t: np.ndarray, signals: dict[str, np.ndarray], axis: str) -> np.ndarray:
    """The following error (m or rad, per sample of ``t``) the axis would have without
    friction, compensators and backlash (:data:`NONLINEAR_FIELDS` zeroed, gravity and the
    servo kept), following the run's own set points ``nc.<axis>_set`` / ``_rate``: the
    same compiled axis model, so the servo's exact linear lag (the 40 Hz speed loop, the
    acceleration terms of a fast reversal) cancels in the difference."""
    from mc_sim_drives.five_axis_params import entry_of

    params = scn.machine.axes[axis]
    entry = entry_of(params)
    lin = dataclasses.replace(params, **{f: 0.0 for f in NONLINEAR_FIELDS if hasattr(params, f)})
    pos = np.ascontiguousarray(signals[f"nc.{axis}_set"], dtype=float)
    vel = np.ascontiguousarray(signals[f"nc.{axis}_rate"], dtype=float)
    drive = entry.model(lin, scn.dt, scn.source, "dt", q0=float(pos[0]))
    rec = np.zeros((t.size, drive.state.shape[0]))
    entry.module.follow_hold(drive.state, drive.p, 0, t.size, scn.substeps, scn.dt, pos, vel, rec)
    return np.asarray(entry.module.axis_signals("a", rec, lin)["a.following_error"])


def reversal_steps(scn: Scenario, t: np.ndarray, signals: dict[str, np.ndarray], axis: str,
                   cmd: Any = None) -> list[tuple[float, float]]:
    """(path angle deg, step) of every commanded reversal of ``axis`` inside the evaluation
    window: the change of the following error against :func:`linear_following_error`
    from the 0.1 s before the reversal to 0.3-0.45 s after it, when the glitch has settled
    (m or rad; with the compensator mis-set it is B_c - b_m - 2 f_t / K_a at the table,
    C.6). A reversal whose windows do not fit into the run has the step ``nan`` (listed,
    not measured). ``cmd``: the path's :func:`~mc_sim_process.five_axis_path.commands`, if
    already at hand."""
    from mc_sim_process.five_axis_path import commands, reversal_angles

    p = scn.process.path
    t0, t1 = evaluation_window(p, float(t[-1]))
    cmd = commands(p) if cmd is None else cmd
    q = cmd.q[:, FIVE_AXIS_JOINTS.index(axis)]
    found = [(t_r, th) for t_r, th in zip(reversal_angles(cmd.t, q), reversal_angles(cmd.theta, q)) if t0 <= t_r <= t1]
    if not found:
        return []
    resid = signals[f"feed_{axis}.following_error"] - linear_following_error(scn, t, signals, axis)
    out = []
    for t_r, th in found:
        step = float("nan")
        if t[0] <= t_r + STEP_BEFORE[0] and t_r + STEP_AFTER[1] <= t[-1]:
            before = resid[(t >= t_r + STEP_BEFORE[0]) & (t < t_r + STEP_BEFORE[1])].mean()
            after = resid[(t >= t_r + STEP_AFTER[0]) & (t <= t_r + STEP_AFTER[1])].mean()
            step = float(after - before)
        out.append((math.degrees(float(th)) % 360, step))
    return out


def five_axis_rows(res: Any) -> list[str]:
    """The run summary in the evaluation window: per axis span, top speed, reversals, peak
    following error and reversal step; the scenario's axis faults; ball-bar circularity and
    normal deviation; tool marks."""
    scn = res.scenario
    ev = evaluate(scn, res.t, res.signals)
    p = scn.process.path
    if ev.t.size == 0:
        return [f"(the run ends before t_eval = {p.t_eval:g} s: nothing to evaluate)"]
    from mc_sim_process.five_axis_path import commands

    cmd = commands(p)
    m = (res.t >= ev.t[0]) & (res.t <= ev.t[-1])
    rows = [f"evaluated {ev.t[0]:.3f}-{ev.t[-1]:.3f} s ({abs(ev.theta[-1] - ev.theta[0]) / (2 * math.pi):.3f} rev; "
            "one revolution from t_eval, the start ramp and the path's final stop left out)",
            "axis | span | top speed | reversals at theta (deg) | peak following error | reversal step (each; n/m: "
            "the run ends too soon to measure it)"]
    for a in FIVE_AXIS_JOINTS:
        rot = a in ("b", "c")
        unit, scale, sp = ("deg", math.degrees(1.0), "deg/s") if rot else ("mm", 1e3, "mm/s")
        eu, es = ("mdeg", math.degrees(1.0) * 1e3) if rot else ("um", 1e6)
        pos, vel = res.signals[f"feed_{a}.position"][m], res.signals[f"feed_{a}.velocity"][m]
        steps = reversal_steps(scn, res.t, res.signals, a, cmd)
        rows.append(f"{a} | {pos.min() * scale:.2f} .. {pos.max() * scale:.2f} {unit} | {np.abs(vel).max() * scale:.2f} {sp} | "
                    + (", ".join(f"{round(th, 1) % 360:.1f}" for th, _ in steps) or "none") + f" | {ev.following[a] * es:.1f} {eu} | "
                    + (", ".join("n/m" if math.isnan(st) else f"{st * es:+.2f}" for _, st in steps) or "-") + f" {eu}")
    for sched in fault_schedules(scn.timeline.faults, scn.machine.axes, round(scn.comm_step * 1e9)).values():
        rows += [f"fault: {st.message}" for i in sched.event_ticks() for st in sched.statuses_at(i)]
    L = ev.dL + p.R_TCP
    rows.append(f"ball bar: circularity (max - min of L) {np.ptp(L) * 1e6:.2f} um, dL {ev.dL.min() * 1e6:+.2f} .. "
                f"{ev.dL.max() * 1e6:+.2f} um; normal deviation d_n {ev.d_n.min() * 1e6:+.2f} .. {ev.d_n.max() * 1e6:+.2f} um")
    if ev.marks is not None:
        for label, prof in (("bottom z_W = 0", ev.marks.bottom), (f"upper z_W = {p.a_p * 1e3:g} mm", ev.marks.upper)):
            bad = np.degrees(prof.psi[prof.disturbed]) % 360
            rows.append(f"tool marks {label}: {prof.psi.size} marks, mean spacing {np.mean(prof.spacing) * 1e6:.2f} um "
                        f"(nominal {prof.spacing_nominal * 1e6:.2f}), {prof.n_disturbed} disturbed at (deg) {angle_clusters(bad)}")
    return rows
