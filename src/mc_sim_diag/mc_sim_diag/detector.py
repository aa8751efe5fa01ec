"""The detector interface: what every fault detector of mc-sim looks like to the
``tool_diagnosis`` node and to ``mc-sim score``.

Pure Python / numpy, no rclpy. A detector is a **streaming object** fed the measured samples a
real controller has, one sample at a time (:meth:`Detector.update`) or in blocks
(:meth:`Detector.update_block`, the same result), keyed by the channel names of
:data:`CHANNELS` (SI units). It reports

* a :class:`DetectorStatus` (``level`` OK / WARN / ERROR, a message, key-values) after every
  sample (:attr:`Detector.status`);
* its **decision score** of the last sample (:attr:`Detector.score`, dimensionless): the
  statistic it compares with its threshold, normalised so that the detector alarms when
  ``score >= 1``; NaN when the sample completed no decision (e.g. inside a tooth sector or
  while suspended). ``mc-sim score`` sweeps the alarm rule ``score >= lambda`` over this
  trace for the ROC curve in one pass (exact where the detector's state does not depend on
  its own alarms, see docs/diagnosis.md);
* its alarms so far as :class:`Alarm` (time, score, suspected tooth or insert, deciding
  channel; :meth:`Detector.alarms`).

A detector **class** also says how it is built (:class:`DetectorClass`): its settings
(``params_class``, a frozen dataclass of :func:`mc_sim_core.params.param` fields, validated
with ConfigError; declared by the node as ROS parameters ``detector.<field>``), the YAML
section it reads from a config file (``config_section``), the machine data it needs
(``machine_data``, a subset of ``("z", "gear_ratio")``) and ``create(params, machine)``.

Classes are named ``module:Class`` (module importable, e.g. on ``PYTHONPATH``) or
``path/to/file.py:Class`` (loaded from that file), or by a built-in name (:data:`BUILTIN`).
:func:`load_detector_class` checks the class against the interface and raises ConfigError
naming the parameter and what is wrong.
"""

from __future__ import annotations

import dataclasses
import importlib
import importlib.util
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Protocol, Sequence, runtime_checkable

import numpy as np

from mc_sim_core.errors import ConfigError

OK, WARN, ERROR = "OK", "WARN", "ERROR"
LEVELS = (OK, WARN, ERROR)


@dataclass(frozen=True)
class Channel:
    """One measured signal a detector may ask for.

    Attributes:
        name: signal name (``<model>.<state>``, as in the topic table and the bags).
        unit: SI unit of the samples.
        topic: topic it comes from, relative to the machine namespace.
        path: message field, e.g. ``vector.x`` or ``velocity[1]``.
        meaning: what it is.
    """

    name: str
    unit: str
    topic: str
    path: str
    meaning: str


