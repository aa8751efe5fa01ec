# Fanuc lathe dialect, G-code system A (the CNC lathe of paper B).  Read by mc_sim_nc.dialect.
# X is programmed in diameter; U and W are incremental X (diameter) and Z.  In system A,
# G90 and G94 are turning and facing cycles (not distance and feed modes) and are refused.
name: fanuc_lathe
description: Fanuc lathe, G-code system A (X in diameter, G98/G99 feed modes)
axes: [X, Z]
rotary_axes: []
diameter_axes: [X]
incremental_axes: {U: X, W: Z}
words: [F, S, T, P, R, I, K]
word_ranges:
  X: [-100000, 100000]
  Z: [-100000, 100000]
  U: [-100000, 100000]
  W: [-100000, 100000]
  I: [-100000, 100000]
  K: [-100000, 100000]
  R: [-100000, 100000]
  F: [0, 100000]
  S: [0, 100000]
  T: [0, 9999]
  P: [0, 100000]
tool_word: tool_offset
codes:
  G0: [motion, rapid]
  G1: [motion, linear]
  G2: [motion, arc_cw]
  G3: [motion, arc_ccw]
  G4: [non_modal, dwell]
  G28: [non_modal, home]
  G50: [non_modal, spindle_clamp]
  G53: [non_modal, machine_coordinates]
  G18: [plane, xz]
  G20: [units, inch]
  G21: [units, mm]
  G40: [cutter_comp, "off"]
  G54: [coordinate_system, work_offset]
  G55: [coordinate_system, work_offset]
  G56: [coordinate_system, work_offset]
  G57: [coordinate_system, work_offset]
  G58: [coordinate_system, work_offset]
  G59: [coordinate_system, work_offset]
  G61: [path_control, exact_stop]
  G64: [path_control, blend]
  G96: [spindle_mode, css]
  G97: [spindle_mode, rpm]
  G98: [feed_mode, per_minute]
  G99: [feed_mode, per_rev]
  M0: [stopping, program_stop]
  M1: [stopping, optional_stop]
  M2: [stopping, end]
  M30: [stopping, end_rewind]
  M3: [spindle, cw]
  M4: [spindle, ccw]
  M5: [spindle, stop]
  M8: [coolant, flood]
  M9: [coolant, "off"]
aliases: {}
refused:
  G17: a lathe works in the XZ plane (G18)
  G19: a lathe works in the XZ plane (G18)
  G41: cutter radius compensation is not supported (tool nose radius compensation; program the tool path, G40)
  G42: cutter radius compensation is not supported (tool nose radius compensation; program the tool path, G40)
  G70: the finishing cycle G70 is not supported (program the passes as G1/G2/G3 blocks)
  G71: the roughing cycle G71 is not supported (program the passes as G1/G2/G3 blocks)
  G72: the facing roughing cycle G72 is not supported
  G76: threading cycles are not supported
  G90: in Fanuc G-code system A, G90 is the turning cycle, which is not supported (X/Z are absolute, U/W incremental)
  G92: in Fanuc G-code system A, G92 is the threading cycle, which is not supported
  G94: in Fanuc G-code system A, G94 is the facing cycle, which is not supported (feed per minute is G98)
  G95: in Fanuc G-code system A, feed per revolution is G99
  G43: "tool offsets on the lathe come with the T word (T0101: tool 1, offset 1)"
defaults: [G0, G18, G21, G40, G54, G61, G97, G99]
cycle_clearance: 0.254
