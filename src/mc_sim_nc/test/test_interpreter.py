"""Interpreter: canonical moves in machine coordinates per dialect, modes, cycles, refusals."""

from __future__ import annotations

import dataclasses
import math

import pytest

from mc_sim_nc.canonical import Dwell, End, Event, Motion, Spindle, Stop, ToolChange
from mc_sim_nc.errors import ProgramError
from mc_sim_nc.interpreter import NcSetup, interpret, interpret_file


def run(machines, name, text, **setup):
    m = machines[name]
    s = m.setup if not setup else NcSetup(**{**m.setup.__dict__, **setup})
    return interpret(text, m.dialect, s, source="t.nc")


def moves(blocks):
    return [a for b in blocks for a in b.actions if isinstance(a, Motion)]


def test_mill_offsets_tool_length_and_modes(machines):
    blocks = run(machines, "fanuc_mill", "G55 T1 M6\nG43 H1 G0 X10 Y20 Z5\nG91 G1 X5 F100\nG90 G20 G1 X1\n"
                                        "G49 G21 G53 G0 Z300\n")
    m = moves(blocks)
    assert m[0].end == (110.0, 70.0, 5 - 10 + 120.0)        # G55 offset + tool length H1
    assert m[1].end == (115.0, 70.0, 115.0)                  # G91: 5 mm along X
    assert m[2].end == pytest.approx((100 + 25.4, 70.0, 115.0))
    assert m[2].feed == pytest.approx(100 * 25.4)            # F in inch/min -> mm/min
    assert m[3].end == (125.4, 70.0, 300.0)                  # G53: machine coordinates
    assert isinstance(blocks[0].actions[0], ToolChange) and blocks[0].actions[0].tool == 1


def test_order_of_execution_within_a_block(machines):
    """F, S, M6, spindle, coolant and dwell come before the motion; the stop after it."""
    (block,) = run(machines, "fanuc_mill", "G1 X10 F200 S500 M3 T1 M6 M8\n")[-1:]
    kinds = [type(a) for a in block.actions]
    assert kinds == [ToolChange, Spindle, Event, Motion]
    (block,) = run(machines, "fanuc_mill", "G1 X10 F200 M0\n", program_stop="pause")
    assert [type(a) for a in block.actions] == [Motion, Stop] and block.actions[1].pause
    (block,) = run(machines, "fanuc_mill", "M1\n", optional_stop="ignore")
    assert block.actions == (Stop("optional_stop", False),)


def test_program_end_stops_interpreting(machines):
    blocks = run(machines, "fanuc_mill", "G0 X1\nM30\nG0 X2\n")
    assert [b.line for b in blocks] == [1, 2] and blocks[-1].actions == (End("M30"),)


def test_block_numbers_and_text_are_kept(machines):
    blocks = run(machines, "fanuc_mill", "%\nO1\nN10 G0 X1 (a)\n/N20 G0 X2\nN30 G0 X3\n")
    assert [(b.line, b.n, b.text) for b in blocks] == [(2, None, "O1"), (3, 10, "N10 G0 X1 (a)"),
                                                       (5, 30, "N30 G0 X3")]
    blocks = run(machines, "fanuc_mill", "N10 G0 X1\n/N20 G0 X2\n", block_delete=False)
    assert moves(blocks)[-1].end[0] == 2.0


@pytest.mark.parametrize("plane, text, center, sweep", [
    ("xy", "G17 G0 X10 Y0\nG3 X0 Y10 I-10 J0 F100", (0.0, 0.0), math.pi / 2),
    ("xy", "G17 G0 X10 Y0\nG2 X0 Y10 R10 F100", (10.0, 10.0), -math.pi / 2),
    ("xy", "G17 G0 X10 Y0\nG2 X0 Y10 R-10 F100", (0.0, 0.0), -3 * math.pi / 2),
    # G18 works in (Z, X): from angle 90 deg (z 0, x 10) counter-clockwise to 0 deg (z 10, x 0)
    ("xz", "G18 G0 X10 Z0\nG3 X0 Z10 I-10 K0 F100", (0.0, 0.0), 3 * math.pi / 2),
    ("yz", "G19 G0 Y10 Z0\nG3 Y0 Z10 J-10 K0 F100", (0.0, 0.0), math.pi / 2),
    ("xy", "G17 G0 X10 Y0\nG3 X10 Y0 I-10 J0 Z-5 F100", (0.0, 0.0), 2 * math.pi),  # full helix turn
])
def test_arcs_in_each_plane(machines, plane, text, center, sweep):
    m = moves(run(machines, "fanuc_mill", text))[-1]
    assert m.kind == "arc" and m.arc.center == pytest.approx(center, abs=1e-12)
    assert m.arc.sweep == pytest.approx(sweep) and m.arc.radius == pytest.approx(10.0)


