"""The lathe's data-set generator (``mc-sim dataset --machine lathe``): randomized turning
runs of the CNC lathe of paper B, half of them with an insert fracture, plus long healthy
passes for false-alarm rates.

Every run is derived from a base scenario (default ``config/scenarios/lathe_b8.yaml``:
machine, workpiece, force model kept) and draws, as ``benchmarks/bench_lathe_detection.py``
does (the ranges are :class:`LatheDatasetConfig` settings):

* the spindle speed ``n`` in ``[rpm_min, rpm_max]`` (600-1400 rpm, set at 0 s; the benchmark
  draws up to 1500 rpm in its own loop, but the machine file's drive reaches 1413 rpm without
  load and the scenario validation refuses more), the depth of
  cut ``d`` in ``[d_min_mm, d_max_mm]`` (0.5-3 mm) and the feed ``f`` in ``[f_min_mm,
  f_max_mm]`` (0.1-0.5 mm/rev): the validity box of the force regression;
* the entry at ``[t_on_min, t_on_max]`` (1.0-1.2 s), a cut of ``[cut_min_s, cut_max_s]``
  (2.0-2.5 s), the exit, the end ``exit_s`` (0.3 s) later;
* with probability ``change_probability`` (0.75) one NC set-point change during the cut
  (depth, feed or speed, equally likely; the new value drawn from the same range, at least
  ``change_min`` (15 %) away from the old) at a random time at least 0.3 s from the entry
  and the exit;
* the sensor noise: a factor in ``[noise_scale_min, noise_scale_max]`` (0.5-2) on the rms
  noise of the sensor profile (``lathe`` of ``config/sensors.yaml``), written into the
  run's own sensor file ``scenarios/run_NNNN.sensors.yaml``;
* for a fraction ``broken_fraction`` of the runs (every second run for 0.5) an insert
  fracture at a uniformly random time in the cut (entry .. exit - ``fracture_margin_s``;
  the detectors' blind windows included), force factor uniform in ``[factor_min,
  factor_max]`` (1.15-1.6), or 0 (the insert stops cutting) for a share
  ``zero_factor_share`` (0.1) of them;
* a share ``long_fraction`` of the healthy runs are **long passes**: one continuous cut of
  ``long_cut_s`` (120 s, a stepped shaft roughed in one go) with a depth, feed or speed
  change every ``[long_step_min_s, long_step_max_s]`` (2-8 s).

NC times and the fracture time are rounded to the 1 ms tick (where the lockstep coupling
latches a fracture: the label is the tick at which it acts). Run ``i`` of master seed
``s`` draws from ``SeedSequence([s, i])`` alone and its sensor noise from ``[s, i, 1]``, as
the milling runs. The runs are simulated by the lathe's lockstep engine (the node graph's
1 ms coupling without ROS: the same bag as ``mc-sim run --engine lockstep``), with the
measured spindle current of the sensor model on ``spindle/current``.

Labels per run (:data:`LABEL_COLUMNS`): ``broken``, ``tooth`` (the insert: 1) and ``z``
(one insert) in the milling sets' terms so that ``mc-sim score`` reads both; ``t_break`` =
``t_onset`` the fracture time, ``force_factor``, ``t_first_contact`` / ``t_cut_end`` the NC
entry and exit, the drawn conditions and ``changes`` (every set-point change, ``t kind
value`` separated by ``;``; values in rpm, mm, mm/rev).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

from mc_sim_core.errors import ConfigError
from mc_sim_core.params import param

#: kinds of a set-point change during the cut
CHANGE_KINDS = ("none", "depth", "feed", "speed")
#: label row keys, in the order of labels.csv
LABEL_COLUMNS = ("index", "split", "broken", "tooth", "t_break", "t_onset", "force_factor", "z", "rpm", "d_mm",
                 "f_mm", "change", "t_change", "n_changes", "changes", "noise_scale", "long", "t_spindle", "t_feed",
                 "t_first_contact", "t_cut_end", "duration", "seed", "sensor_seed", "bag")


@dataclass(frozen=True)
class LatheDatasetConfig:
    """Ranges of the lathe runs' randomized conditions ([PROP] choices of the benchmark)."""

    broken_fraction: float = param("-", "fraction of runs with an insert fracture", ge=0, le=1, default=0.5)
    rpm_min: float = param("rpm", "lowest spindle speed (also after a change)", ge=100, le=3000, default=600.0)
    rpm_max: float = param("rpm", "highest spindle speed (also after a change); lathe_b reaches 1413 rpm without "
                           "load, and a scenario above its reach is refused", ge=100, le=3000, default=1400.0)
    d_min_mm: float = param("mm", "smallest depth of cut", ge=0.1, le=5, default=0.5)
    d_max_mm: float = param("mm", "largest depth of cut", ge=0.1, le=5, default=3.0)
    f_min_mm: float = param("mm/rev", "smallest feed", ge=0.02, le=1, default=0.1)
    f_max_mm: float = param("mm/rev", "largest feed", ge=0.02, le=1, default=0.5)
    t_on_min: float = param("s", "earliest entry (the spindle starts at 0 s)", gt=0, le=10, default=1.0)
    t_on_max: float = param("s", "latest entry", gt=0, le=10, default=1.2)
    cut_min_s: float = param("s", "shortest cut of a short run", ge=0.7, le=600, default=2.0)
    cut_max_s: float = param("s", "longest cut of a short run", ge=0.7, le=600, default=2.5)
    change_probability: float = param("-", "probability of one set-point change in a short run's cut", ge=0, le=1,
                                      default=0.75)
    change_min: float = param("-", "smallest relative distance of a changed value from the old one", ge=0.01,
                              le=0.5, default=0.15)
    noise_scale_min: float = param("-", "smallest factor on the sensor profile's rms noise", ge=0, le=10,
                                   default=0.5)
    noise_scale_max: float = param("-", "largest factor on the sensor profile's rms noise", ge=0, le=10,
                                   default=2.0)
    factor_min: float = param("-", "smallest force factor of a fracture (besides the zero ones)", gt=0, le=5,
                              default=1.15)
    factor_max: float = param("-", "largest force factor of a fracture", gt=0, le=5, default=1.6)
    zero_factor_share: float = param("-", "share of the fractures with force factor 0 (the insert stops cutting)",
                                     ge=0, le=1, default=0.1)
    fracture_margin_s: float = param("s", "no fracture in the last this of the cut", ge=0, le=1, default=0.05)
    long_fraction: float = param("-", "share of the healthy runs that are long passes (false-alarm exposure)",
                                 ge=0, le=1, default=0.0)
    long_cut_s: float = param("s", "cut of a long pass", ge=5, le=3600, default=120.0)
    long_step_min_s: float = param("s", "shortest time between the set-point changes of a long pass", gt=0.5,
                                   le=600, default=2.0)
    long_step_max_s: float = param("s", "longest time between the set-point changes of a long pass", gt=0.5,
                                   le=600, default=8.0)
    exit_s: float = param("s", "simulated time after the exit", gt=0, le=5, default=0.3)
    test_fraction: float = param("-", "share of the runs in the test split (by master seed and run index; no "
                                 "effect on the draws)", ge=0, le=1, default=0.2)

    def check(self, source: str, prefix: str) -> None:
        """Cross-field checks (called by ``from_mapping``)."""
        for lo, hi in (("rpm_min", "rpm_max"), ("d_min_mm", "d_max_mm"), ("f_min_mm", "f_max_mm"),
                       ("t_on_min", "t_on_max"), ("cut_min_s", "cut_max_s"), ("noise_scale_min", "noise_scale_max"),
                       ("factor_min", "factor_max"), ("long_step_min_s", "long_step_max_s")):
            if getattr(self, lo) > getattr(self, hi):
                key = f"{prefix}.{lo}" if prefix else lo
                raise ConfigError(source, key, f"{getattr(self, lo)!r} must not exceed {hi} = {getattr(self, hi)!r} "
                                  f"(allowed: [.., {hi}])")


