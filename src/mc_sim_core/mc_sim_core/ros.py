"""ROS 2 glue shared by every mc-sim node: parameters from schemas, lockstep participation,
message filling from the topic table, and the Jazzy ``main()`` idiom.

This module imports rclpy; the models never import it.
"""

from __future__ import annotations

import dataclasses
import math
import struct
import sys
from collections import deque
from typing import Any, Callable, Mapping

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy_impl
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.task import Future
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rosgraph_msgs.msg import Clock

from mc_sim_core.cdr import parse_doubles, parse_joint_state
from mc_sim_core.errors import ConfigError, ForeignInputError, McSimError
from mc_sim_core.params import from_mapping, range_text
from mc_sim_core.topics import TOPICS, Topic, TopicEncoder

_RCLError = _rclpy_impl.RCLError  # rclpy raises it for rcl failures, e.g. on a shut-down context

#: QoS of every published topic and /clock (and of the recorder's and diagnosis node's
#: subscriptions): reliable and transient-local, so a reliable subscriber that matches
#: late (discovery takes milliseconds, also in one process) or lags still receives every
#: message. The history holds 10 s of ticks: once a reliable writer's history is full,
#: Fast DDS sends a heartbeat with every message, every reliable reader answers it, and a
#: publish waits for the oldest message's acknowledgement (at 1000 the 4 s lathe run ran
#: at 0.65x instead of 1.1x, README "Coupling in the node graph"); longer runs get slower,
#: not wrong.
LOCKSTEP_QOS = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)
CLOCK_QOS = LOCKSTEP_QOS
#: QoS of the lockstep readers: /clock and the inputs of every participant, and sim_clock's
#: watch on the participants' outputs. Best effort: a reliable reader answers the
#: writer's heartbeats with acknowledgements, which about doubles the context switches per
#: delivered message (``benchmarks/bench_graph.py``, "reliable lockstep readers" row). A
#: lost message cannot go unnoticed: the tick it belongs to never completes, sim_clock
#: sends that tick's /clock again after ``resend_period`` and every participant answers a
#: repeated /clock by publishing its last two ticks' outputs again (:class:`TopicPublisher`
#: keeps them); receivers take the first message per stamp. The writers stay reliable
#: and transient-local, so the recorder and the diagnosis node (reliable readers) lose
#: nothing.
LOCKSTEP_READER_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT,
                                 history=HistoryPolicy.KEEP_LAST, durability=DurabilityPolicy.VOLATILE)
#: values of the ``lockstep_qos`` parameter
READER_QOS = {"best_effort": LOCKSTEP_READER_QOS, "reliable": LOCKSTEP_QOS}
NS = 1_000_000_000
_CLOCK = struct.Struct("<iI")  # rosgraph_msgs/Clock after the 4-byte CDR header: sec, nanosec
TOPIC_BY_NAME: dict[str, Topic] = {tp.name: tp for tp in TOPICS}


def known_topics() -> dict[str, str]:
    """Relative name -> message type of every per-tick topic of every registered machine
    (:mod:`mc_sim_core.machines`; a name two machines share has one type in both)."""
    from mc_sim_core.machines import MACHINES
    from mc_sim_core.topics import machine_topics

    return {tp.name: tp.msgtype for kind in MACHINES for tp in machine_topics(kind)}


def with_sim_time(kwargs: dict[str, Any]) -> list[Parameter]:
    """Pop ``parameter_overrides`` from a node's kwargs, adding ``use_sim_time=True`` unless
    the caller set it: every mc-sim node but sim_clock runs on /clock."""
    overrides = list(kwargs.pop("parameter_overrides", None) or [])
    if not any(p.name == "use_sim_time" for p in overrides):
        overrides.append(Parameter("use_sim_time", Parameter.Type.BOOL, True))
    return overrides


