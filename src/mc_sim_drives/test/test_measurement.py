"""Current-sensor model: noise, quantisation, low-pass, sample and hold, determinism."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml

from mc_sim_core.errors import ConfigError
from mc_sim_core.params import from_mapping
from mc_sim_drives.measurement import (
    CHANNELS,
    DEFAULTS,
    NOISE_FREE,
    CurrentSensor,
    CurrentSensorParams,
    channel_seed,
    load_sensors,
)

SENSORS_YAML = Path(__file__).resolve().parents[3] / "config" / "sensors.yaml"
ALL_ON = CurrentSensorParams(cutoff_hz=300.0, noise_rms=0.1, lsb=200.0 / 4096, full_scale=100.0, sample_rate=1000.0)


def test_noise_free_is_identity():
    x = np.random.default_rng(1).normal(3.0, 2.0, 5000)
    s = CurrentSensor(NOISE_FREE, 10_000.0, seed=5)
    assert NOISE_FREE.is_noise_free
    np.testing.assert_array_equal(s.measure_array(x), x)
    assert s.measure(1.2345) == 1.2345


def test_noise_rms_and_mean():
    s = CurrentSensor(CurrentSensorParams(noise_rms=0.25), 1000.0, seed=3)
    y = s.measure_array(np.full(200_000, 2.0)) - 2.0
    assert abs(y.std() - 0.25) < 0.01 * 0.25
    assert abs(y.mean()) < 4 * 0.25 / math.sqrt(y.size)


def test_quantisation_step_and_error():
    lsb = 50.0 / 4096
    s = CurrentSensor(CurrentSensorParams(lsb=lsb), 1000.0)
    x = np.linspace(-3.0, 3.0, 20_001)
    y = s.measure_array(x)
    np.testing.assert_allclose(y / lsb, np.round(y / lsb), atol=1e-9)  # multiples of the lsb
    assert np.max(np.abs(y - x)) <= lsb / 2 + 1e-12
    steps = np.unique(np.round(np.diff(y) / lsb, 9))
    assert set(steps) <= {0.0, 1.0}  # a slow ramp climbs one lsb at a time
    assert (np.diff(y) > 0).sum() == pytest.approx(6.0 / lsb, abs=2)


def test_clipping_to_the_converter_range():
    p = CurrentSensorParams.adc(12, 25.0)
    assert p.lsb == pytest.approx(50.0 / 4096)
    s = CurrentSensor(p, 1000.0)
    y = s.measure_array(np.array([-40.0, -25.0, 0.0, 24.99, 25.0, 40.0]))
    assert y[0] == -25.0 and y[1] == -25.0
    assert y[-1] == pytest.approx(25.0 - p.lsb) and y[-2] == pytest.approx(25.0 - p.lsb)


@pytest.mark.parametrize("ratio, gain", [(1.0, 1 / math.sqrt(2)), (0.1, 1 / math.sqrt(1.01)), (10.0, 1 / math.sqrt(101))])
def test_low_pass_gain(ratio, gain):
    """First order: |H| = 1/sqrt(1 + (f/fc)^2); -3 dB at the cutoff (fc << input rate)."""
    fs, fc = 100_000.0, 300.0
    f = ratio * fc
    n = int(fs * (20 / f + 0.05))  # settle (> 20 periods and 15 time constants), then measure
    t = np.arange(n) / fs
    y = CurrentSensor(CurrentSensorParams(cutoff_hz=fc), fs).measure_array(np.sin(2 * math.pi * f * t))
    tail = slice(n // 2, n)
    A = np.c_[np.sin(2 * math.pi * f * t[tail]), np.cos(2 * math.pi * f * t[tail])]
    amp = np.hypot(*np.linalg.lstsq(A, y[tail], rcond=None)[0])
    assert amp == pytest.approx(gain, rel=5e-3)


def test_low_pass_starts_settled_and_has_unit_dc_gain():
    s = CurrentSensor(CurrentSensorParams(cutoff_hz=300.0), 10_000.0)
    y = s.measure_array(np.full(100, 7.5))
    np.testing.assert_allclose(y, 7.5, rtol=1e-12)


def test_sample_and_hold_decimation():
    x = np.arange(50, dtype=float)
    s = CurrentSensor(CurrentSensorParams(sample_rate=1000.0), 10_000.0)
    assert s.decim == 10 and s.output_rate == 1000.0
    y = s.measure_array(x)
    np.testing.assert_array_equal(y, np.repeat(x[::10], 10))
    np.testing.assert_array_equal(s.decimate(y), x[::10])
    assert s.conversion_mask(12).sum() == 2


def test_same_seed_same_numbers_other_seed_other_numbers():
    x = np.sin(np.linspace(0, 40, 30_000)) * 10
    a = CurrentSensor(ALL_ON, 10_000.0, seed=11).measure_array(x)
    b = CurrentSensor(ALL_ON, 10_000.0, seed=11).measure_array(x)
    c = CurrentSensor(ALL_ON, 10_000.0, seed=12).measure_array(x)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    s = CurrentSensor(ALL_ON, 10_000.0, seed=11)
    s.measure_array(x[:100])
    s.reset()
    np.testing.assert_array_equal(s.measure_array(x), a)


def test_channel_seeds():
    assert CHANNELS == ("spindle.I_A", "feed_x.I_MF")
    assert channel_seed(100, 0) == 100 and channel_seed(100, "feed_x.I_MF") == 101


@pytest.mark.parametrize("params", [ALL_ON, NOISE_FREE, replace(ALL_ON, sample_rate=0.0), DEFAULTS["feed_x.I_MF"]])
def test_array_equals_sequential_bit_for_bit(params):
    """One sample per call (a node per message), a whole array, or chunks: identical."""
    x = np.random.default_rng(2).normal(0.0, 5.0, 4_321)
    whole = CurrentSensor(params, 10_000.0, seed=7).measure_array(x)
    s = CurrentSensor(params, 10_000.0, seed=7)
    seq = np.array([s.measure(v) for v in x])
    np.testing.assert_array_equal(seq, whole)
    s = CurrentSensor(params, 10_000.0, seed=7)
    chunks = np.concatenate([s.measure_array(c) for c in np.array_split(x, [1, 7, 500, 501, 3000])])
    np.testing.assert_array_equal(chunks, whole)


def test_bad_configurations_raise_config_error():
    with pytest.raises(ConfigError, match="must divide the input rate"):
        CurrentSensor(CurrentSensorParams(sample_rate=300.0), 1000.0)
    with pytest.raises(ConfigError, match="Nyquist"):
        CurrentSensor(CurrentSensorParams(cutoff_hz=600.0), 1000.0)
    with pytest.raises(ConfigError, match="noise_rms"):
        from_mapping(CurrentSensorParams, {"noise_rms": -1.0}, "test.yaml", "ch")
    with pytest.raises(ConfigError, match="full_scale"):
        from_mapping(CurrentSensorParams, {"lsb": 1.0, "full_scale": 0.5}, "test.yaml", "ch")
    with pytest.raises(ConfigError, match="unknown channel"):
        load_sensors({"spindle.I_E": "noise-free"}, "test.yaml")


def test_sensor_file_profiles():
    data = yaml.safe_load(SENSORS_YAML.read_text())
    default = load_sensors(data["profiles"]["default"], str(SENSORS_YAML), "profiles.default")
    assert default == DEFAULTS
    free = load_sensors(data["profiles"]["noise-free"], str(SENSORS_YAML), "profiles.noise-free")
    assert all(p.is_noise_free for p in free.values()) and set(free) == set(CHANNELS)
    for p in default.values():  # 12 bit over the range, 1 kHz
        assert p.lsb == pytest.approx(2 * p.full_scale / 4096) and p.sample_rate == 1000.0
