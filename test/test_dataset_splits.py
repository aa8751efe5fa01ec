"""Provenance and train/test splits of `mc-sim dataset`: labels.json records the generator
version and format, the master seed, the resolved config, the base scenario with its hash
and the sensor profile; every run's split depends on the master seed, its index and the
test fraction only, the test share is even, and a bad fraction is refused with its range."""

from __future__ import annotations

import csv
import hashlib
import json
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
import pytest

import mc_sim_core
from mc_sim_bringup import dataset as ds
from mc_sim_bringup.cli import main as cli_main
from mc_sim_core.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]
BASE = ROOT / "config" / "scenarios" / "example2.yaml"
#: short runs (about 1 s), no bags: the labels are what is checked
SMALL = replace(ds.DatasetConfig(), t_feed=0.3, v_min_mm_s=30.0, settle_s=0.1, arm_rev=0.5, stationary_min_s=0.05,
                stationary_min_rev=3.0, change_probability=0.0, exit_probability=0.0, test_fraction=0.4)


def sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_labels_record_the_provenance_and_the_split(tmp_path):
    sensors = ds.load_sensor_profile(None, "default")
    ds.generate(5, 11, out=tmp_path, bags=False, workers=1, cfg=SMALL, base=BASE, sensors=sensors)
    doc = json.loads((tmp_path / "labels.json").read_text())
    assert doc["generator"] == "mc_sim_bringup.dataset" and doc["generator_version"] == mc_sim_core.__version__
    assert doc["generator_format"] == ds.GENERATOR_FORMAT == 2
    assert (doc["seed"], doc["n"], doc["config"]) == (11, 5, asdict(SMALL))
    assert doc["base"] == str(BASE) and doc["base_sha256"] == sha(BASE)
    assert doc["files_sha256"] == {"machines/mc5.yaml": sha(ROOT / "config" / "machines" / "mc5.yaml"),
                                   "materials.yaml": sha(ROOT / "config" / "materials.yaml")}
    assert doc["sensors"] == {"file": str(ROOT / "config" / "sensors.yaml"), "profile": "default",
                              "channels": {ch: asdict(p) for ch, p in sorted(sensors.items())}}
    assert doc["sensors"]["channels"]["spindle.I_A"]["noise_rms"] > 0
    splits = [ds.split_of(11, i, 0.4) for i in range(5)]
    assert [r["split"] for r in doc["runs"]] == splits
    assert doc["split"] == {"test_fraction": 0.4, "train": splits.count("train"), "test": splits.count("test")}
    rows = list(csv.DictReader(open(tmp_path / "labels.csv")))
    assert [r["split"] for r in rows] == splits and list(rows[0])[:3] == ["index", "split", "broken"]


def test_the_split_depends_on_seed_index_and_fraction_only():
    """Not on n or the draws (no config but the fraction enters); even test shares: among
    the first k of 1000 runs, and among the healthy (even) and broken (odd) runs, the test
    count stays within 4 of k times the fraction; 0 and 1 put every run into one split."""
    for seed in (0, 1, 12345):
        for f in (0.1, 0.2, 0.5):
            s = np.array([ds.split_of(seed, i, f) == "test" for i in range(1000)])
            k = np.arange(1, 1001)
            assert np.max(np.abs(np.cumsum(s) - f * k)) < 4
            for par in (0, 1):
                assert np.max(np.abs(np.cumsum(s[par::2]) - f * k[:500])) < 4
    a = [ds.split_of(3, i, 0.2) for i in range(200)]
    assert a == [ds.split_of(3, i, 0.2) for i in range(200)] != [ds.split_of(4, i, 0.2) for i in range(200)]
    assert {ds.split_of(3, i, 0.0) for i in range(200)} == {"train"}
    assert {ds.split_of(3, i, 1.0) for i in range(200)} == {"test"}
    # a larger fraction only moves runs from train to test
    lo, hi = ([ds.split_of(3, i, f) for i in range(200)] for f in (0.2, 0.3))
    assert all(h == "test" for a_, h in zip(lo, hi) if a_ == "test") and hi.count("test") > lo.count("test")


def test_a_bad_test_fraction_is_refused(tmp_path, capsys):
    cfg = tmp_path / "c.yaml"
    cfg.write_text("dataset:\n  test_fraction: 1.5\n")
    with pytest.raises(ConfigError) as info:
        ds.load_config(cfg)
    assert info.value.key == "dataset.test_fraction" and "outside the allowed range [0, 1]" in str(info.value)
    assert cli_main(["dataset", "--n", "2", "--out", str(tmp_path / "o"), "--no-bags", "--test-fraction", "-0.1"]) == 2
    err = capsys.readouterr().err
    assert "--test-fraction: -0.1 is outside the allowed range [0, 1]" in err and not (tmp_path / "o").exists()
    assert ds.load_config(ROOT / "config" / "diagnosis.yaml") == ds.DatasetConfig()  # the documented defaults
