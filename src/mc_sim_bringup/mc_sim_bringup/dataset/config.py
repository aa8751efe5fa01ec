"""Data-set generator configuration: the ranges of the drawn conditions and the sensor profile."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mc_sim_core.errors import ConfigError
from mc_sim_core.params import from_mapping, param


@dataclass(frozen=True)
class DatasetConfig:
    """Ranges of the randomized conditions ([PROP] choices, see the module docstring)."""

    broken_fraction: float = param("-", "fraction of runs with a tooth breakage", ge=0, le=1, default=0.5)
    z_min: int = param("-", "fewest teeth", ge=2, le=8, kind=int, default=2)
    z_max: int = param("-", "most teeth", ge=2, le=8, kind=int, default=8)
    radius_min_mm: float = param("mm", "smallest nominal cutter radius (must exceed the distance from the cutter "
                                 "axis to either workpiece edge: the cutter covers the width)", ge=5, le=60,
                                 default=16.0)
    radius_max_mm: float = param("mm", "largest nominal cutter radius, uniform in [min, max]", ge=5, le=60,
                                 default=40.0)
    runout_max_um: float = param("um", "radial run-out per tooth, uniform in [0, max]", ge=0, le=50, default=25.0)
    entry_gap_mm: float = param("mm", "air gap between the cutter and the workpiece edge at the feed start "
                                "(x_A0 = -(r + gap); larger than the run-out)", gt=0.05, le=50, default=0.5)
    c45_share: float = param("-", "share of the runs cut in C45 (materials.yaml c45); the rest in St 50 (st50)",
                             ge=0, le=1, default=0.5)
    rpm_min: float = param("rpm", "lowest spindle speed (also after a change)", ge=100, le=3000, default=400.0)
    rpm_max: float = param("rpm", "highest spindle speed (also after a change)", ge=100, le=3000, default=2400.0)
    tooth_freq_max: float = param("Hz", "highest tooth-passing frequency n z / 60 (1 kHz recording)", gt=0, le=250,
                                  default=200.0)
    fz_min_mm: float = param("mm", "smallest feed per tooth (also after a change)", ge=0.02, le=0.4, default=0.05)
    fz_max_mm: float = param("mm", "largest feed per tooth (also after a change)", ge=0.02, le=0.4, default=0.25)
    a_p_min_mm: float = param("mm", "smallest depth of cut", ge=0.1, le=5, default=0.3)
    a_p_max_mm: float = param("mm", "largest depth of cut", ge=0.1, le=5, default=3.0)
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
    runup_start_probability: float = param("-", "probability that the feed starts while the spindle still runs "
                                           "up: feed start uniform in [t_spindle + runup_feed_min_s, t_spindle + "
                                           "runup_feed_max_s] instead of t_feed", ge=0, le=1, default=0.2)
    runup_feed_min_s: float = param("s", "earliest feed start after the spindle start in a run-up run", ge=0,
                                    le=5, default=0.02)
    runup_feed_max_s: float = param("s", "latest feed start after the spindle start in a run-up run", ge=0,
                                    le=5, default=0.4)
    runup_settle_s: float = param("s", "time after the spindle start before which no stationary cut (and no "
                                  "breakage) starts: the spindle is at speed under load", ge=0, le=10, default=1.0)
    stationary_min_s: float = param("s", "shortest stationary phase", gt=0, le=600, default=0.25)
    stationary_min_rev: float = param("rev", "shortest stationary phase in spindle revolutions", ge=3, le=100,
                                      default=5.0)
    settle_s: float = param("s", "settling time after a set-point change (no breakage within settle_s + arm_rev "
                            "revolutions)", ge=0, le=5, default=0.35)
    arm_rev: float = param("rev", "revolutions after settle_s (and after the entry) before the stationary cut "
                           "starts", ge=0, le=20, default=2.0)
    margin_rev: float = param("rev", "revolutions between a breakage and the next change / the end", ge=1.5,
                              le=50, default=3.0)
    long_fraction: float = param("-", "share of the healthy runs that are long passes (false-alarm exposure: "
                                 "hours of healthy cutting)", ge=0, le=1, default=0.0)
    long_cut_s: float = param("s", "stationary cut of a long pass (split in two by a set-point change; shorter "
                              "when travel_max_mm ends it first)", gt=0, le=3600, default=120.0)
    travel_max_mm: float = param("mm", "longest x travel of a pass, entry included (bounds a long pass)", gt=10,
                                 le=10000, default=1000.0)
    exit_s: float = param("s", "simulated time after the exit starts", gt=0, le=5, default=0.3)
    record_rate: float = param("Hz", "engine recording rate (sensor-model input)", gt=0, le=50000, default=10000.0)
    sample_rate: float = param("Hz", "ADC / bag sampling rate of the data set", gt=0, le=10000, default=1000.0)
    test_fraction: float = param("-", "share of the runs in the test split (by master seed and run index; no "
                                 "effect on the draws)", ge=0, le=1, default=0.2)

    def check(self, source: str, prefix: str) -> None:
        """Cross-field checks (called by ``from_mapping`` and :func:`load_config`)."""

        def key(name: str) -> str:
            return f"{prefix}.{name}" if prefix else name

        for lo, hi in (("z_min", "z_max"), ("rpm_min", "rpm_max"), ("fz_min_mm", "fz_max_mm"),
                       ("a_p_min_mm", "a_p_max_mm"), ("change_min", "change_max"),
                       ("radius_min_mm", "radius_max_mm"), ("runup_feed_min_s", "runup_feed_max_s"),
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


class SensorProfile(dict):
    """Sensor parameters per channel (``channel -> CurrentSensorParams``), remembering the
    file and the profile name they came from (recorded in ``labels.json``)."""

    def __init__(self, channels: dict, file: str | None = None, profile: str | None = None) -> None:
        super().__init__(channels)
        self.file = file
        self.profile = profile


def load_sensor_profile(path: str | Path | None = None, profile: str = "default") -> SensorProfile:
    """Sensor parameters per channel of a profile in ``config/sensors.yaml``.

    Falls back to :data:`mc_sim_drives.measurement.DEFAULTS` when ``path`` is None and no
    file is found.
    """
    from mc_sim_core.yamlio import load_yaml, require_mapping
    from mc_sim_drives.measurement import DEFAULTS, NOISE_FREE, load_sensors

    if path is None:
        p = default_sensor_file()
        if not p.exists():
            return SensorProfile(dict(DEFAULTS) if profile == "default" else {c: NOISE_FREE for c in DEFAULTS},
                                 None, profile)
        path = p
    src = str(path)
    data = require_mapping(load_yaml(path), src, "")
    profiles = require_mapping(data.get("profiles"), src, "profiles")
    if profile not in profiles:
        raise ConfigError(src, f"profiles.{profile}", f"no such sensor profile; defined: {', '.join(profiles)}")
    return SensorProfile(load_sensors(profiles[profile], src, f"profiles.{profile}"), src, profile)
