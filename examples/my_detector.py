"""A user's own detector, outside the mc-sim packages: plugged into the ``tool_diagnosis``
node and into ``mc-sim score`` by name, with no edit of mc-sim.

``RevolutionRippleRise`` alarms when the ripple (max - min) of the spindle current over one
spindle revolution exceeds that of the revolution before by more than ``rise_A``: after a
tooth is lost, its successor cuts a chip twice as thick, so the current's peaks grow (its
mean hardly changes: the successor removes the lost tooth's material). No tooth is named.
It implements :class:`mc_sim_diag.detector.Detector` structurally (no base class needed;
:class:`~mc_sim_diag.detector.DetectorMixin` would add ``update_block``, written out here)::

    # score it on a data set of `mc-sim dataset`
    PYTHONPATH=examples mc-sim score --dataset runs/dataset --detector my_detector:RevolutionRippleRise
    mc-sim score --dataset runs/dataset --detector examples/my_detector.py:RevolutionRippleRise

    # run it in the node graph
    ros2 run mc_sim_diag tool_diagnosis --ros-args -p detector_class:=examples/my_detector.py:RevolutionRippleRise \\
        -p detector.rise_A:=1.0 -r __ns:=/mc5
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from mc_sim_core.params import param
from mc_sim_diag.detector import ERROR, OK, Alarm, DetectorStatus, MachineInfo


@dataclass(frozen=True)
class RevolutionRippleRiseParams:
    """Settings; the node declares them as ROS parameters ``detector.<name>``."""

    rise_A: float = param("A", "alarm when the ripple of the spindle current over a revolution grows by more "
                          "than this", gt=0, default=1.0)
    settle_s: float = param("s", "blind time after a set-point change", ge=0, le=10, default=0.4)
    latch: bool = param("-", "stay in ERROR after the first alarm", kind=bool, default=True)


class RevolutionRippleRise:
    """Growth of the spindle current's ripple (max - min over a revolution) from one revolution to the next."""

    requires = ("spindle.I_A", "spindle.phi_SH", "nc.omega_M_set", "nc.v_set")
    optional = ()
    params_class = RevolutionRippleRiseParams
    config_section = "my_detector"
    tool_kind = "cutter"
    machine_data = ()

    @classmethod
    def create(cls, params: RevolutionRippleRiseParams | None, machine: MachineInfo) -> "RevolutionRippleRise":
        return cls(params)

    def __init__(self, params: RevolutionRippleRiseParams | None = None) -> None:
        self.p = params or RevolutionRippleRiseParams()
        self.reset()

    def reset(self) -> None:
        self.events: list[Alarm] = []
        self._sp = None
        self._blind_until = -math.inf
        self._rev = None  # revolution counter of the samples being summed
        self._lo = self._hi = math.nan
        self._prev = None  # ripple of the last complete revolution
        self._partial = True
        self._score = math.nan

    def update(self, t: float, sample: Mapping[str, float]) -> Alarm | None:
        self._score = math.nan
        sp = (sample["nc.omega_M_set"], sample["nc.v_set"])
        if sp != self._sp:
            self._sp, self._blind_until = sp, t + self.p.settle_s
            self._rev, self._prev, self._partial = None, None, True
        if t < self._blind_until or sp[0] <= 0 or sp[1] <= 0:
            return None
        rev = math.floor(sample["spindle.phi_SH"] / (2 * math.pi))
        event = None
        if rev != self._rev:
            if self._rev is not None:
                ripple = self._hi - self._lo
                if self._prev is not None:
                    self._score = (ripple - self._prev) / self.p.rise_A
                    if self._score >= 1.0 and not (self.p.latch and self.events):
                        event = Alarm(t=t, score=self._score, tooth=None, channel="spindle.I_A")
                        self.events.append(event)
                # the first revolution after a restart is partial: no reference
                self._prev = ripple if self._rev == rev - 1 and not self._partial else None
                self._partial = False
            self._rev, self._lo, self._hi = rev, math.inf, -math.inf
        i_a = sample["spindle.I_A"]
        self._lo, self._hi = min(self._lo, i_a), max(self._hi, i_a)
        return event

    def update_block(self, t, samples: Mapping[str, np.ndarray]) -> list:
        return [e for i, ti in enumerate(np.asarray(t, dtype=float))
                if (e := self.update(float(ti), {k: float(v[i]) for k, v in samples.items()})) is not None]

    @property
    def score(self) -> float:
        return self._score

    @property
    def status(self) -> DetectorStatus:
        vals: dict[str, Any] = {"detections": len(self.events)}
        if self.events and self.p.latch:
            return DetectorStatus(ERROR, f"spindle current ripple grew at t = {self.events[-1].t:.4f} s", vals)
        return DetectorStatus(OK, "monitoring", vals)

    def alarms(self) -> list[Alarm]:
        return list(self.events)
