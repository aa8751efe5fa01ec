"""Every machine parameter has a finite allowed range: an absurd value in a machine or
scenario file (a friction or a backlash compensation of 1e300) is refused with an error
naming the file, the key and the range, never run (issue 23, "Scenario files too")."""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import math
from pathlib import Path

import pytest
import yaml

from mc_sim_bringup.scenario import load_scenario
from mc_sim_core.errors import ConfigError
from mc_sim_core.params import range_text

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "config"

#: the modules whose dataclasses hold the parameters of the machine kinds
MODULES = [f"mc_sim_drives.{m}" for m in ("servo", "ballscrew_axis", "twin_drive_axis", "direct_drive_axis",
                                          "dc_spindle_drive", "pmsm_feed_drive", "pwm_dc_spindle_drive",
                                          "measurement")] + \
          [f"mc_sim_process.{m}" for m in ("kienzle", "milling", "turning")]


def parameter_fields():
    """(class, field) of every numeric, validated field of the parameter dataclasses of MODULES."""
    out = []
    for name in MODULES:
        mod = importlib.import_module(name)
        for _, cls in inspect.getmembers(mod, inspect.isclass):
            if cls.__module__ != name or not dataclasses.is_dataclass(cls):
                continue
            for f in dataclasses.fields(cls):
                meta = f.metadata
                if "unit" in meta and meta.get("kind") in (float, int):
                    out.append((cls, f))
    return out


FIELDS = parameter_fields()


def test_the_parameter_classes_are_found():
    names = {cls.__name__ for cls, _ in FIELDS}
    assert {"ServoParams", "BallscrewAxisParams", "TwinDriveAxisParams", "DirectDriveAxisParams",
            "DcSpindleDriveParams", "PmsmFeedDriveParams", "PwmDcSpindleDriveParams", "CurrentSensorParams",
            "KienzleMaterial", "MillingScalars", "MillingParams", "TurningForceParams", "InsertFracture"} <= names
    assert len(FIELDS) > 150


@pytest.mark.parametrize("cls,field", FIELDS, ids=[f"{c.__name__}.{f.name}" for c, f in FIELDS])
def test_every_parameter_has_a_finite_range(cls, field):
    meta = field.metadata
    hi = meta["le"] if meta["le"] is not None else meta["lt"]
    lo = meta["ge"] if meta["ge"] is not None else meta["gt"]
    assert hi is not None and math.isfinite(hi), f"{cls.__name__}.{field.name}: no upper bound ({range_text(meta)})"
    assert lo is not None and math.isfinite(lo), f"{cls.__name__}.{field.name}: no lower bound ({range_text(meta)})"
    assert lo < hi
    if field.default is not dataclasses.MISSING:
        assert lo <= field.default <= hi, f"{cls.__name__}.{field.name}: default outside {range_text(meta)}"


def _files(tmp_path: Path, scenario: str) -> Path:
    """Copies of config/ (machines, materials, ...) and of one scenario under tmp_path."""
    (tmp_path / "machines").mkdir()
    (tmp_path / "scenarios").mkdir()
    for m in (CONFIG / "machines").glob("*.yaml"):
        (tmp_path / "machines" / m.name).write_text(m.read_text())
    for f in CONFIG.glob("*.yaml"):
        (tmp_path / f.name).write_text(f.read_text())
    data = yaml.safe_load((CONFIG / "scenarios" / f"{scenario}.yaml").read_text())
    if "path" in data.get("process", {}):
        data["process"]["path"] = str(CONFIG / "five_axis" / f"{data['process']['path']}.yaml")
    path = tmp_path / "scenarios" / f"{scenario}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def _set(path: Path, dotted: str, value) -> None:
    data = yaml.safe_load(path.read_text())
    node = data
    parts = dotted.split(".")
    for p in parts[:-1]:
        node = node.setdefault(p, {})
    node[parts[-1]] = value
    path.write_text(yaml.safe_dump(data, sort_keys=False))


#: (scenario, machine file, key, unit of the range): frictions and compensations in the machine files
MACHINE_CASES = [
    ("five_axis_s1", "five_axis.yaml", "axes.x.f_t", "N"),
    ("five_axis_s1", "five_axis.yaml", "axes.x.f_b", "N·m"),
    ("five_axis_s1", "five_axis.yaml", "axes.x.B_c", "m"),
    ("five_axis_s1", "five_axis.yaml", "axes.y.f_t1", "N"),
    ("five_axis_s1", "five_axis.yaml", "axes.z.B_c2", "m"),
    ("five_axis_s1", "five_axis.yaml", "axes.b.f", "N·m"),
    ("five_axis_s1", "five_axis.yaml", "axes.c.B_c", "rad"),
    ("example1", "mc5.yaml", "main_drive.M_C_SH", "N·m"),
    ("example1", "mc5.yaml", "feed_x.F_C_T", "N"),
    ("example1", "mc5.yaml", "feed_x.M_C_S", "N·m"),
    ("lathe_b8", "lathe_b.yaml", "spindle_drive.T_SF", "N·m"),
    ("lathe_b8", "lathe_b.yaml", "spindle_drive.T_SMF", "N·m"),
]


@pytest.mark.parametrize("scenario,machine,key,unit", MACHINE_CASES, ids=[c[2] for c in MACHINE_CASES])
def test_1e300_in_a_machine_file_is_refused(tmp_path, scenario, machine, key, unit):
    path = _files(tmp_path, scenario)
    mfile = tmp_path / "machines" / machine
    _set(mfile, key, 1e300)
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    msg = str(info.value)
    assert info.value.key == key, msg
    assert str(mfile) in msg or f"machines/{machine}" in msg, msg
    assert "1e+300 is outside the allowed range [0, " in msg and f"] {unit}" in msg, msg


@pytest.mark.parametrize("key", ["axes.x.f_t", "axes.x.B_c", "axes.y.B_c1", "axes.b.f", "axes.b.B_c"])
def test_1e300_in_a_five_axis_scenario_is_refused(tmp_path, key):
    path = _files(tmp_path, "five_axis_s1")
    _set(path, key, 1e300)
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    msg = str(info.value)
    assert info.value.key == key and str(path) in msg, msg
    assert "1e+300 is outside the allowed range [0, " in msg, msg


def test_the_bound_itself_is_accepted(tmp_path):
    """The upper bound is a value a file may use (closed range)."""
    from mc_sim_drives.ballscrew_axis import BallscrewAxisParams

    hi = BallscrewAxisParams.__dataclass_fields__["f_t"].metadata["le"]
    path = _files(tmp_path, "five_axis_s1")
    _set(path, "axes.x.f_t", hi)
    assert load_scenario(path).machine.axes["x"].f_t == hi
