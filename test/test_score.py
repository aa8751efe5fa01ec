"""`mc-sim score` on a tiny data set of `mc-sim dataset` (4 short runs, bags): the same
report twice byte for byte, report fields consistent with the labels, a train or test split
scored alone (the same again byte for byte), the user's example detector scored by file
path, error cases; and the tool_diagnosis node running the example
detector in the real rclpy node graph, alarming at the sample the offline detector does."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import rclpy

from mc_sim_bringup.cli import main as cli_main
from mc_sim_bringup.graph import InProcessGraph, _to_ros, graph_parameters
from mc_sim_core.errors import ConfigError
from mc_sim_diag.bagio import read_bag
from mc_sim_diag.baseline import RevolutionStepDetector
from mc_sim_diag.detector import MachineInfo, load_detector_class
from mc_sim_diag.tool_diagnosis_node import ToolDiagnosisNode

from graph_helpers import ROOT, fresh_domain, short

EXAMPLE = f"{ROOT / 'examples' / 'my_detector.py'}:RevolutionRippleRise"
SMALL = {"stationary_min_s": 0.1, "stationary_min_rev": 3.0, "v_min_mm_s": 10.0, "exit_s": 0.1, "test_fraction": 0.5}


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    """4 runs (2 healthy, 2 broken) of about 2 s, with bags (about 4 s to generate)."""
    root = tmp_path_factory.mktemp("score")
    cfg = root / "small.yaml"
    cfg.write_text("dataset:\n" + "".join(f"  {k}: {v}\n" for k, v in SMALL.items()))
    out = root / "set"
    assert cli_main(["dataset", "--n", "4", "--seed", "5", "--out", str(out), "--workers", "1",
                     "--config", str(cfg)]) == 0
    return out


def score(dataset: Path, out: Path, detector: str, *extra: str) -> dict:
    assert cli_main(["score", "--dataset", str(dataset), "--detector", detector, "--out", str(out), *extra]) == 0
    return json.loads((out / "report.json").read_text())


def test_scoring_twice_gives_identical_reports(dataset, tmp_path):
    a = score(dataset, tmp_path / "a", "tooth_breakage")
    score(dataset, tmp_path / "b", "tooth_breakage")
    for name in ("report.json", "report.md"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name
    for png in ("roc.png", "snr.png", "delay.png"):
        assert (tmp_path / "a" / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert a["detector"] == "mc_sim_diag.breakage:BreakageDetector" and a["settings"]["latch"] is False
    text = (tmp_path / "a" / "report.md").read_text()
    assert "| detected within 1 spindle revolution of the onset | 2/2 |" in text and "## By z" in text


@pytest.fixture(scope="module")
def breakage_report(dataset, tmp_path_factory) -> tuple[dict, Path]:
    """The built-in detector scored on all runs without figures: (report, its directory)."""
    out = tmp_path_factory.mktemp("bd")
    return score(dataset, out, "tooth_breakage", "--no-figures"), out


def test_report_fields_agree_with_the_labels(dataset, breakage_report, tmp_path):
    """Counts from labels.json; the built-in detector finds both breakages within one
    revolution, with no false alarm; the baseline's one-pass ROC at lambda = 1 equals its own
    alarms (its state does not depend on them)."""
    labels = json.loads((dataset / "labels.json").read_text())["runs"]
    rep, bd = breakage_report
    s = rep["summary"]
    broken = [r for r in labels if r["broken"]]
    assert (s["runs"], s["broken"], s["healthy"]) == (4, len(broken), 4 - len(broken)) == (4, 2, 2)
    assert s["detected_within_1_rev"] == 2 and s["tooth_correct"] == 2 and s["false_alarms"] == 0
    assert 0 <= s["delay_rev"]["median"] <= s["delay_rev"]["p95"] <= s["delay_rev"]["max"] <= 1.0
    assert s["delay_passes"]["max"] == pytest.approx(max(r["delay_rev"] * r["label_z"] for r in rep["runs"]
                                                         if r["broken"]), rel=1e-5)
    cut_h = sum(min(r["t_cut_end"], r["t_break"] or 1e9) - r["t_first_contact"] for r in labels) / 3600
    assert s["cutting_h"] == pytest.approx(cut_h, rel=1e-5)
    assert s["false_alarms_per_h_upper95"] == pytest.approx(2.995732 / cut_h, rel=1e-4)
    # the generator's format-2 conditions (radius, material, feed start in the run-up) are broken down too
    assert set(rep["by"]) == {"z", "rpm", "a_p_mm", "noise_scale", "change", "radius_mm", "material", "feed_in_runup"}
    assert sum(g["runs"] for g in rep["by"]["rpm"]) == 4 and sum(g["broken"] for g in rep["by"]["z"]) == 2
    assert [r["snr_db"] is not None for r in rep["runs"]] == [r["broken"] for r in labels]
    assert sum(b["runs"] for b in rep["snr_curve"]) == 2
    assert (bd / "report.md").exists() and not (bd / "roc.png").exists()
    base = score(dataset, tmp_path / "base", "revolution_step", "--config", str(ROOT / "config" / "diagnosis.yaml"),
                 "--no-figures")
    (at1,) = [r for r in base["roc"] if r["lambda"] == 1.0]
    bs = base["summary"]
    assert (at1["detected_within_1_rev"], at1["false_alarms"]) == (bs["detected_within_1_rev"], bs["false_alarms"])
    tprs = [r["tpr"] for r in base["roc"]]
    assert tprs == sorted(tprs, reverse=True)  # a higher threshold never detects more


def test_a_split_scores_its_runs_only_and_says_so(dataset, breakage_report, tmp_path):
    """--split train / test: the runs of that split of labels.json, each scored as in the whole
    set (train + test = all, run for run); the report names the split; twice byte for byte."""
    labels = json.loads((dataset / "labels.json").read_text())
    split = {r["index"]: r["split"] for r in labels["runs"]}
    assert split == {0: "test", 1: "test", 2: "train", 3: "test"}  # seed 5, test_fraction 0.5
    assert labels["split"] == {"test_fraction": 0.5, "train": 1, "test": 3}
    whole = breakage_report[0]
    assert whole["dataset"]["split"] == "all" and whole["dataset"]["runs_in_split"] == 4
    parts = {}
    for name in ("train", "test"):
        rep = parts[name] = score(dataset, tmp_path / name, "tooth_breakage", "--no-figures", "--split", name)
        assert [r["index"] for r in rep["runs"]] == [i for i, s in split.items() if s == name]
        assert rep["dataset"] == {**whole["dataset"], "split": name, "runs_in_split": len(rep["runs"])}
        assert rep["summary"]["runs"] == len(rep["runs"])
        assert f"split {name} ({len(rep['runs'])} of 4 runs)" in (tmp_path / name / "report.md").read_text()
    assert sorted(parts["train"]["runs"] + parts["test"]["runs"], key=lambda r: r["index"]) == whole["runs"]
    for k in ("broken", "healthy", "detected_within_1_rev", "false_alarms"):
        assert parts["train"]["summary"][k] + parts["test"]["summary"][k] == whole["summary"][k], k
    score(dataset, tmp_path / "train2", "tooth_breakage", "--no-figures", "--split", "train")
    for name in ("report.json", "report.md"):
        assert (tmp_path / "train" / name).read_bytes() == (tmp_path / "train2" / name).read_bytes(), name


def test_split_errors(dataset, tmp_path, capsys):
    """Unknown split; a data set without split labels; an empty split: exit 2 with the reason."""
    with pytest.raises(SystemExit) as exc:
        cli_main(["score", "--dataset", str(dataset), "--detector", "tooth_breakage", "--split", "dev"])
    assert exc.value.code == 2 and "invalid choice: 'dev'" in capsys.readouterr().err
    doc = json.loads((dataset / "labels.json").read_text())
    old = tmp_path / "old"
    old.mkdir()
    (old / "labels.json").write_text(json.dumps({**doc, "runs": [{k: v for k, v in r.items() if k != "split"}
                                                                for r in doc["runs"]]}))
    assert cli_main(["score", "--dataset", str(old), "--detector", "tooth_breakage", "--split", "train"]) == 2
    assert "runs[].split: this data set has no train/test split labels" in capsys.readouterr().err
    (old / "labels.json").write_text(json.dumps({**doc, "split": {"test_fraction": 0.0, "train": 4, "test": 0},
                                                 "runs": [{**r, "split": "train"} for r in doc["runs"]]}))
    assert cli_main(["score", "--dataset", str(old), "--detector", "tooth_breakage", "--split", "test"]) == 2
    assert "no run in split 'test' (test_fraction = 0.0)" in capsys.readouterr().err


def test_the_example_detector_is_scored_by_its_file_path(dataset, tmp_path):
    rep = score(dataset, tmp_path / "ex", EXAMPLE, "--no-figures")
    assert rep["detector"] == EXAMPLE and rep["settings"] == {"rise_A": 1.0, "settle_s": 0.4, "latch": False}
    assert rep["summary"]["tooth_named"] == 0  # it names no tooth
    assert len(rep["runs"]) == 4


def test_errors_name_the_option_and_the_key(dataset, tmp_path, capsys):
    cfg = tmp_path / "bad.yaml"
    cfg.write_text("baseline_detector:\n  threshold_a: 0.4\n")
    assert cli_main(["score", "--dataset", str(dataset), "--detector", "revolution_step", "--config", str(cfg),
                     "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert str(cfg) in err and "baseline_detector.threshold_a: unknown key" in err and "threshold_A" in err
    assert cli_main(["score", "--dataset", str(dataset), "--detector", "my_detector:Nope",
                     "--out", str(tmp_path / "x")]) == 2
    assert "--detector: 'my_detector:Nope': module 'my_detector' not found" in capsys.readouterr().err
    assert cli_main(["score", "--dataset", str(tmp_path), "--detector", "tooth_breakage"]) == 2
    assert "no labels.json" in capsys.readouterr().err


def test_default_out_is_one_folder_per_detector_and_never_replaced_silently(dataset, capsys):
    """Without --out each detector (and split) writes its own folder under <dataset>/score,
    so the docs' commands stand side by side; a second score into a folder with a report is
    refused (exit 2, naming the folder and --overwrite) before anything is scored, and the
    report stays; --overwrite replaces it."""
    cmd = ["score", "--dataset", str(dataset), "--no-figures", "--quiet", "--detector"]
    assert cli_main([*cmd, "tooth_breakage"]) == 0
    assert cli_main([*cmd, "revolution_step"]) == 0
    assert cli_main([*cmd, EXAMPLE]) == 0
    assert cli_main([*cmd, "tooth_breakage", "--split", "test"]) == 0
    folders = {p.name: json.loads((p / "report.json").read_text())["detector"]
               for p in (dataset / "score").iterdir()}
    assert folders == {"tooth_breakage": "mc_sim_diag.breakage:BreakageDetector",
                       "revolution_step": "mc_sim_diag.baseline:RevolutionStepDetector",
                       "my_detector.RevolutionRippleRise": EXAMPLE,
                       "tooth_breakage-test": "mc_sim_diag.breakage:BreakageDetector"}
    out = dataset / "score" / "tooth_breakage"
    stamp = (out / "report.json").stat().st_mtime_ns
    capsys.readouterr()
    assert cli_main([*cmd, "tooth_breakage"]) == 2
    err = capsys.readouterr().err
    assert f"{out}: --out: holds a report already" in err and "--overwrite" in err, err
    assert cli_main([*cmd, "revolution_step", "--out", str(out)]) == 2  # an explicit --out alike
    assert (out / "report.json").stat().st_mtime_ns == stamp
    assert json.loads((out / "report.json").read_text())["detector"] == "mc_sim_diag.breakage:BreakageDetector"
    assert cli_main([*cmd, "revolution_step", "--out", str(out), "--overwrite"]) == 0
    assert json.loads((out / "report.json").read_text())["detector"] == "mc_sim_diag.baseline:RevolutionStepDetector"


def test_score_help_names_every_builtin_detector(capsys):
    from mc_sim_diag.detector import BUILTIN

    with pytest.raises(SystemExit):
        cli_main(["score", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert BUILTIN and all(f"{name} ({cls})" in text for name, cls in BUILTIN.items()), text


UNDECLARED = """
from mc_sim_diag.detector import DetectorMixin, DetectorStatus