@dataclass(frozen=True)
class LatheRunSpec:
    """Conditions and ground truth of one lathe run (times in s; units in the field names;
    ``changes`` as ``t kind value; ...``)."""

    index: int
    seed: int
    sensor_seed: int
    broken: bool
    tooth: int | None
    t_break: float | None
    t_onset: float | None
    force_factor: float | None
    z: int
    rpm: float
    d_mm: float
    f_mm: float
    change: str
    t_change: float | None
    n_changes: int
    changes: str
    noise_scale: float
    long: bool
    t_spindle: float
    t_feed: float
    t_first_contact: float
    t_cut_end: float
    duration: float


def _other(rng: Any, lo: float, hi: float, cur: float, rel: float) -> float:
    """A value in [lo, hi] at least ``rel`` (relative) away from ``cur``."""
    for _ in range(10000):
        v = float(rng.uniform(lo, hi))
        if abs(v - cur) >= rel * cur:
            return v
    raise ConfigError("lathe data-set config", "change_min", f"no value in [{lo:g}, {hi:g}] is {rel:g} away from "
                      f"{cur:g}: widen the range or lower change_min")


def _ranges(cfg: LatheDatasetConfig) -> dict[str, tuple[float, float]]:
    return {"speed": (cfg.rpm_min, cfg.rpm_max), "depth": (cfg.d_min_mm, cfg.d_max_mm),
            "feed": (cfg.f_min_mm, cfg.f_max_mm)}