def share_clock(node: Node) -> Callable[[int], None] | None:
    """Drive the node's ROS (sim-time) clock from the node's own ``/clock`` subscription.

    With ``use_sim_time`` rclpy's TimeSource adds a second ``/clock`` subscription to every
    node, doubling the clock deliveries of a lockstep graph (about 15 % of the
    one-process-per-node run time, ``benchmarks/bench_graph.py``). This removes that
    subscription and returns ``feed(t_ns)``, which sets the node's clocks exactly as
    TimeSource's own callback does; the node keeps running on sim time. Returns None (and
    changes nothing) if the node does not use sim time or rclpy's TimeSource differs.
    """
    from rclpy.clock import ClockType
    from rclpy.time import Time

    ts = getattr(node, "_time_source", None)
    if ts is None or not getattr(ts, "ros_time_is_active", False) or getattr(ts, "_clock_sub", None) is None:
        return None
    node.destroy_subscription(ts._clock_sub)
    ts._clock_sub = None

    def feed(t_ns: int) -> None:
        t = Time(nanoseconds=t_ns, clock_type=ClockType.ROS_TIME)
        ts._last_time_set = t
        for clock in ts._associated_clocks:
            clock.set_ros_time_override(t)

    return feed


def pin_use_sim_time(node: Node) -> None:
    """Refuse a run-time change of ``use_sim_time`` (``ros2 param set ... use_sim_time false``)
    with a reason: time belongs to sim_clock, every other node follows its /clock (and
    sim_clock itself runs on wall time); switching would silently change nothing or break
    the lockstep. Setting the current value again is accepted."""
    def check(params: list[Parameter]) -> SetParametersResult:
        for p in params:
            if p.name == "use_sim_time" and node.has_parameter("use_sim_time") and \
                    p.value != node.get_parameter("use_sim_time").value:
                return SetParametersResult(
                    successful=False,
                    reason=f"use_sim_time cannot be changed at run time (it is "
                           f"{str(node.get_parameter('use_sim_time').value).lower()}): time belongs to sim_clock, "
                           "which publishes /clock from wall time and drives every other node's clock")
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(check)


def node_source(node: Node) -> str:
    """Origin string of a node's parameters, for ConfigError messages."""
    return f"node '{node.get_fully_qualified_name()}' parameters"


#: while :func:`node_help` builds a node: (name, default, description) of every declaration
_DECLARED: list[tuple[str, Any, str]] | None = None


def declare(node: Node, name: str, default: Any, description: str, *, read_only: bool = True) -> Any:
    """Declare a parameter with a description (dynamic typing: the value is validated by us)."""
    if _DECLARED is not None:
        _DECLARED.append((name, default, description))
    desc = ParameterDescriptor(description=description, read_only=read_only, dynamic_typing=True)
    return node.declare_parameter(name, default, desc).value


def declare_schema(node: Node, cls: type, prefix: str) -> None:
    """Declare one ROS parameter per field of parameter dataclass ``cls`` as ``<prefix>.<field>``,
    with unit, range and meaning in the description; required fields have no default."""
    for f in dataclasses.fields(cls):
        meta = f.metadata
        if "unit" not in meta:
            continue
        default = None if f.default is dataclasses.MISSING else f.default
        declare(node, f"{prefix}.{f.name}", default,
                f"{meta['doc']} [{meta['unit']}], allowed {range_text(meta)}")


def read_schema(node: Node, cls: type, prefix: str, extra: Mapping[str, Any] | None = None) -> Any:
    """Build ``cls`` from the node's ``<prefix>.*`` parameters, validated by :func:`from_mapping`.

    Raises:
        ConfigError: naming the node and the parameter (``<prefix>.<field>``) and the range.
    """
    values: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        if "unit" not in f.metadata:
            continue
        p = node.get_parameter(f"{prefix}.{f.name}")
        if p.type_ != Parameter.Type.NOT_SET:
            values[f.name] = p.value
    values.update(extra or {})
    return from_mapping(cls, values, node_source(node), prefix)


def number(node: Node, name: str, *, gt: float | None = None, ge: float | None = None,
           le: float | None = None, unit: str = "") -> float:
    """A declared numeric parameter, validated; ConfigError names node and parameter."""
    v = node.get_parameter(name).value
    lo = gt if gt is not None else ge
    rng = f"{'(' if gt is not None else '['}{'-inf' if lo is None else f'{lo:g}'}, {'inf' if le is None else f'{le:g}'}{']' if le is not None else ')'}"
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ConfigError(node_source(node), name, f"expected a number in {rng} {unit}, got {v!r}")
    if (gt is not None and not v > gt) or (ge is not None and not v >= ge) or (le is not None and not v <= le):
        raise ConfigError(node_source(node), name, f"{v!r} is outside the allowed range {rng} {unit}")
    return float(v)


