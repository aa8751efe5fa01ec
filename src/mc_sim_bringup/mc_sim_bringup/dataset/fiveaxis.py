"""The five-axis machine's data-set generator (``mc-sim dataset --machine five_axis``):
randomized path runs of the table-tilting B/C machine of paper C, half of them with an axis
fault, for feed-drive condition monitoring (lost motion, friction, compensators, a damaged
twin side, imbalance, servo mismatch).

Every run is derived from a base scenario (default ``config/scenarios/five_axis_s1_matched.yaml``,
the "original setting": compensators matched to the lost motion) and draws (the ranges are
:class:`FiveAxisDatasetConfig` settings):

* the **path family**: with probability ``cone_share`` the cone-frustum test itself
  (``cone_frustum``: the base scenario's path, 1.1 revolutions, about 35 s), else a
  ``random_cone``: the same cone frustum of the path module with a random TCP radius
  ``R_TCP`` in ``[R_min_mm, R_max_mm]``, inclination ``alpha`` in ``[alpha_min_deg,
  alpha_max_deg]``, feed ``F`` in ``[F_min_mm_min, F_max_mm_min]``, start angle in [0, 360)
  deg, direction CW or CCW and ``n_rev`` in ``[n_rev_min, n_rev_max]`` revolutions (every
  value inside the ranges :class:`~mc_sim_process.five_axis_path.FiveAxisParams` validates;
  the scenario loader checks the IK against the B range). The run lasts the path's time
  plus ``tail_s``;
* the **sensor noise**: a factor in ``[noise_scale_min, noise_scale_max]`` on the rms noise
  of the sensor profile (``five_axis`` of ``config/sensors.yaml``: the motor torques as the
  drives' current feedback, the screw axes' motor encoders quantised), written into the
  run's own sensor file; the engine applies it to what the bag carries (the NC's signals);
* for a fraction ``fault_fraction`` of the runs (every second run for 0.5) one **axis
  fault** (:mod:`mc_sim_process.axis_faults`): its kind uniformly among the six, the axis
  uniformly among those the kind applies to, a side (1 or 2) on a twin-driven axis (always
  for ``twin_side_damage``, else with probability 1/2), the onset uniformly in
  ``[onset_min_s, duration - onset_margin_s]``, a linear ramp of ``[0, ramp_max_s]`` with
  probability ``ramp_probability`` (else a step) and a random **magnitude** (label
  ``magnitude``, in ``magnitude_unit``; larger is more severe):

  ====================  ==========================================================  ======
  kind                  target (base value: the base scenario's)                    unit
  ====================  ==========================================================  ======
  backlash_growth       ``b_m`` = base + m, m in [backlash_min_um, backlash_max_um]  um
  friction_change       ``f_t`` (X, Y, Z) or ``f`` (B, C) = base (1 + m),            -
                        m in [friction_min, friction_max]
  compensator_change    ``B_c`` = base + m (either sign, never below 0),             um / urad
                        m in [compensator_min_um, compensator_max_um] (um at the
                        table; on B, C in urad, ten times the range)
  twin_side_damage      ``f_t<side>`` = base (1 + m), m in [twin_min, twin_max];     -
                        with probability 1/2 also ``K_a<side>`` = base / (1 + m)
  imbalance             ``M_g`` of B = base + m (either sign), m in [imbalance_min,  N·m
                        imbalance_max]
  servo_mismatch        ``K_pp`` = base (1 - m), m in [servo_min, servo_max]         -
  ====================  ==========================================================  ======

Times are rounded to the 1 ms tick (where the fault schedule starts a fault). Run ``i`` of
master seed ``s`` draws from ``SeedSequence([s, i])`` alone and its sensor noise from
``[s, i, 1]``, as the other kinds. The runs are simulated by the five-axis engine compiled
per axis (``--engine direct``: the node graph's numbers), recorded at 1 kHz.

Labels per run (:data:`LABEL_COLUMNS`): ``fault`` (kind or ``none``), ``broken`` (a fault),
``axis``, ``side`` (0: the whole axis), ``t_onset`` (= ``t_break``, the tick the fault
starts), ``ramp``, ``magnitude`` and ``magnitude_unit``, ``values`` (the fault's value keys,
``key=value;...`` in SI units), the path (family and parameters), ``noise_scale``, the
duration and the seeds; ``tooth`` empty and ``z`` 1 in the other kinds' terms.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

from mc_sim_core.errors import ConfigError
from mc_sim_core.params import param

#: the path families
FAMILIES = ("cone_frustum", "random_cone")
#: fault kind -> the axes it is drawn on
FAULT_AXES = {"backlash_growth": ("x", "y", "z"), "friction_change": ("x", "y", "z", "b", "c"),
              "compensator_change": ("x", "y", "z", "b", "c"), "twin_side_damage": ("y", "z"),
              "imbalance": ("b",), "servo_mismatch": ("x", "y", "z", "b", "c")}
TWIN_AXES = ("y", "z")
#: label row keys, in the order of labels.csv
LABEL_COLUMNS = ("index", "split", "broken", "fault", "axis", "side", "t_onset", "t_break", "ramp", "magnitude",
                 "magnitude_unit", "values", "tooth", "z", "path", "R_TCP_mm", "alpha_deg", "F_mm_min",
                 "theta_0_deg", "direction", "n_rev", "noise_scale", "t_first_contact", "t_cut_end", "duration",
                 "seed", "sensor_seed", "bag")


@dataclass(frozen=True)
class FiveAxisDatasetConfig:
    """Ranges of the five-axis runs' randomized conditions ([PROP] choices)."""

    fault_fraction: float = param("-", "fraction of runs with an axis fault", ge=0, le=1, default=0.5)
    cone_share: float = param("-", "share of the runs that are the cone-frustum test itself (the rest: random "
                              "cones)", ge=0, le=1, default=0.25)
    R_min_mm: float = param("mm", "smallest TCP radius of a random cone", ge=10, le=200, default=20.0)
    R_max_mm: float = param("mm", "largest TCP radius of a random cone", ge=10, le=200, default=60.0)
    alpha_min_deg: float = param("deg", "smallest inclination of a random cone (beta = 15 deg: kept away from it, "
                                 "the IK's b = 0 singularity)", ge=0, le=14, default=2.0)
    alpha_max_deg: float = param("deg", "largest inclination of a random cone", ge=0, le=14, default=12.0)
    F_min_mm_min: float = param("mm/min", "lowest feed of a random cone", ge=60, le=6000, default=600.0)
    F_max_mm_min: float = param("mm/min", "highest feed of a random cone", ge=60, le=6000, default=2400.0)
    n_rev_min: float = param("-", "fewest revolutions of a random cone (two or more: every reversal repeats, which the "
                        "learned references need)", gt=0, le=20, default=2.0)
    n_rev_max: float = param("-", "most revolutions of a random cone", gt=0, le=20, default=3.0)
    tail_s: float = param("s", "simulated time after the path's end", ge=0, le=10, default=0.5)
    onset_min_s: float = param("s", "earliest fault onset", ge=0, le=600, default=2.0)
    onset_margin_s: float = param("s", "no onset in the last this of a run", ge=0, le=600, default=3.0)
    ramp_probability: float = param("-", "probability that a fault ramps in (else a step)", ge=0, le=1,
                                    default=0.5)
    ramp_max_s: float = param("s", "longest ramp", ge=0, le=600, default=5.0)
    backlash_min_um: float = param("um", "smallest backlash growth", gt=0, le=200, default=2.0)
    backlash_max_um: float = param("um", "largest backlash growth", gt=0, le=200, default=30.0)
    friction_min: float = param("-", "smallest relative friction increase", gt=0, le=10, default=0.2)
    friction_max: float = param("-", "largest relative friction increase", gt=0, le=10, default=2.0)
    compensator_min_um: float = param("um", "smallest compensator error (B, C: urad, x 10)", gt=0, le=200,
                                      default=2.0)
    compensator_max_um: float = param("um", "largest compensator error (B, C: urad, x 10)", gt=0, le=200,
                                      default=20.0)
    twin_min: float = param("-", "smallest relative guide-friction increase of a damaged side", gt=0, le=10,
                            default=0.2)
    twin_max: float = param("-", "largest relative guide-friction increase of a damaged side", gt=0, le=10,
                            default=3.0)
    imbalance_min: float = param("N·m", "smallest change of B's gravity torque", gt=0, le=500, default=5.0)
    imbalance_max: float = param("N·m", "largest change of B's gravity torque", gt=0, le=500, default=60.0)
    servo_min: float = param("-", "smallest relative position-gain loss", gt=0, lt=1, default=0.05)
    servo_max: float = param("-", "largest relative position-gain loss", gt=0, lt=1, default=0.5)
    noise_scale_min: float = param("-", "smallest factor on the sensor profile's rms noise", ge=0, le=10,
                                   default=0.5)
    noise_scale_max: float = param("-", "largest factor on the sensor profile's rms noise", ge=0, le=10,
                                   default=2.0)
    test_fraction: float = param("-", "share of the runs in the test split (by master seed and run index; no "
                                 "effect on the draws)", ge=0, le=1, default=0.2)

    def check(self, source: str, prefix: str) -> None:
        """Cross-field checks (called by ``from_mapping``)."""
        for lo, hi in (("R_min_mm", "R_max_mm"), ("alpha_min_deg", "alpha_max_deg"), ("F_min_mm_min", "F_max_mm_min"),
                       ("n_rev_min", "n_rev_max"), ("backlash_min_um", "backlash_max_um"),
                       ("friction_min", "friction_max"), ("compensator_min_um", "compensator_max_um"),
                       ("twin_min", "twin_max"), ("imbalance_min", "imbalance_max"), ("servo_min", "servo_max"),
                       ("noise_scale_min", "noise_scale_max")):
            if getattr(self, lo) > getattr(self, hi):
                key = f"{prefix}.{lo}" if prefix else lo
                raise ConfigError(source, key, f"{getattr(self, lo)!r} must not exceed {hi} = {getattr(self, hi)!r} "
                                  f"(allowed: [.., {hi}])")


