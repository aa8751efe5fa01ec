"""Dialects are data: the built-in files, a new dialect from a file, validation."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from mc_sim_core.errors import ConfigError
from mc_sim_nc.dialect import BUILTIN, dialect_path, load_dialect
from mc_sim_nc.errors import ProgramError
from mc_sim_nc.interpreter import NcSetup, interpret


def test_builtin_dialects_load_from_the_installed_package():
    """The YAML files are package data: installed beside the modules (not read from src/)."""
    for name in BUILTIN:
        d = load_dialect(name)
        assert d.name == name and dialect_path(name).is_file()
        assert Path(sys.prefix).resolve() in dialect_path(name).resolve().parents


def test_feed_mode_codes_differ_between_the_lathe_dialects_and_the_mill():
    mill, fanuc, iso = (load_dialect(n) for n in ("fanuc_mill", "fanuc_lathe", "iso_lathe"))
    assert (mill.lookup("G98").group, mill.lookup("G98").meaning) == ("return_mode", "initial")
    assert (fanuc.lookup("G98").meaning, fanuc.lookup("G99").meaning) == ("per_minute", "per_rev")
    assert (iso.lookup("G94").meaning, iso.lookup("G95").meaning) == ("per_minute", "per_rev")
    assert "G94" in fanuc.refused and "G99" in iso.refused
    assert fanuc.diameter_axes == {"X"} and "G18" in fanuc.defaults and "G99" in fanuc.defaults


def test_five_axis_aliases():
    d = load_dialect("fanuc_5axis")
    assert d.lookup("G234").meaning == "tcp" and d.lookup("M128").meaning == "tcp"
    assert d.lookup("G93").meaning == "inverse_time"
    assert load_dialect("fanuc_mill").lookup("G43.4") is None


def test_a_new_dialect_is_a_file(tmp_path):
    """A plotter-like two-axis dialect with P in milliseconds and G12 as its linear move."""
    text = (dialect_path("fanuc_mill").read_text()
            .replace("name: fanuc_mill", "name: tiny_xy")
            .replace("axes: [X, Y, Z]", "axes: [X, Y]").replace("  Z: [-100000, 100000]\n", "")
            .replace("  G1: [motion, linear]", "  G12: [motion, linear]")
            .replace("cycle_clearance: 0.254", "cycle_clearance: 0.254\ndwell_p_scale: 0.001"))
    path = tmp_path / "tiny_xy.yaml"
    path.write_text(text)
    d = load_dialect(path)
    blocks = interpret("G12 X3 Y4 F100\nG4 P1500\n", d, NcSetup())
    assert blocks[0].actions[0].end == (3.0, 4.0)
    assert blocks[1].actions[0].seconds == pytest.approx(1.5)
    with pytest.raises(ProgramError, match="G1 is not supported by dialect tiny_xy"):
        interpret("G1 X1 F10", d, NcSetup())
    with pytest.raises(ProgramError, match="word Z is not accepted"):
        interpret("G12 Z1 F10", d, NcSetup())


@pytest.mark.parametrize("edit, key", [
    (("  G1: [motion, linear]", "  G1: [motion, linaer]"), "codes.G1"),
    (("  G1: [motion, linear]", "  G01: [motion, linear]"), "codes.G01"),
    (("defaults: [G0,", "defaults: [G1, G0,"), "defaults"),
    (("name: fanuc_mill", "name: fanuc_mill\nbogus: 1"), "bogus"),
    (("  M3: [spindle, cw]", "  M3: [motion, rapid]"), "codes.M3"),
    (("aliases: {}", "aliases: {G234: G43.4}"), "aliases.G234"),
    (("  F: [0, 100000]", "  F: [10, 1]"), "word_ranges.F"),
])
def test_bad_dialect_files_name_file_and_key(tmp_path, edit, key):
    path = tmp_path / "bad.yaml"
    path.write_text(dialect_path("fanuc_mill").read_text().replace(*edit))
    with pytest.raises(ConfigError) as err:
        load_dialect(path)
    assert err.value.key == key and str(path) in str(err.value)


def test_unknown_dialect_names_the_builtins():
    with pytest.raises(ConfigError, match="fanuc_mill, fanuc_lathe"):
        load_dialect("no_such_dialect")
