"""Scenario files: machine, process, NC timeline, faults and output, validated up front.

A scenario YAML (see ``config/scenarios/example1.yaml``) names a machine file
(``config/machines/<name>.yaml``) and a material (``config/materials.yaml``); both are
looked up next to the scenario (``../machines``, ``..``) unless given as paths. Every
value is checked before anything runs; errors name the file, the key and the allowed range.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mc_sim_core.errors import ConfigError
from mc_sim_drives.pmsm_feed_drive import PmsmFeedDriveParams
from mc_sim_process.timeline import Timeline
from mc_sim_core.steps import step_index
from mc_sim_core.machines import DEFAULT_KIND, MACHINES, machine_kind
from mc_sim_core.yamlio import check_keys, load_yaml, number_in, require_mapping

STORAGES = ("mcap", "sqlite3")
#: optional top-level scenario keys of every machine kind (a kind adds its ``scenario_keys``)
COMMON_KEYS = {"description", "namespace", "output", "setpoints", "faults", "comm_step", "sensors"}


@dataclass(frozen=True)
class Machine:
    """A machine tool: spindle drive and feed axes (the MC5 has the x axis only).

    ``kind`` selects the model set: ``mc5`` (DC spindle drive with flux weakening, PMSM x
    feed drive; file keys ``main_drive``, ``feed_x``) or ``lathe`` (paper B's PWM DC
    spindle drive with toothed belt, no feed drive; file key ``spindle_drive`` with
    ``model: pwm_dc``, optional ``turning`` defaults for the process).
    """

    name: str
    source: str
    spindle: Any  # DcSpindleDriveParams (mc5) or PwmDcSpindleDriveParams (lathe); None: not modelled
    feed_x: PmsmFeedDriveParams | None
    kind: str = "mc5"
    turning: dict = dataclasses.field(default_factory=dict)  # lathe: process defaults (force_model, r_WP)
    #: per-axis parameters of a machine whose feed_axes host several axis models (five_axis)
    axes: dict = dataclasses.field(default_factory=dict)

    @property
    def spindle_model(self) -> str:
        """Spindle drive model name (the spindle_drive node's ``model`` parameter)."""
        return machine_kind(self.kind).spindle_model

    @property
    def motor_per_spindle(self) -> float:
        """Motor speed / spindle speed: i_B i_G (MC5) or 1 / Gamma (lathe)."""
        return float(machine_kind(self.kind).hook("motor_per_spindle")(self.spindle))


@dataclass(frozen=True)
class Output:
    """What a run records: sampling period (s), bag storage, bag path (None: no bag) and the
    MCAP chunk compression (``none``, ``zstd``, ``lz4``)."""

    period: float
    storage: str
    bag: Path | None
    compression: str = "none"


@dataclass(frozen=True)
class Scenario:
    """A fully validated run description. Times in s, lengths in m."""

    name: str
    source: str
    description: str
    namespace: str
    duration: float
    dt: float
    machine: Machine
    process: Any  # MillingParams (milling) or TurningSetup (turning)
    material_name: str
    timeline: Timeline
    output: Output
    raw: dict  # the scenario mapping as read, for the bag metadata
    comm_step: float = 1.0e-3  # s, communication step of the node graph / lockstep engine
    #: current-sensor model per measured channel (``spindle.I_A``, ``feed_x.I_MF``); a
    #: missing channel is noise-free. Applied once per communication step (see README).
    sensors: dict = dataclasses.field(default_factory=dict)
    sensor_seed: int = 0  # run seed of the sensor noise (channel c uses seed + c)

    @property
    def kind(self) -> str:
        """Machine kind: ``mc5`` (milling) or ``lathe`` (turning)."""
        return self.machine.kind

    @property
    def n_steps(self) -> int:
        """Number of integration steps."""
        return int(round(self.duration / self.dt))

    @property
    def substeps(self) -> int:
        """Integration steps per communication step."""
        return int(round(self.comm_step / self.dt))

    @property
    def n_ticks(self) -> int:
        """Communication steps of a lockstep run (ticks 0..n_ticks, inclusive)."""
        return int(round(self.duration / self.comm_step))

    @property
    def decimation(self) -> int:
        """Integration steps per recorded sample."""
        return int(round(self.output.period / self.dt))


def resolve_ref(ref: str, base: Path, subdir: str, source: str, key: str) -> Path:
    """A file named by ``ref``: a path (absolute or relative to ``base``) or a bare name,
    looked up in ``<base>/../<subdir>`` and ``<base>/<subdir>``.

    Raises:
        ConfigError: naming ``source`` (the file that names it) and ``key``, when no such
            file exists; the message lists the paths looked at.
    """
    p = Path(ref)
    if p.suffix in (".yaml", ".yml"):
        cands = [p if p.is_absolute() else (base / p)]
    else:
        cands = [base.parent / subdir / f"{ref}.yaml", base / subdir / f"{ref}.yaml"]
    for cand in cands:
        if cand.is_file():
            return cand
    raise ConfigError(source, key, f"{ref!r} names no file: looked for {' and '.join(str(c) for c in cands)} "
                      f"(a name of {subdir}/ beside the scenario or its folder, or a path to a .yaml file)")


def load_machine(path: Path) -> Machine:
    """Read and validate a machine file: ``main_drive`` and ``feed_x`` (MC5), or
    ``spindle_drive`` with ``model: pwm_dc`` and optional ``turning`` (lathe); the kind is
    the registered one whose ``file_key`` the file has (default: the MC5)."""
    src = str(path)
    data = require_mapping(load_yaml(path), src, "")
    kind = next((k for k in MACHINES.values() if k.file_key in data), MACHINES[DEFAULT_KIND])
    return kind.hook("load_machine")(data, src, path)


def reachable_spindle_rpm(machine: Machine) -> tuple[float, str]:
    """Highest spindle speed in rpm the machine's spindle drive reaches without load, from
    its parameters (``max_speed_no_load`` of the drive model), and what limits it."""
    w_motor, why = machine_kind(machine.kind).hook("max_motor_speed")(machine.spindle)
    return w_motor / machine.motor_per_spindle * 60.0 / (2 * math.pi), why


def check_reachable_speed(machine: Machine, timeline: Timeline, source: str) -> None:
    """Refuse a spindle set point above the highest speed the drive can reach (in the air,
    no cut: under load it is lower still); the message gives the reachable range."""
    n_max, why = reachable_spindle_rpm(machine)
    for i, step in enumerate(timeline.spindle):
        if step.rpm > n_max:
            raise ConfigError(source, f"setpoints.spindle_speed[{i}].rpm",
                              f"{step.rpm:g} rpm cannot be reached by the spindle drive of machine "
                              f"{machine.name!r} ({machine.source}); reachable range [0, {math.floor(n_max):g}] rpm "
                              f"without load ({why})")


def load_sensors_key(data: Any, source: str, scenario_dir: Path) -> tuple[dict, int, str]:
    """The ``sensors`` key: ``{profile: <name in sensors.yaml>, seed: int, file: path}``.

    Returns (channel -> CurrentSensorParams of the non-noise-free channels, seed, profile).
    Absent: noise-free. ``file`` defaults to ``sensors.yaml`` next to the scenarios folder.
    """
    from mc_sim_drives.measurement import load_sensors

    if data is None:
        return {}, 0, "noise-free"
    data = require_mapping(data, source, "sensors")
    check_keys(data, source, "sensors", set(), {"profile", "seed", "file"})
    profile = data.get("profile", "default")
    if not isinstance(profile, str):
        raise ConfigError(source, "sensors.profile", f"expected a sensor profile name, got {profile!r}")
    seed = number_in(data, "seed", source, "sensors", ge=0, le=2**31 - 1, default=0, unit="(integer)")
    if not float(seed).is_integer():
        raise ConfigError(source, "sensors.seed", f"expected a whole number in [0, 2147483647], got {seed!r}")
    ref = data.get("file")
    if ref is not None and not isinstance(ref, str):
        raise ConfigError(source, "sensors.file", f"expected a path to a sensor file, got {ref!r}")
    if ref is not None:
        path = Path(ref) if Path(ref).is_absolute() else scenario_dir / ref
    else:
        cands = [scenario_dir.parent / "sensors.yaml", scenario_dir / "sensors.yaml"]
        path = next((c for c in cands if c.exists()), cands[0])
    if profile == "noise-free" and ref is None and not path.exists():
        return {}, int(seed), profile
    if not path.exists():
        raise ConfigError(source, "sensors.file", f"sensor file {path} does not exist")
    src = str(path)
    lib = require_mapping(load_yaml(path), src, "")
    profiles = require_mapping(lib.get("profiles"), src, "profiles")
    if profile not in profiles:
        raise ConfigError(source, "sensors.profile", f"unknown sensor profile {profile!r}; {src} defines: "
                          f"{', '.join(profiles)}")
    chans = load_sensors(profiles[profile], src, f"profiles.{profile}")
    return {c: p for c, p in chans.items() if not p.is_noise_free}, int(seed), str(profile)


def load_scenario(path: str | Path, *, bag: str | Path | None = None, storage: str | None = None) -> Scenario:
    """Read and validate a scenario file and everything it references.

    Args:
        path: scenario YAML.
        bag: override of the bag output directory (default ``runs/<name>``).
        storage: override of the bag storage (``mcap`` or ``sqlite3``).
    """
    path = Path(path)
    src = str(path)
    data = require_mapping(load_yaml(path), src, "")
    check_keys(data, src, "", {"name", "machine", "duration", "dt", "process"},
               COMMON_KEYS | {k for kind in MACHINES.values() for k in kind.scenario_keys})
    name = data["name"]
    if not isinstance(name, str) or not name.replace("_", "").replace("-", "").isalnum():
        raise ConfigError(src, "name", f"expected a name of letters, digits, '-' and '_', got {name!r}")
    namespace = data.get("namespace", "")
    if not isinstance(namespace, str) or not all(p.replace("_", "").isalnum() for p in namespace.split("/") if p):
        raise ConfigError(src, "namespace", f"expected a ROS namespace like 'mc5', got {namespace!r}")
    duration = number_in(data, "duration", src, "", gt=0.0, le=3600.0, unit="s")
    dt = number_in(data, "dt", src, "", gt=0.0, le=1.0e-3, unit="s")
    dt_ns = dt * 1e9
    if abs(dt_ns - round(dt_ns)) > 1e-6 * dt_ns or round(dt_ns) < 1:
        raise ConfigError(src, "dt", f"{dt:g} s must be a whole number of nanoseconds")
    machine_ref = data["machine"]
    if not isinstance(machine_ref, str):
        raise ConfigError(src, "machine", f"expected a machine name or path, got {machine_ref!r}")
    machine = load_machine(resolve_ref(machine_ref, path.parent, "machines", src, "machine"))
    proc = dict(require_mapping(data["process"], src, "process"))
    kind = machine_kind(machine.kind, machine.source, "machine")
    check_keys(data, src, "", {"name", "machine", "duration", "dt", "process"}, COMMON_KEYS | set(kind.scenario_keys))
    model = proc.pop("model", kind.process_model)
    if model != kind.process_model:
        raise ConfigError(src, "process.model", f"unknown process model {model!r} for machine {machine.name!r} "
                          f"({machine.kind}); allowed: {kind.process_model}")
    namespace = namespace or kind.namespace
    return kind.hook("load_scenario")(path, data, machine, proc, name, namespace, duration, dt, bag, storage)


def finish_scenario(path: Path, data: dict, name: str, namespace: str, duration: float, dt: float,
                    machine: Machine, process: Any, mat_name: str, timeline: Timeline, bag: Any,
                    storage: str | None) -> Scenario:
    """The keys common to every machine kind: comm_step, output, sensors, fault times; the
    end of every kind's ``load_scenario`` hook."""
    src = str(path)
    comm_step = number_in(data, "comm_step", src, "", gt=0.0, le=0.1, unit="s", default=1.0e-3)
    ratio = comm_step / dt
    if abs(ratio - round(ratio)) > 1e-9 * ratio or round(ratio) < 1:
        raise ConfigError(src, "comm_step", f"{comm_step:g} s must be a whole multiple of dt = {dt:g} s")
    ratio = duration / comm_step
    if abs(ratio - round(ratio)) > 1e-9 * ratio:
        raise ConfigError(src, "duration", f"{duration:g} s must be a whole multiple of comm_step = {comm_step:g} s")
    out = require_mapping(data.get("output", {}) or {}, src, "output")
    check_keys(out, src, "output", set(), {"period", "storage", "bag", "compression"})
    period = number_in(out, "period", src, "output", gt=0.0, le=duration, unit="s", default=comm_step)
    ratio = period / dt
    if abs(ratio - round(ratio)) > 1e-9 * ratio:
        raise ConfigError(src, "output.period", f"{period:g} s must be a whole multiple of dt = {dt:g} s")
    st = storage or out.get("storage", "mcap")
    if st not in STORAGES:
        raise ConfigError(src, "output.storage", f"unknown storage {st!r}; allowed: {', '.join(STORAGES)}")
    compression = out.get("compression", "none")
    from mc_sim_bringup.mcap_bulk import check_compression

    check_compression(compression, st, src, "output.compression")
    bag_path = Path(bag) if bag is not None else Path(out.get("bag", f"runs/{name}"))
    sensors, sensor_seed, _ = load_sensors_key(data.get("sensors"), src, path.parent)
    from mc_sim_drives.measurement import CurrentSensor

    for ch, sp in sensors.items():  # refuse a sample rate / cutoff that does not fit the tick rate
        CurrentSensor(sp, 1.0 / comm_step, source=src, key=f"sensors ({ch}, communication rate {1 / comm_step:g} Hz)")
        if abs(period - comm_step) > 1e-12:
            CurrentSensor(sp, 1.0 / period, source=src, key=f"sensors ({ch}, output rate {1 / period:g} Hz)")
    for i, f in enumerate(timeline.faults):
        if step_index(f.t, dt) > int(round(duration / dt)):
            raise ConfigError(src, f"faults[{i}].t", f"{f.t:g} s is after the end of the run ({duration:g} s)")
    return Scenario(name=name, source=src, description=str(data.get("description", "")), namespace=namespace,
                    duration=duration, dt=dt, machine=machine, process=process, material_name=mat_name,
                    timeline=timeline, output=Output(period, st, bag_path, compression), raw=data, comm_step=comm_step,
                    sensors=sensors, sensor_seed=sensor_seed)