@dataclass(frozen=True)
class FiveAxisRunSpec:
    """Conditions and ground truth of one five-axis run (times in s, SI ``values``)."""

    index: int
    seed: int
    sensor_seed: int
    broken: bool
    fault: str
    axis: str | None
    side: int
    t_onset: float | None
    t_break: float | None
    ramp: float
    magnitude: float | None
    magnitude_unit: str
    values: str
    tooth: int | None
    z: int
    path: str
    R_TCP_mm: float
    alpha_deg: float
    F_mm_min: float
    theta_0_deg: float
    direction: str
    n_rev: float
    noise_scale: float
    t_first_contact: float
    t_cut_end: float
    duration: float


def parse_values(text: str) -> dict[str, float]:
    """The fault's value keys of a label's ``values`` (``key=value;...``)."""
    return {k: float(v) for k, _, v in (s.partition("=") for s in filter(None, (text or "").split(";")))}


def _base_info(base: Path) -> tuple[Any, Any]:
    """(path parameters, axis parameters) of the base scenario."""
    from mc_sim_bringup.scenario import load_scenario

    scn = load_scenario(base)
    return scn.process.path, scn.machine.axes


def _path(cfg: FiveAxisDatasetConfig, rng: Any, p0: Any) -> tuple[str, dict]:
    """The path family and its parameters (R_TCP m, alpha deg, F m/s, theta_0 deg, direction, n_rev)."""
    if float(rng.random()) < cfg.cone_share:
        return "cone_frustum", {"R_TCP": p0.R_TCP, "alpha_deg": p0.alpha_deg, "F": p0.F,
                                "theta_0_deg": p0.theta_0_deg, "direction": p0.direction, "n_rev": p0.n_rev}
    return "random_cone", {
        "R_TCP": round(float(rng.uniform(cfg.R_min_mm, cfg.R_max_mm)) * 1e-3, 9),
        "alpha_deg": round(float(rng.uniform(cfg.alpha_min_deg, cfg.alpha_max_deg)), 6),
        "F": round(float(rng.uniform(cfg.F_min_mm_min, cfg.F_max_mm_min)) / 6e4, 9),
        "theta_0_deg": round(float(rng.uniform(0.0, 360.0)), 6),
        "direction": ("CW", "CCW")[int(rng.integers(2))],
        "n_rev": round(float(rng.uniform(cfg.n_rev_min, cfg.n_rev_max)), 6)}