def message_class(msgtype: str) -> type:
    """The rclpy message class of a ROS type name such as ``sensor_msgs/msg/JointState``."""
    import importlib

    pkg, sub, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.{sub}"), name)


def stamp_ns(msg: Any) -> int:
    """Header stamp of ``msg`` in integer nanoseconds."""
    st = msg.header.stamp
    return st.sec * NS + st.nanosec


def raw_stamp_ns(data: bytes) -> int:
    """Header stamp (ns) of a CDR-serialized stamped message (header first, little endian)."""
    sec, nsec = struct.unpack_from("<iI", data, 4)
    return sec * NS + nsec


def set_stamp(msg: Any, t_ns: int) -> None:
    """Set ``msg.header.stamp`` to ``t_ns`` nanoseconds."""
    msg.header.stamp.sec = t_ns // NS
    msg.header.stamp.nanosec = t_ns % NS


class TopicPublisher:
    """Publishes one topic of the table as raw CDR bytes (:class:`~mc_sim_core.topics.TopicEncoder`).

    Keeps the last two messages for :meth:`republish` (a lockstep participant's answer to
    a repeated /clock); a :class:`LockstepParticipant` registers its publishers for that.
    """

    def __init__(self, node: Node, topic: Topic, qos: QoSProfile = LOCKSTEP_QOS) -> None:
        self.topic = topic
        self.encoder = TopicEncoder(topic)
        self.pub = node.create_publisher(message_class(topic.msgtype), topic.name, qos)
        self._publish = self.pub.publish
        self.last: deque[bytes] = deque(maxlen=2)  # the last two messages, oldest first
        self.muted = False  # loss injection (LockstepParticipant's drop_ticks): keep, do not send
        register = getattr(node, "register_output", None)
        if register is not None:
            register(self)

    def publish(self, t_ns: int, values: Mapping[str, float]) -> None:
        """Publish the topic stamped ``t_ns`` with the given signal values (SI units)."""
        data = self.encoder.encode(t_ns, values)
        if not self.muted:
            self._publish(data)
        self.last.append(data)

    def republish(self) -> None:
        """Publish the kept messages again (same bytes, same stamps)."""
        for data in self.last:
            self._publish(data)


def parser_for(msg_type: type) -> Callable[[bytes], Any]:
    """Raw-bytes parser of a lockstep input type (JointState, Vector3Stamped, WrenchStamped)."""
    name = msg_type.__name__
    if name == "JointState":
        return parse_joint_state
    count = {"Vector3Stamped": 3, "WrenchStamped": 6}[name]
    return lambda data: parse_doubles(data, count)


