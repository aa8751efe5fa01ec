"""Labelled data-set generator: reproducible from its seed, labels match the scenarios and
the bags, clear errors for out-of-range settings."""

from __future__ import annotations

import csv
import json
import math
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
import pytest
import yaml
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from mc_sim_bringup.scenario import load_scenario
from mc_sim_core.errors import ConfigError
from mc_sim_bringup import dataset as ds
from mc_sim_bringup.cli import main as cli_main

ROOT = Path(__file__).resolve().parents[1]
BASE = ROOT / "config" / "scenarios" / "example2.yaml"
# short runs: the ranges of the default set, with shorter phases
SMALL = replace(ds.DatasetConfig(), stationary_min_s=0.1, stationary_min_rev=3.0, v_min_mm_s=10.0, exit_s=0.1)
SEED = 5
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


@pytest.fixture(scope="module")
def sets(tmp_path_factory):
    """The same 6-run set generated twice into two directories (2 worker processes)."""
    out = []
    for name in ("a", "b"):
        root = tmp_path_factory.mktemp(name)
        recs = ds.generate(6, SEED, out=root, bags=False, workers=2, cfg=SMALL, base=BASE)
        out.append((root, recs))
    return out


def test_reproducible_from_the_seed(sets):
    (root_a, a), (root_b, b) = sets
    la = json.loads((root_a / "labels.json").read_text())
    lb = json.loads((root_b / "labels.json").read_text())
    assert la["runs"] == lb["runs"] and la["seed"] == SEED and la["config"] == asdict(SMALL)
    for ra, rb in zip(a, b):
        assert ra.spec == rb.spec
        assert set(ra.signals) == set(rb.signals)
        for k in ra.signals:
            np.testing.assert_array_equal(ra.signals[k], rb.signals[k])
    # run i depends on (seed, i) only: a larger set starts with the same runs, another seed differs
    info = ds.base_info(BASE)
    drawn = [replace(r.spec, **dict.fromkeys(ds.draws.SIMULATED)) for r in a]
    assert [ds.draw_run(SMALL, SEED, i, info) for i in range(6)] == drawn
    assert ds.draw_run(SMALL, SEED + 1, 0, info) != ds.draw_run(SMALL, SEED, 0, info)


def test_labels_match_the_scenarios(sets):
    root, recs = sets[0]
    rows = list(csv.DictReader(open(root / "labels.csv")))
    assert len(rows) == 6 and sum(r["broken"] == "True" for r in rows) == 3  # half healthy, half broken
    for rec, row in zip(recs, rows):
        sp = rec.spec
        scn = load_scenario(root / "scenarios" / f"run_{sp.index:04d}.yaml")  # full validation
        assert int(row["index"]) == sp.index and int(row["z"]) == sp.z == len(scn.process.radii)
        np.testing.assert_allclose(scn.process.radii, sp.radius_mm * 1e-3 + np.array(sp.runout_um) * 1e-6, rtol=0,
                                   atol=1e-12)
        assert SMALL.radius_min_mm <= sp.radius_mm <= SMALL.radius_max_mm
        assert all(0 <= r <= SMALL.runout_max_um for r in sp.runout_um)
        assert scn.material_name == sp.material == row["material"] and sp.material in ds.MATERIALS
        # the cutter starts entry_gap_mm before the workpiece edge, the axis as in the base
        assert scn.process.x_A0 == pytest.approx(-(sp.radius_mm + SMALL.entry_gap_mm) * 1e-3, abs=1e-12)
        assert scn.process.y_A0 == pytest.approx(sp.y_A0_mm * 1e-3) == load_scenario(BASE).process.y_A0
        assert scn.process.a_p == pytest.approx(sp.a_p_mm * 1e-3)
        assert scn.timeline.spindle[0].rpm == sp.rpm and scn.timeline.feed_x[0].velocity == pytest.approx(
            sp.v_mm_s * 1e-3)
        assert sp.fz_mm == pytest.approx(sp.v_mm_s / (sp.z * sp.rpm / 60), rel=1e-3)
        assert SMALL.z_min <= sp.z <= SMALL.z_max and sp.tooth_freq <= SMALL.tooth_freq_max
        assert scn.duration == sp.duration and rec.t[-1] == pytest.approx(sp.duration)
        assert np.all(np.diff(rec.t) == pytest.approx(1e-3))  # 1 kHz signals
        if sp.change == "speed":
            assert [s.rpm for s in scn.timeline.spindle] == [sp.rpm, sp.rpm_after]
        elif sp.change == "feed":
            assert scn.timeline.feed_x[1].velocity == pytest.approx(sp.v_mm_s * 1e-3 * sp.change_factor)
        if sp.exit:
            assert scn.timeline.feed_x[-1].velocity < 0 and scn.timeline.feed_x[-1].t == sp.t_exit
        if sp.broken:
            (f,) = scn.timeline.faults
            assert (f.t, f.tooth) == (sp.t_break, sp.tooth) == (float(row["t_break"]), int(row["tooth"]))
            assert sp.t_stationary <= sp.t_break < sp.duration
            if sp.change != "none" and sp.t_break > sp.t_change:
                assert sp.t_break >= sp.t_change + SMALL.settle_s
            rev = 60.0 / (sp.rpm_after if sp.change == "speed" and sp.t_break > sp.t_change else sp.rpm)
            assert 0.0 <= sp.t_onset - sp.t_break <= 1.01 * rev  # first complete miss within a revolution
        else:
            assert scn.timeline.faults == () and row["tooth"] == "" and sp.t_onset is None
        assert sp.t_first_contact < sp.t_stationary < sp.t_cut_end
        # run-up labels from the simulated spindle speed (2 % of the first set point)
        w = rec.signals["spindle.omega_SH"]
        w_set = sp.rpm * 2 * math.pi / 60
        k = int(np.searchsorted(rec.t, sp.t_at_speed - 1e-9))
        assert abs(w[k] - w_set) <= 0.021 * w_set and np.all(np.abs(w[1:k - 1] - w_set) > 0.019 * w_set)
        assert sp.feed_in_runup == (sp.t_first_contact < sp.t_at_speed)
        assert sp.t_at_speed < sp.t_stationary  # no breakage while running up
        # the spindle load of the run (ground truth) is present and real
        assert rec.signals["process.M"].max() > 0.3


