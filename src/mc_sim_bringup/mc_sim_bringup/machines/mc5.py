"""The MAHO MC5 machining center milling (paper A) as an mc-sim machine kind ``mc5``.

What the registry entry (:mod:`mc_sim_core.machines`) names for this machine and that is
not a model: its machine-file loader (``main_drive``, ``feed_x``), its scenario loader
(milling process, material, step checks), the ``mc-sim check`` phrase and its node graph
(nc_program, spindle_drive, feed_axes with the x axis, cutting_process). The engines are
in :mod:`mc_sim_bringup.engines.mc5_direct` and :mod:`~mc_sim_bringup.engines.mc5_lockstep`.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from mc_sim_core.errors import ConfigError
from mc_sim_core.params import from_mapping
from mc_sim_core.yamlio import check_keys, load_yaml, number_in, require_mapping
from mc_sim_drives.dc_spindle_drive import DcSpindleDriveParams
from mc_sim_drives.dc_spindle_drive import check_step as check_spindle_step
from mc_sim_drives.pmsm_feed_drive import PmsmFeedDriveParams
from mc_sim_drives.pmsm_feed_drive import check_step as check_feed_step
from mc_sim_process.kienzle import KienzleMaterial
from mc_sim_process.milling import MillingParams
from mc_sim_process.timeline import Timeline, parse_timeline, to_parameter

from mc_sim_bringup.graph import add_recorder, fields_of
from mc_sim_bringup.scenario import Machine, Scenario, check_reachable_speed, finish_scenario

MAX_CHORD_ERROR_DEFAULT = 1.0e-5  # m, see check_process_step


def load_mc5_machine(data: dict, src: str, path: Path) -> Machine:
    """The MC5's machine file: ``main_drive`` and ``feed_x``."""
    check_keys(data, src, "", {"main_drive", "feed_x"}, {"machine", "description"})
    return Machine(
        name=str(data.get("machine", path.stem)),
        source=src,
        spindle=from_mapping(DcSpindleDriveParams, data["main_drive"], src, "main_drive"),
        feed_x=from_mapping(PmsmFeedDriveParams, data["feed_x"], src, "feed_x"),
    )


def load_material(ref: Any, scenario_dir: Path, source: str, key: str) -> tuple[str, KienzleMaterial]:
    """A Kienzle material: a name in ``materials.yaml`` next to the scenarios, or a mapping."""
    if isinstance(ref, dict):
        return "custom", from_mapping(KienzleMaterial, ref, source, key)
    if not isinstance(ref, str):
        raise ConfigError(source, key, f"expected a material name or a mapping of Kienzle constants, got {ref!r}")
    for cand in (scenario_dir.parent / "materials.yaml", scenario_dir / "materials.yaml"):
        if cand.exists():
            lib = require_mapping(load_yaml(cand), str(cand), "")
            if ref not in lib:
                raise ConfigError(source, key, f"unknown material '{ref}'; {cand} defines: {', '.join(sorted(lib))}")
            return ref, from_mapping(KienzleMaterial, lib[ref], str(cand), ref)
    raise ConfigError(source, key, f"material '{ref}' given by name but no materials.yaml found next to {scenario_dir}")


def check_process_step(scn_dt: float, timeline: Timeline, process: MillingParams, ratio_ok: float,
                       source: str) -> None:
    """Refuse a step too coarse for the spindle speed.

    Two limits at the highest spindle set point (+10 % overshoot): a tooth must advance
    less than half a tooth pitch per step (so tooth paths never overlap within a step,
    spec A.3.2), and the chord error r (omega dt)^2 / 8 of the border-line update
    (spec A.3.5) must stay below ``ratio_ok`` m.
    """
    rpm = max((s.rpm for s in timeline.spindle), default=0.0) * 1.1
    if rpm <= 0:
        return
    w = rpm * 2 * math.pi / 60
    r = max(process.radii)
    z = len(process.radii)
    dphi = w * scn_dt
    if dphi >= math.pi / z:
        dt_max = math.pi / z / w
        raise ConfigError(source, "dt", f"{scn_dt:g} s is too coarse for {rpm / 1.1:g} rpm with z = {z}: a tooth "
                          f"would move {math.degrees(dphi):.1f} deg per step; allowed range (0, {dt_max:.3g}) s")
    chord = r * dphi**2 / 8
    if chord > ratio_ok:
        dt_max = math.sqrt(8 * ratio_ok / r) / w
        raise ConfigError(source, "dt", f"{scn_dt:g} s is too coarse for {rpm / 1.1:g} rpm: chord error "
                          f"{chord * 1e6:.2f} um > {ratio_ok * 1e6:.2f} um (process.max_chord_error); "
                          f"allowed range (0, {dt_max:.3g}] s")