def _fault(cfg: FiveAxisDatasetConfig, rng: Any, axes: Any, duration: float) -> dict:
    """One drawn axis fault: kind, axis, side, onset, ramp, values, magnitude and its unit."""
    from mc_sim_process.axis_faults import KINDS

    kind = KINDS[int(rng.integers(len(KINDS)))]
    cand = FAULT_AXES[kind]
    axis = cand[int(rng.integers(len(cand)))]
    twin = axis in TWIN_AXES
    side = int(rng.integers(1, 3)) if kind == "twin_side_damage" or (twin and float(rng.random()) < 0.5) else 0
    lo = cfg.onset_min_s
    hi = max(lo, duration - cfg.onset_margin_s)
    t = round(float(rng.uniform(lo, hi)), 3)
    ramp = round(float(rng.uniform(0.0, cfg.ramp_max_s)), 3) if float(rng.random()) < cfg.ramp_probability else 0.0
    p = axes[axis]

    def base(name: str) -> float:
        return float(getattr(p, f"{name}{side}" if side and hasattr(p, f"{name}{side}") else
                             (name if hasattr(p, name) else f"{name}1")))

    u = float(rng.random())
    sign = 1.0 if float(rng.random()) < 0.5 else -1.0
    if kind == "backlash_growth":
        m = cfg.backlash_min_um + u * (cfg.backlash_max_um - cfg.backlash_min_um)
        values, unit = {"b_m": base("b_m") + m * 1e-6}, "um"
    elif kind == "friction_change":
        m = cfg.friction_min + u * (cfg.friction_max - cfg.friction_min)
        key = "f_t" if axis in ("x", "y", "z") else "f"
        values, unit = {key: base(key) * (1.0 + m)}, "-"
    elif kind == "compensator_change":
        m = cfg.compensator_min_um + u * (cfg.compensator_max_um - cfg.compensator_min_um)
        scale = 1e-6 if axis in ("x", "y", "z") else 1e-5  # B, C: urad, ten times the range
        b0 = base("B_c")
        target = b0 + sign * m * scale
        if target < 0:
            target = b0 + m * scale
        values, unit = {"B_c": target}, ("um" if axis in ("x", "y", "z") else "urad")
        m = abs(target - b0) * 1e6  # um at the table, or urad
    elif kind == "twin_side_damage":
        m = cfg.twin_min + u * (cfg.twin_max - cfg.twin_min)
        values, unit = {"f_t": base("f_t") * (1.0 + m)}, "-"
        if float(rng.random()) < 0.5:
            values = {"K_a": base("K_a") / (1.0 + m), **values}
    elif kind == "imbalance":
        m = cfg.imbalance_min + u * (cfg.imbalance_max - cfg.imbalance_min)
        values, unit = {"M_g": base("M_g") + sign * m}, "N·m"
    else:  # servo_mismatch
        m = cfg.servo_min + u * (cfg.servo_max - cfg.servo_min)
        k0 = base("K_pp") or float(p.K_pp)
        values, unit = {"K_pp": k0 * (1.0 - m)}, "-"
    return {"fault": kind, "axis": axis, "side": side, "t": t, "ramp": ramp,
            "values": {k: float(f"{v:.9g}") for k, v in values.items()}, "magnitude": round(m, 6), "unit": unit}


