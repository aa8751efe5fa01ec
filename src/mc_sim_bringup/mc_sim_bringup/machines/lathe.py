"""The CNC lathe of paper B as an mc-sim machine kind ``lathe``.

What the registry entry (:mod:`mc_sim_core.machines`) names for this machine and that is
not a model: its machine-file loader (``spindle_drive`` with ``model: pwm_dc``, optional
``turning`` defaults), its scenario loader (turning process, force model preset), the
``mc-sim check`` phrase and its node graph (nc_program with ``nc/cut``, spindle_drive,
cutting_process; no feed_axes). The engines are in :mod:`mc_sim_bringup.engines.lathe`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mc_sim_core.errors import ConfigError
from mc_sim_core.params import from_mapping
from mc_sim_core.yamlio import check_keys, number_in, require_mapping
from mc_sim_process.timeline import parse_timeline, to_parameter

from mc_sim_bringup.graph import add_recorder, fields_of
from mc_sim_bringup.scenario import Machine, Scenario, check_reachable_speed, finish_scenario

@dataclass(frozen=True)
class TurningSetup:
    """The turning process of a lathe scenario (spec B.6): force regression, workpiece radius."""

    force: Any  # mc_sim_process.turning.TurningForceParams
    r_WP: float  # m
    force_model: str  # preset name (or "custom")


SPINDLE_MODELS = ("pwm_dc",)  # models of the generic ``spindle_drive`` key (the MC5 uses main_drive)


def load_lathe_machine(data: dict, src: str, path: Path) -> Machine:
    """The lathe's machine file: ``spindle_drive`` (``model: pwm_dc``), optional ``turning``."""
    from mc_sim_drives.pwm_dc_spindle_drive import PwmDcSpindleDriveParams

    check_keys(data, src, "", {"spindle_drive"}, {"machine", "description", "turning"})
    sp = dict(require_mapping(data["spindle_drive"], src, "spindle_drive"))
    model = sp.pop("model", None)
    if model not in SPINDLE_MODELS:
        raise ConfigError(src, "spindle_drive.model", f"unknown spindle drive model {model!r}; allowed: "
                          f"{', '.join(SPINDLE_MODELS)} (the MC5 DC drive is given as main_drive + feed_x)")
    turning = dict(require_mapping(data.get("turning", {}) or {}, src, "turning"))
    check_keys(turning, src, "turning", set(), {"force_model", "r_WP", "out_of_range"})
    return Machine(name=str(data.get("machine", path.stem)), source=src,
                   spindle=from_mapping(PwmDcSpindleDriveParams, sp, src, "spindle_drive"), feed_x=None,
                   kind="lathe", turning=turning)


def load_turning_scenario(path: Path, data: dict, machine: Machine, proc: dict, name: str, namespace: str,
                          duration: float, dt: float, bag: Any, storage: str | None) -> Scenario:
    """The turning part of :func:`load_scenario` (machine kind ``lathe``, spec B)."""
    from mc_sim_drives.pwm_dc_spindle_drive import check_step as check_lathe_step
    from mc_sim_process.turning import load_preset, TurningForceParams

    src = str(path)
    check_lathe_step(machine.spindle, dt, src, "dt")
    check_keys(proc, src, "process", set(), {"force_model", "r_WP", "out_of_range"})
    merged = {**machine.turning, **proc}
    ref = merged.get("force_model", "eq28")
    if isinstance(ref, dict):
        force, preset = TurningForceParams.from_config(ref, src, "process.force_model"), "custom"
    else:
        cands = [path.parent.parent / "turning_models.yaml", path.parent / "turning_models.yaml"]
        lib = next((c for c in cands if c.exists()), None)
        if lib is None:
            raise ConfigError(src, "process.force_model", f"preset {ref!r} named but no turning_models.yaml next to "
                              f"{path.parent}")
        force, preset = load_preset(lib, str(ref)), str(ref)
    if "out_of_range" in merged:
        from mc_sim_process.turning import OUT_OF_RANGE_POLICIES

        if merged["out_of_range"] not in OUT_OF_RANGE_POLICIES:
            raise ConfigError(src, "process.out_of_range", f"expected one of {', '.join(OUT_OF_RANGE_POLICIES)}, "
                              f"got {merged['out_of_range']!r}")
        force = dataclasses.replace(force, out_of_range=merged["out_of_range"])
    if "r_WP" not in merged:
        raise ConfigError(src, "process.r_WP", "missing required key (workpiece radius in m, (0, 1])")
    r_WP = number_in(merged, "r_WP", src, "process", gt=0.0, le=1.0, unit="m")
    if require_mapping(data.get("setpoints") or {}, src, "setpoints").get("feed_x"):
        raise ConfigError(src, "setpoints.feed_x", "the lathe has no feed drive: give depth and feed per "
                          "revolution as setpoints.cut")
    timeline = parse_timeline(data, src, duration, 1, kinds=("insert_fracture",))
    check_reachable_speed(machine, timeline, src)
    return finish_scenario(path, data, name, namespace, duration, dt, machine, TurningSetup(force, r_WP, preset), "",
                   timeline, bag, storage)