def load_milling_scenario(path: Path, data: dict, machine: Machine, proc: dict, name: str, namespace: str,
                          duration: float, dt: float, bag: Any, storage: str | None) -> Scenario:
    """The milling part of :func:`load_scenario` (machine kind ``mc5``, spec A)."""
    src = str(path)
    check_spindle_step(machine.spindle, dt, src, "dt")
    check_feed_step(machine.feed_x, dt, src, "dt")
    if "material" not in proc:
        raise ConfigError(src, "process.material", "missing required key (material name or Kienzle mapping)")
    mat_name, material = load_material(proc.pop("material"), path.parent, src, "process.material")
    max_chord = number_in(proc, "max_chord_error", src, "process", gt=0.0, le=1e-3, unit="m",
                     default=MAX_CHORD_ERROR_DEFAULT)
    proc.pop("max_chord_error", None)
    process = MillingParams.from_config(proc, material, src, "process")

    timeline = parse_timeline(data, src, duration, len(process.radii))
    check_process_step(dt, timeline, process, max_chord, src)
    check_reachable_speed(machine, timeline, src)

    return finish_scenario(path, data, name, namespace, duration, dt, machine, process, mat_name, timeline, bag,
                           storage)


def describe_milling(scn: Scenario) -> str:
    """``mc-sim check``'s phrase for a milling scenario: the number of teeth."""
    return f"z = {len(scn.process.radii)}"


#: participant -> the topic it publishes last in every tick (watched by sim_clock)
WATCHED = {
    "nc_program": "nc/setpoints",
    "spindle_drive": "spindle/joint_states",
    "feed_axes": "feed/x/joint_states",
    "cutting_process": "process/load",
}


def mc5_parameters(scn: Scenario, common: dict[str, Any], *, bag: Path | None, timeout: float,
                   real_time_factor: float, autostart: bool, diagnosis: bool) -> dict[str, dict[str, Any]]:
    """The MC5's graph: nc_program, spindle_drive, feed_axes (x), cutting_process (milling)."""
    lockstep_qos = common["lockstep_qos"]
    proc = scn.process
    timeline = to_parameter(scn.timeline)
    process = {"model": "milling", "timeline": timeline}
    process.update({f"process.{k}": getattr(proc, k) for k in ("a_p", "y_W", "x_A0", "y_A0", "kappa_deg", "dy")})
    process["process.radii"] = [float(r) for r in proc.radii]
    process.update(fields_of(proc.material, "material"))
    sp = scn.machine.spindle
    from mc_sim_drives.measurement import NOISE_FREE

    def sensor(channel: str, prefix: str) -> dict[str, Any]:
        return {**fields_of(scn.sensors.get(channel, NOISE_FREE), prefix), "sensor_seed": scn.sensor_seed}

    out: dict[str, dict[str, Any]] = {
        "nc_program": {**common, "timeline": timeline, "gear_ratio": sp.i_B * sp.i_G},
        "spindle_drive": {**common, "model": "dc_flux_weakening", **fields_of(sp, "main_drive"),
                          **sensor("spindle.I_A", "sensor")},
        "feed_axes": {**common, "model": "pmsm_ballscrew", "axes": ["x"], "load_axes": ["x"],
                      **fields_of(scn.machine.feed_x, "feed_x"),
                      **sensor("feed_x.I_MF", "sensor_x")},
        "cutting_process": {**common, **process},
        "sim_clock": {"comm_step": scn.comm_step, "end_time": scn.duration, "participants": list(WATCHED.values()),
                      "timeout": timeout, "real_time_factor": real_time_factor, "autostart": autostart,
                      "lockstep_qos": lockstep_qos},
    }
    if diagnosis:
        out["tool_diagnosis"] = {"use_sim_time": True, "z": len(proc.radii), "gear_ratio": sp.i_B * sp.i_G}
    if bag is not None:
        from mc_sim_bringup.bag_recorder_node import DEFAULT_TOPICS

        add_recorder(scn, out, bag, DEFAULT_TOPICS + (["/diagnostics"] if diagnosis else []), common["share_clock"])
    return out


def mc5_engine(scn: Scenario, name: str) -> tuple[Any, str]:
    """The MC5's engine ``direct`` (tight coupling) or ``lockstep`` (the graph's, no ROS), and its label."""
    from mc_sim_bringup.engines.mc5_direct import DirectEngine
    from mc_sim_bringup.engines.mc5_lockstep import LockstepEngine

    if name == "direct":
        return DirectEngine(scn), "direct engine (tight coupling)"
    return LockstepEngine(scn), "lockstep engine (node-graph coupling, no ROS)"
