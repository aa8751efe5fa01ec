"""Feed-drive condition monitoring of the five-axis machine (paper C) from what an NC has:
the commands (``nc/setpoints``), the motor torques (the drives' current feedback) and the
motor encoders; never the table position (a semi-closed loop has no linear scale on the
servo) and never ground truth. Pure numpy / Python, no rclpy; detectors of the interface
of :mod:`mc_sim_diag.detector`, one status per monitored axis (:attr:`statuses`).

**Lost motion at reversals** (:class:`LostMotionDetector`, built-in ``lost_motion``). At a
commanded reversal of a screw axis (the sign of the set-point rate ``nc.<a>_rate`` flips,
after at least ``min_hold_s`` in the other direction) the motor torque switches from the
friction of one direction to the other's. With mechanical backlash the motor first turns
through the gap against its own friction only and takes up the table later
(docs/five_axis.md, Faults: 1.1 N·m of difference after an X reversal with 20 um while the
encoder barely moves), so the switch is late. Per reversal the detector takes the
sign-normalised torque change ``d(s) = sgn(v_new) (tau(t_r + s) - tau_pre)`` (``tau_pre``:
the mean over the ``pre_s`` before the reversal; on a twin drive the sum of both motors'
torques) over ``window_s``, its settled value ``d_inf`` (the mean over the window's last
``settle_s``) and the **lost motion** ``L = sum over s < window_s - settle_s of (1 - d(s) /
d_inf) |v_set(s)| dt`` (m): the commanded travel the torque switch is missing against an
instantaneous one. The first ``learn`` reversals of each axis and direction are the healthy
**reference**, learned online: their torque traces ``d`` in means over bins of ``bin_s`` (a
path repeated, as a part program is, reverses each axis with the same speed profile every
revolution, while different reversals of one path differ by far more than a fault changes
one). Every later reversal of that axis and direction decides with the score ``max
|d_bin - d_ref,bin| / trace_threshold``: lost motion delays the switch (``L`` grows), a
friction or compensator change shifts its levels, a damaged twin side changes both; ``L``
and the reference's are reported with each decision. A decision is made at the end of the
window (``window_s`` after the reversal; none when the path stops inside it); the alarm
names the axis (and no side).

**Twin-drive asymmetry** (:class:`TwinAsymmetryDetector`, built-in ``twin_asymmetry``).
In steady motion the twin motors of a healthy Y or Z share the load equally, so ``r =
(tau_2 - tau_1) sgn(v)`` is 0; a damaged side (its guide's friction up by ``df``) makes it
``k (d_t1 / d_t2) df`` (docs/five_axis.md). The detector averages ``r`` over blocks of
``block_s`` of steady motion (``|v| >= v_min`` and ``settle_s`` after the last reversal),
learns the healthy mean over its first ``learn_s`` of steady motion (a real machine's
sides are never quite equal) and decides per block with ``|mean - ref| / threshold``. The
side named is the one whose motor carries more: 2 if ``mean - ref > 0``.

**Baselines** (``lost_motion_threshold``, ``twin_torque_threshold``): a fixed threshold on
the raw quantity with nothing learned: ``|L|`` against ``lag_limit`` at every reversal, and ``|tau_2 - tau_1|`` of every sample against ``limit`` (N·m).

**Input noise** (a declared, seeded option of every detector here): ``input_noise`` (N·m
rms, default 0) adds Gaussian noise of that rms to every torque sample fed in (seed
``noise_seed``), for a study on noise-free bags; the data sets of ``mc-sim dataset
--machine five_axis`` carry the sensor noise in their bags already.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from mc_sim_core.params import param
from mc_sim_diag.detector import ERROR, OK, WARN, Alarm, DetectorMixin, DetectorStatus, MachineInfo

#: screw axes monitored for lost motion, and their torque channels (a twin drive: both motors)
SCREW_AXES: dict[str, tuple[str, ...]] = {"x": ("feed_x.tau",), "y": ("feed_y.tau_1", "feed_y.tau_2"),
                                          "z": ("feed_z.tau_1", "feed_z.tau_2")}
#: the twin-driven axes and their (motor 1, motor 2) torque channels
TWIN_AXES: dict[str, tuple[str, str]] = {"y": ("feed_y.tau_1", "feed_y.tau_2"), "z": ("feed_z.tau_1", "feed_z.tau_2")}
#: WARN from this share of the threshold on
WARN_SHARE = 0.5


class _InputNoise:
    """Seeded Gaussian noise on the torque channels fed in (``rms`` 0: none, bit for bit)."""

    def __init__(self, rms: float, seed: int, channels: tuple[str, ...]) -> None:
        self.rms, self.seed, self.channels = float(rms), int(seed), channels
        self.reset()

    def reset(self) -> None:
        self.rng = np.random.Generator(np.random.PCG64(self.seed)) if self.rms > 0 else None

    def apply(self, sample: Mapping[str, float]) -> Mapping[str, float]:
        if self.rng is None:
            return sample
        out = dict(sample)
        noise = self.rng.standard_normal(len(self.channels))
        for c, e in zip(self.channels, noise.tolist()):
            out[c] = out[c] + self.rms * e
        return out


def _noise_fields() -> dict:
    return {"input_noise": param("N·m", "rms of seeded Gaussian noise added to every torque sample fed in (0: "
                                 "none; the data sets' bags carry sensor noise already)", ge=0, le=10, default=0.0),
            "noise_seed": param("-", "seed of input_noise", ge=0, le=2**31 - 1, default=0, kind=int)}


class _AxisDetector(DetectorMixin):
    """What both detectors share: per-axis statuses, alarms, score, the input noise."""

    tool_kind = "axis"
    machine_data: tuple[str, ...] = ()

    def _init(self, params: Any, axes: tuple[str, ...], torques: tuple[str, ...]) -> None:
        self.p = params
        self.axes = axes
        self._noise = _InputNoise(params.input_noise, params.noise_seed, torques)
        self.reset()

    def reset(self) -> None:
        self._noise.reset()
        self._alarms: list[Alarm] = []
        self._score = math.nan
        self._axis_status = {a: DetectorStatus(OK, "learning", {}) for a in self.axes}
        self._reset_state()

    def _reset_state(self) -> None:  # pragma: no cover - overridden
        raise NotImplementedError

    @property
    def score(self) -> float:
        return self._score

    def alarms(self) -> list[Alarm]:
        return list(self._alarms)

    @property
    def statuses(self) -> dict[str, DetectorStatus]:
        """One status per monitored axis (the node publishes each as ``mc_sim/axis/<a>``)."""
        return dict(self._axis_status)

    @property
    def status(self) -> DetectorStatus:
        """The worst axis status (its axis named in the values)."""
        order = {OK: 0, WARN: 1, ERROR: 2}
        a = max(self.axes, key=lambda k: order[self._axis_status[k].level])
        st = self._axis_status[a]
        return DetectorStatus(st.level, f"axis {a}: {st.message}", {"axis": a, **st.values})

    def _decide(self, t: float, axis: str, score: float, side: int | None, channel: str, what: str,
                values: dict) -> Alarm | None:
        self._score = score if math.isnan(self._score) else max(self._score, score)  # the sample's largest
        level = ERROR if score >= 1.0 else WARN if score >= WARN_SHARE else OK
        self._axis_status[axis] = DetectorStatus(level, what, {"score": score, **values})
        if score >= 1.0:
            alarm = Alarm(t=t, score=score, tooth=None, channel=channel, axis=axis, side=side)
            self._alarms.append(alarm)
            return alarm
        return None


# ---------------------------------------------------------------------------------------
# lost motion at reversals
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class LostMotionParams:
    """Settings of :class:`LostMotionDetector` ([PROP], tuned on five-axis development sets)."""

    window_s: float = param("s", "torque window after a commanded reversal", gt=0.05, le=2, default=0.5)
    settle_s: float = param("s", "the window's last part whose mean is the settled torque change", gt=0.01, le=1,
                            default=0.2)
    pre_s: float = param("s", "torque mean before the reversal", gt=0.001, le=0.5, default=0.05)
    v_eps: float = param("m/s", "set-point rates below this carry no direction (no reversal by noise)", ge=0,
                         le=0.01, default=1e-7)
    min_switch: float = param("N·m", "a reversal whose settled torque change is smaller decides nothing", ge=0,
                              le=100, default=0.2)
    min_hold_s: float = param("s", "a reversal counts only after this long in the previous direction (not the "
                              "path's start)", ge=0, le=60, default=1.0)
    learn: int = param("-", "reversals per axis and direction learned as the healthy reference", ge=1, le=20,
                       default=1, kind=int)
    bin_s: float = param("s", "the torque trace is compared in means over bins of this", gt=0, le=0.1,
                         default=0.01)
    trace_threshold: float = param("N·m", "alarm when a bin of the torque trace departs this far from the "
                                   "reference trace", gt=0, le=100, default=0.3)
    input_noise: float = _noise_fields()["input_noise"]
    noise_seed: int = _noise_fields()["noise_seed"]


class _Reversal:
    __slots__ = ("t", "sign", "pre", "d", "v", "stopped")

    def __init__(self, t: float, sign: float, pre: float) -> None:
        self.t, self.sign, self.pre, self.d, self.v, self.stopped = t, sign, pre, [], [], False


class LostMotionDetector(_AxisDetector):
    """Lost motion (backlash growth) at the commanded reversals of X, Y, Z from the motor
    torques (module docstring)."""

    requires = ("nc.x_rate", "nc.y_rate", "nc.z_rate", *(c for cs in SCREW_AXES.values() for c in cs))
    optional: tuple[str, ...] = ()
    params_class = LostMotionParams
    config_section = "lost_motion"

    def __init__(self, params: LostMotionParams | None = None, machine: MachineInfo | None = None) -> None:
        self.rate = (machine or MachineInfo()).sample_rate_hz
        self._init(params or LostMotionParams(), tuple(SCREW_AXES), tuple(c for cs in SCREW_AXES.values() for c in cs))

    @classmethod
    def create(cls, params: Any, machine: MachineInfo) -> "LostMotionDetector":
        return cls(params, machine)

    def _reset_state(self) -> None:
        p = self.p
        self._n_pre = max(1, int(round(p.pre_s * self.rate)))
        self._n_win = max(2, int(round(p.window_s * self.rate)))
        self._n_set = max(1, min(self._n_win - 1, int(round(p.settle_s * self.rate))))
        self._sign = {a: 0.0 for a in self.axes}
        self._since = {a: math.inf for a in self.axes}  # time of the last direction change
        self._hist = {a: deque(maxlen=self._n_pre) for a in self.axes}
        self._open: dict[str, _Reversal | None] = {a: None for a in self.axes}
        self._n_bin = max(1, int(round(p.bin_s * self.rate))) if hasattr(p, "bin_s") else 1
        self._ref: dict[tuple[str, float], list[tuple[float, np.ndarray]]] = {}
        self.events: list[dict] = []

    def lag(self, d: list[float], v: list[float]) -> tuple[float, float]:
        """(lost motion m, settled change N·m) of a window's sign-normalised torque change
        ``d`` and set-point speeds ``|v|``: the commanded travel the torque switch is
        missing, sum of (1 - d / d_inf) |v| dt."""
        arr = np.asarray(d)
        settled = float(arr[-self._n_set:].mean())
        if abs(settled) < 1e-12:
            return math.nan, settled
        n = arr.size - self._n_set
        return float(np.sum((1.0 - arr[:n] / settled) * np.abs(np.asarray(v[:n])))) / self.rate, settled

    def trace(self, d: list[float]) -> np.ndarray:
        """The window's sign-normalised torque change in means over bins of ``bin_s``."""
        arr = np.asarray(d)
        nb = arr.size // self._n_bin
        return arr[:nb * self._n_bin].reshape(nb, self._n_bin).mean(axis=1)

    def _score_of(self, axis: str, sign: float, lag: float, d: list[float]) -> tuple[float, float | None, float]:
        """(score, reference lost motion, largest departure of the trace N·m); NaN score
        while the reference of this axis and direction is being learned."""
        refs = self._ref.setdefault((axis, sign), [])
        tr = self.trace(d)
        if len(refs) < self.p.learn:
            refs.append((lag, tr))
            return math.nan, None, math.nan
        dev = float(np.max(np.abs(tr - np.mean([r[1] for r in refs], axis=0))))
        return dev / self.p.trace_threshold, float(np.mean([r[0] for r in refs])), dev

    def update(self, t: float, sample: Mapping[str, float]) -> Alarm | None:
        sample = self._noise.apply(sample)
        self._score = math.nan
        event = None
        for a, chans in SCREW_AXES.items():
            v = sample[f"nc.{a}_rate"]
            tau = sample[chans[0]] if len(chans) == 1 else sample[chans[0]] + sample[chans[1]]
            rev = self._open[a]
            if rev is not None:
                rev.d.append(rev.sign * (tau - rev.pre))
                rev.v.append(v)
                if abs(v) <= self.p.v_eps:
                    rev.stopped = True  # the path stops inside the window (its end): no decision
                if len(rev.d) >= self._n_win:
                    self._open[a] = None
                    ev = self._close(t, a, rev)
                    event = event or ev
            s = 1.0 if v > self.p.v_eps else -1.0 if v < -self.p.v_eps else 0.0
            if s != 0.0 and s != self._sign[a]:
                if self._sign[a] != 0.0 and len(self._hist[a]) == self._n_pre and self._open[a] is None \
                        and t - self._since[a] >= self.p.min_hold_s:
                    rev = self._open[a] = _Reversal(t, s, float(np.mean(self._hist[a])))
                    rev.d.append(s * (tau - rev.pre))
                    rev.v.append(v)
                self._sign[a] = s
                self._since[a] = t
            self._hist[a].append(tau)
        return event

    def _close(self, t: float, axis: str, rev: _Reversal) -> Alarm | None:
        lag, settled = self.lag(rev.d, rev.v)
        if rev.stopped or not abs(settled) >= self.p.min_switch or math.isnan(lag):
            return None
        score, ref, dev = self._score_of(axis, rev.sign, lag, rev.d)
        self.events.append({"t": t, "t_reversal": rev.t, "axis": axis, "sign": rev.sign, "lost_m": lag,
                            "settled": settled, "reference_m": ref, "deviation": dev, "score": score})
        if math.isnan(score):
            self._axis_status[axis] = DetectorStatus(OK, f"learned the reversal at {rev.t:.3f} s", {"lost_m": lag})
            return None
        what = (f"reversal at {rev.t:.3f} s: lost motion {lag * 1e6:.2f} um (reference {ref * 1e6:.2f} um)"
                + ("" if math.isnan(dev) else f", torque trace {dev:.3f} N·m off the reference"))
        return self._decide(t, axis, score, None, SCREW_AXES[axis][0], what,
                            {"lost_m": lag, "reference_m": ref, "deviation": dev, "t_reversal": rev.t})