def test_lathe_diameter_incremental_uw_and_tool_offsets(machines):
    blocks = run(machines, "fanuc_lathe", "T0202\nG0 X50 Z10\nG1 U-10 W-5 F0.2\nG2 X50 Z0 R5\nT0200\nG0 X50\n")
    m = moves(blocks)
    assert m[0].end == (25.0 + 1.5, 10.0 - 3.0)               # radius, plus offset 02
    assert m[1].end == (21.5, 2.0)                            # U in diameter: -10 -> radius -5
    assert m[1].feed_mode == "per_rev" and m[1].feed == 0.2   # G99 is the default of system A
    assert m[2].arc.axes == (1, 0)                            # G18: (Z, X)
    assert m[2].end == (26.5, -3.0) and m[2].arc.radius == pytest.approx(5.0)   # R is a radius, X a diameter
    assert m[3].end == (25.0, -3.0)                           # offset 00: none
    assert blocks[0].actions[0] == ToolChange(2, 2)
    assert blocks[4].actions[0] == ToolChange(2, 0)


def test_lathe_feed_modes_per_dialect(machines):
    assert moves(run(machines, "fanuc_lathe", "G98 G1 X10 F100"))[0].feed_mode == "per_minute"
    assert moves(run(machines, "iso_lathe", "G94 G1 X10 F100"))[0].feed_mode == "per_minute"
    assert moves(run(machines, "iso_lathe", "G1 X10 F0.1"))[0].feed_mode == "per_rev"
    with pytest.raises(ProgramError, match="G94: in Fanuc G-code system A, G94 is the facing cycle"):
        run(machines, "fanuc_lathe", "G94 G1 X10 F100")
    with pytest.raises(ProgramError, match="feed per revolution is G95 in the ISO dialect"):
        run(machines, "iso_lathe", "G99")


def test_css_spindle_and_clamp(machines):
    blocks = run(machines, "fanuc_lathe", "T0202\nG50 S2500\nG96 S200 M3\nG97 S800\n")
    css = blocks[2].actions[0]
    assert css == Spindle(1, 0.0, 200.0, 2500.0, 0, 1.5)      # X axis, centre = tool offset X
    assert blocks[3].actions[0] == Spindle(1, 800.0, None, 2500.0)


def test_css_follows_a_new_tool_offset(machines):
    blocks = run(machines, "fanuc_lathe", "G96 S200 M3\nT0202\n")
    assert [a for a in blocks[1].actions if isinstance(a, Spindle)] == [Spindle(1, 0.0, 200.0, 4000.0, 0, 1.5)]


def test_five_axis_tcp_inverse_time_and_aliases(machines):
    blocks = run(machines, "fanuc_5axis", "T1 M6\nM128\nG1 X10 B30 C90 F500\nG93 G1 X20 F2\nG94\nG49\n"
                                           "G234 H1\nG43.4 H1\n")
    m = moves(blocks)
    assert m[0].tcp and m[0].end == (10.0, 0.0, 0.0, 30.0, 90.0) and m[0].tool_length == 100.0
    assert m[1].feed_mode == "inverse_time" and m[1].feed == 2.0
    with pytest.raises(ProgramError, match="arcs are not accepted while tool-centre-point"):
        run(machines, "fanuc_5axis", "T1 M6\nG43.4 H1\nG2 X10 Y0 I5 F100")
    with pytest.raises(ProgramError, match=r"line 2, column 1: inverse-time feed \(G93\) needs an F word"):
        run(machines, "fanuc_5axis", "G93 G1 X1 F2\nX3\n")