def test_measured_currents_and_bag(tmp_path):
    recs = ds.generate(2, SEED, out=tmp_path, bags=True, workers=1, cfg=SMALL, base=BASE)
    rec = recs[1]
    assert rec.spec.broken and Path(rec.bag).is_dir()
    with AnyReader([Path(rec.bag)], default_typestore=TYPESTORE) as reader:
        topics = {c.topic for c in reader.connections}
        cur = [(ts, reader.deserialize(raw, c.msgtype)) for c, ts, raw in reader.messages()
               if c.topic == "/mc5/spindle/current"]
    assert "/mc5/feed/x/current" in topics and "/mc5/process/wrench" in topics
    assert len(cur) == len(rec.t)
    np.testing.assert_array_equal([ts for ts, _ in cur], np.arange(len(rec.t)) * 1_000_000)  # 1 kHz, sim time
    i_a = np.array([m.vector.x for _, m in cur])
    np.testing.assert_array_equal(i_a, rec.signals["spindle.I_A"])  # the measured values ...
    lsb = 200.0 / 4096  # ... quantised to the ADC step (12 bit over +-100 A)
    np.testing.assert_allclose(i_a / lsb, np.round(i_a / lsb), atol=1e-6)
    md = yaml.safe_load((Path(rec.bag) / "metadata.yaml").read_text())
    custom = md["rosbag2_bagfile_information"]["custom_data"]
    labels = json.loads(custom["mc_sim.labels"])
    assert (labels["index"], labels["tooth"], labels["t_break"]) == (1, rec.spec.tooth, rec.spec.t_break)
    assert json.loads(custom["mc_sim.sensors"])["spindle.I_A"]["seed"] == rec.spec.sensor_seed
    assert json.loads(custom["mc_sim.sensors"])["feed_x.I_MF"]["seed"] == rec.spec.sensor_seed + 1


