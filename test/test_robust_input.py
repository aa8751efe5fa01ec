"""Issue 11 parts 3 and 4: bad or short data never produces a traceback, summaries say
what they show.

* the CLI, driven as a subprocess with a table of bad inputs, ends with one line naming
  the file (and the key / range where there is one) and the documented exit code;
* summaries and plots of bags with missing messages (dropped, truncated, recovered) work
  and say what is missing;
* the summary columns are the same, and agree, for the direct, lockstep and graph engines.
"""

from __future__ import annotations

import math
import os
import re
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest
import yaml
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer

from graph_helpers import TS, run_graph

ROOT = Path(__file__).resolve().parents[1]
EXE = Path(sys.prefix) / "bin" / "mc-sim"


def scenario_file(tmp: Path, base: str, edit=None, name=None) -> Path:
    """test/conftest.py's scenario_file (loaded by path: ``conftest`` may name the root one)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("_test_conftest", ROOT / "test" / "conftest.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.scenario_file(tmp, base, edit, name)


def _cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([str(EXE), *args], cwd=cwd, capture_output=True, text=True, timeout=300,
                          env=dict(os.environ))


# --------------------------------------------------------------------------- bad input table


def _bad_files(tmp: Path, make_scenario) -> dict[str, Path]:
    """Bad configuration files, by case name."""
    out = {}
    big = tmp / "random50M.yaml"  # the 50 MB file of random bytes of the issue
    with big.open("wb") as f:
        for _ in range(50):
            f.write(os.urandom(1 << 20))
    out["random50M"] = big
    rnd = tmp / "random64k.yaml"
    rnd.write_bytes(os.urandom(1 << 16))
    out["random64k"] = rnd
    latin = tmp / "latin1.yaml"
    latin.write_bytes("name: café\nduration: 1.0\n".encode("latin-1"))
    out["latin1"] = latin
    d = tmp / "adir.yaml"
    d.mkdir()
    out["dir"] = d
    out["missing"] = tmp / "missing.yaml"
    (tmp / "empty.yaml").write_text("")
    out["empty"] = tmp / "empty.yaml"
    (tmp / "comments.yaml").write_text("# nothing here\n\n# at all\n")
    out["comments"] = tmp / "comments.yaml"
    (tmp / "list.yaml").write_text("- name: example1\n- duration: 1.0\n")
    out["list"] = tmp / "list.yaml"
    (tmp / "text.yaml").write_text("just some text\n")
    out["text"] = tmp / "text.yaml"
    out["lathe1500"] = make_scenario("lathe_b8", {"setpoints.spindle_speed": [{"t": 0.0, "rpm": 1500}]},
                                     name="lathe1500")
    out["lathe3000"] = make_scenario("lathe_b8", {"setpoints.spindle_speed": [{"t": 0.0, "rpm": 1000},
                                                                              {"t": 1.0, "rpm": 3000}]},
                                     name="lathe3000")
    out["mc5_5000"] = make_scenario("example1", {"setpoints.spindle_speed": [{"t": 0.01, "rpm": 5000}]},
                                    name="mc5_5000")
    # a machine file that is not UTF-8, named by the scenario
    scn = make_scenario("example1", {"machine": "broken"}, name="broken_machine")
    (scn.parent.parent / "machines" / "broken.yaml").write_bytes(b"main_drive:\n  R_A: 0.7\xff\n")
    out["machine_latin"] = scn
    bag = tmp / "fakebag"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: {version: 9}\n")
    (bag / "fakebag_0.mcap").write_bytes(os.urandom(4096))
    out["fakebag"] = bag
    blocker = tmp / "plainfile"
    blocker.write_text("x")
    out["blocker"] = blocker
    return out


# (case id, argv with {name} placeholders, exit code, texts the one-line message must hold)
BAD = [
    ("run-random50M", ["run", "{random50M}", "--engine", "direct"], 2, ["{random50M}", "too large"]),
    ("check-random64k", ["check", "{random64k}"], 2, ["{random64k}", "binary file"]),
    ("check-latin1", ["check", "{latin1}"], 2, ["{latin1}", "not UTF-8", "0xe9", "line 1"]),
    ("check-dir", ["check", "{dir}"], 2, ["{dir}", "is a directory"]),
    ("check-missing", ["check", "{missing}"], 2, ["{missing}", "cannot read file"]),
    ("check-empty", ["check", "{empty}"], 2, ["{empty}", "file is empty"]),
    ("check-comments", ["check", "{comments}"], 2, ["{comments}", "file is empty"]),
    ("check-list", ["check", "{list}"], 2, ["{list}", "(top level)", "expected a mapping, got a list"]),
    ("check-text", ["check", "{text}"], 2, ["{text}", "expected a mapping, got plain text"]),
    ("check-lathe1500", ["check", "{lathe1500}"], 2,
     ["{lathe1500}", "setpoints.spindle_speed[0].rpm", "1500 rpm", "reachable range [0, 1413] rpm"]),
    ("run-lathe3000", ["run", "{lathe3000}", "--engine", "direct", "--no-bag"], 2,
     ["{lathe3000}", "setpoints.spindle_speed[1].rpm", "3000 rpm", "reachable range [0, 1413] rpm"]),
    ("check-mc5_5000", ["check", "{mc5_5000}"], 2,
     ["{mc5_5000}", "setpoints.spindle_speed[0].rpm", "reachable range [0, 4164] rpm"]),
    ("check-machine_latin", ["check", "{machine_latin}"], 2, ["machines/broken.yaml", "not UTF-8", "0xff"]),
    ("run-out-under-file", ["run", "example1", "--engine", "direct", "--out", "{blocker}/bag"], 2,
     ["{blocker}"]),
    ("summary-missing-bag", ["summary", "{missing}"], 2, ["{missing}", "no such bag"]),
    ("summary-fake-bag", ["summary", "{fakebag}", "--scenario", "example1"], 2, ["{fakebag}", "cannot open bag"]),
    ("plot-fake-bag", ["plot", "{fakebag}", "--out", "{dir}"], 2, ["{fakebag}", "cannot open bag"]),
    ("plot-not-a-bag", ["plot", "{dir}"], 2, ["{dir}", "not a rosbag2 bag"]),
    ("recover-random", ["recover", "{random64k}"], 2, ["{random64k}", "not an MCAP file"]),
    ("recover-fake-bag", ["recover", "{fakebag}"], 2, ["fakebag_0.mcap", "not an MCAP file"]),
    ("ros-params-latin1", ["ros-params", "{latin1}", "-o", "{dir}/p.yaml"], 2, ["{latin1}", "not UTF-8"]),
]


@pytest.fixture(scope="module")
def bad_files(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("bad")
    return _bad_files(tmp, lambda base, edit=None, name=None: scenario_file(tmp, base, edit, name))


@pytest.mark.parametrize("case,argv,code,texts", BAD, ids=[b[0] for b in BAD])
def test_cli_bad_input_one_line_naming_file(bad_files, tmp_path, case, argv, code, texts):
    names = {k: str(v) for k, v in bad_files.items()}
    proc = _cli(*[a.format(**names) for a in argv], cwd=ROOT)
    err = proc.stderr.strip()
    assert "Traceback" not in proc.stderr and "Traceback" not in proc.stdout, proc.stderr
    assert proc.returncode == code, (proc.returncode, err)
    lines = [ln for ln in err.splitlines() if not ln.startswith("[")]  # ROS log lines aside
    assert len(lines) == 1, err
    for text in texts:
        assert text.format(**names) in lines[0], lines[0]


def test_reachable_speed_is_computed_from_the_drive_parameters(make_scenario):
    """The lathe limit follows u_max, K_A, K_N, R, K_b and friction; the drive really stops there."""
    from mc_sim_bringup.scenario import load_scenario, reachable_spindle_rpm
    from mc_sim_core.errors import ConfigError
    from mc_sim_drives.pwm_dc_spindle_drive import PwmDcSpindleDrive

    scn = load_scenario(ROOT / "config" / "scenarios" / "lathe_b8.yaml")
    n_max, _ = reachable_spindle_rpm(scn.machine)
    assert 1405 < n_max < 1420
    drive = PwmDcSpindleDrive(scn.machine.spindle, 2e-5)
    for _ in range(4):  # 4 s at a 3000 rpm set point, no load: settles at the limit
        drive.advance(50000, 3000 * 2 * math.pi / 60 / scn.machine.spindle.Gamma, 0.0)
    assert drive.omega_S * 60 / (2 * math.pi) == pytest.approx(n_max, rel=2e-3)
    # a stronger amplifier raises the limit: it is not a literal
    path = make_scenario("lathe_b8", {"setpoints.spindle_speed": [{"t": 0.0, "rpm": 1500}]})
    lathe = path.parent.parent / "machines" / "lathe_b.yaml"
    with pytest.raises(ConfigError, match=r"reachable range \[0, 1413\] rpm"):
        load_scenario(path)
    data = yaml.safe_load(lathe.read_text())
    data["spindle_drive"]["u_max"] = 12.0
    lathe.write_text(yaml.safe_dump(data))
    assert load_scenario(path).timeline.spindle[0].rpm == 1500


# --------------------------------------------------------------------------- short and partial bags


def copy_bag(src: Path, dst: Path, drop) -> None:
    """Copy bag ``src`` to ``dst`` (MCAP, same custom metadata) without the messages for
    which ``drop(topic, index within topic)`` is true."""
    info = yaml.safe_load((src / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    w = Writer(dst, version=9, storage_plugin=StoragePlugin.MCAP)
    w.open()
    for k, v in (info.get("custom_data") or {}).items():
        w.set_custom_data(k, v)
    with AnyReader([src], default_typestore=TS) as r:
        conns = {c.id: w.add_connection(c.topic, c.msgtype, typestore=TS) for c in r.connections}
        seen: dict[str, int] = {}
        for c, t, raw in r.messages():
            i = seen.get(c.topic, 0)
            seen[c.topic] = i + 1
            if not drop(c.topic, i):
                w.write(conns[c.id], t, raw)
    w.close()


@pytest.fixture(scope="module")
def short_bag(tmp_path_factory):
    """A real 1.2 s Example 1 run (direct engine) with its bag (two MCAP chunks): (scenario path, bag)."""
    from mc_sim_bringup.engines.mc5_direct import DirectEngine
    from mc_sim_bringup.scenario import load_scenario

    tmp = tmp_path_factory.mktemp("short")
    path = scenario_file(tmp, "example1", {"duration": 1.2, "output.bag": str(tmp / "bag")})
    DirectEngine(load_scenario(path)).run(bag=True)
    return path, tmp / "bag"


def test_summary_of_bag_with_missing_messages(short_bag, tmp_path):
    """The crash of the issue: spindle/current lacks a block of ticks, the feed topic its
    end. The summary (the CLI's own bag path) works, says what is missing, never nan."""
    from mc_sim_bringup.summary import result_from_bag
    from mc_sim_bringup.scenario import load_scenario
    from mc_sim_bringup.summary import format_summary

    path, bag = short_bag
    bad = tmp_path / "gappy"
    copy_bag(bag, bad, lambda tp, i: (tp == "/mc5/spindle/current" and 100 <= i <= 149)
             or (tp == "/mc5/feed/x/joint_states" and i >= 1150))
    res = result_from_bag(load_scenario(path), bad, 0.0)
    text = format_summary(res, "graph")
    assert "topic /mc5/spindle/current: 1151 of 1201 ticks, missing 100-149 (0.1-0.149 s)" in text
    assert "topic /mc5/feed/x/joint_states: 1150 of 1201 ticks, missing 1150-1200 (1.15-1.2 s)" in text
    assert "nan" not in text
    rows = [ln for ln in text.splitlines() if ln[:5].strip().replace(".", "").isdigit()]
    assert len(rows) == 3 and rows[-1].endswith(" *") and not any(r.endswith(" *") for r in rows[:2])
    # the stats windows 0.27-0.40 s and 0.87-1.10 s are whole, 1.17-1.20 s lacks feed ticks
    # the same through the CLI, with the scenario the bag names
    proc = _cli("summary", str(bad), "--scenario", str(path), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "missing 100-149" in proc.stdout and "Traceback" not in proc.stderr


def test_summary_and_plot_of_bag_without_a_topic(short_bag, tmp_path):
    """A topic with no message at all and ground truth cut short: n/a, not a traceback."""
    path, bag = short_bag
    bad = tmp_path / "no_current"
    copy_bag(bag, bad, lambda tp, i: tp == "/mc5/spindle/current" or (tp == "/mc5/process/teeth" and i > 200))
    proc = _cli("summary", str(bad), "--scenario", str(path), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "topic /mc5/spindle/current: 0 of 1201 ticks (no message)" in proc.stdout
    assert "topic /mc5/process/teeth: 201 of 1201 ticks, missing 201-1200" in proc.stdout
    assert "n/a" in proc.stdout and "nan" not in proc.stdout
    plot = _cli("plot", str(bad), "--out", str(tmp_path / "png"), cwd=tmp_path)
    assert plot.returncode == 0, plot.stderr
    assert "Traceback" not in plot.stderr
    assert f"{bad}: warning: topic /mc5/spindle/current: 0 of 1201 ticks" in plot.stderr
    assert len(list((tmp_path / "png").glob("*.png"))) >= 4


def test_recovered_truncated_bag_summarizes_with_its_missing_tail(short_bag, tmp_path):
    """A recorder killed hard: the MCAP cut in the middle, recovered, summarized."""
    path, bag = short_bag
    cut = tmp_path / "killed"
    cut.mkdir()
    mcap = next(bag.glob("*.mcap"))
    data = mcap.read_bytes()
    (cut / mcap.name).write_bytes(data[: len(data) * 85 // 100])  # inside the second of two chunks
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    import json

    (cut / "mc_sim_recovery.json").write_text(json.dumps(info["custom_data"]))
    rec = _cli("recover", str(cut), "--out", str(tmp_path / "rec"), cwd=tmp_path)
    assert rec.returncode == 0, rec.stderr
    proc = _cli("summary", str(tmp_path / "rec"), "--scenario", str(path), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "missing data" in proc.stdout and "of 1201 ticks, missing " in proc.stdout
    m = re.search(r"topic /mc5/spindle/current: (\d+) of 1201 ticks, missing (\d+)-1200", proc.stdout)
    assert m and int(m.group(1)) == int(m.group(2)) < 1201, proc.stdout
    assert "nan" not in proc.stdout and "Traceback" not in proc.stderr


def test_bag_coverage_api(short_bag, tmp_path):
    from mc_sim_diag.bagio import read_bag

    _, bag = short_bag
    bad = tmp_path / "uneven"
    copy_bag(bag, bad, lambda tp, i: tp == "/mc5/process/wrench" and i in (0, 7, 8, 9, 600))
    data = read_bag(bad)
    assert data.tick_period() == pytest.approx(1e-3) and data.n_ticks() == 1201
    cov = {c.topic: c for c in data.coverage()}
    w = cov["/mc5/process/wrench"]
    assert (w.present, w.expected, w.missing) == (1196, 1201, ((0, 0), (7, 9), (600, 600)))
    assert cov["/mc5/spindle/current"].complete
    grid = data.on_grid("process.M")
    assert grid.shape == (1201,) and math.isnan(grid[8]) and math.isfinite(grid[10])
    assert data.gaps() == [w.describe()]


# --------------------------------------------------------------------------- same columns in every engine


def _table(text: str) -> tuple[list[str], list[list[str]]]:
    lines = text.splitlines()
    i = next(k for k, ln in enumerate(lines) if ln.startswith("phase"))
    head = [c.strip() for c in lines[i].split("|")]
    rows = []
    for ln in lines[i + 1:]:
        if "|" not in ln:
            break
        rows.append([c.strip() for c in ln.split("|")])
    return head, rows


def _compare(texts: dict[str, str], tol: dict[str, tuple[float, float]]) -> None:
    tables = {k: _table(v) for k, v in texts.items()}
    heads = {k: tuple(h) for k, (h, _) in tables.items()}
    assert len(set(heads.values())) == 1, heads
    head = next(iter(heads.values()))
    for col in head[1:]:
        assert col.endswith(("(true)", "(meas)")) or col in ("n_set rpm", "v_set mm/s", "fz set mm", "d mm",
                                                            "f mm/rev") or "from true" in col, col
    ref_name, (_, ref) = next(iter(tables.items()))
    for name, (_, rows) in tables.items():
        assert len(rows) == len(ref), name
        for r0, r1 in zip(ref, rows):
            for col, a, b in zip(head, r0, r1):
                assert "nan" not in b and "n/a" not in b, (name, col, b)
                if col.startswith("phase"):
                    assert a == b
                    continue
                rel, ab = tol.get(col.split(" ")[0], (0.02, 0.02))
                assert float(b) == pytest.approx(float(a), rel=rel, abs=ab), (ref_name, name, col, a, b)


def test_mc5_summary_same_columns_and_values_in_every_engine(tmp_path):
    """Example 1: the direct and lockstep engines report the measured current, as the graph
    does (the issue: I_A peak 4.30 A from the graph, 4.08 A (true) from the others)."""
    from mc_sim_bringup.summary import result_from_bag
    from mc_sim_bringup.engines.mc5_direct import DirectEngine
    from mc_sim_bringup.engines.mc5_lockstep import LockstepEngine
    from mc_sim_bringup.scenario import load_scenario
    from mc_sim_bringup.summary import format_summary

    scn = load_scenario(ROOT / "config" / "scenarios" / "example1.yaml")
    scn = replace(scn, output=replace(scn.output, bag=tmp_path / "bag"))
    texts = {"direct": format_summary(DirectEngine(scn).run(bag=False)),
             "lockstep": format_summary(LockstepEngine(scn).run(bag=False))}
    out = run_graph(scn, tmp_path / "bag")
    assert out.exit_code == 0, out.error
    texts["graph"] = format_summary(result_from_bag(scn, tmp_path / "bag", out.wall_s))
    # coupling tolerance: tight vs 1 ms coupling; tooth passes counted at the window edges
    _compare(texts, {"tooth": (0.0, 1.0), "fz": (0.02, 2e-4), "I_x": (0.03, 0.02), "M": (0.02, 0.05),
                     "I_A": (0.02, 0.05), "I_E": (0.01, 0.005)})
    peak = {k: float(_table(v)[1][-1][_table(v)[0].index("I_A peak A (meas)")]) for k, v in texts.items()}
    assert peak["direct"] == pytest.approx(peak["graph"], abs=0.05)


def test_lathe_summary_same_columns_and_values_in_every_engine(tmp_path):
    """The lathe: no nan in the current column of the graph engine, the same columns."""
    from mc_sim_bringup.summary import result_from_bag
    from mc_sim_bringup.engines.lathe import LatheEngine
    from mc_sim_bringup.scenario import load_scenario
    from mc_sim_bringup.summary import format_summary

    scn = load_scenario(ROOT / "config" / "scenarios" / "lathe_b8.yaml")
    scn = replace(scn, duration=2.4, output=replace(scn.output, bag=tmp_path / "bag"))
    texts = {"direct": format_summary(LatheEngine(scn, tight=True).run(bag=False)),
             "lockstep": format_summary(LatheEngine(scn, tight=False).run(bag=False))}
    out = run_graph(scn, tmp_path / "bag")
    assert out.exit_code == 0, out.error
    texts["graph"] = format_summary(result_from_bag(scn, tmp_path / "bag", out.wall_s))
    assert "nan" not in texts["graph"]
    _compare(texts, {"n_S": (0.005, 0.5), "T_C": (0.02, 0.05), "I_S": (0.02, 0.05)})
