# Fanuc/ISO dialect of the table-tilting five-axis machine (paper C).  Read by mc_sim_nc.dialect.
# codes: code -> [modal group, meaning]; the interpreter implements the meanings.
name: fanuc_5axis
description: Fanuc/ISO five-axis milling, table-tilting XYZBC (B tilt, C rotary table)
axes: [X, Y, Z, B, C]
rotary_axes: [B, C]
diameter_axes: []
incremental_axes: {}
words: [F, S, T, H, D, P, Q, R, I, J, K, L]
word_ranges:
  X: [-100000, 100000]
  Y: [-100000, 100000]
  Z: [-100000, 100000]
  B: [-100000, 100000]
  C: [-100000, 100000]
  I: [-100000, 100000]
  J: [-100000, 100000]
  K: [-100000, 100000]
  R: [-100000, 100000]
  F: [0, 100000]
  S: [0, 100000]
  T: [0, 99]
  H: [0, 99]
  D: [0, 99]
  P: [0, 100000]
  Q: [0, 10000]
  L: [1, 1000]
tool_word: select
codes:
  G0: [motion, rapid]
  G1: [motion, linear]
  G2: [motion, arc_cw]
  G3: [motion, arc_ccw]
  G73: [motion, cycle_chip_break]
  G80: [motion, cycle_cancel]
  G81: [motion, cycle_drill]
  G82: [motion, cycle_drill_dwell]
  G83: [motion, cycle_peck]
  G4: [non_modal, dwell]
  G28: [non_modal, home]
  G53: [non_modal, machine_coordinates]
  G17: [plane, xy]
  G18: [plane, xz]
  G19: [plane, yz]
  G20: [units, inch]
  G21: [units, mm]
  G40: [cutter_comp, "off"]
  G43: [tool_length, "on"]
  G43.4: [tool_length, tcp]
  G93: [feed_mode, inverse_time]
  G49: [tool_length, "off"]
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
  G98: [return_mode, initial]
  G99: [return_mode, r_plane]
  M0: [stopping, program_stop]
  M1: [stopping, optional_stop]
  M2: [stopping, end]
  M30: [stopping, end_rewind]
  M3: [spindle, cw]
  M4: [spindle, ccw]
  M5: [spindle, stop]
  M6: [tool_change, change]
  M7: [coolant, mist]
  M8: [coolant, flood]
  M9: [coolant, "off"]
aliases:
  G234: G43.4
  M128: G43.4
  M129: G49
refused:
  G41: cutter radius compensation is not supported (program the tool centre path, G40)
  G42: cutter radius compensation is not supported (program the tool centre path, G40)
  G96: constant surface speed is a lathe function
defaults: [G0, G17, G21, G40, G49, G54, G61, G90, G94, G98]
cycle_clearance: 0.254
