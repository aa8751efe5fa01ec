"""Baseline tool-breakage detector: a fixed threshold on the revolution-to-revolution change
of the spindle current's tooth-sector means.

Pure Python, no rclpy. The comparison a reviewer asks for: what does the simplest detector
that knows the tooth period achieve on the same data? :class:`RevolutionStepDetector`
implements :class:`mc_sim_diag.detector.Detector` and computes exactly this:

1. *Sectors.* The spindle angle ``phi`` (encoder, cumulative) is cut into tooth sectors of
   ``w = 2 pi / z``; sector ``k`` spans ``[b0 + k w, b0 + (k + 1) w)`` with ``b0 =
   engage_center_deg + lag_deg - w / 2`` (in rad): centred ``lag_deg`` past the angle at
   which tooth ``1 + (-k mod z)`` is in the middle of its engagement arc. A fixed angle lag,
   no speed-dependent lag model.
2. *Feature.* ``F_k`` = the plain mean of the spindle current samples ``spindle.I_A`` whose
   angle lies in sector ``k`` (A); a sector with fewer than ``min_sector_samples`` samples
   (or one cut short by a suspension) yields no feature.
3. *Change.* ``d_k = F_k - F_(k - z)``: the same sector one revolution earlier (A).
4. *Decision.* ``score = -d_k / threshold_A``; an alarm when ``score >= 1``, i.e. when the
   sector mean dropped by at least ``threshold_A`` within one revolution. The tooth named
   is ``1 + (-k mod z)``. No noise estimate, no load-dependent threshold, no trend removal.
5. *NC awareness* (the least that keeps it usable): idle while the spindle speed set point
   or the feed set point is <= 0; after any change of ``nc.omega_M_set`` or ``nc.v_set``
   suspended for ``settle_s``; histories restart after idle or suspension (the first
   revolution after that only fills them).

The state does not depend on the alarms (without ``latch`` the detector just goes on), so
the score trace gives the exact alarms of every other threshold: ``threshold_A / lambda``
alarms where ``score >= lambda``.

Settings: :class:`RevolutionStepParams`, section ``baseline_detector`` of
``config/diagnosis.yaml`` (defaults [PROP]).
"""

from __future__ import annotations

import math
import numbers
from collections import deque
from dataclasses import dataclass
from typing import Any, Mapping

from mc_sim_core.errors import ConfigError
from mc_sim_core.params import from_mapping, param
from mc_sim_diag.detector import ERROR, OK, WARN, Alarm, DetectorMixin, DetectorStatus, MachineInfo

TWO_PI = 2.0 * math.pi
REQUIRED = ("spindle.I_A", "spindle.phi_SH", "nc.omega_M_set", "nc.v_set")


@dataclass(frozen=True)
class RevolutionStepParams:
    """Settings of the baseline detector ([PROP]: chosen, not from a paper or a fit)."""

    threshold_A: float = param("A", "alarm when a tooth sector's mean spindle current dropped by at least this "
                               "within one revolution [PROP]", gt=0, le=100, default=0.5)
    engage_center_deg: float = param("deg", "tooth angle at the middle of the engagement arc (270: cutter axis "
                                     "centred on the workpiece, spec A.7)", ge=0, lt=360, default=270.0)
    lag_deg: float = param("deg", "fixed angle by which the sector grid trails the tooth in the middle of its "
                           "arc (response lag of the current; fits about 1200 rpm) [PROP]", ge=0, lt=360, default=60.0)
    settle_s: float = param("s", "suspension after a change of the spindle speed or feed set point [PROP]", ge=0,
                            le=10, default=0.35)
    min_sector_samples: int = param("-", "fewest samples of a sector that give a feature", ge=1, le=1000, kind=int,
                                    default=2)
    warn_ratio: float = param("-", "score above which the status is WARN", gt=0, le=1, default=0.6)
    latch: bool = param("-", "stay in ERROR after the first alarm (false: go on; scoring counts every alarm)",
                        kind=bool, default=True)


def load_params(data: Any, source: str = "baseline_detector", prefix: str = "baseline_detector"
                ) -> RevolutionStepParams:
    """Validate a mapping of settings (unknown or out-of-range keys: ConfigError)."""
    return from_mapping(RevolutionStepParams, data, source, prefix)


def load_params_file(path: str, section: str = "baseline_detector") -> RevolutionStepParams:
    """Settings from section ``section`` of a YAML file (``config/diagnosis.yaml``)."""
    from mc_sim_core.yamlio import load_yaml, require_mapping

    data = require_mapping(load_yaml(path), str(path), "")
    if section not in data:
        raise ConfigError(str(path), section, "missing section with the baseline detector settings")
    return load_params(data[section] or {}, str(path), section)