#: Every channel a detector can be fed (what a real control knows: currents, encoder, linear
#: scale, NC set points; never forces or ground truth). The node subscribes to the topics of
#: the channels a detector names in ``requires`` and ``optional``.
CHANNELS: dict[str, Channel] = {c.name: c for c in (
    # milling machine (MC5)
    Channel("spindle.I_A", "A", "spindle/current", "vector.x", "main (spindle) drive armature current, measured"),
    Channel("spindle.I_E", "A", "spindle/current", "vector.y", "main drive field current, measured"),
    Channel("feed_x.I_MF", "A", "feed/x/current", "vector.x", "x feed motor current, measured"),
    Channel("spindle.phi_SH", "rad", "spindle/joint_states", "position[1]",
            "spindle angle from the encoder, cumulative (tooth 1 at phi)"),
    Channel("spindle.omega_SH", "rad/s", "spindle/joint_states", "velocity[1]", "spindle speed from the encoder"),
    Channel("feed_x.x_T", "m", "feed/x/joint_states", "position[1]", "table position from the linear scale"),
    Channel("nc.omega_M_set", "rad/s", "nc/setpoints", "velocity[0]",
            "NC main motor speed set point (spindle set point times the gear ratio)"),
    Channel("nc.v_set", "m/s", "nc/setpoints", "velocity[1]", "NC x feed velocity set point"),
    Channel("nc.x_set", "m", "nc/setpoints", "position[1]", "NC x position set point"),
    # lathe
    Channel("spindle.I_S", "A", "spindle/current", "vector.x", "lathe spindle motor current, measured"),
    Channel("spindle.phi_S", "rad", "spindle/joint_states", "position[1]", "lathe spindle angle from the encoder"),
    Channel("spindle.omega_S", "rad/s", "spindle/joint_states", "velocity[1]", "lathe spindle speed from the encoder"),
    Channel("nc.d", "m", "nc/cut", "vector.x", "NC depth-of-cut set point (<= 0: tool out of the workpiece)"),
    Channel("nc.f", "m/rev", "nc/cut", "vector.y", "NC feed set point per revolution"),
    # five-axis machine (paper C): commands, motor torques (current feedback), motor encoders
    *(Channel(f"nc.{a}_set", "rad" if a in "bc" else "m", "nc/setpoints", f"position[{i}]",
              f"NC {a} position set point (IK of the path)") for i, a in enumerate("xyzbc")),
    *(Channel(f"nc.{a}_rate", "rad/s" if a in "bc" else "m/s", "nc/setpoints", f"velocity[{i}]",
              f"NC {a} set-point rate (secant to the next IK point)") for i, a in enumerate("xyzbc")),
    Channel("feed_x.tau", "N·m", "feed/x/joint_states", "effort[0]", "X motor torque (current feedback)"),
    Channel("feed_x.theta_m", "rad", "feed/x/joint_states", "position[0]", "X motor encoder angle"),
    *(Channel(f"feed_{a}.tau_{j}", "N·m", f"feed/{a}/joint_states", f"effort[{j - 1}]",
              f"{a.upper()} twin motor {j} torque (current feedback)") for a in "yz" for j in (1, 2)),
    *(Channel(f"feed_{a}.theta_m{j}", "rad", f"feed/{a}/joint_states", f"position[{j - 1}]",
              f"{a.upper()} twin motor {j} encoder angle") for a in "yz" for j in (1, 2)),
    *(Channel(f"feed_{a}.tau", "N·m", f"feed/{a}/joint_states", "effort[0]", f"{a.upper()} torque motor torque")
      for a in "bc"),
    *(Channel(f"feed_{a}.position", "rad", f"feed/{a}/joint_states", "position[0]",
              f"{a.upper()} table angle (direct-drive encoder)") for a in "bc"),
    # the table's linear scales: a declared option (a semi-closed loop has none on its servo)
    Channel("feed_x.position", "m", "feed/x/joint_states", "position[1]", "X table position (linear scale, option)"),
    *(Channel(f"feed_{a}.position", "m", f"feed/{a}/joint_states", "position[2]",
              f"{a.upper()} driven part's centre (linear scale, option)") for a in "yz"),
)}

#: built-in detectors by their ``detector_kind`` names
BUILTIN: dict[str, str] = {
    "tooth_breakage": "mc_sim_diag.breakage:BreakageDetector",
    "insert_fracture": "mc_sim_diag.fracture:FractureDetector",
    "revolution_step": "mc_sim_diag.baseline:RevolutionStepDetector",
    "lost_motion": "mc_sim_diag.feed_drives:LostMotionDetector",
    "lost_motion_threshold": "mc_sim_diag.feed_drives:LostMotionThreshold",
    "twin_asymmetry": "mc_sim_diag.feed_drives:TwinAsymmetryDetector",
    "twin_torque_threshold": "mc_sim_diag.feed_drives:TwinTorqueThreshold",
}


@dataclass
class DetectorStatus:
    """Diagnostic status: ``level`` OK / WARN / ERROR, a message and key-values."""

    level: str = OK
    message: str = "idle"
    values: dict[str, Any] = field(default_factory=dict)

    def key_values(self) -> list[tuple[str, str]]:
        """(key, value) strings, as in ``diagnostic_msgs/KeyValue``."""
        return [(k, f"{v:.6g}" if isinstance(v, float) else str(v)) for k, v in self.values.items()]


@dataclass(frozen=True)
class Alarm:
    """One alarm of a detector, in the interface's common form.

    Attributes:
        t: time of the sample at which the alarm was raised, s.
        score: decision score at the alarm (>= 1 at the detector's own threshold), -.
        tooth: suspected tooth (milling, 1-based, spec A.3.1 numbering) or insert (turning:
            1), None if the detector names none.
        channel: signal or check that decided (e.g. ``spindle.I_A``, ``step``).
        t_onset: the detector's own estimate of the fault onset, s, or None.
        axis: suspected feed axis (five-axis machine: ``x`` .. ``c``), or None.
        side: suspected side of a twin drive (1 or 2), or None.
    """

    t: float
    score: float
    tooth: int | None = None
    channel: str = ""
    t_onset: float | None = None
    axis: str | None = None
    side: int | None = None


@dataclass(frozen=True)
class MachineInfo:
    """Machine and tool data a control knows (not ground truth).

    Attributes:
        z: number of teeth of the milling cutter, or None (turning).
        gear_ratio: main motor speed / spindle speed, or None.
        sample_rate_hz: rate of the samples fed in, Hz.
    """

    z: int | None = None
    gear_ratio: float | None = None
    sample_rate_hz: float = 1000.0


