"""Labelled tool-breakage data set: randomized MAHO MC5 milling runs with ground truth.

Every run is derived from a base scenario (default ``config/scenarios/example2.yaml``):
machine, material, workpiece and tool geometry are kept; the generator draws

* the number of teeth ``z`` in ``[z_min, z_max]`` (equally spaced, nominal radius
  ``radius_mm``) and a radial run-out per tooth, uniform in ``[0, runout_max_um]``;
* the spindle speed ``n`` in ``[rpm_min, rpm_max]`` rpm, with the tooth-passing frequency
  ``n z / 60 <= tooth_freq_max`` (currents are recorded at ``sample_rate`` = 1 kHz: at
  180 Hz a tooth period still spans 5.6 samples, well below the 500 Hz Nyquist limit);
* the feed per tooth ``f_z`` and the depth of cut ``a_p``; combinations whose feed
  velocity ``v = f_z z n / 60`` is below ``v_min_mm_s`` (entry would take too long) or
  whose mean cutting power (spec A.9 check 3 formula) exceeds ``power_max_kw`` are
  drawn again;
* with probability ``change_probability`` one set-point change in the stationary cut: a
  spindle speed step (feed velocity kept, so ``f_z`` changes too) or a feed velocity step,
  by a factor ``1 ± [change_min, change_max]`` (the tooth-frequency and ``f_z`` limits
  hold after the change as well);
* with probability ``exit_probability`` an exit at the end: the feed reverses
  (retract at the cutting velocity) and the cut dies out;
* the noise level: a factor in ``[noise_scale_min, noise_scale_max]`` on the rms noise of
  the sensor profile (``config/sensors.yaml``; bandwidth and ADC stay as in the profile);
* for a fraction ``broken_fraction`` of the runs (every second run for 0.5), a breakage
  of a random tooth at a random time in the **stationary cut**: from ``arm_rev``
  revolutions after the later of the end of the entry transient and ``t_feed +
  settle_s``, or from ``settle_s`` + ``arm_rev`` revolutions after a set-point change, to
  ``margin_rev`` revolutions before the next set-point change or the end of the cut.
  ``settle_s`` (0.35 s) covers the drives' settling after a set-point change (spindle
  speed steps take ~0.3 s, feed steps ~0.25 s); a detector that suspends itself after
  set-point changes is blind there, which the "stationary" definition makes explicit.

Timeline of every run: spindle start at ``t_spindle``; feed start at ``t_feed`` (the spindle
runs at speed in the air in between, so a detector can learn idle currents); entry
transient until the cutter axis reaches ``x_A = -sqrt(r^2 - (y_W - y_A0)^2)`` (5.5 mm of
travel from ``x_A0``); stationary phase(s) of at least ``max(stationary_min_s,
stationary_min_rev revolutions)``; optional change; optional exit. Ground truth per run:
breakage time and tooth, ``t_onset`` (start of the first pass the broken tooth misses
completely), first contact and end of the cut (from the simulated spindle load).

Reproducibility: run ``i`` of a set with seed ``s`` draws from
``Generator(PCG64(SeedSequence([s, i])))``, so the first ``k`` runs of a set do not depend
on ``n``; the sensor noise of channel ``c`` of that run uses ``run_seed + c`` with
``run_seed = SeedSequence([s, i, 1]).generate_state(1)[0]``
(:func:`mc_sim_drives.measurement.channel_seed`).

Execution: each run's scenario is written as YAML (``<out>/scenarios/run_NNNN.yaml``, next
to copies of the machine and material files, so ``mc-sim run`` replays it) and loaded
with the full scenario validation; the direct engine records at ``record_rate``
(10 kHz, the quasi-continuous input of the sensor model's anti-alias filter); the
sensor model turns the true currents into 1 kHz ADC samples; every other signal is
sampled at 1 kHz. Runs go to ``workers`` processes (spawned).

Output (``<out>``): ``labels.csv`` and ``labels.json`` (ground truth and conditions per
run, plus the generator config and seed), and unless ``--no-bags`` one rosbag2 bag per
run, ``bags/run_NNNN``, written with the engine's bag writer
(:class:`mc_sim_bringup.bag.BagSink`, same topics and metadata as ``mc-sim run``) at
1 kHz, with the **measured** currents on ``spindle/current`` and ``feed/x/current``
(the topic table calls them "measured") and the labels and sensor settings in the bag's
custom metadata (``mc_sim.labels``, ``mc_sim.sensors``).

This module needs :mod:`mc_sim_bringup` at run time (imported inside the functions, as
``mc_sim_bringup`` itself depends on ``mc_sim_diag``).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import shutil
import sys
import tempfile
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from mc_sim_core.errors import ConfigError
from mc_sim_core.params import from_mapping, param

# Signals handed to a detector / kept per run (sampled at sample_rate). Currents are the
# measured (sensor-model) values; the rest is what the control knows exactly (encoder,
# linear scale, NC set points), plus the ground-truth spindle load for bookkeeping.
RECORD_SIGNALS = ("spindle.I_A", "feed_x.I_MF", "spindle.phi_SH", "spindle.omega_SH", "feed_x.x_T",
                  "nc.omega_M_set", "nc.v_set", "nc.x_set")
TRUTH_SIGNALS = ("process.M", "process.Fx")

CHANGE_KINDS = ("none", "speed", "feed")


@dataclass(frozen=True)
class DatasetConfig:
    """Ranges of the randomized conditions ([PROP] choices, see the module docstring)."""

    broken_fraction: float = param("-", "fraction of runs with a tooth breakage", ge=0, le=1, default=0.5)
    z_min: int = param("-", "fewest teeth", ge=2, le=8, kind=int, default=2)
    z_max: int = param("-", "most teeth", ge=2, le=8, kind=int, default=8)
    radius_mm: float = param("mm", "nominal tooth radius", ge=20, le=25.4, default=25.0)
    runout_max_um: float = param("um", "radial run-out per tooth, uniform in [0, max]", ge=0, le=20, default=20.0)
    rpm_min: float = param("rpm", "lowest spindle speed (also after a change)", ge=100, le=3000, default=400.0)
    rpm_max: float = param("rpm", "highest spindle speed (also after a change)", ge=100, le=3000, default=2000.0)
    tooth_freq_max: float = param("Hz", "highest tooth-passing frequency n z / 60 (1 kHz recording)", gt=0, le=250,
                                  default=180.0)
    fz_min_mm: float = param("mm", "smallest feed per tooth (also after a change)", ge=0.02, le=0.4, default=0.05)
    fz_max_mm: float = param("mm", "largest feed per tooth (also after a change)", ge=0.02, le=0.4, default=0.25)
    a_p_min_mm: float = param("mm", "smallest depth of cut", ge=0.1, le=5, default=0.5)
    a_p_max_mm: float = param("mm", "largest depth of cut", ge=0.1, le=5, default=2.0)
    v_min_mm_s: float = param("mm/s", "slowest feed velocity (entry length 5.5 mm / v)", gt=0, le=50, default=3.0)
    power_max_kw: float = param("kW", "highest mean cutting power (10 kW main drive)", gt=0, le=10, default=7.0)
    change_probability: float = param("-", "probability of a set-point change in the cut", ge=0, le=1, default=0.6)
    speed_change_share: float = param("-", "share of the changes that are spindle speed steps (rest: feed)", ge=0,
                                      le=1, default=0.5)
    change_min: float = param("-", "smallest relative size of a set-point change", ge=0.02, le=0.5, default=0.1)
    change_max: float = param("-", "largest relative size of a set-point change", ge=0.02, le=0.5, default=0.25)
    exit_probability: float = param("-", "probability of an exit (feed reversal) at the end", ge=0, le=1,
                                    default=0.3)
    noise_scale_min: float = param("-", "smallest factor on the sensor profile's rms noise", ge=0, le=10,
                                   default=0.0)
    noise_scale_max: float = param("-", "largest factor on the sensor profile's rms noise", ge=0, le=10,
                                   default=2.0)
    t_spindle: float = param("s", "spindle start", ge=0, le=1, default=0.01)
    t_feed: float = param("s", "feed start (spindle idle before)", gt=0, le=5, default=0.8)
    stationary_min_s: float = param("s", "shortest stationary phase", gt=0, le=10, default=0.25)
    stationary_min_rev: float = param("rev", "shortest stationary phase in spindle revolutions", ge=3, le=100,
                                      default=5.0)
    settle_s: float = param("s", "settling time after a set-point change (no breakage within settle_s + arm_rev "
                            "revolutions)", ge=0, le=5, default=0.35)
    arm_rev: float = param("rev", "revolutions after settle_s (and after the entry) before the stationary cut "
                           "starts", ge=0, le=20, default=2.0)
    margin_rev: float = param("rev", "revolutions between a breakage and the next change / the end", ge=1.5,
                              le=50, default=2.0)
    exit_s: float = param("s", "simulated time after the exit starts", gt=0, le=5, default=0.3)
    record_rate: float = param("Hz", "engine recording rate (sensor-model input)", gt=0, le=50000, default=10000.0)
    sample_rate: float = param("Hz", "ADC / bag sampling rate of the data set", gt=0, le=10000, default=1000.0)

    def check(self, source: str, prefix: str) -> None:
        """Cross-field checks (called by ``from_mapping`` and :func:`load_config`)."""

        def key(name: str) -> str:
            return f"{prefix}.{name}" if prefix else name

        for lo, hi in (("z_min", "z_max"), ("rpm_min", "rpm_max"), ("fz_min_mm", "fz_max_mm"),
                       ("a_p_min_mm", "a_p_max_mm"), ("change_min", "change_max"),
                       ("noise_scale_min", "noise_scale_max")):
            if getattr(self, lo) > getattr(self, hi):
                raise ConfigError(source, key(lo), f"{getattr(self, lo)!r} must not exceed {hi} = "
                                  f"{getattr(self, hi)!r} (allowed: [.., {hi}])")
        if not self.tooth_freq_max < self.sample_rate / 2:
            raise ConfigError(source, key("tooth_freq_max"), f"{self.tooth_freq_max:g} Hz must be below half the "
                              f"sampling rate ({self.sample_rate / 2:g} Hz)")
        if self.z_min * self.rpm_min / 60 > self.tooth_freq_max:
            raise ConfigError(source, key("rpm_min"), f"{self.rpm_min:g} rpm with z = {self.z_min} exceeds "
                              f"tooth_freq_max = {self.tooth_freq_max:g} Hz: no admissible speed")
        ratio = self.record_rate / self.sample_rate
        if abs(ratio - round(ratio)) > 1e-9 * ratio or round(ratio) < 1:
            raise ConfigError(source, key("sample_rate"), f"{self.sample_rate:g} Hz must divide record_rate = "
                              f"{self.record_rate:g} Hz")
        if self.t_feed <= self.t_spindle:
            raise ConfigError(source, key("t_feed"), f"{self.t_feed:g} s must be after t_spindle = "
                              f"{self.t_spindle:g} s")


@dataclass(frozen=True)
class RunSpec:
    """Conditions and ground truth of one run (times in s; units in the field names).

    ``tooth`` uses the spec A.3.1 numbering (1-based; successor of tooth i is i-1);
    ``t_break`` / ``tooth`` are None for a healthy run. ``t_onset`` (start of the first pass
    the broken tooth misses completely, :func:`onset_time`) and the cut times (first
    contact, end of the cut, from the simulated spindle load) are filled in from the
    simulation.
    """

    index: int
    seed: int
    sensor_seed: int
    z: int
    radius_mm: float
    runout_um: tuple
    rpm: float
    fz_mm: float
    a_p_mm: float
    v_mm_s: float
    change: str
    t_change: float | None
    change_factor: float | None
    rpm_after: float
    fz_after_mm: float
    exit: bool
    t_exit: float | None
    noise_scale: float
    broken: bool
    tooth: int | None
    t_break: float | None
    t_spindle: float
    t_feed: float
    t_stationary: float
    duration: float
    t_onset: float | None = None
    t_first_contact: float | None = None
    t_cut_end: float | None = None

    @property
    def radii_m(self) -> tuple:
        """Per-tooth radii in m (nominal + run-out)."""
        return tuple(round(self.radius_mm * 1e-3 + r * 1e-6, 9) for r in self.runout_um)

    @property
    def tooth_freq(self) -> float:
        """Highest tooth-passing frequency of the run, Hz."""
        return max(self.rpm, self.rpm_after) * self.z / 60.0


# ---------------------------------------------------------------------------------------
# configuration
# ---------------------------------------------------------------------------------------
def load_config(path: str | Path | None = None, section: str = "dataset") -> DatasetConfig:
    """The generator config: defaults, or section ``section`` of a YAML file (e.g.
    ``config/diagnosis.yaml``). Raises ConfigError naming the file, key and range."""
    if path is None:
        return DatasetConfig()
    from mc_sim_core.yamlio import load_yaml, require_mapping

    data = require_mapping(load_yaml(path), str(path), "")
    if section not in data:
        raise ConfigError(str(path), section, "missing section with the data-set generator settings")
    return config_from_mapping(data[section], str(path), section)


def config_from_mapping(data: Any, source: str = "dataset config", prefix: str = "dataset") -> DatasetConfig:
    """Validate a mapping of :class:`DatasetConfig` keys (unknown / out-of-range: ConfigError)."""
    return from_mapping(DatasetConfig, data, source, prefix)


def default_base() -> Path:
    """``config/scenarios/example2.yaml`` of a checkout, else the installed copy."""
    from mc_sim_bringup.share import config_dir

    return config_dir() / "scenarios" / "example2.yaml"


def default_sensor_file() -> Path:
    """``config/sensors.yaml`` of a checkout, else the installed copy."""
    from mc_sim_bringup.share import config_dir

    return config_dir() / "sensors.yaml"


def load_sensor_profile(path: str | Path | None = None, profile: str = "default") -> dict:
    """Sensor parameters per channel of a profile in ``config/sensors.yaml``.

    Falls back to :data:`mc_sim_drives.measurement.DEFAULTS` when ``path`` is None and no
    file is found.
    """
    from mc_sim_core.yamlio import load_yaml, require_mapping
    from mc_sim_drives.measurement import DEFAULTS, NOISE_FREE, load_sensors

    if path is None:
        p = default_sensor_file()
        if not p.exists():
            return dict(DEFAULTS) if profile == "default" else {c: NOISE_FREE for c in DEFAULTS}
        path = p
    src = str(path)
    data = require_mapping(load_yaml(path), src, "")
    profiles = require_mapping(data.get("profiles"), src, "profiles")
    if profile not in profiles:
        raise ConfigError(src, f"profiles.{profile}", f"no such sensor profile; defined: {', '.join(profiles)}")
    return load_sensors(profiles[profile], src, f"profiles.{profile}")


# ---------------------------------------------------------------------------------------
# drawing the runs
# ---------------------------------------------------------------------------------------
def _base_info(base: Path) -> dict:
    from mc_sim_bringup.scenario import load_scenario

    scn = load_scenario(base)
    m = scn.machine
    p = scn.process
    return {"K_v": m.feed_x.K_v, "x_A0": p.x_A0, "y_A0": p.y_A0, "y_W": p.y_W,
            "material": p.material, "ratio": m.spindle.i_B * m.spindle.i_G}


def _mean_power_kw(z: int, r: float, a_p_mm: float, fz_mm: float, rpm: float, info: dict) -> float:
    """Mean cutting power (spec A.9 check 3 formula, generalised to the engagement arc)."""
    mat = info["material"]
    e = mat.one_minus_m_c
    y0, yw = info["y_A0"], info["y_W"]
    # engagement: psi = phi - pi in (0, pi) with y = y_A0 + r cos(psi) ... in [0, y_W]
    c_lo = max(-1.0, min(1.0, (y0 - yw) / r))
    c_hi = max(-1.0, min(1.0, y0 / r))
    psi = np.linspace(math.acos(c_hi), math.acos(c_lo), 400)
    integral = float(np.trapezoid(np.sin(psi) ** e, psi))
    M = z * r * a_p_mm * mat.k_c11 * fz_mm**e / (2 * math.pi) * integral
    return M * rpm * 2 * math.pi / 60 / 1e3


def run_rng(seed: int, index: int) -> np.random.Generator:
    """The random generator of run ``index`` of a set with seed ``seed``."""
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence([int(seed), int(index)])))


def sensor_seed(seed: int, index: int) -> int:
    """Base noise seed of run ``index`` (channel c uses this + c)."""
    return int(np.random.SeedSequence([int(seed), int(index), 1]).generate_state(1)[0])


def draw_run(cfg: DatasetConfig, seed: int, index: int, info: dict) -> RunSpec:
    """Draw the conditions of run ``index`` (deterministic in ``seed`` and ``index``)."""
    rng = run_rng(seed, index)
    f = cfg.broken_fraction
    broken = math.floor((index + 1) * f + 1e-9) > math.floor(index * f + 1e-9)
    r0 = cfg.radius_mm * 1e-3
    for _attempt in range(10000):
        z = int(rng.integers(cfg.z_min, cfg.z_max + 1))
        rpm_hi = min(cfg.rpm_max, cfg.tooth_freq_max * 60 / z)
        if rpm_hi < cfg.rpm_min:
            continue
        rpm = float(rng.uniform(cfg.rpm_min, rpm_hi))
        fz = float(rng.uniform(cfg.fz_min_mm, cfg.fz_max_mm))
        a_p = float(rng.uniform(cfg.a_p_min_mm, cfg.a_p_max_mm))
        v = fz * z * rpm / 60.0  # mm/s
        if v < cfg.v_min_mm_s or _mean_power_kw(z, r0, a_p, fz, rpm, info) > cfg.power_max_kw:
            continue
        change = "none"
        factor = None
        rpm2, fz2, v2 = rpm, fz, v
        if rng.uniform() < cfg.change_probability:
            change = "speed" if rng.uniform() < cfg.speed_change_share else "feed"
            mag = float(rng.uniform(cfg.change_min, cfg.change_max))
            factor = 1.0 + mag if rng.uniform() < 0.5 else 1.0 - mag
            if change == "speed":
                rpm2 = rpm * factor
                fz2 = fz / factor
            else:
                v2 = v * factor
                fz2 = fz * factor
            ok = (cfg.rpm_min <= rpm2 <= cfg.rpm_max and rpm2 * z / 60 <= cfg.tooth_freq_max
                  and cfg.fz_min_mm <= fz2 <= cfg.fz_max_mm and v2 >= cfg.v_min_mm_s
                  and _mean_power_kw(z, r0, a_p, fz2, rpm2, info) <= cfg.power_max_kw)
            if not ok:
                continue
        break
    else:  # pragma: no cover - the checks in DatasetConfig.check make this unreachable in practice
        raise ConfigError("dataset config", "dataset", "no admissible cutting condition found in 10000 draws")
    runout = tuple(round(float(x), 3) for x in rng.uniform(0.0, cfg.runout_max_um, z))
    r_max = r0 + max(runout) * 1e-6
    noise = float(rng.uniform(cfg.noise_scale_min, cfg.noise_scale_max))
    do_exit = bool(rng.uniform() < cfg.exit_probability)
    # times
    rev1, rev2 = 60.0 / rpm, 60.0 / rpm2
    v_m = v * 1e-3
    x_full = -math.sqrt(max(r0**2 - (info["y_W"] - info["y_A0"]) ** 2, 0.0))
    t_stat = max(cfg.t_feed + (x_full - info["x_A0"]) / v_m + 1.0 / info["K_v"], cfg.t_feed + cfg.settle_s) \
        + cfg.arm_rev * rev1
    seg_len1 = max(cfg.stationary_min_s, cfg.stationary_min_rev * rev1)
    segments = [(t_stat, t_stat + seg_len1, rev1)]
    t_change = None
    t_end_cut = t_stat + seg_len1
    if change != "none":
        t_change = _round(t_end_cut)
        start2 = t_change + cfg.settle_s + cfg.arm_rev * rev2
        seg_len2 = max(cfg.stationary_min_s, cfg.stationary_min_rev * rev2)
        segments.append((start2, start2 + seg_len2, rev2))
        t_end_cut = start2 + seg_len2
    t_exit = _round(t_end_cut) if do_exit else None
    duration = _round((t_exit + cfg.exit_s) if do_exit else t_end_cut, 1e-3)
    tooth = t_break = None
    if broken:
        a, b, rev = segments[int(rng.integers(0, len(segments)))]
        lo, hi = a, b - cfg.margin_rev * rev
        t_break = _round(float(rng.uniform(lo, max(hi, lo))))
        tooth = int(rng.integers(1, z + 1))
    return RunSpec(index=index, seed=int(seed), sensor_seed=sensor_seed(seed, index), z=z, radius_mm=cfg.radius_mm,
                   runout_um=runout,
                   rpm=round(rpm, 3), fz_mm=round(fz, 5), a_p_mm=round(a_p, 4), v_mm_s=round(v, 5), change=change,
                   t_change=t_change, change_factor=None if factor is None else round(factor, 5),
                   rpm_after=round(rpm2, 3), fz_after_mm=round(fz2, 5), exit=do_exit, t_exit=t_exit,
                   noise_scale=round(noise, 4), broken=broken, tooth=tooth, t_break=t_break,
                   t_spindle=cfg.t_spindle, t_feed=cfg.t_feed, t_stationary=round(t_stat, 5), duration=duration)


def _round(t: float, q: float = 1e-4) -> float:
    return round(round(t / q) * q, 9)


def draw_runs(cfg: DatasetConfig, n: int, seed: int, base: str | Path | None = None) -> list[RunSpec]:
    """The conditions of runs ``0 .. n-1`` of a set."""
    info = _base_info(Path(base) if base is not None else default_base())
    return [draw_run(cfg, seed, i, info) for i in range(n)]


# ---------------------------------------------------------------------------------------
# scenarios
# ---------------------------------------------------------------------------------------
def scenario_mapping(spec: RunSpec, base_raw: dict, cfg: DatasetConfig, bag: str | None = None) -> dict:
    """The scenario YAML mapping of a run (base scenario with the run's conditions)."""
    raw = json.loads(json.dumps(base_raw))
    raw["name"] = f"run_{spec.index:04d}"
    raw["description"] = (f"mc_sim_diag data set run {spec.index} (seed {spec.seed}): z = {spec.z}, {spec.rpm:g} rpm, "
                          f"f_z = {spec.fz_mm:g} mm, a_p = {spec.a_p_mm:g} mm, "
                          + (f"tooth {spec.tooth} breaks at {spec.t_break:g} s" if spec.broken else "healthy"))
    raw["duration"] = spec.duration
    raw.pop("sensors", None)  # the data set applies its own sensor model to the 10 kHz currents
    out = dict(raw.get("output", {}) or {})
    out["period"] = 1.0 / cfg.record_rate
    if bag is not None:
        out["bag"] = str(bag)
    raw["output"] = out
    proc = dict(raw["process"])
    proc["radii"] = list(spec.radii_m)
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


def prepare_dir(root: Path, base: Path) -> Path:
    """``root/scenarios`` next to copies of the base's machine file and materials.yaml."""
    from mc_sim_bringup.scenario import load_scenario

    scn = load_scenario(base)
    (root / "scenarios").mkdir(parents=True, exist_ok=True)
    (root / "machines").mkdir(exist_ok=True)
    shutil.copyfile(scn.machine.source, root / "machines" / Path(scn.machine.source).name)
    mat = base.parent.parent / "materials.yaml"
    if not mat.exists():
        mat = base.parent / "materials.yaml"
    shutil.copyfile(mat, root / "materials.yaml")
    return root / "scenarios"


def write_scenario(spec: RunSpec, base: Path, cfg: DatasetConfig, scen_dir: Path, bag: str | None = None) -> Path:
    """Write the run's scenario YAML into ``scen_dir`` and return its path."""
    import yaml

    from mc_sim_core.yamlio import load_yaml

    check_spec(spec)
    raw = load_yaml(base)
    machine = raw.get("machine")
    if isinstance(machine, str) and machine.endswith((".yaml", ".yml")):
        raw["machine"] = Path(machine).stem
    path = scen_dir / f"run_{spec.index:04d}.yaml"
    text = yaml.safe_dump(scenario_mapping(spec, raw, cfg, bag), sort_keys=False)
    path.write_text(f"# generated by mc_sim_bringup.dataset (seed {spec.seed}, run {spec.index})\n" + text)
    return path


# ---------------------------------------------------------------------------------------
# running
# ---------------------------------------------------------------------------------------
@dataclass
class RunRecord:
    """One simulated run: conditions + ground truth, and the 1 kHz signals a control sees."""

    spec: RunSpec
    t: np.ndarray
    signals: dict[str, np.ndarray] = field(repr=False)
    bag: str | None = None

    def labels(self) -> dict:
        """Flat label row (csv / json)."""
        return labels_row(self.spec, self.bag)


def labels_row(spec: RunSpec, bag: str | None = None) -> dict:
    d = asdict(spec)
    d["runout_um"] = list(spec.runout_um)
    d["tooth_freq_hz"] = round(spec.tooth_freq, 4)
    d["bag"] = bag
    return d


def onset_time(spec: RunSpec, t: np.ndarray, phi: np.ndarray, y_A0: float, y_W: float) -> float | None:
    """Start of the first pass the broken tooth misses completely: the first time at or
    after ``t_break`` at which the tooth enters its engagement arc (``y = y_W``). A tooth
    that breaks inside the arc loses the rest of that pass too (a partial pass, which a
    detector may already catch); ``t`` and ``phi`` are the sampled spindle angle."""
    if not spec.broken:
        return None
    r = spec.radii_m[spec.tooth - 1]
    c_lo = max(-1.0, min(1.0, (y_A0 - y_W) / r))  # cos(phi_i) at y = y_W (entry)
    a_in = 2 * math.pi - math.acos(c_lo)
    ph = np.asarray(phi) + (spec.tooth - 1) * 2 * math.pi / spec.z - a_in
    turns = np.floor(ph / (2 * math.pi))  # increments by 1 when the tooth crosses the entry angle
    k0 = int(np.searchsorted(t, spec.t_break - 1e-12))
    if k0 >= len(t):
        return None
    idx = np.flatnonzero(turns[k0:] > turns[k0])
    if not idx.size:
        return None
    k = k0 + idx[0]
    # interpolate the crossing inside the sample interval
    p0, p1 = ph[k - 1] - turns[k] * 2 * math.pi, ph[k] - turns[k] * 2 * math.pi
    frac = 0.0 if p1 == p0 else min(1.0, max(0.0, -p0 / (p1 - p0)))
    return float(t[k - 1] + frac * (t[k] - t[k - 1]))


def simulate(spec: RunSpec, scenario_path: Path, cfg: DatasetConfig, sensors: dict, *, bag: bool = False,
             overwrite: bool = False) -> RunRecord:
    """Run one scenario file with the direct engine, apply the sensor model, optionally
    write the 1 kHz bag; return the sampled record with the ground-truth times filled in."""
    from mc_sim_bringup.engines.mc5_direct import DirectEngine, bag_topics, scenario_events
    from mc_sim_bringup.engines.recording import ArrayStepper, Recording, bag_metadata, record_run
    from mc_sim_bringup.scenario import load_scenario
    from mc_sim_drives.measurement import CHANNELS, CurrentSensor, channel_seed

    scn = load_scenario(scenario_path)
    res = DirectEngine(scn).run(bag=False)
    decim = int(round(cfg.record_rate / cfg.sample_rate))
    sig = res.signals
    n = (len(res.t) - 1) // decim + 1
    idx = np.arange(n) * decim
    out: dict[str, np.ndarray] = {}
    used = {}
    for c, ch in enumerate(CHANNELS):
        p = sensors.get(ch)
        if p is None:
            continue
        p = replace(p, noise_rms=p.noise_rms * spec.noise_scale, sample_rate=cfg.sample_rate)
        s = CurrentSensor(p, cfg.record_rate, channel_seed(spec.sensor_seed, c), source=str(scenario_path), key=ch)
        out[ch] = s.decimate(s.measure_array(sig[ch]))
        used[ch] = {**asdict(p), "seed": s.seed, "input_rate": cfg.record_rate}
    # true signals at the sample rate, the data set's own measurements under the channel names
    # (not the base scenario's sensor outputs ``*_meas``)
    full = {k: v[idx] for k, v in sig.items() if not k.endswith("_meas")}
    full.update(out)
    t = res.t[idx]
    onset = onset_time(spec, res.t, sig["spindle.phi_SH"], scn.process.y_A0, scn.process.y_W)
    cut = np.flatnonzero(sig["process.M"] > 0)
    spec = replace(spec, t_onset=None if onset is None else round(onset, 6),
                   t_first_contact=float(res.t[cut[0]]) if cut.size else None,
                   t_cut_end=float(res.t[cut[-1]]) if cut.size else None)
    bag_path = None
    if bag and scn.output.bag is not None:
        # the resampled, measured rows go through the one recording loop in one chunk
        meta = bag_metadata(scn, "direct", period=repr(1.0 / cfg.sample_rate), sensors=json.dumps(used, sort_keys=True),
                            labels=json.dumps(labels_row(spec), sort_keys=True))
        rec = Recording(topics=bag_topics(scn), metadata=meta, events=scenario_events(scn, 1.0 / cfg.sample_rate),
                        measured=(), sample_rate=cfg.sample_rate, chunk_rows=max(1, n))
        record_run(scn, ArrayStepper(t, full, int(round(1e9 / cfg.sample_rate))), rec, overwrite=overwrite)
        bag_path = str(scn.output.bag)
    keep = {k: full[k] for k in RECORD_SIGNALS + TRUTH_SIGNALS}
    return RunRecord(spec=spec, t=t, signals=keep, bag=bag_path)


def _worker(job: tuple) -> RunRecord:
    spec, path, cfg, sensors, bag, overwrite = job
    return simulate(spec, Path(path), cfg, sensors, bag=bag, overwrite=overwrite)


def generate(n: int, seed: int, *, out: str | Path | None = None, bags: bool = True, workers: int = 2,
             cfg: DatasetConfig | None = None, base: str | Path | None = None,
             sensors: dict | None = None, overwrite: bool = False, progress: bool = False) -> list[RunRecord]:
    """Draw, simulate and label ``n`` runs; write labels (and bags) into ``out``.

    Args:
        n: number of runs.
        seed: master seed (the set is a pure function of seed, n, cfg, base, sensors).
        out: output directory; None: a temporary directory (nothing kept, no bags).
        bags: write one rosbag2 bag per run (``out/bags/run_NNNN``).
        workers: processes (1: in this process).
        cfg: generator ranges (default :class:`DatasetConfig`).
        base: base scenario (default ``config/scenarios/example2.yaml``).
        sensors: channel -> CurrentSensorParams (default: profile ``default`` of
            ``config/sensors.yaml``).
        overwrite: replace existing bags.

    Returns:
        The runs in index order.
    """
    cfg = cfg or DatasetConfig()
    cfg.check("dataset config", "dataset")
    if n < 1:
        raise ConfigError("dataset", "n", f"{n!r} runs: expected a whole number >= 1")
    base = Path(base) if base is not None else default_base()
    sensors = load_sensor_profile() if sensors is None else sensors
    specs = draw_runs(cfg, n, seed, base)
    tmp = None
    if out is None:
        tmp = tempfile.TemporaryDirectory(prefix="mc_sim_dataset_")
        root = Path(tmp.name)
        bags = False
    else:
        root = Path(out)
    try:
        scen_dir = prepare_dir(root, base)
        jobs = []
        for spec in specs:
            bag = str((root / "bags" / f"run_{spec.index:04d}").resolve()) if bags else None
            path = write_scenario(spec, base, cfg, scen_dir, bag)
            jobs.append((spec, str(path), cfg, sensors, bags, overwrite))
        records = _map(_worker, jobs, workers, progress)
    finally:
        if tmp is not None:
            tmp.cleanup()
    if out is not None:
        write_labels(records, root, cfg, seed, base)
    return records


def _map(fn, jobs: list, workers: int, progress: bool) -> list:
    if workers <= 1 or len(jobs) <= 1:
        res = []
        for i, j in enumerate(jobs):
            res.append(fn(j))
            if progress and ((i + 1) % 20 == 0 or i + 1 == len(jobs)):
                print(f"{i + 1}/{len(jobs)} runs", file=sys.stderr, flush=True)
    else:
        import multiprocessing as mp

        ctx = mp.get_context("spawn")
        res = []
        with ctx.Pool(min(workers, len(jobs))) as pool:
            for i, r in enumerate(pool.imap(fn, jobs, chunksize=1)):
                res.append(r)
                if progress and ((i + 1) % 20 == 0 or i + 1 == len(jobs)):
                    print(f"{i + 1}/{len(jobs)} runs", file=sys.stderr, flush=True)
    return res


LABEL_COLUMNS = ("index", "broken", "tooth", "t_break", "t_onset", "z", "radius_mm", "rpm", "rpm_after", "fz_mm", "fz_after_mm",
                 "a_p_mm", "v_mm_s", "tooth_freq_hz", "runout_um", "change", "t_change", "change_factor", "exit",
                 "t_exit", "noise_scale", "t_spindle", "t_feed", "t_first_contact", "t_stationary", "t_cut_end",
                 "duration", "seed", "sensor_seed", "bag")


def write_labels(records: Sequence[RunRecord], root: Path, cfg: DatasetConfig, seed: int, base: Path) -> None:
    """``labels.csv`` (one row per run) and ``labels.json`` (rows + config + seed)."""
    rows = [r.labels() for r in records]
    root.mkdir(parents=True, exist_ok=True)
    with open(root / "labels.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=LABEL_COLUMNS)
        w.writeheader()
        for row in rows:
            w.writerow({k: (";".join(f"{x:g}" for x in row[k]) if k == "runout_um" else
                            "" if row[k] is None else row[k]) for k in LABEL_COLUMNS})
    doc = {"generator": "mc_sim_bringup.dataset", "seed": int(seed), "n": len(rows), "base": str(base),
           "config": asdict(cfg), "runs": rows}
    (root / "labels.json").write_text(json.dumps(doc, indent=1))


# ---------------------------------------------------------------------------------------
# command line
# ---------------------------------------------------------------------------------------
def add_arguments(ap: argparse.ArgumentParser) -> None:
    """The options of ``mc-sim dataset`` / ``python -m mc_sim_bringup.dataset``."""
    ap.add_argument("--n", type=int, default=20, help="number of runs (default 20; half healthy, half broken)")
    ap.add_argument("--seed", type=int, default=0, help="master seed (default 0)")
    ap.add_argument("--out", type=Path, default=Path("runs/dataset"), help="output directory (default runs/dataset)")
    ap.add_argument("--no-bags", action="store_true", help="labels and scenario files only, no rosbag2 bags")
    ap.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    ap.add_argument("--config", type=Path, help="YAML with a 'dataset:' section (e.g. config/diagnosis.yaml)")
    ap.add_argument("--base", type=Path, help="base scenario (default config/scenarios/example2.yaml)")
    ap.add_argument("--sensors", type=Path, help="sensor file (default config/sensors.yaml)")
    ap.add_argument("--profile", default="default", help="sensor profile in the sensor file (default 'default'; "
                    "'noise-free' for none)")
    ap.add_argument("--overwrite", action="store_true", help="replace existing bags in --out")


def cmd_dataset(args: argparse.Namespace) -> int:
    """Run the generator from parsed arguments; prints a one-line summary per run."""
    if args.n < 1:
        raise ConfigError("--n", "", f"{args.n} runs: expected a whole number >= 1")
    if args.workers < 1:
        raise ConfigError("--workers", "", f"{args.workers}: expected a whole number >= 1")
    cfg = load_config(args.config)
    sensors = load_sensor_profile(args.sensors, args.profile)
    recs = generate(args.n, args.seed, out=args.out, bags=not args.no_bags, workers=args.workers, cfg=cfg,
                    base=args.base, sensors=sensors, overwrite=args.overwrite, progress=True)
    n_b = sum(r.spec.broken for r in recs)
    print(f"{len(recs)} runs ({len(recs) - n_b} healthy, {n_b} broken) in {args.out}: labels.csv, labels.json"
          + ("" if args.no_bags else ", bags/"))
    return 0


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``dataset`` to an ``argparse`` sub-parser set (as ``mc-sim dataset``)."""
    p = subparsers.add_parser("dataset", help="generate a labelled tool-breakage data set (runs, labels, bags)",
                              description=__doc__.split("\n\n")[0])
    add_arguments(p)
    p.set_defaults(fn=cmd_dataset)
    return p


def main(argv: list[str] | None = None) -> int:
    """``python -m mc_sim_bringup.dataset``: the same as ``mc-sim dataset`` (exit code 0,
    2 for bad input, 3 for a blow-up)."""
    from mc_sim_bringup.cli import main as cli_main

    return cli_main(["dataset", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":
    sys.exit(main())
