"""Direct-engine output: bag round trip, CLI run and summary, blow-up handling."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from mc_sim_bringup.engines.mc5_direct import DirectEngine
from mc_sim_bringup.scenario import load_scenario
from mc_sim_core.topics import TOPICS
from mc_sim_core.errors import SimulationError

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


def read_bag(path: Path) -> dict[str, list]:
    """topic -> list of (bag timestamp ns, message)."""
    out: dict[str, list] = {}
    with AnyReader([path], default_typestore=TYPESTORE) as reader:
        for conn, ts, raw in reader.messages():
            out.setdefault(conn.topic, []).append((ts, reader.deserialize(raw, conn.msgtype)))
    return out


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_bag_round_trip(make_scenario, tmp_path, storage):
    """Every topic of the table is in the bag, one message per sample, stamped in sim time
    (header = bag timestamp = k * period), with the values of the engine's signals."""
    path = make_scenario("example1", {"duration": 0.6})
    scn = load_scenario(path, bag=tmp_path / "bag", storage=storage)
    res = DirectEngine(scn).run()
    msgs = read_bag(tmp_path / "bag")
    assert set(msgs) == {f"/mc5/{tp.name}" for tp in TOPICS} | {"/mc5/process/teeth", "/mc5/process/events"}
    n = len(res.t)
    assert n == 601
    assert [ts for ts, _ in msgs.pop("/mc5/process/events")] == [0]  # run-out at t = 0, no breakage
    for topic, items in msgs.items():
        assert len(items) == n, topic
        stamps = np.array([ts for ts, _ in items])
        np.testing.assert_array_equal(stamps, np.arange(n) * 1_000_000)
        hdr = np.array([m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for _, m in items])
        np.testing.assert_array_equal(hdr, stamps)
    cur = msgs["/mc5/spindle/current"]
    np.testing.assert_array_equal([m.vector.x for _, m in cur], res.signals["spindle.I_A_meas"])
    js = msgs["/mc5/feed/x/joint_states"]
    assert list(js[0][1].name) == ["x_motor", "x"]
    np.testing.assert_array_equal([m.position[1] for _, m in js], res.signals["feed_x.x_T"])
    wr = msgs["/mc5/process/wrench"]
    np.testing.assert_array_equal([m.wrench.torque.z for _, m in wr], res.signals["process.M"])
    assert max(m.wrench.torque.z for _, m in wr) > 5.0  # the cut has started by 0.6 s


def test_bag_metadata_reproduces_run(make_scenario, tmp_path):
    """The bag's custom metadata holds scenario, machine and material: enough to rerun it."""
    import json

    import yaml

    path = make_scenario("example2", {"duration": 1.05})
    DirectEngine(load_scenario(path, bag=tmp_path / "bag")).run()
    meta = yaml.safe_load((tmp_path / "bag" / "metadata.yaml").read_text())
    custom = meta["rosbag2_bagfile_information"]["custom_data"]
    assert custom["mc_sim.version"] == "0.1.0"
    scenario = json.loads(custom["mc_sim.scenario"])
    machine = json.loads(custom["mc_sim.machine"])
    assert scenario["process"]["radii"][4] == pytest.approx(0.0251)
    assert machine["main_drive"]["R_A"] == pytest.approx(0.7)
    assert json.loads(custom["mc_sim.material"])["k_c11"] == pytest.approx(1499.0)