def _fmt_changes(changes: list[tuple[float, str, float]]) -> str:
    return "; ".join(f"{t:.3f} {kind} {value:.6g}" for t, kind, value in changes)


def parse_changes(text: str) -> list[tuple[float, str, float]]:
    """The set-point changes of a label's ``changes`` (``t kind value; ...``)."""
    out = []
    for item in filter(None, (s.strip() for s in (text or "").split(";"))):
        t, kind, value = item.split()
        out.append((float(t), kind, float(value)))
    return out


def draw_run(cfg: LatheDatasetConfig, index: int, seed: int) -> LatheRunSpec:
    """The conditions of run ``index`` of master seed ``seed`` (``SeedSequence([seed, index])``)."""
    from mc_sim_bringup.dataset.draws import run_rng, sensor_seed

    rng = run_rng(seed, index)
    f = cfg.broken_fraction
    broken = math.floor((index + 1) * f + 1e-9) > math.floor(index * f + 1e-9)
    cur = {"speed": float(rng.uniform(cfg.rpm_min, cfg.rpm_max)), "depth": float(rng.uniform(cfg.d_min_mm, cfg.d_max_mm)),
           "feed": float(rng.uniform(cfg.f_min_mm, cfg.f_max_mm))}
    start = dict(cur)
    t_on = round(float(rng.uniform(cfg.t_on_min, cfg.t_on_max)), 3)
    noise = float(rng.uniform(cfg.noise_scale_min, cfg.noise_scale_max))
    long = not broken and float(rng.random()) < cfg.long_fraction
    changes: list[tuple[float, str, float]] = []
    ranges = _ranges(cfg)
    if long:
        t_off = round(t_on + cfg.long_cut_s, 3)
        t = t_on + float(rng.uniform(cfg.long_step_min_s, cfg.long_step_max_s))
        while t < t_off - 0.3:
            kind = ("depth", "feed", "speed")[int(rng.integers(3))]
            cur[kind] = _other(rng, *ranges[kind], cur[kind], cfg.change_min)
            changes.append((round(t, 3), kind, cur[kind]))
            t += float(rng.uniform(cfg.long_step_min_s, cfg.long_step_max_s))
    else:
        t_off = round(t_on + float(rng.uniform(cfg.cut_min_s, cfg.cut_max_s)), 3)
        if float(rng.random()) < cfg.change_probability:
            kind = ("depth", "feed", "speed")[int(rng.integers(3))]
            t_ch = round(float(rng.uniform(t_on + 0.3, t_off - 0.3)), 3)
            changes.append((t_ch, kind, _other(rng, *ranges[kind], cur[kind], cfg.change_min)))
    t_break = factor = None
    if broken:
        t_break = round(float(rng.uniform(t_on, t_off - cfg.fracture_margin_s)), 3)
        factor = 0.0 if float(rng.random()) < cfg.zero_factor_share else round(float(rng.uniform(cfg.factor_min,
                                                                                                  cfg.factor_max)), 6)
    return LatheRunSpec(index=index, seed=int(seed), sensor_seed=sensor_seed(seed, index) % 2**31, broken=broken,
                        tooth=1 if broken else None, t_break=t_break, t_onset=t_break, force_factor=factor, z=1,
                        rpm=round(start["speed"], 6), d_mm=round(start["depth"], 6), f_mm=round(start["feed"], 6),
                        change=changes[0][1] if len(changes) == 1 else ("none" if not changes else "many"),
                        t_change=changes[0][0] if changes else None, n_changes=len(changes),
                        changes=_fmt_changes(changes), noise_scale=round(noise, 6), long=long, t_spindle=0.0,
                        t_feed=t_on, t_first_contact=t_on, t_cut_end=t_off, duration=round(t_off + cfg.exit_s, 3))


