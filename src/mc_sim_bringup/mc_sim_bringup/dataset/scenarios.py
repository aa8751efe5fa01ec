"""Scenario files of a data set's runs: the base scenario with each run's conditions."""

from __future__ import annotations

import json
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

from mc_sim_core.errors import ConfigError
from mc_sim_bringup.dataset.config import DatasetConfig
from mc_sim_bringup.dataset.draws import CHANGE_KINDS, RunSpec


def _dumper() -> type:
    import yaml

    return getattr(yaml, "CSafeDumper", yaml.SafeDumper)


#: the YAML dumper of the scenario files (PyYAML's safe dumper, on libyaml if available)
SCENARIO_DUMPER = _dumper()


def scenario_mapping(spec: RunSpec, base_raw: dict, cfg: DatasetConfig, bag: str | None = None,
                     compression: str | None = None) -> dict:
    """The scenario YAML mapping of a run (base scenario with the run's conditions; the
    bag's chunk ``compression`` if given, else the base scenario's)."""
    raw = json.loads(json.dumps(base_raw))
    raw["name"] = f"run_{spec.index:04d}"
    raw["description"] = (f"mc_sim_diag data set run {spec.index} (seed {spec.seed}): z = {spec.z}, {spec.rpm:g} rpm, "
                          f"r = {spec.radius_mm:g} mm, f_z = {spec.fz_mm:g} mm, a_p = {spec.a_p_mm:g} mm, {spec.material}, "
                          + (f"tooth {spec.tooth} breaks at {spec.t_break:g} s" if spec.broken else "healthy"))
    raw["duration"] = spec.duration
    raw.pop("sensors", None)  # the data set applies its own sensor model to the 10 kHz currents
    out = dict(raw.get("output", {}) or {})
    out["period"] = 1.0 / cfg.record_rate
    if bag is not None:
        out["bag"] = str(bag)
    if compression is not None:
        out["compression"] = compression
    raw["output"] = out
    proc = dict(raw["process"])
    proc["radii"] = list(spec.radii_m)
    proc["material"] = spec.material
    proc["x_A0"] = round(spec.x_A0_mm * 1e-3, 9)
    proc["a_p"] = round(spec.a_p_mm * 1e-3, 9)
    raw["process"] = proc
    spindle = [{"t": spec.t_spindle, "rpm": spec.rpm}]
    v = spec.v_mm_s * 1e-3
    feed = [{"t": spec.t_feed, "velocity": round(v, 9)}]
    if spec.change == "speed":
        spindle.append({"t": spec.t_change, "rpm": spec.rpm_after})
    elif spec.change == "feed":
        v = v * spec.change_factor
        feed.append({"t": spec.t_change, "velocity": round(v, 9)})
    if spec.exit:
        feed.append({"t": spec.t_exit, "velocity": round(-v, 9)})
    raw["setpoints"] = {"spindle_speed": spindle, "feed_x": feed}
    raw["faults"] = ([{"type": "tooth_breakage", "t": spec.t_break, "tooth": spec.tooth}] if spec.broken else [])
    return raw


def check_spec(spec: RunSpec, source: str = "data set run") -> None:
    """Refuse a run whose fault lies outside the run (tooth not in 1..z, time outside the cut)."""
    key = f"runs[{spec.index}]"
    if spec.broken:
        if spec.tooth is None or not 1 <= spec.tooth <= spec.z:
            raise ConfigError(source, f"{key}.tooth", f"{spec.tooth!r} is outside the allowed range [1, {spec.z}] "
                              f"(z = {spec.z} teeth)")
        if spec.t_break is None or not spec.t_stationary <= spec.t_break < spec.duration:
            raise ConfigError(source, f"{key}.t_break", f"{spec.t_break!r} s is outside the stationary cut "
                              f"[{spec.t_stationary:g}, {spec.duration:g}) s")
    elif spec.tooth is not None or spec.t_break is not None:
        raise ConfigError(source, f"{key}.broken", "a healthy run must not name a broken tooth or breakage time")
    if spec.change not in CHANGE_KINDS:
        raise ConfigError(source, f"{key}.change", f"unknown change {spec.change!r}; allowed: {', '.join(CHANGE_KINDS)}")


def base_files(base: Path) -> dict[str, Path]:
    """The files a data set's runs are made from: the base scenario, its machine file and
    the materials.yaml beside them (keys ``base``, ``machine``, ``materials``)."""
    from mc_sim_bringup.scenario import load_scenario

    scn = load_scenario(base)
    mat = base.parent.parent / "materials.yaml"
    if not mat.exists():
        mat = base.parent / "materials.yaml"
    return {"base": Path(base), "machine": Path(scn.machine.source), "materials": mat}


def prepare_dir(root: Path, base: Path) -> Path:
    """``root/scenarios`` next to copies of the base's machine file and materials.yaml
    (an identical copy is left alone, so a resumed data set keeps its files)."""
    files = base_files(base)
    (root / "scenarios").mkdir(parents=True, exist_ok=True)
    (root / "machines").mkdir(exist_ok=True)
    _write_if_changed(root / "machines" / files["machine"].name, files["machine"].read_bytes())
    _write_if_changed(root / "materials.yaml", files["materials"].read_bytes())
    return root / "scenarios"


def _write_if_changed(path: Path, data: bytes) -> None:
    if not (path.is_file() and path.read_bytes() == data):
        path.write_bytes(data)


def write_run_scenario(index: int, seed: int, base: Path, scen_dir: Path, mapping: Any, generator: str) -> Path:
    """Write run ``index``'s scenario into ``scen_dir`` (every kind's generator): the base
    scenario's mapping (its machine path reduced to the name of the copy beside the
    scenarios) through ``mapping(raw) -> dict``, headed by a comment naming ``generator``
    and the seed; only when the bytes change. Returns its path."""
    import yaml

    from mc_sim_core.yamlio import load_yaml_shared

    raw = dict(load_yaml_shared(base))  # the mapping functions copy it deeply
    machine = raw.get("machine")
    if isinstance(machine, str) and machine.endswith((".yaml", ".yml")):
        raw["machine"] = Path(machine).stem
    path = scen_dir / f"run_{index:04d}.yaml"
    # libyaml's emitter where PyYAML has it: the same text as yaml.safe_dump, some 5x faster
    # (test_dataset_throughput.py compares both)
    text = yaml.dump(mapping(raw), Dumper=SCENARIO_DUMPER, sort_keys=False)
    _write_if_changed(path, (f"# generated by {generator} (seed {seed}, run {index})\n" + text).encode())
    return path


def write_run_sensors(index: int, noise_scale: float, scenario: Path, sensors: dict) -> None:
    """Run ``index``'s sensor file beside its scenario: the profile's channels with the
    run's noise scale (profile ``run``)."""
    import yaml

    chans = {ch: {k: float(v) for k, v in asdict(replace(p, noise_rms=p.noise_rms * noise_scale)).items()}
             for ch, p in sorted(sensors.items())}
    _write_if_changed(scenario.with_name(f"run_{index:04d}.sensors.yaml"),
                      yaml.safe_dump({"profiles": {"run": chans}}, sort_keys=True).encode())


def write_scenario(spec: RunSpec, base: Path, cfg: DatasetConfig, scen_dir: Path, bag: str | None = None,
                   compression: str | None = None) -> Path:
    """Write the run's scenario YAML into ``scen_dir`` and return its path."""
    check_spec(spec)
    return write_run_scenario(spec.index, spec.seed, base, scen_dir,
                              lambda raw: scenario_mapping(spec, raw, cfg, bag, compression), "mc_sim_bringup.dataset")