def test_blow_up_names_model_and_state_and_keeps_bag(make_scenario, tmp_path):
    """A numerically unstable model stops the run with the model and state named; the bag
    holds every sample before the blow-up and stays readable.

    Validation refuses every unstable parameter set it knows of, so the instability is made
    behind its back: a negative table damping (-5e6 N·s/m on 400 kg) grows the feed motion
    by e^(12500 t) as soon as the table moves at 0.4 s.
    """
    path = make_scenario("example1", {"duration": 0.6})
    scn = load_scenario(path, bag=tmp_path / "bag")
    engine = DirectEngine(scn)
    engine.p_fd = engine.p_fd._replace(d_T=-5.0e6)
    with pytest.raises(SimulationError) as info:
        engine.run()
    err = info.value
    assert err.model == "feed_x"
    assert "feed_x" in str(err) and f"'{err.state}'" in str(err)
    assert 0.4 < err.t < 0.5
    msgs = read_bag(tmp_path / "bag")
    cur = msgs["/mc5/feed/x/current"]
    assert len(cur) == int(err.t / 1e-3) + 1 or len(cur) == int(err.t / 1e-3)
    assert all(np.isfinite(m.vector.x) for _, m in cur)
    assert len(msgs["/mc5/spindle/current"]) == len(cur)


def _cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    exe = Path(sys.prefix) / "bin" / "mc-sim"
    return subprocess.run([str(exe), *args], cwd=cwd, capture_output=True, text=True, timeout=300,
                          env=dict(os.environ))


def test_cli_run_prints_summary_and_writes_bag(make_scenario, tmp_path):
    path = make_scenario("example1")
    out = tmp_path / "out"
    proc = _cli("run", str(path), "--out", str(out), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    text = proc.stdout
    assert "example1" in text and "real time" in text
    assert f"bag: {out}" in text
    # the three cutting phases with their f_z set points and simulated values
    rows = [line for line in text.splitlines() if "|" in line and line.strip()[0].isdigit()]
    fz_set = [float(r.split("|")[3]) for r in rows]
    fz_sim = [float(r.split("|")[4]) for r in rows]
    assert fz_set[-3:] == pytest.approx([0.2, 0.25, 0.2])
    assert fz_sim[-3:] == pytest.approx([0.2, 0.25, 0.2], rel=0.02)
    assert (out / "metadata.yaml").exists()
    again = _cli("run", str(path), "--out", str(out), cwd=tmp_path)
    assert again.returncode == 2 and "exists" in again.stderr
    assert (out / "metadata.yaml").exists()  # nothing already recorded is lost


def test_cli_bad_scenario_exit_code_and_message(make_scenario, tmp_path):
    path = make_scenario("example1", {"process.radii": [0.025, -0.025, 0.025]})
    proc = _cli("check", str(path), cwd=tmp_path)
    assert proc.returncode == 2
    assert str(path) in proc.stderr and "process.radii" in proc.stderr and "(0, 1]" in proc.stderr


def test_cli_builtin_scenario_by_name(tmp_path):
    """Outside a checkout the built-in scenarios come from the installed share/ copy."""
    proc = _cli("check", "example2", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "share/mc_sim_bringup/config/scenarios/example2.yaml: ok" in proc.stdout


@pytest.mark.parametrize("jazzy", [False, True])
def test_fast_write_is_byte_identical(tmp_path, jazzy):
    """The recorder's and BagSink's write path gives the MCAP file rosbags' own
    ``Writer.write`` gives, byte for byte (chunks closing at 1 MiB included), also with
    the JazzyWriter the recorder and BagSink use."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    from mc_sim_bringup.bag import TYPESTORE, JazzyWriter, fast_write

    if jazzy:
        Writer = JazzyWriter  # noqa: N806

    rng = np.random.default_rng(3)
    msgs = [(int(i % 3), 1000 * i, rng.bytes(int(rng.integers(40, 400)))) for i in range(9000)]
    files = []
    for name, fast in (("ref", False), ("fast", True)):
        w = Writer(tmp_path / name / "bag", version=9, storage_plugin=StoragePlugin.MCAP)
        w.open()
        conns = [w.add_connection(f"/t{i}", "std_msgs/msg/String", typestore=TYPESTORE) for i in range(3)]
        write = fast_write(w) if fast else w.write
        for c, t, data in msgs:
            write(conns[c], t, data)
        w.close()
        files.append((tmp_path / name / "bag" / "bag.mcap").read_bytes())
    assert len(files[0]) > 2**21  # several chunks
    assert files[0] == files[1]