def describe_turning(scn: Scenario) -> str:
    """``mc-sim check``'s phrase for a turning scenario: the force model."""
    return f"turning, {scn.process.force_model}"


#: the lathe's participants and the topic each publishes last in a tick
LATHE_WATCHED = {"nc_program": "nc/setpoints", "spindle_drive": "spindle/joint_states",
                 "cutting_process": "process/load"}


def lathe_parameters(scn: Scenario, common: dict[str, Any], *, bag: Path | None, timeout: float,
                     real_time_factor: float, autostart: bool, diagnosis: bool) -> dict[str, dict[str, Any]]:
    """The lathe's graph: the same node types with the lathe's models, no feed_axes node."""
    from mc_sim_core.topics import EVENTS_TOPIC, machine_topics
    from mc_sim_drives.measurement import NOISE_FREE

    ratio = scn.machine.motor_per_spindle
    force = scn.process.force
    timeline = to_parameter(scn.timeline)
    process = {**common, "model": "turning", "timeline": timeline, "turning.r_WP": scn.process.r_WP,
               **{f"turning.{k}": getattr(force, k) for k in force.__dataclass_fields__}}
    out: dict[str, dict[str, Any]] = {
        "nc_program": {**common, "kind": "lathe", "timeline": timeline, "gear_ratio": ratio},
        "spindle_drive": {**common, "model": "pwm_dc", **fields_of(scn.machine.spindle, "spindle_drive"),
                          **fields_of(scn.sensors.get("spindle.I_S", NOISE_FREE), "sensor"),
                          "sensor_seed": scn.sensor_seed},
        "cutting_process": process,
        "sim_clock": {"comm_step": scn.comm_step, "end_time": scn.duration,
                      "participants": list(LATHE_WATCHED.values()), "timeout": timeout,
                      "real_time_factor": real_time_factor, "autostart": autostart,
                      "lockstep_qos": common["lockstep_qos"]},
    }
    if diagnosis:
        sp = scn.machine.spindle  # machine data known to the control: the observer gains
        out["tool_diagnosis"] = {"use_sim_time": True, "detector_kind": "insert_fracture",
                                 "detector.spindle_per_motor": sp.Gamma,
                                 "detector.k_J": (sp.J_SM / sp.Gamma + sp.Gamma * sp.J_S) / sp.K_T,
                                 "detector.k_v": (sp.Gamma * sp.B_S + sp.B_SM / sp.Gamma) / sp.K_T}
    if bag is not None:
        topics = [tp.name for tp in machine_topics(scn.kind)] + [EVENTS_TOPIC, "/clock"]
        add_recorder(scn, out, bag, topics + (["/diagnostics"] if diagnosis else []), common["share_clock"])
    return out
