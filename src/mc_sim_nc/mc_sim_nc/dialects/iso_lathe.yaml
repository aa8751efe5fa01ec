# ISO 6983 lathe dialect (Fanuc system B-like): X in diameter, G90/G91 distance modes,
# G94/G95 feed per minute / per revolution.  Read by mc_sim_nc.dialect.
name: iso_lathe
description: ISO lathe (X in diameter, G90/G91, G94/G95 feed modes)
axes: [X, Z]
rotary_axes: []
diameter_axes: [X]
incremental_axes: {}
words: [F, S, T, P, R, I, K]
word_ranges:
  X: [-100000, 100000]
  Z: [-100000, 100000]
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
  G90: [distance, absolute]
  G91: [distance, incremental]
  G94: [feed_mode, per_minute]
  G95: [feed_mode, per_rev]
  G96: [spindle_mode, css]
  G97: [spindle_mode, rpm]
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
  G76: threading cycles are not supported
  G92: coordinate system setting with G92 is not supported (use G54-G59)
  G98: feed per minute is G94 in the ISO dialect
  G99: feed per revolution is G95 in the ISO dialect
  G43: "tool offsets on the lathe come with the T word (T0101: tool 1, offset 1)"
defaults: [G0, G18, G21, G40, G54, G61, G90, G95, G97]
cycle_clearance: 0.254