def draw_run(cfg: FiveAxisDatasetConfig, index: int, seed: int, info: tuple[Any, Any]) -> FiveAxisRunSpec:
    """The conditions of run ``index`` of master seed ``seed`` (``SeedSequence([seed, index])``);
    ``info``: the base scenario's (path, axes)."""
    from mc_sim_bringup.dataset.draws import run_rng, sensor_seed

    p0, axes = info
    rng = run_rng(seed, index)
    f = cfg.fault_fraction
    broken = math.floor((index + 1) * f + 1e-9) > math.floor(index * f + 1e-9)
    family, path = _path(cfg, rng, p0)
    params = replace(p0, R_TCP=path["R_TCP"], alpha_deg=path["alpha_deg"], F=path["F"],
                     theta_0_deg=path["theta_0_deg"], direction=path["direction"], n_rev=path["n_rev"])
    params.check("five-axis data set", f"runs[{index}]")
    duration = round(math.ceil((params.duration + cfg.tail_s) * 1e3) / 1e3, 3)
    noise = float(rng.uniform(cfg.noise_scale_min, cfg.noise_scale_max))
    fault = _fault(cfg, rng, axes, duration) if broken else None
    if fault is not None and fault["t"] >= duration:
        raise ConfigError("five-axis data-set config", "onset_min_s", f"onset {fault['t']:g} s is not inside the "
                          f"run of {duration:g} s (run {index}): lower onset_min_s or lengthen the paths")
    return FiveAxisRunSpec(
        index=index, seed=int(seed), sensor_seed=sensor_seed(seed, index) % 2**31, broken=broken,
        fault=fault["fault"] if fault else "none", axis=fault["axis"] if fault else None,
        side=fault["side"] if fault else 0, t_onset=fault["t"] if fault else None,
        t_break=fault["t"] if fault else None, ramp=fault["ramp"] if fault else 0.0,
        magnitude=fault["magnitude"] if fault else None, magnitude_unit=fault["unit"] if fault else "",
        values=";".join(f"{k}={v!r}" for k, v in fault["values"].items()) if fault else "", tooth=None, z=1,
        path=family, R_TCP_mm=round(path["R_TCP"] * 1e3, 6), alpha_deg=path["alpha_deg"],
        F_mm_min=round(path["F"] * 6e4, 6), theta_0_deg=path["theta_0_deg"], direction=path["direction"],
        n_rev=path["n_rev"], noise_scale=round(noise, 6), t_first_contact=0.0, t_cut_end=duration,
        duration=duration)


