"""The topic table: one place that says which signal goes to which topic, field and unit.

Both the direct engine's bag writer and (later) the ROS nodes publish exactly these
topics, relative to the machine namespace (``/mc5/...``). Signals are addressed by
``<model>.<state>`` names, e.g. ``spindle.I_A``; see :data:`TOPICS`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np


@dataclass(frozen=True)
class Field:
    """One message field filled from one signal."""

    path: str  # message field, e.g. "vector.x" or "velocity[1]"
    signal: str  # signal name, e.g. "spindle.I_A"; "" for a constant 0 / NaN
    unit: str
    meaning: str


@dataclass(frozen=True)
class Topic:
    """A published/recorded topic (name relative to the machine namespace)."""

    name: str
    msgtype: str  # ROS type name, e.g. "sensor_msgs/msg/JointState"
    frame_id: str
    names: tuple[str, ...]  # JointState joint names (empty for other types)
    fields: tuple[Field, ...]


TOPICS: tuple[Topic, ...] = (
    Topic("nc/setpoints", "sensor_msgs/msg/JointState", "", ("spindle_motor", "x"), (
        Field("position[0]", "", "rad", "NaN (speed-controlled)"),
        Field("position[1]", "nc.x_set", "m", "table x position set point"),
        Field("velocity[0]", "nc.omega_M_set", "rad/s", "main motor speed set point (= i_B i_G x spindle set point)"),
        Field("velocity[1]", "nc.v_set", "m/s", "table x feed velocity set point"),
    )),
    Topic("spindle/joint_states", "sensor_msgs/msg/JointState", "", ("spindle_motor", "spindle"), (
        Field("position[0]", "spindle.phi_M", "rad", "motor angle"),
        Field("position[1]", "spindle.phi_SH", "rad", "spindle angle (tooth 1 at phi)"),
        Field("velocity[0]", "spindle.omega_M", "rad/s", "motor speed"),
        Field("velocity[1]", "spindle.omega_SH", "rad/s", "spindle speed"),
        Field("effort[0]", "spindle.M_M", "N·m", "motor air-gap torque Psi_H I_A"),
        Field("effort[1]", "spindle.M_drive_SH", "N·m", "gearbox torque acting on the spindle, i_G M_G"),
    )),
    Topic("spindle/current", "geometry_msgs/msg/Vector3Stamped", "", (), (
        Field("vector.x", "spindle.I_A", "A", "armature current I_A (measured)"),
        Field("vector.y", "spindle.I_E", "A", "field (exciting) current I_E (measured)"),
        Field("vector.z", "spindle.I_A_set", "A", "armature current set point I_A,s"),
    )),
    Topic("spindle/voltage", "geometry_msgs/msg/Vector3Stamped", "", (), (
        Field("vector.x", "spindle.U_A", "V", "armature voltage U_A (bridge output)"),
        Field("vector.y", "spindle.U_E", "V", "field voltage U_E"),
        Field("vector.z", "spindle.U_A_set", "V", "armature voltage set point U_A,s (before dead time)"),
    )),
    Topic("feed/x/joint_states", "sensor_msgs/msg/JointState", "", ("x_motor", "x"), (
        Field("position[0]", "feed_x.phi_MF", "rad", "feed motor angle"),
        Field("position[1]", "feed_x.x_T", "m", "table travel x_T (cutter relative to workpiece)"),
        Field("velocity[0]", "feed_x.omega_MF", "rad/s", "feed motor speed"),
        Field("velocity[1]", "feed_x.v_T", "m/s", "table feed velocity"),
        Field("effort[0]", "feed_x.M_MF", "N·m", "feed motor torque k_T I_MF"),
        Field("effort[1]", "feed_x.F_S", "N", "ball-screw nut force on the table"),
    )),
    Topic("feed/x/current", "geometry_msgs/msg/Vector3Stamped", "", (), (
        Field("vector.x", "feed_x.I_MF", "A", "feed motor (torque-forming) current I_MF (measured)"),
        Field("vector.y", "feed_x.I_set", "A", "current set point I_s (speed controller output)"),
        Field("vector.z", "", "-", "0 (unused)"),
    )),
    Topic("process/wrench", "geometry_msgs/msg/WrenchStamped", "workpiece", (), (
        Field("wrench.force.x", "process.Fx", "N", "cutting force on the workpiece, x (feed direction)"),
        Field("wrench.force.y", "process.Fy", "N", "cutting force on the workpiece, y"),
        Field("wrench.force.z", "process.Fz", "N", "cutting force on the workpiece, z (passive)"),
        Field("wrench.torque.x", "", "N·m", "0"),
        Field("wrench.torque.y", "", "N·m", "0"),
        Field("wrench.torque.z", "process.M", "N·m", "spindle load torque M = sum r_i F_c,i (opposes rotation)"),
    )),
    Topic("process/load", "geometry_msgs/msg/WrenchStamped", "workpiece", (), (
        Field("wrench.force.x", "process.load_Fx", "N", "F_x applied to the x feed drive over [stamp, stamp + comm_step)"),
        Field("wrench.force.y", "process.load_Fy", "N", "mean F_y over the same interval"),
        Field("wrench.force.z", "process.load_Fz", "N", "mean F_z over the same interval"),
        Field("wrench.torque.x", "", "N·m", "0"),
        Field("wrench.torque.y", "", "N·m", "0"),
        Field("wrench.torque.z", "process.load_M", "N·m", "M applied to the spindle drive over the same interval"),
    )),
)


#: The lathe of paper B: the same topic names and types, filled from its own models
#: (spindle model ``pwm_dc``, process model ``turning``, no feed drive: the cut is given
#: by ``nc/cut``). Spindle drive topics of the PWM DC drive:
PWM_DC_SPINDLE_TOPICS: tuple[Topic, ...] = (
    Topic("spindle/joint_states", "sensor_msgs/msg/JointState", "", ("spindle_motor", "spindle"), (
        Field("position[0]", "spindle.phi_1", "rad", "motor angle phi_1"),
        Field("position[1]", "spindle.phi_S", "rad", "spindle angle phi_S"),
        Field("velocity[0]", "spindle.omega_1", "rad/s", "motor speed"),
        Field("velocity[1]", "spindle.omega_S", "rad/s", "spindle speed"),
        Field("effort[0]", "spindle.T_SG", "N·m", "motor torque K_T I_S"),
        Field("effort[1]", "spindle.T_SD", "N·m", "belt torque on the spindle pulley T_SD"),
    )),
    Topic("spindle/current", "geometry_msgs/msg/Vector3Stamped", "", (), (
        Field("vector.x", "spindle.I_S", "A", "motor (armature) current I_S (measured)"),
        Field("vector.y", "", "A", "0 (no field winding modelled)"),
        Field("vector.z", "", "A", "0 (no current set point: inner current feedback K_N)"),
    )),
    Topic("spindle/voltage", "geometry_msgs/msg/Vector3Stamped", "", (), (
        Field("vector.x", "spindle.V_SM", "V", "PWM amplifier output voltage V_SM"),
        Field("vector.y", "", "V", "0"),
        Field("vector.z", "spindle.u", "V", "speed PI output u (amplifier command before K_N feedback)"),
    )),
)

#: Turning: the depth of cut and feed set points of the NC program (lathe only).
NC_CUT_TOPIC = Topic("nc/cut", "geometry_msgs/msg/Vector3Stamped", "", (), (
    Field("vector.x", "nc.d", "m", "depth of cut set point d (0: tool not engaged)"),
    Field("vector.y", "nc.f", "m/rev", "feed per revolution set point f"),
    Field("vector.z", "", "-", "0 (unused)"),
))

TURNING_PROCESS_TOPICS: tuple[Topic, ...] = tuple(
    Topic(name, "geometry_msgs/msg/WrenchStamped", "tool", (), (
        Field("wrench.force.x", "", "N", "0 (radial force not modelled)"),
        Field("wrench.force.y", f"process.{pre}F_t", "N", what_f),
        Field("wrench.force.z", "", "N", "0 (feed force not modelled)"),
        Field("wrench.torque.x", "", "N·m", "0"),
        Field("wrench.torque.y", "", "N·m", "0"),
        Field("wrench.torque.z", f"process.{pre}T_C", "N·m", what_t),
    ))
    for name, pre, what_f, what_t in (
        ("process/wrench", "", "tangential (cutting) force F_t (regression, eq. (28))",
         "cutting torque on the spindle T_C = r_WP F_t (opposes rotation)"),
        ("process/load", "load_", "F_t applied over [stamp, stamp + comm_step)",
         "T_C applied to the spindle drive over the same interval"),
    )
)

#: The lathe's NC set points: the spindle joint of ``nc/setpoints`` only.
NC_LATHE_TOPIC = Topic("nc/setpoints", "sensor_msgs/msg/JointState", "", ("spindle_motor",), (
    Field("position[0]", "", "rad", "NaN (speed-controlled)"),
    Field("velocity[0]", "nc.omega_M_set", "rad/s", "spindle motor speed set point (= spindle set point / Gamma)"),
))

#: the lathe's per-tick topics (paper B: PWM DC spindle, no feed drive, turning)
LATHE_TOPICS: tuple[Topic, ...] = (NC_LATHE_TOPIC, *PWM_DC_SPINDLE_TOPICS, NC_CUT_TOPIC, *TURNING_PROCESS_TOPICS)


def machine_topics(kind: str) -> tuple[Topic, ...]:
    """The per-tick topics of a registered machine kind (:mod:`mc_sim_core.machines`)."""
    from mc_sim_core.machines import machine_kind

    return tuple(machine_kind(kind).hook("topics"))


def topic_table_markdown(namespace: str, kind: str) -> str:
    """The topic table of a machine kind as Markdown (for the docs)."""
    lines = ["| topic | type | field | signal | unit |", "|---|---|---|---|---|"]
    for tp in machine_topics(kind):
        short = tp.msgtype.replace("/msg/", "/")
        for i, f in enumerate(tp.fields):
            name = f"`/{namespace}/{tp.name}`" if i == 0 else ""
            typ = f"`{short}`" if i == 0 else ""
            lines.append(f"| {name} | {typ} | `{f.path}` | {f.meaning} | {f.unit} |")
    return "\n".join(lines)


#: Signals computed from a model's state, per model kind ("feed" covers feed_x, feed_y, ...):
#: signal -> (state name, parameter factor name).
DERIVED: dict[str, dict[str, tuple[str, str]]] = {
    "spindle": {"M_drive_SH": ("M_G", "i_G")},
    "feed": {"M_MF": ("I_MF", "k_T")},
}


def state_signals(model: str, names: tuple[str, ...], state, params, derived: bool = True) -> dict[str, float]:
    """Signal values ``<model>.<state>`` of one state vector, plus the derived signals of
    that model (scalars; ``params`` is the model's parameter dataclass; ``derived`` False
    for models without them, e.g. the lathe's spindle drive)."""
    values = {f"{model}.{n}": float(state[i]) for i, n in enumerate(names)}
    kind = "feed" if model.startswith("feed_") else model
    for sig, (src, factor) in (DERIVED.get(kind, {}) if derived else {}).items():
        values[f"{model}.{sig}"] = values[f"{model}.{src}"] * float(getattr(params, factor))
    return values


def teeth_topic(z: int) -> Topic:
    """Ground truth per tooth (cutting process, milling): chip thickness and cutting force
    of teeth 1..z at the stamp. Diagnosis never subscribes to it; scoring does."""
    names = tuple(f"tooth_{i}" for i in range(1, z + 1))
    fields = []
    for i in range(z):
        fields.append(Field(f"position[{i}]", f"truth.h_{i + 1}", "m", f"chip thickness h_{i + 1} of tooth {i + 1} "
                            "(ground truth; > 0: tooth engaged)"))
        fields.append(Field(f"effort[{i}]", f"truth.F_c_{i + 1}", "N", f"cutting (tangential) force F_c,{i + 1} "
                            "(ground truth)"))
    return Topic("process/teeth", "sensor_msgs/msg/JointState", "", names, tuple(fields))


#: Ground-truth fault events of the cutting process (published when they happen; run-out
#: per tooth once at t = 0). One DiagnosticStatus per event, see ``mc_sim_process.faults``.
EVENTS_TOPIC = "process/events"
EVENTS_TYPE = "diagnostic_msgs/msg/DiagnosticArray"


def axis_topics(axis: str) -> tuple[Topic, ...]:
    """The feed topics of axis ``axis`` (the table's x-axis entries with the axis renamed)."""
    out = []
    for tp in TOPICS:
        if tp.name.startswith("feed/x/"):
            names = tuple(n.replace("x", axis, 1) if n in ("x_motor", "x") else n for n in tp.names)
            fields = tuple(Field(f.path, f.signal.replace("feed_x.", f"feed_{axis}.") if f.signal else "", f.unit,
                                 f.meaning) for f in tp.fields)
            out.append(Topic(tp.name.replace("feed/x/", f"feed/{axis}/"), tp.msgtype, tp.frame_id, names, fields))
    return tuple(out)


#: topic -> :meth:`TopicEncoder.layout` (topics are frozen: one layout each)
_LAYOUTS: dict[Topic, tuple[bytes, tuple[tuple[int, str], ...]]] = {}


class TopicEncoder:
    """CDR bytes of one topic of the table from named signal values (SI units).

    The one place that knows how signals fill message fields: the nodes publish these
    bytes raw and the direct engine's bag writer stores them, so both carry identical
    messages. Pure Python (:mod:`mc_sim_core.cdr`), no rclpy.
    """

    def __init__(self, topic: Topic) -> None:
        from mc_sim_core.cdr import JointStateCodec, StampedDoublesCodec

        self.topic = topic
        self.joint = topic.msgtype == "sensor_msgs/msg/JointState"
        if self.joint:
            n = len(topic.names)
            self.codec = JointStateCodec(topic.names, topic.frame_id)
            self.arrays = {"position": [float("nan")] * n, "velocity": [float("nan")] * n, "effort": [0.0] * n}
            self.slots = [(self.arrays[f.path.split("[")[0]], int(f.path[:-1].split("[")[1]), f.signal)
                          for f in topic.fields if f.signal]
        else:
            self.values = [0.0] * len(topic.fields)
            self.codec = StampedDoublesCodec(len(topic.fields), topic.frame_id)
            self.slots = [(self.values, i, f.signal) for i, f in enumerate(topic.fields) if f.signal]

    def encode(self, t_ns: int, values: "dict[str, float]") -> bytes:
        """The message stamped ``t_ns`` (ns) with ``values[signal]`` in its fields."""
        for arr, idx, sig in self.slots:
            arr[idx] = values[sig]
        if self.joint:
            a = self.arrays
            return self.codec.pack(t_ns, a["position"], a["velocity"], a["effort"])
        return self.codec.pack(t_ns, self.values)

    def layout(self) -> tuple[bytes, tuple[tuple[int, str], ...]]:
        """The fixed layout of this topic's messages: the CDR bytes of the message stamped 0
        with every signal 0 (constant fields as :meth:`encode` leaves them), and the byte
        offset (from the start of the message) and signal of every float64 field a signal
        fills, in field order (made once per topic and process)."""
        lay = _LAYOUTS.get(self.topic)
        if lay is None:
            lay = _LAYOUTS[self.topic] = self._make_layout()
        return lay

    def _make_layout(self) -> tuple[bytes, tuple[tuple[int, str], ...]]:
        enc = TopicEncoder(self.topic)
        template = enc.encode(0, {sig: 0.0 for _, _, sig in enc.slots})
        if self.joint:
            starts = dict(zip(("position", "velocity", "effort"), self.codec.offsets))
            cols = tuple((starts[f.path.split("[")[0]] + 8 * int(f.path[:-1].split("[")[1]), f.signal)
                         for f in self.topic.fields if f.signal)
        else:
            cols = tuple((self.codec.offset + 8 * i, f.signal) for i, f in enumerate(self.topic.fields) if f.signal)
        return template, cols

    def encode_rows(self, rows: "np.ndarray", t_ns: "np.ndarray", values: "Mapping[str, np.ndarray]") -> None:
        """Many messages at once, bytes equal to :meth:`encode`'s: row ``i`` of ``rows`` (n, L)
        uint8, L = len(template) (a view with contiguous rows is fine) becomes the message
        stamped ``t_ns[i]`` (ns) with ``values[signal][i]`` in its fields."""
        from mc_sim_core.cdr import put_column, put_stamps

        template, cols = self.layout()
        rows[:] = np.frombuffer(template, dtype=np.uint8)
        put_stamps(rows, t_ns)
        for off, sig in cols:
            put_column(rows, off, values[sig])


# --- the five-axis machine of paper C -------------------------------------------------------
#: joints of its NC set points and axes, in kinematic order (x, y, z in m; b, c in rad)
FIVE_AXIS_JOINTS = ("x", "y", "z", "b", "c")


def _unit(axis: str) -> tuple[str, str]:
    """(position unit, rate unit) of a five-axis joint: rotary b, c in rad, linear in m."""
    return ("rad", "rad/s") if axis in ("b", "c") else ("m", "m/s")


def five_axis_nc_topic(joints: tuple[str, ...] = FIVE_AXIS_JOINTS) -> Topic:
    """``nc/setpoints`` of a path-following NC: per joint the IK point of the tick and the
    secant rate to the next one (the linear hold the servo follows over the tick)."""
    fields = []
    for i, a in enumerate(joints):
        u, r = _unit(a)
        what = " (physical right-hand table rotation b; a part program's B word is -b, ISO 841)" if a == "b" else ""
        fields.append(Field(f"position[{i}]", f"nc.{a}_set", u, f"{a} position set point at the tick (IK of the "
                            f"path){what}"))
    for i, a in enumerate(joints):
        u, r = _unit(a)
        fields.append(Field(f"velocity[{i}]", f"nc.{a}_rate", r, f"{a} set-point rate over the tick (secant to the "
                            "next IK point)"))
    return Topic("nc/setpoints", "sensor_msgs/msg/JointState", "", tuple(joints), tuple(fields))


def servo_topic(axis: str) -> Topic:
    """``feed/<axis>/servo``: the position loop of a five-axis axis (at the table)."""
    u, _ = _unit(axis)
    p = f"feed_{axis}"
    return Topic(f"feed/{axis}/servo", "geometry_msgs/msg/Vector3Stamped", "", (), (
        Field("vector.x", f"{p}.following_error", u, "following error: vector.z - actual position at the stamp"),
        Field("vector.y", f"{p}.comp_offset", u, "backlash compensator offset at the table (motor 1 of a twin drive)"),
        Field("vector.z", f"{p}.command", u, "position command q_ref of the last servo step: the linear hold "
              "sampled one servo step dt before the stamp (the set point of the stamp minus dt times the rate)"),
    ))


def ballscrew_axis_topics(axis: str) -> tuple[Topic, ...]:
    """Topics of a 2-DOF ball-screw axis (spec C.5, X): servo, then joint states (watched)."""
    p = f"feed_{axis}"
    return (servo_topic(axis), Topic(f"feed/{axis}/joint_states", "sensor_msgs/msg/JointState", "",
                                     (f"{axis}_motor", axis), (
        Field("position[0]", f"{p}.theta_m", "rad", "motor (and screw) angle"),
        Field("position[1]", f"{p}.position", "m", "table position (forward-kinematics input)"),
        Field("velocity[0]", f"{p}.omega_m", "rad/s", "motor speed"),
        Field("velocity[1]", f"{p}.velocity", "m/s", "table velocity"),
        Field("effort[0]", f"{p}.tau", "N·m", "motor torque (ideal current loop)"),
        Field("effort[1]", f"{p}.F_a", "N", "screw-nut axial force on the table"),
    )))


def twin_drive_axis_topics(axis: str) -> tuple[Topic, ...]:
    """Topics of a 4-DOF twin-drive axis (spec C.5, Y and Z): servo, then joint states."""
    p = f"feed_{axis}"
    return (servo_topic(axis), Topic(f"feed/{axis}/joint_states", "sensor_msgs/msg/JointState", "",
                                     (f"{axis}_motor1", f"{axis}_motor2", axis, f"{axis}_yaw"), (
        Field("position[0]", f"{p}.theta_m1", "rad", "motor 1 angle"),
        Field("position[1]", f"{p}.theta_m2", "rad", "motor 2 angle"),
        Field("position[2]", f"{p}.position", "m", "position of the driven part's centre (forward-kinematics input)"),
        Field("position[3]", f"{p}.yaw", "rad", "yaw of the driven part"),
        Field("velocity[0]", f"{p}.omega_m1", "rad/s", "motor 1 speed"),
        Field("velocity[1]", f"{p}.omega_m2", "rad/s", "motor 2 speed"),
        Field("velocity[2]", f"{p}.velocity", "m/s", "velocity of the driven part"),
        Field("velocity[3]", f"{p}.yaw_rate", "rad/s", "yaw rate"),
        Field("effort[0]", f"{p}.tau_1", "N·m", "motor 1 torque"),
        Field("effort[1]", f"{p}.tau_2", "N·m", "motor 2 torque"),
        Field("effort[2]", f"{p}.F_a1", "N", "screw 1 axial force on the driven part"),
        Field("effort[3]", f"{p}.F_a2", "N", "screw 2 axial force on the driven part"),
    )))


def direct_drive_axis_topics(axis: str) -> tuple[Topic, ...]:
    """Topics of a 1-DOF direct-drive rotary axis (spec C.5, B and C): servo, then joint states."""
    p = f"feed_{axis}"
    return (servo_topic(axis), Topic(f"feed/{axis}/joint_states", "sensor_msgs/msg/JointState", "", (axis,), (
        Field("position[0]", f"{p}.position", "rad", "table angle (encoder; forward-kinematics input)"),
        Field("velocity[0]", f"{p}.velocity", "rad/s", "table speed"),
        Field("effort[0]", f"{p}.tau", "N·m", "motor torque (ideal current loop)"),
    )))


#: ground truth of the five-axis machine, from the forward kinematics of the actual axis
#: positions at the stamp (frame ``workpiece`` = W); diagnosis never subscribes to it
FIVE_AXIS_TRUTH_TOPICS: tuple[Topic, ...] = (
    Topic("truth/tcp", "geometry_msgs/msg/PointStamped", "workpiece", (), (
        Field("point.x", "truth.tcp_x", "m", "TCP in W, x (ground truth, forward kinematics)"),
        Field("point.y", "truth.tcp_y", "m", "TCP in W, y"),
        Field("point.z", "truth.tcp_z", "m", "TCP in W, z (0 in the cone's bottom plane)"),
    )),
    Topic("truth/tool_axis", "geometry_msgs/msg/Vector3Stamped", "workpiece", (), (
        Field("vector.x", "truth.tool_x", "-", "unit tool axis in W, x"),
        Field("vector.y", "truth.tool_y", "-", "unit tool axis in W, y"),
        Field("vector.z", "truth.tool_z", "-", "unit tool axis in W, z"),
    )),
    Topic("truth/ball_bar", "geometry_msgs/msg/Vector3Stamped", "workpiece", (), (
        Field("vector.x", "truth.L", "m", "ball-bar length L = |P_W| (table ball at the W origin)"),
        Field("vector.y", "truth.dL", "m", "ball-bar deviation dL = L - R_TCP"),
        Field("vector.z", "truth.d_n", "m", "TCP deviation along the surface normal e_n"),
    )),
)

#: the five-axis machine's per-tick topics (X ball screw, Y and Z twin drives, B and C direct
#: drives, then the ground truth)
FIVE_AXIS_TOPICS: tuple[Topic, ...] = (
    five_axis_nc_topic(), *ballscrew_axis_topics("x"), *twin_drive_axis_topics("y"), *twin_drive_axis_topics("z"),
    *direct_drive_axis_topics("b"), *direct_drive_axis_topics("c"), *FIVE_AXIS_TRUTH_TOPICS,
)