class LockstepParticipant(Node):
    """Base of the nodes that sim_clock advances in lockstep.

    On ``/clock`` tick k (time t_k) the node calls :meth:`tick` with the messages of its
    inputs stamped t_{k-1} (``None`` at tick 0). Inputs may arrive before or after the clock
    message; a tick runs once the clock and every input of the previous tick are there, so
    the result never depends on delivery order. The first valid message per input and
    stamp is used; a message refused by the input's validator is logged, counted in
    :attr:`rejected` and otherwise ignored (it never reaches the model). A second valid
    message for a stamp that differs from the first (a publisher that is not the graph's)
    raises :class:`~mc_sim_core.errors.ForeignInputError` naming the topic's publishers: the
    run stops rather than go on with inputs the bag may not hold. Repeats of a message
    (sim_clock's resent ticks) are the same bytes and are ignored.

    A /clock for a tick it has already received (sim_clock repeats a tick that did not
    complete, see :data:`LOCKSTEP_READER_QOS`) makes the node publish its last two ticks'
    outputs again; it does not tick twice.

    Parameters: ``dt`` (integration step, s), ``comm_step`` (s, a multiple of dt) and
    ``lockstep_qos`` (reliability of the /clock and input subscriptions).
    """

    def __init__(self, name: str, **kwargs: Any) -> None:
        super().__init__(name, parameter_overrides=with_sim_time(kwargs), **kwargs)
        pin_use_sim_time(self)
        declare(self, "dt", 2.0e-5, "integration step of the model [s], allowed (0, 1e-3]")
        declare(self, "comm_step", 1.0e-3, "communication step: one /clock tick [s], a multiple of dt")
        declare(self, "passthrough", False, "benchmark only: skip the model, publish the initial state every tick")
        declare(self, "share_clock", True, "feed the node's sim-time clock from the lockstep /clock subscription "
                "(false: rclpy's TimeSource adds its own, a second delivery per tick)")
        declare(self, "lockstep_qos", "best_effort", "reliability of the /clock and input subscriptions: "
                "best_effort (a lost message is sent again on sim_clock's repeated /clock) or reliable")
        # Tests only (simulated message loss: tick indices whose outputs are not sent the
        # first time; sim_clock's repeated /clock recovers them). Declared only when given,
        # so users never see it and a parameter dump never holds an unset (null) value.
        if "drop_ticks" in self._parameter_overrides:
            declare(self, "drop_ticks", [0], "tests only: tick indices whose outputs are not sent the first time")
        self._feed_clock = share_clock(self) if self.get_parameter("share_clock").value else None
        self.passthrough = bool(self.get_parameter("passthrough").value)
        self.dt = number(self, "dt", gt=0.0, le=1e-3, unit="s")
        self.comm_step = number(self, "comm_step", gt=0.0, le=0.1, unit="s")
        ratio = self.comm_step / self.dt
        if abs(ratio - round(ratio)) > 1e-9 * ratio or round(ratio) < 1:
            raise ConfigError(node_source(self), "comm_step",
                              f"{self.comm_step:g} s must be a whole multiple of dt = {self.dt:g} s")
        self.substeps = int(round(ratio))
        self.comm_ns = int(round(self.comm_step * NS))
        self.reader_qos = reader_qos(self)
        drop = self.get_parameter("drop_ticks").value if self.has_parameter("drop_ticks") else None
        if drop in ("null", "~"):  # a dump of an older version (rcl reads YAML null as a string)
            drop = None
        if drop is not None and (not isinstance(drop, (list, tuple)) or
                                 not all(isinstance(k, int) and not isinstance(k, bool) for k in drop)):
            raise ConfigError(node_source(self), "drop_ticks", f"expected a list of tick indices, got {drop!r}")
        self._drop_ticks = frozenset(drop or ())
        self._outputs: list[TopicPublisher] = []
        self.republished = 0  # repeated /clock ticks answered
        self._inputs: dict[str, dict[int, Any]] = {}
        self._raw: dict[str, dict[int, bytes]] = {}  # bytes of the messages in _inputs and of the last used
        self._validators: dict[str, Callable[[Any], str | None]] = {}
        self._pending: list[int] = []
        self.rejected: dict[str, int] = {}
        self.ticks = 0
        self.create_subscription(Clock, "/clock", self._on_clock, self.reader_qos, raw=True)
        exit_at_end(self)

    def register_output(self, pub: "TopicPublisher") -> None:
        """Keep ``pub`` for answering a repeated /clock (TopicPublisher calls this)."""
        self._outputs.append(pub)

    def add_input(self, topic: str, msg_type: type, validate: Callable[[Any], str | None] | None = None) -> None:
        """Subscribe (raw) to an input; messages reach :meth:`tick` as parsed views
        (:class:`~mc_sim_core.cdr.JointStateView`, :class:`~mc_sim_core.cdr.DoublesView`);
        ``validate(view)`` returns None or the reason to refuse it."""
        self._inputs[topic] = {}
        self._raw[topic] = {}
        self.rejected[topic] = 0
        if validate is not None:
            self._validators[topic] = validate
        parse = parser_for(msg_type)
        self.create_subscription(msg_type, topic, lambda data, t=topic: self._on_input(t, parse(data), data),
                                 self.reader_qos, raw=True)

    def tick(self, t_ns: int, inputs: dict[str, Any] | None) -> None:  # pragma: no cover - abstract
        """Compute and publish the outputs of the tick at ``t_ns``."""
        raise NotImplementedError

    def _on_clock(self, data: bytes) -> None:
        sec, nsec = _CLOCK.unpack_from(data, 4)
        t_ns = sec * NS + nsec
        expected = (self.ticks + len(self._pending)) * self.comm_ns
        if (self.ticks - 1) * self.comm_ns <= t_ns < expected:
            # sim_clock repeats a tick that did not complete: a message of ours may be lost
            self.republished += 1
            for pub in self._outputs:
                pub.republish()
            return
        if t_ns != expected:  # a stale clock of an earlier run: not ours
            self.get_logger().warning(f"ignoring /clock {t_ns * 1e-9:.6f} s (expected {expected * 1e-9:.6f} s)",
                                      throttle_duration_sec=5.0)
            return
        if self._feed_clock is not None:
            self._feed_clock(t_ns)
        self._pending.append(t_ns)
        self._try_ticks()

    def _on_input(self, topic: str, msg: Any, data: bytes) -> None:
        ns = msg.stamp_ns
        buf = self._inputs[topic]
        # An input of tick j is published after /clock j, so it can be at most one tick ahead
        # of the newest clock we know, and not older than the tick we need next: anything
        # else is stale history of an earlier run (transient-local) or foreign, and dropped.
        newest = (self.ticks + len(self._pending)) * self.comm_ns
        if ns > newest or ns < (self.ticks - 1) * self.comm_ns:
            return
        check = self._validators.get(topic)
        reason = check(msg) if check is not None else None
        if reason is not None:
            self.rejected[topic] += 1
            self.get_logger().warning(f"rejected message on '{topic}' stamped {ns * 1e-9:.6f} s: {reason}",
                                      throttle_duration_sec=1.0)
            return
        raw = self._raw[topic]
        if ns in raw:
            if raw[ns] != data:
                raise ForeignInputError(self.get_fully_qualified_name(), self.resolve_topic_name(topic), ns / NS,
                                        [f"{i.node_namespace.rstrip('/')}/{i.node_name}"
                                         for i in self.get_publishers_info_by_topic(self.resolve_topic_name(topic))])
            return  # a repeat (sim_clock's resent tick)
        raw[ns] = bytes(data)
        buf[ns] = msg
        self._try_ticks()

    def _try_ticks(self) -> None:
        while self._pending:
            t_ns = self._pending[0]
            if t_ns == 0:
                inputs = None
            else:
                prev = t_ns - self.comm_ns
                if any(prev not in buf for buf in self._inputs.values()):
                    return
                inputs = {}
                for topic, buf in self._inputs.items():
                    inputs[topic] = buf.pop(prev)
                    for old in [s for s in buf if s < prev]:
                        del buf[old]
                    raw = self._raw[topic]  # kept one tick longer: repeats come for the last two
                    for old in [s for s in raw if s < prev - self.comm_ns]:
                        del raw[old]
            self._pending.pop(0)
            if self.ticks in self._drop_ticks:
                for pub in self._outputs:
                    pub.muted = True
                try:
                    self.tick(t_ns, inputs)
                finally:
                    for pub in self._outputs:
                        pub.muted = False
            else:
                self.tick(t_ns, inputs)
            self.ticks += 1