@runtime_checkable
class Detector(Protocol):
    """A streaming fault detector (see the module docstring).

    Attributes:
        requires: channels every sample must hold (names of :data:`CHANNELS`).
        optional: channels used when present (the node always provides them).
    """

    requires: tuple[str, ...]
    optional: tuple[str, ...]

    def reset(self) -> None:
        """Forget everything learned and every alarm."""

    def update(self, t: float, sample: Mapping[str, float]) -> Any | None:
        """Process one sample at time ``t`` (s); returns a detector-specific event on a new alarm."""

    def update_block(self, t: Sequence[float] | np.ndarray, samples: Mapping[str, np.ndarray]) -> list:
        """Process samples ``t[i]``, ``samples[name][i]`` in order; the new events (same as per sample)."""

    @property
    def status(self) -> DetectorStatus:
        """Status after the last sample."""

    @property
    def score(self) -> float:
        """Decision score of the last sample (alarm at >= 1), NaN when it decided nothing."""

    def alarms(self) -> list[Alarm]:
        """Every alarm so far, in time order."""


class DetectorClass(Protocol):
    """What a detector class offers for being built by the node and by ``mc-sim score``.

    Attributes:
        params_class: frozen dataclass of ``param()`` fields (its settings), or None.
        config_section: YAML section of a config file holding those settings.
        tool_kind: default tool name in the diagnostic status (``cutter``, ``insert``).
        machine_data: machine data it needs from the node / data set: ``z``, ``gear_ratio``.
    """

    params_class: type | None
    config_section: str
    tool_kind: str
    machine_data: tuple[str, ...]

    def create(self, params: Any, machine: MachineInfo) -> Detector:  # a classmethod on the class
        """A fresh detector with settings ``params`` (an instance of ``params_class`` or None)."""


class DetectorMixin:
    """Defaults for detectors: block updates and an offline run (the same code as streaming)."""

    optional: tuple[str, ...] = ()
    params_class: type | None = None
    config_section: str = "detector"
    tool_kind: str = "tool"
    machine_data: tuple[str, ...] = ()

    def update_block(self, t: Sequence[float] | np.ndarray, samples: Mapping[str, np.ndarray]) -> list:
        """Feed ``t[i]`` with ``{name: samples[name][i]}`` one by one; return the new events."""
        keys = list(samples)
        cols = [np.asarray(samples[k], dtype=float).tolist() for k in keys]
        out = []
        for i, ti in enumerate(np.asarray(t, dtype=float).tolist()):
            ev = self.update(ti, {k: c[i] for k, c in zip(keys, cols)})  # type: ignore[attr-defined]
            if ev is not None:
                out.append(ev)
        return out


MEMBERS = ("requires", "optional", "reset", "update", "update_block", "status", "score", "alarms",
           "params_class", "config_section", "tool_kind", "machine_data", "create")


def missing_members(cls: type) -> list[str]:
    """Names of the interface members (:class:`Detector`, :class:`DetectorClass`) ``cls`` lacks."""
    return [m for m in MEMBERS if not hasattr(cls, m)]


def load_detector_class(spec: str, source: str = "detector", key: str = "detector") -> type:
    """The detector class named by ``spec``: a built-in name (:data:`BUILTIN`), ``module:Class``
    or ``path/to/file.py:Class``.

    Raises:
        ConfigError: naming ``source`` and ``key``: malformed spec, module or file not found,
            import failure, no such class, or a class that lacks interface members.
    """
    if not isinstance(spec, str) or not spec.strip():
        raise ConfigError(source, key, f"{spec!r}: expected module:Class, path/to/file.py:Class or a built-in "
                          f"name ({', '.join(BUILTIN)})")
    spec = BUILTIN.get(spec.strip(), spec.strip())
    mod_name, sep, cls_name = spec.rpartition(":")
    if not sep or not mod_name or not cls_name.isidentifier():
        raise ConfigError(source, key, f"{spec!r}: expected module:Class, path/to/file.py:Class or a built-in "
                          f"name ({', '.join(BUILTIN)})")
    try:
        if mod_name.endswith(".py"):
            path = Path(mod_name)
            if not path.is_file():
                raise ConfigError(source, key, f"{spec!r}: no such file {mod_name}")
            name = f"mc_sim_user_detector_{path.stem}"
            mod = sys.modules.get(name)
            if mod is None or getattr(mod, "__file__", None) != str(path.resolve()):
                imp = importlib.util.spec_from_file_location(name, path.resolve())
                mod = importlib.util.module_from_spec(imp)  # type: ignore[arg-type]
                sys.modules[name] = mod
                imp.loader.exec_module(mod)  # type: ignore[union-attr]
        else:
            mod = importlib.import_module(mod_name)
    except ConfigError:
        raise
    except ModuleNotFoundError as exc:
        raise ConfigError(source, key, f"{spec!r}: module {exc.name!r} not found (put its folder on PYTHONPATH, "
                          "or give path/to/file.py:Class)") from None
    except Exception as exc:  # noqa: BLE001 - any failure while importing the user's module
        raise ConfigError(source, key, f"{spec!r}: importing {mod_name} failed: {type(exc).__name__}: {exc}") from None
    cls = getattr(mod, cls_name, None)
    if cls is None:
        raise ConfigError(source, key, f"{spec!r}: module {mod_name} has no attribute {cls_name!r}")
    if not isinstance(cls, type):
        raise ConfigError(source, key, f"{spec!r}: {cls_name} is a {type(cls).__name__}, not a class")
    miss = missing_members(cls)
    if miss:
        raise ConfigError(source, key, f"{spec!r}: {cls_name} does not implement the detector interface "
                          f"(mc_sim_diag.detector.Detector): lacks {', '.join(miss)}")
    unknown = [c for c in (*cls.requires, *cls.optional) if c not in CHANNELS]
    if unknown:
        raise ConfigError(source, key, f"{spec!r}: {cls_name} asks for unknown channel(s) {', '.join(unknown)}; "
                          f"known: {', '.join(CHANNELS)}")
    return cls