@dataclass(frozen=True)
class LostMotionThresholdParams:
    """Settings of :class:`LostMotionThreshold` (the baseline)."""

    window_s: float = param("s", "torque window after a commanded reversal", gt=0.05, le=2, default=0.5)
    settle_s: float = param("s", "the window's last part whose mean is the settled torque change", gt=0.01, le=1,
                            default=0.2)
    pre_s: float = param("s", "torque mean before the reversal", gt=0.001, le=0.5, default=0.05)
    v_eps: float = param("m/s", "set-point rates below this carry no direction", ge=0, le=0.01, default=1e-7)
    min_switch: float = param("N·m", "a reversal whose settled torque change is smaller decides nothing", ge=0,
                              le=100, default=0.2)
    min_hold_s: float = param("s", "a reversal counts only after this long in the previous direction", ge=0,
                              le=60, default=1.0)
    lag_limit: float = param("m", "alarm when |lost motion| exceeds this (fixed, nothing learned)", gt=0,
                             le=0.01, default=2.5e-4)
    input_noise: float = _noise_fields()["input_noise"]
    noise_seed: int = _noise_fields()["noise_seed"]


class LostMotionThreshold(LostMotionDetector):
    """Baseline: the switch lag of every reversal against a fixed limit (nothing learned)."""

    params_class = LostMotionThresholdParams
    config_section = "lost_motion_threshold"

    def __init__(self, params: LostMotionThresholdParams | None = None, machine: MachineInfo | None = None) -> None:
        self.rate = (machine or MachineInfo()).sample_rate_hz
        self._init(params or LostMotionThresholdParams(), tuple(SCREW_AXES),
                   tuple(c for cs in SCREW_AXES.values() for c in cs))

    def _score_of(self, axis: str, sign: float, lag: float, d: list[float]) -> tuple[float, float | None, float]:
        return abs(lag) / self.p.lag_limit, self.p.lag_limit, math.nan


