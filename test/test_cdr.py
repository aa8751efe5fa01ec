"""The raw CDR codecs (mc_sim_core.cdr) against rclpy's own serialization: what the nodes
publish as bytes is the standard message, and what they parse is what rclpy wrote."""

from __future__ import annotations

import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Vector3Stamped, WrenchStamped
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

from mc_sim_core.cdr import (JointStateCodec, Status, StampedDoublesCodec, pack_diagnostic_array,
                             parse_diagnostic_array, parse_doubles, parse_joint_state)

T_NS = 12 * 1_000_000_000 + 345_678_901


def test_joint_state_round_trip():
    codec = JointStateCodec(("spindle_motor", "x", "tooth_3"), "frame")
    data = codec.pack(T_NS, [math.nan, 0.25, -1e-4], [1.5, math.nan, 2.0], [3.0, -4.0, 5.5])
    msg = deserialize_message(data, JointState)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id) == (12, 345_678_901, "frame")
    assert list(msg.name) == ["spindle_motor", "x", "tooth_3"]
    assert math.isnan(msg.position[0]) and list(msg.position[1:]) == [0.25, -1e-4]
    assert list(msg.effort) == [3.0, -4.0, 5.5]
    view = parse_joint_state(serialize_message(msg))
    assert view.stamp_ns == T_NS and view.name == ("spindle_motor", "x", "tooth_3")
    assert view.effort == (3.0, -4.0, 5.5) and view.velocity[2] == 2.0


def test_stamped_doubles_round_trip():
    v = deserialize_message(StampedDoublesCodec(3).pack(T_NS, [1.0, -2.5, 3e-9]), Vector3Stamped)
    assert (v.vector.x, v.vector.y, v.vector.z) == (1.0, -2.5, 3e-9)
    w = WrenchStamped()
    w.header.stamp.sec, w.header.stamp.nanosec, w.header.frame_id = 12, 345_678_901, "workpiece"
    w.wrench.force.y, w.wrench.torque.z = 428.9, 10.72
    view = parse_doubles(serialize_message(w), 6)
    assert view.stamp_ns == T_NS and view.values == (0.0, 428.9, 0.0, 0.0, 0.0, 10.72)


def test_diagnostic_array_round_trip():
    statuses = [Status(2, "cutter/tooth_breakage", "tooth 5 broken", "cutting_process",
                       (("t", "1.0"), ("tooth", "5"))),
                Status(0, "cutter/runout", "", "", ())]
    msg = deserialize_message(pack_diagnostic_array(T_NS, statuses, "f"), DiagnosticArray)
    assert msg.header.frame_id == "f" and len(msg.status) == 2
    st = msg.status[0]
    assert (st.level, st.name, st.message, st.hardware_id) == (b"\x02", "cutter/tooth_breakage", "tooth 5 broken",
                                                               "cutting_process")
    assert [(kv.key, kv.value) for kv in st.values] == [("t", "1.0"), ("tooth", "5")]
    ref = DiagnosticArray()
    ref.header.stamp.sec, ref.header.stamp.nanosec = 12, 345_678_901
    ref.status = [DiagnosticStatus(level=b"\x01", name="n", message="m", hardware_id="h",
                                   values=[KeyValue(key="k", value="v")])]
    t, parsed = parse_diagnostic_array(serialize_message(ref))
    assert t == T_NS and parsed == [Status(1, "n", "m", "h", (("k", "v"),))]