def draw_runs(cfg: FiveAxisDatasetConfig, n: int, seed: int, base: Path | None = None) -> list[FiveAxisRunSpec]:
    """Runs 0 .. n-1 of master seed ``seed``."""
    info = _base_info(Path(base) if base is not None else default_base())
    return [draw_run(cfg, i, seed, info) for i in range(n)]


def default_base() -> Path:
    """``config/scenarios/five_axis_s1_matched.yaml`` of a checkout, else the installed copy."""
    from mc_sim_bringup.share import config_dir

    return config_dir() / "scenarios" / "five_axis_s1_matched.yaml"


def base_files(base: Path) -> dict[str, Path]:
    """The base scenario, its machine file and its path preset."""
    from mc_sim_bringup.scenario import load_scenario, resolve_ref
    from mc_sim_core.yamlio import load_yaml_shared

    scn = load_scenario(base)
    ref = (load_yaml_shared(base).get("process") or {}).get("path", "cone_frustum")
    return {"base": Path(base), "machine": Path(scn.machine.source),
            "path_preset": resolve_ref(ref, Path(base).parent, "five_axis", str(base), "process.path")}


def prepare_dir(root: Path, base: Path) -> Path:
    """``root/scenarios`` next to copies of the machine file and the path preset."""
    from mc_sim_bringup.dataset.scenarios import _write_if_changed

    files = base_files(base)
    (root / "scenarios").mkdir(parents=True, exist_ok=True)
    (root / "machines").mkdir(exist_ok=True)
    (root / "five_axis").mkdir(exist_ok=True)
    _write_if_changed(root / "machines" / files["machine"].name, files["machine"].read_bytes())
    _write_if_changed(root / "five_axis" / files["path_preset"].name, files["path_preset"].read_bytes())
    return root / "scenarios"