#: sim_clock's end-of-run topic, relative to the machine namespace (sim_clock's ``~/finished``):
#: rosgraph_msgs/Clock, the time of the last tick; published once, reliable and transient-local
FINISHED_TOPIC = "sim_clock/finished"


def exit_at_end(node: Node, on_finished: Callable[[int], None] | None = None) -> None:
    """Declare ``exit_at_end``; if true, give the node a ``done`` future (:func:`spin_node`
    stops on it, exit code 0) that completes when sim_clock announces the end of the run on
    :data:`FINISHED_TOPIC`: at once, or, with ``on_finished(t_end_ns)``, when that callback
    (or a later one of the node) completes ``node.done``."""
    declare(node, "exit_at_end", True, "exit by itself (code 0) once sim_clock has finished the run (the "
            "recorder after closing the bag); false: keep running, e.g. for interactive use")
    if not node.get_parameter("exit_at_end").value:
        return
    node.done = Future()

    def finished(data: bytes) -> None:
        sec, nsec = _CLOCK.unpack_from(data, 4)
        if node.done.done():
            return
        if on_finished is None:
            node.done.set_result(True)
        else:
            on_finished(sec * NS + nsec)

    node.create_subscription(Clock, FINISHED_TOPIC, finished, LOCKSTEP_QOS, raw=True)


