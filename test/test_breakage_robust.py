"""The milling breakage detector on the wide generator's hard cases: the feed starting while
the spindle still runs up (no steady air phase: the idle current comes from the no-load
model, which agrees with what a steady air phase measures), and a shallow cut at high speed
with twice the default sensor noise whose breakage is above the SNR at which the benchmark
detects within one revolution (benchmarks/bench_detection.py, docs/diagnosis.md)."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import pytest

from mc_sim_bringup import dataset as ds
from mc_sim_diag.breakage import BreakageDetector, BreakageDetectorParams, detect
from mc_sim_diag.scoring import evaluate_run, score_run, truth_from_labels

# short runs at high speed (long run-up and flux-weakening transient), no set-point change
SMALL = replace(ds.DatasetConfig(), stationary_min_s=0.1, stationary_min_rev=3.0, v_min_mm_s=10.0, exit_s=0.1,
                rpm_min=1800.0, change_probability=0.0, exit_probability=0.0)
PARAMS = replace(BreakageDetectorParams(), latch=False)
#: SNR (dB) of the lost tooth's current step at which breakages are detectable within one
#: revolution: at 20 dB and above the seed-2024 benchmark found 196 of 197 within one
#: revolution, below 20 dB 2 of 3 (docs/diagnosis.md, SNR curve); 5 dB of margin
SNR_DETECTABLE_DB = 25.0


def _run(rec) -> tuple[BreakageDetector, object]:
    det = BreakageDetector(PARAMS, rec.spec.z, 1.5)
    return det, evaluate_run(det, rec.t, rec.signals, truth_from_labels(ds.labels_row(rec.spec)))


@pytest.fixture(scope="module")
def runup_and_normal():
    """Runs 0 (healthy) and 1 (broken) of seed 5 twice: feed started during the spindle run-up,
    and (same draws otherwise) started after 1.2 s of the spindle at speed in the air."""
    runup = ds.generate(2, 5, bags=False, workers=1, cfg=replace(SMALL, runup_start_probability=1.0))
    normal = ds.generate(2, 5, bags=False, workers=1, cfg=replace(SMALL, runup_start_probability=0.0, t_feed=1.2))
    return runup, normal


def test_feed_started_in_the_run_up(runup_and_normal):
    """First contact before the spindle is at speed: no air measurement exists, the idle current
    is the no-load model's, which matches the idle current a steady air phase at the same speed
    measures (within 0.1 A, against 3-4 A); no false alarm; the breakage is found within one
    revolution of the onset and the broken tooth is named."""
    runup, normal = runup_and_normal
    for rec_r, rec_n in zip(runup, normal):
        sp = rec_r.spec
        assert sp.feed_in_runup and sp.t_first_contact < sp.t_at_speed  # the cut starts in the run-up
        assert (rec_n.spec.rpm, rec_n.spec.z, rec_n.spec.feed_in_runup) == (sp.rpm, sp.z, False)
        w = sp.rpm * 2 * math.pi / 60
        det_r, res_r = _run(rec_r)
        det_n, res_n = _run(rec_n)
        model = PARAMS.idle_model("spindle.I_A", w)
        ch_r, ch_n = det_r.ch["spindle.I_A"], det_n.ch["spindle.I_A"]
        assert ch_r.idle is None and ch_r.idle_at(w) == model  # no air: the model
        assert ch_n.idle is not None and ch_n.idle_at(w) == pytest.approx(ch_n.idle)  # air: the measurement
        assert 3.0 < ch_n.idle < 5.0 and abs(model - ch_n.idle) < 0.1  # flux weakening: the idle rises with speed
        for res in (res_r, res_n):
            assert res.false == []
            if sp.broken:
                assert res.detected is not None and res.detected["rev"] <= 1.0 and res.detected["tooth_ok"]
    assert [r.spec.broken for r in runup] == [False, True]


def test_runup_streaming_equals_offline(runup_and_normal):
    """detect() over the arrays gives the events of the streamed detector, sample for sample."""
    rec = runup_and_normal[0][1]
    det, res = _run(rec)
    keys = [k for k in (*BreakageDetector.requires, *BreakageDetector.optional) if k in rec.signals]
    assert detect(rec.t, {k: rec.signals[k] for k in keys}, rec.spec.z, PARAMS) == det.events != []


def test_shallow_fast_cut_with_twice_the_noise(tmp_path):
    """a_p < 0.8 mm, above 1800 rpm, noise 2 x the default profile: a breakage whose SNR (as
    mc-sim score computes it from the bag) is above the detectable level is detected within one
    revolution, on the right tooth, with no false alarm before it."""
    cfg = replace(SMALL, a_p_min_mm=0.3, a_p_max_mm=0.8, noise_scale_min=2.0, noise_scale_max=2.0,
                  runup_start_probability=0.0, broken_fraction=1.0)
    ds.generate(3, 5, out=tmp_path, bags=True, workers=1, cfg=cfg)
    row = json.loads((tmp_path / "labels.json").read_text())["runs"][2]
    assert row["a_p_mm"] < 0.8 and row["rpm"] > 1800 and row["noise_scale"] == 2.0 and row["broken"]
    res = score_run(BreakageDetector, PARAMS, Path(tmp_path), row)
    assert 20 * math.log10(res.truth.snr) >= SNR_DETECTABLE_DB
    assert res.false == [] and res.detected is not None
    assert res.detected["rev"] <= 1.0 and res.detected["tooth_ok"]