# ---------------------------------------------------------------------------------------
# twin-drive asymmetry
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class TwinAsymmetryParams:
    """Settings of :class:`TwinAsymmetryDetector` ([PROP])."""

    v_min: float = param("m/s", "steady motion: set-point speed at least this", ge=0, le=0.1, default=5e-4)
    settle_s: float = param("s", "steady motion: this long after the last reversal", ge=0, le=5, default=0.3)
    block_s: float = param("s", "averaging block of steady motion (one decision each)", gt=0.001, le=10,
                           default=0.25)
    learn_s: float = param("s", "steady motion learned as the healthy reference per axis (0: reference 0, the "
                           "nominally symmetric machine)", ge=0, le=60, default=1.0)
    threshold: float = param("N·m", "alarm when a block's mean departs this far from the reference", gt=0, le=100,
                             default=0.05)
    input_noise: float = _noise_fields()["input_noise"]
    noise_seed: int = _noise_fields()["noise_seed"]


class TwinAsymmetryDetector(_AxisDetector):
    """A damaged side of the Y or Z twin drive from the torque difference in steady motion
    (module docstring)."""

    requires = ("nc.y_rate", "nc.z_rate", *(c for cs in TWIN_AXES.values() for c in cs))
    optional: tuple[str, ...] = ()
    params_class = TwinAsymmetryParams
    config_section = "twin_asymmetry"

    def __init__(self, params: TwinAsymmetryParams | None = None, machine: MachineInfo | None = None) -> None:
        self.rate = (machine or MachineInfo()).sample_rate_hz
        self._init(params or TwinAsymmetryParams(), tuple(TWIN_AXES), tuple(c for cs in TWIN_AXES.values() for c in cs))

    @classmethod
    def create(cls, params: Any, machine: MachineInfo) -> "TwinAsymmetryDetector":
        return cls(params, machine)

    def _reset_state(self) -> None:
        p = self.p
        self._n_block = max(1, int(round(p.block_s * self.rate)))
        self._n_learn = int(round(p.learn_s * self.rate))
        self._n_settle = int(round(p.settle_s * self.rate))
        self._sign = {a: 0.0 for a in self.axes}
        self._since = {a: 0 for a in self.axes}  # samples since the last reversal
        self._acc = {a: [0.0, 0] for a in self.axes}
        self._learned = {a: [0.0, 0] for a in self.axes}
        self.events: list[dict] = []

    def update(self, t: float, sample: Mapping[str, float]) -> Alarm | None:
        sample = self._noise.apply(sample)
        self._score = math.nan
        event = None
        for a, (c1, c2) in TWIN_AXES.items():
            v = sample[f"nc.{a}_rate"]
            s = 1.0 if v > 0 else -1.0 if v < 0 else 0.0
            if s != self._sign[a]:
                self._since[a] = 0
                self._sign[a] = s
            else:
                self._since[a] += 1
            if abs(v) < self.p.v_min or self._since[a] < self._n_settle:
                continue
            r = (sample[c2] - sample[c1]) * s
            acc = self._acc[a]
            acc[0] += r
            acc[1] += 1
            if acc[1] >= self._n_block:
                mean = acc[0] / acc[1]
                acc[0], acc[1] = 0.0, 0
                ev = self._block(t, a, mean)
                event = event or ev
        return event

    def _block(self, t: float, axis: str, mean: float) -> Alarm | None:
        learned = self._learned[axis]
        if learned[1] < self._n_learn:
            learned[0] += mean * self._n_block
            learned[1] += self._n_block
            self._axis_status[axis] = DetectorStatus(OK, "learning the healthy torque difference", {"mean": mean})
            return None
        ref = learned[0] / learned[1] if learned[1] else 0.0
        dev = mean - ref
        score = abs(dev) / self.p.threshold
        side = 2 if dev > 0 else 1
        self.events.append({"t": t, "axis": axis, "mean": mean, "reference": ref, "score": score, "side": side})
        return self._decide(t, axis, score, side, f"{TWIN_AXES[axis][1]}-{TWIN_AXES[axis][0].rpartition('.')[2]}",
                            f"(tau_2 - tau_1) sgn(v) {mean:+.4f} N·m (reference {ref:+.4f}): side {side} carries "
                            "more", {"mean": mean, "reference": ref, "side": side})