def flush_publishers(node: Node, timeout_s: float = 2.0) -> None:
    """Wait (at most ``timeout_s`` each) until every reliable reader has acknowledged what the
    node's publishers sent, so a process that exits right after publishing loses nothing."""
    from rclpy.duration import Duration

    for pub in list(node.publishers):
        try:
            pub.wait_for_all_acked(Duration(seconds=timeout_s))
        except Exception:  # noqa: BLE001 - a publisher of a context that is gone already
            pass


def reader_qos(node: Node) -> QoSProfile:
    """The node's ``lockstep_qos`` parameter as a QoS profile; ConfigError if unknown."""
    value = node.get_parameter("lockstep_qos").value
    if value not in READER_QOS:
        raise ConfigError(node_source(node), "lockstep_qos", f"{value!r} is not one of {', '.join(READER_QOS)}")
    return READER_QOS[value]


def _exiting() -> None:
    """From here on the process only closes and exits: a late SIGINT or SIGTERM (a second
    Ctrl-C, a supervisor stopping a node that is already exiting by itself at the end of the
    run) must not turn the exit code into a death by signal (-2, no message). Python puts its
    own handlers back to SIG_DFL while it finalizes; SIG_IGN it keeps."""
    import signal

    from rclpy.signals import uninstall_signal_handlers

    uninstall_signal_handlers()  # rclpy's chain first, so no handler of it is left to restore later
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_IGN)


def spin_node(make: Callable[[], Node], args: list[str] | None = None, *, defer_signals: bool = False) -> int:
    """The Jazzy ``main()`` idiom: init, spin an EventsExecutor, clean shutdown.

    ``make()`` builds the node after ``rclpy.init``. A node with a ``done`` future (sim_clock)
    spins until it completes and returns its ``exit_code``; a node with ``close()`` (the bag
    recorder) is closed first and its ``exit_code`` read after that. Returns the process exit
    code: 0 (also for a requested shutdown: Ctrl-C, SIGTERM), 2 for bad parameters (message on
    stderr names node and parameter), 3 for another mc-sim error, or the node's own code.
    ``-h`` or ``--help`` (before ``--ros-args``) prints :func:`node_help` and returns 0.

    ``defer_signals``: SIGINT and SIGTERM only end the spin (within 0.1 s) instead of raising
    KeyboardInterrupt wherever the node happens to be and shutting the context down, so a
    callback is never cut off halfway (the recorder would lose what it had just taken) and
    ``close()`` still has a working context to take what is queued. Once the spin has ended,
    both are ignored: the process is closing anyway and its exit code must stay its own.
    """
    import signal

    from rclpy.experimental import EventsExecutor
    from rclpy.signals import SignalHandlerOptions

    from mc_sim_core.errors import ConfigError
    from mc_sim_core.machines import load_plugins

    argv = sys.argv if args is None else args
    try:
        load_plugins()  # plugin machine kinds ($MC_SIM_PLUGINS, entry points): their topics are valid here
    except ConfigError as exc:
        print(f"{argv[0] if argv else 'node'}: {exc}", file=sys.stderr)
        return 2
    cli = argv[1:argv.index("--ros-args")] if "--ros-args" in argv else argv[1:]
    if "-h" in cli or "--help" in cli:
        print(node_help(make, argv[0] if argv else ""))
        return 0
    stop: list[int] = []
    if defer_signals:
        rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda signum, _frame: stop.append(signum))
    else:
        rclpy.init(args=argv)
    node = None
    code = 0
    try:
        node = make()
        executor = EventsExecutor()
        executor.add_node(node)
        # EventsExecutor's spin() and spin_until_future_complete() without a timeout do not
        # process events here (rclpy 7.1): spin in bounded slices until the node is done
        # (sim_clock) or the context shuts down (Ctrl-C, SIGTERM).
        done = getattr(node, "done", None) or Future()
        while not done.done() and node.context.ok() and not stop:
            executor.spin_until_future_complete(done, timeout_sec=0.1 if defer_signals else 0.5)
        code = int(getattr(node, "exit_code", 0))
        flush_publishers(node)  # the end of a run: the last messages reach the recorder
    except (KeyboardInterrupt, ExternalShutdownException):
        # A requested shutdown: SIGINT (KeyboardInterrupt, or rclpy's handler shutting the
        # context down when the starting shell ignored SIGINT) or SIGTERM. Not a failure.
        code = 0
    except _RCLError:
        # rclpy's signal handler shut the context down while the constructor or a callback
        # was inside an rcl call (creating a subscription while a node loads its kernels,
        # sim_clock's start-up timer counting publishers): "context is invalid". Part of the
        # requested shutdown; any other rcl error is a failure.
        if rclpy.ok():
            raise
        code = 0
    except ConfigError as exc:
        print(f"mc-sim: configuration error: {exc}", file=sys.stderr)
        code = 2
    except McSimError as exc:
        print(f"mc-sim: {exc}", file=sys.stderr)
        code = 3
    finally:
        _exiting()
        if node is not None:
            close = getattr(node, "close", None)
            if close is not None:
                close()  # the recorder: may find the bag incomplete (exit_code)
                code = code or int(getattr(node, "exit_code", 0))
            node.destroy_node()
        rclpy.try_shutdown()
    return code