def scenario_mapping(spec: FiveAxisRunSpec, base_raw: dict, bag: str | None = None,
                     compression: str | None = None) -> dict:
    """The scenario YAML mapping of a run: the base with the run's path, sensors and fault."""
    raw = json.loads(json.dumps(base_raw))
    raw["name"] = f"run_{spec.index:04d}"
    raw["description"] = (f"mc_sim five-axis data set run {spec.index} (seed {spec.seed}): {spec.path}, R_TCP "
                          f"{spec.R_TCP_mm:g} mm, F {spec.F_mm_min:g} mm/min, " + (
                              f"{spec.fault} on {spec.axis}" + (f" side {spec.side}" if spec.side else "")
                              + f" at {spec.t_onset:g} s" if spec.broken else "healthy"))
    raw["duration"] = spec.duration
    out = dict(raw.get("output", {}) or {})
    if bag is not None:
        out["bag"] = str(bag)
    if compression is not None:
        out["compression"] = compression
    raw["output"] = out
    proc = dict(raw.get("process", {}) or {})
    if spec.path != "cone_frustum":
        proc.update({"R_TCP": round(spec.R_TCP_mm * 1e-3, 9), "alpha_deg": spec.alpha_deg,
                     "F": round(spec.F_mm_min / 6e4, 9), "theta_0_deg": spec.theta_0_deg,
                     "direction": spec.direction, "n_rev": spec.n_rev})
    raw["process"] = proc
    raw["sensors"] = {"profile": "run", "seed": spec.sensor_seed, "file": f"run_{spec.index:04d}.sensors.yaml"}
    faults = []
    if spec.broken:
        f: dict[str, Any] = {"type": spec.fault, "t": spec.t_onset, "axis": spec.axis}
        if spec.side:
            f["side"] = spec.side
        if spec.ramp:
            f["ramp"] = spec.ramp
        f.update(parse_values(spec.values))
        faults.append(f)
    raw["faults"] = faults
    return raw


def write_scenario(spec: FiveAxisRunSpec, base: Path, cfg: FiveAxisDatasetConfig, scen_dir: Path,
                   bag: str | None = None, compression: str | None = None) -> Path:
    """Write the run's scenario YAML into ``scen_dir``; its path (the sensor file is written
    by :func:`simulate`, with the profile it is given)."""
    from mc_sim_bringup.dataset.scenarios import write_run_scenario

    return write_run_scenario(spec.index, spec.seed, base, scen_dir,
                              lambda raw: scenario_mapping(spec, raw, bag, compression),
                              "mc_sim_bringup.dataset --machine five_axis")


#: the signals a run's record keeps (what the NC has: commands, encoders, torques)
RECORD_SIGNALS = tuple(f"nc.{a}_{s}" for a in ("x", "y", "z", "b", "c") for s in ("set", "rate")) + (
    "feed_x.tau", "feed_y.tau_1", "feed_y.tau_2", "feed_z.tau_1", "feed_z.tau_2", "feed_b.tau", "feed_c.tau",
    "feed_x.theta_m", "feed_y.theta_m1", "feed_y.theta_m2", "feed_z.theta_m1", "feed_z.theta_m2",
    "feed_b.position", "feed_c.position")