def draw_runs(cfg: LatheDatasetConfig, n: int, seed: int, base: Path | None = None) -> list[LatheRunSpec]:
    """Runs 0 .. n-1 of master seed ``seed``."""
    return [draw_run(cfg, i, seed) for i in range(n)]


def default_base() -> Path:
    """``config/scenarios/lathe_b8.yaml`` of a checkout, else the installed copy."""
    from mc_sim_bringup.share import config_dir

    return config_dir() / "scenarios" / "lathe_b8.yaml"


def base_files(base: Path) -> dict[str, Path]:
    """The base scenario, its machine file and the turning_models.yaml beside them."""
    from mc_sim_bringup.scenario import load_scenario

    scn = load_scenario(base)
    models = base.parent.parent / "turning_models.yaml"
    if not models.exists():
        models = base.parent / "turning_models.yaml"
    return {"base": Path(base), "machine": Path(scn.machine.source), "turning_models": models}


def prepare_dir(root: Path, base: Path) -> Path:
    """``root/scenarios`` next to copies of the machine file and turning_models.yaml."""
    from mc_sim_bringup.dataset.scenarios import _write_if_changed

    files = base_files(base)
    (root / "scenarios").mkdir(parents=True, exist_ok=True)
    (root / "machines").mkdir(exist_ok=True)
    _write_if_changed(root / "machines" / files["machine"].name, files["machine"].read_bytes())
    _write_if_changed(root / "turning_models.yaml", files["turning_models"].read_bytes())
    return root / "scenarios"


def scenario_mapping(spec: LatheRunSpec, base_raw: dict, bag: str | None = None,
                     compression: str | None = None) -> dict:
    """The scenario YAML mapping of a run: the base with the run's NC program and fault."""
    raw = json.loads(json.dumps(base_raw))
    raw["name"] = f"run_{spec.index:04d}"
    raw["description"] = (f"mc_sim lathe data set run {spec.index} (seed {spec.seed}): {spec.rpm:g} rpm, d = "
                          f"{spec.d_mm:g} mm, f = {spec.f_mm:g} mm/rev, " + (
                              f"insert fracture x{spec.force_factor:g} at {spec.t_break:g} s" if spec.broken
                              else "healthy") + (" (long pass)" if spec.long else ""))
    raw["duration"] = spec.duration
    out = dict(raw.get("output", {}) or {})
    if bag is not None:
        out["bag"] = str(bag)
    if compression is not None:
        out["compression"] = compression
    raw["output"] = out
    speed = [{"t": 0.0, "rpm": spec.rpm}]
    d, f = spec.d_mm, spec.f_mm
    cut = [{"t": spec.t_first_contact, "depth": round(d * 1e-3, 9), "feed": round(f * 1e-3, 9)}]
    for t, kind, value in parse_changes(spec.changes):
        if kind == "speed":
            speed.append({"t": t, "rpm": value})
            continue
        d, f = (value, f) if kind == "depth" else (d, value)
        cut.append({"t": t, "depth": round(d * 1e-3, 9), "feed": round(f * 1e-3, 9)})
    cut.append({"t": spec.t_cut_end, "depth": 0.0, "feed": 0.0})
    raw["setpoints"] = {"spindle_speed": speed, "cut": cut}
    raw["sensors"] = {"profile": "run", "seed": spec.sensor_seed, "file": f"run_{spec.index:04d}.sensors.yaml"}
    raw["faults"] = ([{"type": "insert_fracture", "t": spec.t_break, "force_factor": spec.force_factor}]
                     if spec.broken else [])
    return raw