def undeclared_channel(exc: KeyError, detector: Any, sample: Mapping[str, Any], t: float, source: str,
                       where: str = "") -> ConfigError | None:
    """The error to raise for a ``KeyError`` that ``detector.update(t, sample)`` raised by
    reading a channel its sample does not hold (it did not declare it); None when the
    KeyError is of another kind (a key that is no channel name, ``<model>.<state>``: re-raise
    that one).

    A sample holds exactly the channels a detector declares in ``requires`` and those of
    ``optional`` that are present: the ConfigError names ``source`` (the detector as it was
    given), the run or node (``where``), the time, the channel and the declared channels."""
    name = exc.args[0] if len(exc.args) == 1 else None
    if not isinstance(name, str) or name in sample or not (name in CHANNELS or "." in name):
        return None  # not a channel name: a KeyError of the detector's own
    cls = type(detector).__name__
    declared = ", ".join(dict.fromkeys((*getattr(detector, "requires", ()), *getattr(detector, "optional", ()))))
    unknown = "" if name in CHANNELS else f"; {name!r} is no channel at all (known: {', '.join(CHANNELS)})"
    return ConfigError(source, "requires", f"{cls} read channel {name!r}{' ' + where if where else ''} at t = "
                       f"{t:.6f} s, but a sample holds only the channels the detector declares in requires and "
                       f"optional ({declared or 'none'}): add {name!r} to {cls}.requires (or to optional, and read "
                       f"it only when `{name!r} in sample`){unknown}")


def class_name(cls: type) -> str:
    """``module:Class`` of a class (the name a report gives)."""
    return f"{cls.__module__}:{cls.__qualname__}"


def params_from_mapping(cls: type, data: Any, source: str, prefix: str) -> Any:
    """Settings of detector class ``cls`` from a mapping (None: defaults); ConfigError on
    unknown keys or values out of range. None for a class without ``params_class``."""
    from mc_sim_core.params import from_mapping

    if cls.params_class is None:
        if data:
            raise ConfigError(source, prefix, f"{class_name(cls)} takes no settings, got {sorted(data)}")
        return None
    return from_mapping(cls.params_class, data or {}, source, prefix)


def params_from_file(cls: type, path: str | Path | None) -> Any:
    """Settings of ``cls`` from section ``cls.config_section`` of a YAML file; the defaults
    without a file. A file without that section is a ConfigError."""
    if path is None:
        return params_from_mapping(cls, {}, "defaults", cls.config_section)
    from mc_sim_core.yamlio import load_yaml, require_mapping

    data = require_mapping(load_yaml(path), str(path), "")
    sec = cls.config_section
    if sec not in data:
        raise ConfigError(str(path), sec, f"missing section with the settings of {class_name(cls)} "
                          f"(sections here: {', '.join(map(str, data)) or 'none'})")
    return params_from_mapping(cls, data[sec], str(path), sec)


def without_latch(params: Any) -> Any:
    """``params`` with ``latch = False`` if it has such a field (scoring counts every alarm)."""
    if params is not None and dataclasses.is_dataclass(params) and "latch" in {f.name for f in
                                                                            dataclasses.fields(params)}:
        return dataclasses.replace(params, latch=False)
    return params