def test_tcp_positions_are_the_tool_tip_in_the_work_frame(machines):
    """G43.4: the work offset applies, the tool length does not (it is Motion.tool_length,
    for the kinematics); G43 adds it to Z as before."""
    m = machines["fanuc_5axis"]
    setup = dataclasses.replace(m.setup, work_offsets={"G54": {"X": 1.0, "Y": 2.0, "Z": 3.0}})
    blocks = interpret("T1 M6\nG43.4 H1\nG1 X10 Y20 Z30 B5 C6 F500\nG49\nG43 H1\nG1 Z30\n", m.dialect, setup)
    tcp, plain = moves(blocks)
    assert tcp.tcp and tcp.end == (11.0, 22.0, 33.0, 5.0, 6.0) and tcp.tool_length == 100.0
    assert not plain.tcp and plain.end[2] == 133.0


def test_rotary_only_feed_is_in_degrees_per_minute(machines):
    (m,) = moves(run(machines, "fanuc_5axis", "G20 G1 C90 F3600"))
    assert m.feed == 3600.0                                    # no inch conversion for rotary axes


def test_g28_goes_home_through_the_intermediate_point(machines):
    m = moves(run(machines, "fanuc_mill", "G0 X10 Y10 Z10\nG91 G28 Z5\n", home={"Z": 400.0}))
    assert m[1].end == (10.0, 10.0, 15.0) and m[2].end == (10.0, 10.0, 400.0)


def test_g83_pecks_and_retracts(machines):
    """Peck Q = 4 from R = 2 to Z = -10: feed to -2, -6, -10; out to R after each peck; back
    down to 0.254 mm above the depth reached; G98 out to the initial Z (20)."""
    blocks = run(machines, "fanuc_mill", "G0 X0 Y0 Z20\nG98 G83 X5 Y6 Z-10 R2 Q4 F60\n")
    m = moves(blocks)[1:]
    z = [round(x.end[2], 6) for x in m]
    assert z == [20.0, 2.0, -2.0, 2.0, -1.746, -6.0, 2.0, -5.746, -10.0, 20.0]
    kinds = [x.kind for x in m]
    assert kinds == ["rapid", "rapid", "linear", "rapid", "rapid", "linear", "rapid", "rapid", "linear", "rapid"]
    assert m[0].end[:2] == (5.0, 6.0) and all(x.end[:2] == (5.0, 6.0) for x in m)
    assert all(x.feed == 60.0 for x in m if x.kind == "linear")


def test_g73_g81_g82_and_g99(machines):
    m = moves(run(machines, "fanuc_mill", "G0 Z20\nG99 G73 X0 Y0 Z-5 R1 Q2 F60\n"))[1:]
    assert [round(x.end[2], 6) for x in m] == [1.0, -1.0, -0.746, -3.0, -2.746, -5.0, 1.0]
    blocks = run(machines, "fanuc_mill", "G0 Z20\nG98 G82 X0 Y0 Z-5 R1 P0.5 F60\nX10\nG80\n")
    acts = blocks[1].actions
    assert [type(a) for a in acts] == [Motion, Motion, Dwell, Motion] and acts[2].seconds == 0.5
    assert acts[-1].end[2] == 20.0
    second = moves(blocks[2:3])
    assert second[0].end == (10.0, 0.0, 20.0) and second[-1].end[2] == 20.0   # sticky R, Z, P
    m = moves(run(machines, "fanuc_mill", "G0 Z20\nG91 G81 X5 Z-6 R-18 L3 F60\n"))[1:]
    holes = sorted({x.end[0] for x in m})
    assert holes == [5.0, 10.0, 15.0] and min(x.end[2] for x in m) == -4.0
    m = moves(run(machines, "fanuc_mill", "G0 Z20\nG91 G99 G81 X5 Z-6 R-18 L3 F60\n"))[1:]
    xy_moves = [x.end[2] for x in m if x.end[0] != x.start[0]]
    assert xy_moves == [20.0, 2.0, 2.0] and min(x.end[2] for x in m) == -4.0   # every hole from R = 2


