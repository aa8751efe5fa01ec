"""Bad input: every scenario/machine error names the file, the key and the allowed range."""

from __future__ import annotations

import pytest

from mc_sim_bringup.scenario import load_scenario
from mc_sim_core.errors import ConfigError

CASES = [
    # (scenario edit, machine edit, key expected in the message, text expected)
    ({"duartion": 1.0}, None, "duartion", "unknown key"),
    ({"duration": ...}, None, "duration", "missing required key"),
    ({"duration": "long"}, None, "duration", "expected a number"),
    ({"duration": -1.0}, None, "duration", "(0, 3600]"),
    ({"dt": 2.5e-4}, None, "dt", "too coarse for the main drive: allowed (0, "),
    ({"dt": 1.0e-4, "setpoints.spindle_speed": [{"t": 0.01, "rpm": 6000}]}, None, "dt", "too coarse"),
    ({"process.radii": []}, None, "process.radii", "z >= 1"),
    ({"process.radii": [0.025, 0.0, 0.025]}, None, "process.radii", "(0, 1]"),
    ({"process.x_A0": -0.02}, None, "process.x_A0", "inside the workpiece"),
    ({"process.a_p": "1mm"}, None, "process.a_p", "expected a number"),
    ({"process.material": "unobtainium"}, None, "process.material", "unknown material"),
    ({"process.model": "turning"}, None, "process.model", "allowed: milling"),
    ({"setpoints.spindle_speed": [{"t": 0.5, "rpm": 1200}, {"t": 0.2, "rpm": 900}]}, None,
     "setpoints.spindle_speed[1].t", "times must increase"),
    ({"faults": [{"type": "tooth_breakage", "t": 1.0, "tooth": 4}]}, None, "faults[0].tooth", "[1, 3]"),
    ({"faults": [{"type": "tooth_breakage", "t": 2.5, "tooth": 1}]}, None, "faults[0].t", "[0, 1.7]"),
    ({"faults": [{"type": "meteor", "t": 1.0}]}, None, "faults[0].type", "allowed: tooth_breakage"),
    ({"output.period": 1.5e-5}, None, "output.period", "multiple of dt"),
    ({"output.storage": "rosbag1"}, None, "output.storage", "allowed: mcap, sqlite3"),
    (None, {"main_drive.J_M": -0.06}, "main_drive.J_M", "(0, 1000]"),
    (None, {"main_drive.J_SH": ...}, "main_drive.J_SH", "missing required key"),
    (None, {"feed_x.m_T": "heavy"}, "feed_x.m_T", "expected a number"),
    (None, {"feed_x.lead": 0.01}, "feed_x.lead", "unknown key"),
]


@pytest.mark.parametrize("edit,machine,key,text", CASES, ids=[c[2] + ":" + c[3][:12] for c in CASES])
def test_bad_input_is_refused_with_file_key_and_range(make_scenario, edit, machine, key, text):
    path = make_scenario("example1", edit, machine=machine)
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    msg = str(info.value)
    assert info.value.key == key, msg
    assert text in msg, msg
    src = "machines/mc5.yaml" if machine else str(path)
    assert src in msg


def test_missing_and_malformed_files(tmp_path):
    with pytest.raises(ConfigError, match="cannot read file"):
        load_scenario(tmp_path / "nope.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: [unclosed\n")
    with pytest.raises(ConfigError, match=r"bad.yaml: .*not valid YAML at line"):
        load_scenario(bad)


def test_builtin_examples_are_valid():
    from pathlib import Path

    root = Path(__file__).resolve().parents[1] / "config" / "scenarios"
    for name in ("example1", "example2"):
        scn = load_scenario(root / f"{name}.yaml")
        assert scn.dt == 2e-5 and scn.decimation == 50