class RevolutionStepDetector(DetectorMixin):
    """Fixed-threshold detector on the sector-mean change of ``spindle.I_A`` (module docstring).

    Args:
        params: settings (default :class:`RevolutionStepParams`).
        z: number of teeth, [1, 64].
        motor_per_spindle: main motor speed / spindle speed (only to tell that the spindle
            set point is on; the decision does not use it).
    """

    requires = REQUIRED
    optional = ()
    params_class = RevolutionStepParams
    config_section = "baseline_detector"
    tool_kind = "cutter"
    machine_data = ("z", "gear_ratio")

    @classmethod
    def create(cls, params: RevolutionStepParams | None, machine: MachineInfo) -> "RevolutionStepDetector":
        if machine.z is None:
            raise ConfigError("baseline_detector", "z", "missing: the baseline detector needs the tooth count")
        return cls(params, machine.z, machine.gear_ratio or 1.0)

    def __init__(self, params: RevolutionStepParams | None = None, z: int = 6, motor_per_spindle: float = 1.5) -> None:
        if isinstance(z, bool) or not (isinstance(z, numbers.Real) and float(z).is_integer() and 1 <= z <= 64):
            raise ConfigError("baseline_detector", "z", f"{z!r}: expected a whole number of teeth in [1, 64]")
        self.p = params or RevolutionStepParams()
        self.z = int(z)
        self.ratio = float(motor_per_spindle)
        self.w = TWO_PI / self.z
        self.b0 = math.radians(self.p.engage_center_deg + self.p.lag_deg) - 0.5 * self.w
        self.reset()

    def reset(self) -> None:
        """Forget histories and alarms."""
        self.events: list[Alarm] = []
        self.state = "IDLE"
        self.sp: tuple[float, float] | None = None
        self.suspend_until = -math.inf
        self._restart()
        self._t = 0.0
        self._score_now = math.nan
        self._last: dict[str, float] = {}
        self._new: Alarm | None = None

    def _restart(self) -> None:
        self.k: int | None = None  # sector of the samples being summed
        self.acc = 0.0
        self.n = 0
        self.hist: deque = deque(maxlen=self.z)  # (k, F_k) of the last z sectors

    def update(self, t: float, sample: Mapping[str, float]) -> Alarm | None:
        """Process one sample (time ``t`` in s); returns an :class:`Alarm` on a new alarm."""
        try:
            i_a = float(sample["spindle.I_A"])
            phi = float(sample["spindle.phi_SH"])
            sp = (float(sample["nc.omega_M_set"]), float(sample["nc.v_set"]))
        except KeyError as exc:
            raise KeyError(f"sample lacks {exc.args[0]!r}; needed: {', '.join(REQUIRED)}") from None
        t = float(t)
        self._t = t
        self._score_now = math.nan
        self._new = None
        if sp != self.sp:
            if self.sp is not None:
                self.suspend_until = t + self.p.settle_s
            self.sp = sp
        latched = self.p.latch and self.events
        if sp[0] <= 0 or sp[1] <= 0:
            mode = "IDLE"
        elif t < self.suspend_until:
            mode = "SUSPENDED"
        else:
            mode = "MONITORING"
        self.state = "ALARM" if latched else mode
        if mode != "MONITORING":
            self._restart()
            return None
        k = math.floor((phi - self.b0) / self.w)
        if self.k is None:
            self.k = k
            self.n = -1  # the first sector is incomplete: no feature
        if k != self.k:
            event = self._close(t)
            self.k, self.acc, self.n = k, 0.0, 0
        else:
            event = None
        self.acc += i_a
        if self.n >= 0:
            self.n += 1
        return event

    def _close(self, t: float) -> Alarm | None:
        if self.n < self.p.min_sector_samples:
            self.hist.clear()
            return None
        if self.hist and self.hist[-1][0] != self.k - 1:  # a sector skipped: start over
            self.hist.clear()
        F = self.acc / self.n
        event = None
        if len(self.hist) == self.z and self.hist[0][0] == self.k - self.z:
            d = F - self.hist[0][1]
            score = -d / self.p.threshold_A
            self._score_now = score
            tooth = 1 + ((-self.k) % self.z)
            self._last = {"score": score, "d": d, "F": F}
            if score >= 1.0 and not (self.p.latch and self.events):
                event = Alarm(t=t, score=score, tooth=tooth, channel="spindle.I_A")
                self.events.append(event)
                self._new = event
                if self.p.latch:
                    self.state = "ALARM"
        self.hist.append((self.k, F))
        return event

    @property
    def score(self) -> float:
        """``-d_k / threshold_A`` of the sector closed by the last sample; NaN otherwise."""
        return self._score_now

    def alarms(self) -> list[Alarm]:
        return list(self.events)

    @property
    def status(self) -> DetectorStatus:
        vals: dict[str, Any] = {"state": self.state, "t": self._t, **{k: float(v) for k, v in self._last.items()}}
        if self.events:
            e = self.events[-1]
            vals.update({"t_detect": e.t, "tooth": e.tooth, "detections": len(self.events)})
        e = self.events[-1] if self.state == "ALARM" else self._new
        if e is not None:
            return DetectorStatus(ERROR, f"tool breakage (baseline): tooth {e.tooth} at t = {e.t:.4f} s "
                                  f"(sector mean -{e.score * self.p.threshold_A:.3f} A)", vals)
        s = self._last.get("score", 0.0)
        if self.state == "MONITORING" and s >= self.p.warn_ratio:
            return DetectorStatus(WARN, f"sector-mean drop at {s:.0%} of the threshold", vals)
        return DetectorStatus(OK, {"MONITORING": "monitoring", "SUSPENDED": "suspended after a set-point change",
                                   "IDLE": "idle (spindle or feed off)"}.get(self.state, self.state), vals)
