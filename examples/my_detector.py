"""A user's own detector, outside the mc-sim packages: plugged into the ``tool_diagnosis``
node and into ``mc-sim score`` by name, with no edit of mc-sim.

``RevolutionMeanDrop`` alarms when the mean spindle current of one spindle revolution falls
by more than ``drop_A`` below that of the revolution before (a lost tooth takes away its
share of the load; no tooth is named). It implements :class:`mc_sim_diag.detector.Detector`
structurally (no base class needed; :class:`~mc_sim_diag.detector.DetectorMixin` would add
``update_block``, written out here)::

    # score it on a data set of `mc-sim dataset`
    PYTHONPATH=examples mc-sim score --dataset runs/dataset --detector my_detector:RevolutionMeanDrop
    mc-sim score --dataset runs/dataset --detector examples/my_detector.py:RevolutionMeanDrop

    # run it in the node graph
    ros2 run mc_sim_diag tool_diagnosis --ros-args -p detector:=examples/my_detector.py:RevolutionMeanDrop \\
        -p detector.drop_A:=0.3 -r __ns:=/mc5
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from mc_sim_core.params import param
from mc_sim_diag.detector import ERROR, OK, Alarm, DetectorStatus, MachineInfo


@dataclass(frozen=True)
class RevolutionMeanDropParams:
    """Settings; the node declares them as ROS parameters ``detector.<name>``."""

    drop_A: float = param("A", "alarm when the revolution-mean spindle current drops by more than this", gt=0,
                          default=0.3)
    settle_s: float = param("s", "blind time after a set-point change", ge=0, le=10, default=0.4)
    latch: bool = param("-", "stay in ERROR after the first alarm", kind=bool, default=True)


class RevolutionMeanDrop:
    """Drop of the revolution-mean spindle current from one revolution to the next."""

    requires = ("spindle.I_A", "spindle.phi_SH", "nc.omega_M_set", "nc.v_set")
    optional = ()
    params_class = RevolutionMeanDropParams
    config_section = "my_detector"
    tool_kind = "cutter"
    machine_data = ()

    @classmethod
    def create(cls, params: RevolutionMeanDropParams | None, machine: MachineInfo) -> "RevolutionMeanDrop":
        return cls(params)

    def __init__(self, params: RevolutionMeanDropParams | None = None) -> None:
        self.p = params or RevolutionMeanDropParams()
        self.reset()

    def reset(self) -> None:
        self.events: list[Alarm] = []
        self._sp = None
        self._blind_until = -math.inf
        self._rev = None  # revolution counter of the samples being summed
        self._sum = 0.0
        self._n = 0
        self._prev = None  # mean of the last complete revolution
        self._score = math.nan

    def update(self, t: float, sample: Mapping[str, float]) -> Alarm | None:
        self._score = math.nan
        sp = (sample["nc.omega_M_set"], sample["nc.v_set"])
        if sp != self._sp:
            self._sp, self._blind_until = sp, t + self.p.settle_s
            self._rev, self._prev = None, None
        if t < self._blind_until or sp[0] <= 0 or sp[1] <= 0:
            return None
        rev = math.floor(sample["spindle.phi_SH"] / (2 * math.pi))
        event = None
        if rev != self._rev:
            if self._rev is not None and self._n:
                mean = self._sum / self._n
                if self._prev is not None:
                    self._score = (self._prev - mean) / self.p.drop_A
                    if self._score >= 1.0 and not (self.p.latch and self.events):
                        event = Alarm(t=t, score=self._score, tooth=None, channel="spindle.I_A")
                        self.events.append(event)
                self._prev = mean if self._rev == rev - 1 else None
            self._rev, self._sum, self._n = rev, 0.0, 0
        self._sum += sample["spindle.I_A"]
        self._n += 1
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
            return DetectorStatus(ERROR, f"revolution-mean current drop at t = {self.events[-1].t:.4f} s", vals)
        return DetectorStatus(OK, "monitoring", vals)

    def alarms(self) -> list[Alarm]:
        return list(self.events)