class ReadsFeed(DetectorMixin):
    requires = ("spindle.I_A", "spindle.phi_SH")
    score = float("nan")
    status = DetectorStatus()

    @classmethod
    def create(cls, params, machine):
        return cls()

    def reset(self):
        pass

    def alarms(self):
        return []

    def update(self, t, sample):
        if t >= 0.5:
            return sample["feed_x.I_MF"] > 1.0  # read, but not declared
        return None
"""


def test_a_detector_reading_an_undeclared_channel_is_told_the_rule(dataset, tmp_path, capsys):
    """Offline (mc-sim score) a detector that reads a channel it did not declare ends with
    exit 2 and a message naming the detector, the run, the time, the channel and the
    declared channels, not with "unexpected error KeyError"."""
    path = tmp_path / "reads_feed.py"
    path.write_text(UNDECLARED)
    spec = f"{path}:ReadsFeed"
    assert cli_main(["score", "--dataset", str(dataset), "--detector", spec, "--out", str(tmp_path / "o"),
                     "--no-figures", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"mc-sim: configuration error: {spec}: requires: ReadsFeed read channel 'feed_x.I_MF' "
                          f"in run 0 ({dataset / 'bags' / 'run_0000'}) at t = 0.5"), err
    assert "holds only the channels the detector declares in requires and optional (spindle.I_A, " \
           "spindle.phi_SH)" in err and "KeyError" not in err, err
    # a KeyError that is no channel name is the detector's own: not disguised as one
    own = tmp_path / "own_key_error.py"
    own.write_text(UNDECLARED.replace('sample["feed_x.I_MF"]', '{}["threshold"]'))
    assert cli_main(["score", "--dataset", str(dataset), "--detector", f"{own}:ReadsFeed", "--out", str(tmp_path / "p"),
                     "--no-figures", "--quiet"]) == 1
    assert "unexpected error KeyError: 'threshold'" in capsys.readouterr().err


def test_the_node_names_an_undeclared_channel_too(tmp_path):
    """In the node graph the same rule: a ConfigError out of the run naming the detector,
    the node and the time."""
    path = tmp_path / "reads_feed.py"
    path.write_text(UNDECLARED)
    spec = f"{path}:ReadsFeed"
    with InProcessGraph(short("example1", 0.6), bag=None, diagnosis=True, domain_id=fresh_domain(),
                        overrides={"tool_diagnosis": {"detector_class": spec}}) as g:
        with pytest.raises(ConfigError) as info:
            g.run(wall_limit=300)
    msg = str(info.value)
    assert msg.startswith(f"{spec}: requires: ReadsFeed read channel 'feed_x.I_MF' in node /mc5/tool_diagnosis "
                          "at t = 0.5"), msg


@pytest.fixture
def ctx():
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=fresh_domain())
    yield context
    rclpy.try_shutdown(context=context)


def test_node_builds_any_detector_and_refuses_bad_names(ctx):
    """``detector_kind`` keeps the built-ins (plus revolution_step); ``detector_class`` takes a
    class; a bad name is a ConfigError naming the node and the parameter."""
    p = graph_parameters(short("example2", 0.1), diagnosis=True)["tool_diagnosis"]
    for extra, cls in (({}, "BreakageDetector"), ({"detector_kind": "revolution_step"}, "RevolutionStepDetector"),
                       ({"detector_class": EXAMPLE, "detector.rise_A": 0.7}, "RevolutionRippleRise")):
        node = ToolDiagnosisNode(context=ctx, namespace="mc5", parameter_overrides=_to_ros({**p, **extra}))
        try:
            assert type(node.detector).__name__ == cls
            if cls == "RevolutionStepDetector":
                assert node.detector.z == 6 and node.tool == "cutter"
            if cls == "RevolutionRippleRise":
                assert node.detector.p.rise_A == 0.7 and node.n_parts == 4
        finally:
            node.destroy_node()
    for extra, key, what in (({"detector_class": "no_such_mod:Det"}, "detector_class", "module 'no_such_mod' not found"),
                             ({"detector_class": "mc_sim_diag.breakage"}, "detector_class", "expected module:Class"),
                             ({"detector_kind": "wear"}, "detector_kind", "unknown detector 'wear'"),
                             ({"detector_class": EXAMPLE, "detector.rise_A": -1.0}, "detector.rise_A", "outside")):
        with pytest.raises(ConfigError) as info:
            ToolDiagnosisNode(context=ctx, namespace="mc5", parameter_overrides=_to_ros({**p, **extra}))
        assert info.value.key == key and what in str(info.value), str(info.value)
        assert "node '/mc5/tool_diagnosis'" in str(info.value)


def test_node_runs_the_example_detector_in_the_graph(tmp_path):
    """Example 2 (tooth 5 breaks at 1.0 s) as a node graph with the example detector in
    tool_diagnosis: ERROR on /diagnostics after the breakage only, at the very sample the
    same class flags offline on the recorded bag's signals."""
    scn = short("example2", 1.15)
    bag = tmp_path / "bag"
    with InProcessGraph(scn, bag=bag, diagnosis=True, domain_id=fresh_domain(),
                        overrides={"tool_diagnosis": {"detector_class": EXAMPLE}}) as g:
        res = g.run(wall_limit=300)
        node = g.nodes["tool_diagnosis"]
        detections, cls = node.detections, type(node.detector)
    assert res.exit_code == 0 and cls.__name__ == "RevolutionRippleRise"
    data = read_bag(bag)
    (status,) = data.diagnostics().values()
    assert status.name == "mc_sim/tool/cutter" and status.level[status.t < 1.0].max() < 2
    t_error = status.t[np.argmax(status.level >= 2)]
    assert 1.0 < t_error < 1.15 and detections == 1
    offline = load_detector_class(EXAMPLE).create(None, MachineInfo())
    sig = {k: data[k] for k in offline.requires}
    offline.update_block(data.t("spindle.I_A"), sig)
    assert [a.t for a in offline.alarms()] == [t_error]
    # the baseline offline on the same bag, for comparison: it fires too, after the breakage
    base = RevolutionStepDetector(None, 6, 1.5)
    base.update_block(data.t("spindle.I_A"), {k: data[k] for k in base.requires})
    assert base.alarms() and base.alarms()[0].t > 1.0