def simulate(spec: FiveAxisRunSpec, scenario_path: Path, cfg: FiveAxisDatasetConfig, sensors: dict, *,
             bag: bool = False, bag_dir: str | Path | None = None, hashes: dict[str, str] | None = None,
             overwrite: bool = False) -> Any:
    """Run one five-axis scenario with the compiled engine (the graph's numbers), the run's
    sensors applied to the measured channels, writing the bag into ``bag_dir`` (else the
    scenario's ``output.bag``); the record of the run (the measured channels under their
    names)."""
    import numpy as np

    from mc_sim_bringup.dataset.labels import RunRecord
    from mc_sim_bringup.engines.five_axis import FiveAxisEngine, fault_events
    from mc_sim_bringup.engines.recording import Recording, bag_metadata, measured_channels, record_run, \
        require_tick_period
    from mc_sim_bringup.dataset.scenarios import write_run_sensors
    from mc_sim_bringup.scenario import load_scenario
    from mc_sim_core.topics import FIVE_AXIS_TOPICS

    write_run_sensors(spec.index, spec.noise_scale, Path(scenario_path), sensors)
    scn = load_scenario(scenario_path)
    final = scn.output.bag
    target = scn if bag_dir is None else replace(scn, output=replace(scn.output, bag=Path(bag_dir)))
    eng = FiveAxisEngine(target, compiled=True)
    require_tick_period(target)
    meta = bag_metadata(target, "direct", comm_step=repr(scn.comm_step),
                        labels=json.dumps(labels_row(spec), sort_keys=True))
    rec = Recording(topics=FIVE_AXIS_TOPICS, metadata=meta, events=fault_events(eng.schedules, eng.period_ns),
                    measured=measured_channels(target), sample_rate=1.0 / scn.comm_step, chunk_rows=5000,
                    digest=hashes is not None)
    res = record_run(target, eng, rec, bag=bag and final is not None, overwrite=overwrite)
    if hashes is not None:
        hashes.update(res.files)
    sig = {k: np.asarray(res.signals.get(f"{k}_meas", res.signals[k])) for k in RECORD_SIGNALS}
    return RunRecord(spec=spec, t=res.t, signals=sig, bag=str(final) if bag and final is not None else None)


def labels_row(spec: FiveAxisRunSpec, bag: str | None = None) -> dict:
    """The label row of a run."""
    return {**asdict(spec), "bag": bag}


def warm_up(job: Any) -> None:
    """Load the five-axis engine's compiled kernels before pool workers are forked."""
    from mc_sim_bringup.engines import recording  # noqa: F401
    from mc_sim_bringup.engines.five_axis import FiveAxisEngine
    from mc_sim_bringup.scenario import load_scenario

    try:
        FiveAxisEngine(load_scenario(job.scenario), compiled=True)  # compiles/loads every axis kernel
    except Exception:  # noqa: BLE001 - the run itself reports its error
        pass


def _five_axis() -> Any:
    from mc_sim_bringup.dataset.kinds import DatasetKind

    return DatasetKind(
        machine="five_axis", description="randomized five-axis path runs (cone frustum, random cones), half with "
        "an axis fault", spec_class=FiveAxisRunSpec, config_class=FiveAxisDatasetConfig,
        config_section="five_axis_dataset", simulated=(), label_columns=LABEL_COLUMNS, default_profile="five_axis",
        default_detector="lost_motion", default_base=default_base, base_files=base_files, draw_runs=draw_runs,
        prepare_dir=prepare_dir, write_scenario=write_scenario, simulate=simulate, labels_row=labels_row,
        warm_up=warm_up, campaign_extra={"machine": "five_axis"})


#: the five-axis generator (the registry's ``five_axis`` hook ``dataset``)
FIVE_AXIS = _five_axis()