@dataclass(frozen=True)
class TwinTorqueThresholdParams:
    """Settings of :class:`TwinTorqueThreshold` (the baseline)."""

    limit: float = param("N·m", "alarm when |tau_2 - tau_1| of a sample exceeds this", gt=0, le=100, default=0.2)
    input_noise: float = _noise_fields()["input_noise"]
    noise_seed: int = _noise_fields()["noise_seed"]


class TwinTorqueThreshold(TwinAsymmetryDetector):
    """Baseline: ``|tau_2 - tau_1|`` of every sample against a fixed limit (no motion gating,
    no averaging, nothing learned); the side named is the one with the larger torque
    magnitude."""

    params_class = TwinTorqueThresholdParams
    config_section = "twin_torque_threshold"

    def __init__(self, params: TwinTorqueThresholdParams | None = None, machine: MachineInfo | None = None) -> None:
        self.rate = (machine or MachineInfo()).sample_rate_hz
        self._init(params or TwinTorqueThresholdParams(), tuple(TWIN_AXES),
                   tuple(c for cs in TWIN_AXES.values() for c in cs))

    def _reset_state(self) -> None:
        self.events = []

    def update(self, t: float, sample: Mapping[str, float]) -> Alarm | None:
        sample = self._noise.apply(sample)
        self._score = math.nan
        event = None
        for a, (c1, c2) in TWIN_AXES.items():
            t1, t2 = sample[c1], sample[c2]
            score = abs(t2 - t1) / self.p.limit
            side = 2 if abs(t2) > abs(t1) else 1
            was = self._axis_status[a].level
            ev = self._decide(t, a, score, side, f"{c2}-tau_1", f"|tau_2 - tau_1| {abs(t2 - t1):.4f} N·m",
                              {"diff": t2 - t1})
            if ev is not None and was == ERROR:
                self._alarms.pop()  # one alarm per excursion above the limit, not one per sample
                ev = None
            event = event or ev
        return event