def help_value(value: Any) -> str:
    if value is None:
        return "required"
    if isinstance(value, bool):
        return f"default {str(value).lower()}"
    return f"default {value!r}"


def node_parameters(make: Callable[..., Node]) -> tuple[str, list[tuple[str, list[tuple[str, Any, str]]]]]:
    """The node's name and its declared parameters, ``[(section label, [(name, default,
    description), ...]), ...]`` (for ``--help`` and the generated parameter tables).

    Generated from the node's own declarations: the node is built (in a private context,
    nothing published) with each parameter set of
    :func:`mc_sim_bringup.graph.help_samples` (one per model: the mc5 and the lathe
    scenario), recording every :func:`declare`; a model's extra parameters get a section of
    their own (label ``""`` for the first). Defaults are the declared ones (``None``: required).
    """
    import importlib

    global _DECLARED
    try:
        samples = importlib.import_module("mc_sim_bringup.graph").help_samples(make)
    except ImportError:  # pragma: no cover - mc_sim_bringup is installed with every node
        samples = [("", {}, None)]
    sections: list[tuple[str, list[tuple[str, Any, str]]]] = []
    seen: dict[str, Any] = {}
    name = ""
    for label, params, cleanup in samples:
        ctx = rclpy.Context()
        rclpy.init(args=[], context=ctx, domain_id=232)  # a domain of its own: nothing is seen
        _DECLARED = []
        node = None
        try:
            node = make(context=ctx, parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
        except (McSimError, KeyError, ValueError, TypeError):
            pass  # every declaration before the failure is recorded
        finally:
            declared, _DECLARED = _DECLARED, None
            if node is not None:
                name = node.get_name()
                node.destroy_node()
            rclpy.try_shutdown(context=ctx)
            if cleanup is not None:
                cleanup()
        new = [d for d in declared if d[0] not in seen or seen[d[0]] != d[1]]
        for d in declared:
            seen.setdefault(d[0], d[1])
        if new:
            sections.append((label, new))
    return name, sections


def node_help(make: Callable[..., Node], prog: str = "") -> str:
    """Usage and parameters (name, default, description) of a node console script, from
    :func:`node_parameters`."""
    import os
    import textwrap

    name, sections = node_parameters(make)
    module = sys.modules.get(getattr(make, "__module__", ""), None)
    doc = (getattr(module, "__doc__", None) or "").strip()
    prog = os.path.basename(prog) or name or "node"
    lines = [f"usage: {prog} [-h] [--ros-args [--params-file FILE] [-p NAME:=VALUE ...] [-r __ns:=/NAMESPACE]]",
             ""]
    if doc:
        lines += [doc, ""]
    lines += ["Parameters (ROS parameters: --ros-args -p name:=value, or a params file; "
              "use_sim_time is fixed, time comes from sim_clock):"]
    for label, decls in sections:
        if label:
            lines += ["", f"  {label}:"]
        for pname, default, desc in decls:
            lines.append(f"  {pname} ({help_value(default)})")
            lines += textwrap.wrap(desc, width=96, initial_indent="      ", subsequent_indent="      ")
    lines += ["", "Exit codes: 0 done or stopped (SIGINT, SIGTERM), 2 bad parameters, 3 other mc-sim errors, "
              "4 participant timeout (sim_clock), 5 incomplete bag (bag_recorder), 1 otherwise."]
    return "\n".join(lines)