def test_out_of_range_settings_give_config_errors(tmp_path):
    with pytest.raises(ConfigError, match=r"dataset\.broken_fraction.*\[0, 1\]"):
        ds.config_from_mapping({"broken_fraction": 1.5})
    with pytest.raises(ConfigError, match=r"dataset\.z_max"):
        ds.config_from_mapping({"z_max": 9})
    with pytest.raises(ConfigError, match=r"dataset\.z_min.*must not exceed z_max"):
        ds.config_from_mapping({"z_min": 6, "z_max": 4})
    with pytest.raises(ConfigError, match=r"tooth_freq_max.*half the sampling rate"):
        ds.config_from_mapping({"tooth_freq_max": 250.0, "sample_rate": 400.0})
    cfg_file = tmp_path / "diag.yaml"
    cfg_file.write_text("dataset:\n  runout_max_um: 60.0\n")
    with pytest.raises(ConfigError) as exc:
        ds.load_config(cfg_file)
    assert str(cfg_file) in str(exc.value) and "dataset.runout_max_um" in str(exc.value)
    with pytest.raises(ConfigError, match=r"dataset\.radius_min_mm.*must not exceed radius_max_mm"):
        ds.config_from_mapping({"radius_min_mm": 30.0, "radius_max_mm": 20.0})
    with pytest.raises(ConfigError, match=r"dataset\.runup_feed_min_s.*must not exceed runup_feed_max_s"):
        ds.config_from_mapping({"runup_feed_min_s": 0.5, "runup_feed_max_s": 0.1})
    # a cutter narrower than the workpiece half-width (15 mm in example2): refused with the base named
    with pytest.raises(ConfigError, match=r"dataset\.radius_min_mm.*15 mm.*example2"):
        ds.draw_run(replace(SMALL, radius_min_mm=12.0), SEED, 0, ds.base_info(BASE))
    # a fault outside the run: a tooth the cutter does not have, a time outside the cut
    spec = ds.draw_run(SMALL, SEED, 1, ds.base_info(BASE))
    with pytest.raises(ConfigError, match=rf"tooth.*outside the allowed range \[1, {spec.z}\]"):
        ds.check_spec(replace(spec, tooth=spec.z + 1))
    with pytest.raises(ConfigError, match="t_break.*outside the stationary cut"):
        ds.check_spec(replace(spec, t_break=spec.duration + 1.0))
    assert cli_main(["dataset", "--n", "0", "--out", str(tmp_path / "x")]) == 2
    assert cli_main(["dataset", "--config", str(cfg_file), "--out", str(tmp_path / "y")]) == 2


def test_command_line(tmp_path, capsys):
    cfg_file = tmp_path / "diag.yaml"
    cfg_file.write_text(yaml.safe_dump({"dataset": {k: getattr(SMALL, k) for k in
                                                    ("stationary_min_s", "stationary_min_rev", "v_min_mm_s",
                                                     "exit_s")}}))
    out = tmp_path / "set"
    assert cli_main(["dataset", "--n", "2", "--seed", "3", "--out", str(out), "--no-bags", "--workers", "1",
                    "--config", str(cfg_file), "--base", str(BASE)]) == 0
    assert "2 runs (1 healthy, 1 broken)" in capsys.readouterr().out
    assert len(list(csv.DictReader(open(out / "labels.csv")))) == 2 and not (out / "bags").exists()
    import argparse

    ap = argparse.ArgumentParser(prog="mc-sim")
    sub = ap.add_subparsers(dest="cmd", required=True)
    ds.add_parser(sub)
    args = ap.parse_args(["dataset", "--n", "4", "--seed", "1", "--no-bags"])
    assert args.fn is ds.cmd_dataset and args.n == 4 and args.no_bags and args.workers == 2
    assert math.isclose(SMALL.tooth_freq_max, 200.0)


def test_runup_starts_and_long_passes(tmp_path):
    """Feed starts during the spindle run-up (labelled from the simulated speed) and long
    healthy passes bounded by the x travel."""
    cfg = replace(SMALL, runup_start_probability=1.0, rpm_min=1800.0, broken_fraction=0.0, long_fraction=1.0,
                  long_cut_s=3.0, travel_max_mm=80.0, change_probability=0.0, exit_probability=0.0)
    recs = ds.generate(3, SEED, out=tmp_path, bags=False, workers=1, cfg=cfg, base=BASE)
    for rec in recs:
        sp = rec.spec
        assert sp.long and not sp.broken
        assert cfg.t_spindle + cfg.runup_feed_min_s <= sp.t_feed <= cfg.t_spindle + cfg.runup_feed_max_s + 1e-4
        # at >= 1800 rpm the MC5 spindle needs > 0.4 s to run up: the cutter enters at a fraction of the speed
        assert sp.feed_in_runup and sp.t_first_contact < sp.t_at_speed
        w = rec.signals["spindle.omega_SH"][np.searchsorted(rec.t, sp.t_first_contact)]
        assert w < 0.98 * sp.rpm * 2 * math.pi / 60
        # the pass: long_cut_s of stationary cut, unless the travel ends it first
        x_end = rec.signals["feed_x.x_T"][-1]
        stat = sp.duration - sp.t_stationary
        assert stat == pytest.approx(3.0, abs=2e-3) or x_end <= cfg.travel_max_mm * 1e-3 + 1e-6
        assert x_end <= cfg.travel_max_mm * 1e-3 + 1e-6
        assert stat > 0.5