@pytest.mark.parametrize("name, text, line, column, phrase", [
    ("fanuc_mill", "G0 X0\nG1 X10\n", 2, 1, "G1 without a feed"),
    ("fanuc_mill", "G0 X0\nG1 X10 F0\n", 2, 1, "G1 with F0: the feed must be > 0"),
    ("fanuc_mill", "G1 X1 F10\nG41 D1\n", 2, 1, "cutter radius compensation is not supported"),
    ("fanuc_mill", "G0 X1\n  G12 X1\n", 2, 3, "G12 is not supported by dialect fanuc_mill"),
    ("fanuc_mill", "G1 X10 F100\nG2 X0 Y10 I-5 J0\n", 2, 1, "end point is off its circle"),
    ("fanuc_mill", "G1 X10 F100\nG2 X30 Y0 R5\n", 2, 11, "smaller than half the chord"),
    ("fanuc_mill", "N7 G0 X700\n", 1, 1, "block 'N7 G0 X700' reaches X = 700.0000 mm (machine), beyond the travel [-200, 600]"),
    ("fanuc_mill", "G0 X10 Y10\nG2 X10 Y10 I0 J380 F100\n", 2, 1, "Y = 770.0000 mm"),
    ("fanuc_mill", "S5000 M3\n", 1, 1, "above the machine's n_max = 3000 rpm"),
    ("fanuc_mill", "G1 X1 F-5\n", 1, 7, "out of range: allowed 0 to 100000"),
    ("fanuc_mill", "G0 G1 X1\n", 1, 4, "both in modal group 'motion'"),
    ("fanuc_mill", "G0 X1 X2\n", 1, 7, "a second X word"),
    ("fanuc_mill", "G0 U1\n", 1, 4, "word U is not accepted"),
    ("fanuc_mill", "G0 Y1 X123456\n", 1, 7, "X123456 is out of range: allowed -100000 to 100000"),
    ("fanuc_mill", "G80 X1\n", 1, 5, "G80 is in force"),
    ("fanuc_mill", "G4\n", 1, 1, "needs a P word"),
    ("fanuc_mill", "G43 H7\n", 1, 5, "tool offset 7 is not in the tool table"),
    ("fanuc_mill", "G83 X1 Y1 Z-5 R1 F10\n", 1, 1, "needs a Q word"),
    ("fanuc_mill", "G81 X1 Y1 Z-5 F10\n", 1, 1, "needs an R word"),
    ("fanuc_mill", "G18 G81 X1 Z-5 R1 F10\n", 1, 5, "XY plane (G17) only"),
    ("fanuc_mill", "G91 G53 G0 X1\n", 1, 5, "G53 works with G0 or G1"),
    ("fanuc_lathe", "G0 Y5\n", 1, 4, "word Y is not accepted by dialect fanuc_lathe"),
    ("fanuc_lathe", "G71 U1 R1\n", 1, 1, "the roughing cycle G71 is not supported"),
    ("fanuc_lathe", "G17\n", 1, 1, "a lathe works in the XZ plane"),
    ("fanuc_lathe", "G50\n", 1, 1, "G50 needs an S word"),
    ("fanuc_lathe", "G50 S2000 X100\n", 1, 11, "G50 with axis words (coordinate system setting) is not supported"),
    ("fanuc_lathe", "T0109\n", 1, 1, "tool offset 9 is not in the tool table"),
    ("fanuc_lathe", "G0 X10 U2\n", 1, 8, "U and X both move axis X"),
    ("fanuc_5axis", "G0 B120\n", 1, 1, "B = 120.0000 deg (machine), beyond the travel"),
])
def test_bad_programs_name_line_and_column(machines, name, text, line, column, phrase):
    with pytest.raises(ProgramError) as err:
        run(machines, name, text)
    assert (err.value.line, err.value.column) == (line, column), str(err.value)
    assert phrase in str(err.value) and str(err.value).startswith(f"t.nc: line {line}, column {column}:")


def test_junk_and_binary_files_give_a_clear_error(tmp_path, machines):
    m = machines["fanuc_mill"]
    junk = tmp_path / "junk.nc"
    junk.write_bytes(b"%$&!" * (512 * 1024))                     # 2 MB of junk
    with pytest.raises(ProgramError, match=r"junk.nc: line 1, column 2: unexpected character '\$'"):
        interpret_file(junk, m.dialect, m.setup)
    binary = tmp_path / "bin.nc"
    binary.write_bytes(bytes(range(256)) * 8192)
    with pytest.raises(ProgramError, match="not a text file"):
        interpret_file(binary, m.dialect, m.setup)


def test_example_programs_interpret(machines, programs):
    for file, name in (("mc5_slot_drill.nc", "fanuc_mill"), ("lathe_face_turn.nc", "fanuc_lathe")):
        m = machines[name]
        blocks = interpret_file(programs / file, m.dialect, m.setup)
        assert isinstance(blocks[-1].actions[-1], End)
        assert all(b.line > 0 and b.column > 0 for b in blocks)