def write_scenario(spec: LatheRunSpec, base: Path, cfg: LatheDatasetConfig, scen_dir: Path, bag: str | None = None,
                   compression: str | None = None) -> Path:
    """Write the run's scenario YAML into ``scen_dir``; its path (the sensor file is written
    by :func:`simulate`, with the profile it is given)."""
    from mc_sim_bringup.dataset.scenarios import write_run_scenario

    if spec.broken and not (spec.t_first_contact <= spec.t_break < spec.t_cut_end):
        raise ConfigError("lathe data set run", f"runs[{spec.index}].t_break", f"{spec.t_break!r} s is outside the "
                          f"cut [{spec.t_first_contact:g}, {spec.t_cut_end:g}) s")
    return write_run_scenario(spec.index, spec.seed, base, scen_dir,
                              lambda raw: scenario_mapping(spec, raw, bag, compression),
                              "mc_sim_bringup.dataset --machine lathe")


def simulate(spec: LatheRunSpec, scenario_path: Path, cfg: LatheDatasetConfig, sensors: dict, *, bag: bool = False,
             bag_dir: str | Path | None = None, hashes: dict[str, str] | None = None, overwrite: bool = False) -> Any:
    """Run one lathe scenario with the lockstep engine (the graph's coupling), writing the bag
    into ``bag_dir`` (else the scenario's ``output.bag``); the record of the run."""
    from mc_sim_bringup.dataset.labels import RunRecord
    from mc_sim_bringup.engines.lathe import LatheEngine
    from mc_sim_bringup.dataset.scenarios import write_run_sensors
    from mc_sim_bringup.scenario import load_scenario

    write_run_sensors(spec.index, spec.noise_scale, Path(scenario_path), sensors)
    scn = load_scenario(scenario_path)
    final = scn.output.bag
    target = scn if bag_dir is None else replace(scn, output=replace(scn.output, bag=Path(bag_dir)))
    res = LatheEngine(target, tight=False).run(bag=bag and final is not None, overwrite=overwrite)
    signals = {k: v for k, v in (res.signals or {}).items()}
    return RunRecord(spec=spec, t=res.t, signals=signals, bag=str(final) if bag and final is not None else None)


def labels_row(spec: LatheRunSpec, bag: str | None = None) -> dict:
    """The label row of a run."""
    return {**asdict(spec), "bag": bag}


def warm_up(job: Any) -> None:
    """Load the lathe engine's compiled kernel before pool workers are forked."""
    from mc_sim_bringup.engines import recording  # noqa: F401
    from mc_sim_bringup.engines.lathe import LatheEngine  # noqa: F401


def _lathe() -> Any:
    from mc_sim_bringup.dataset.kinds import DatasetKind

    return DatasetKind(
        machine="lathe", description="randomized CNC lathe turning runs, half with an insert fracture",
        spec_class=LatheRunSpec, config_class=LatheDatasetConfig, config_section="lathe_dataset", simulated=(),
        label_columns=LABEL_COLUMNS, default_profile="lathe", default_detector="insert_fracture",
        default_base=default_base, base_files=base_files, draw_runs=draw_runs, prepare_dir=prepare_dir,
        write_scenario=write_scenario, simulate=simulate, labels_row=labels_row, warm_up=warm_up,
        campaign_extra={"machine": "lathe"})


#: the lathe generator (the registry's ``lathe`` hook ``dataset``)
LATHE = _lathe()
