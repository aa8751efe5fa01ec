"""Tool-breakage detection from drive currents, synchronous with the spindle angle.

Pure numpy, no rclpy: a diagnosis node feeds :meth:`BreakageDetector.update` one sample
per message; :func:`detect` runs the very same code over recorded arrays, so streaming
and offline results are identical.

**Inputs** (what a real control knows; never cutting forces or ground truth), one sample
at a time, keyed by the mc-sim signal names:

* ``spindle.I_A``: main (spindle) drive armature current, measured, A;
* ``feed_x.I_MF``: x feed motor current, measured, A;
* ``spindle.phi_SH``: spindle angle from the spindle encoder, rad (tooth 1 at phi);
* ``nc.omega_M_set``: NC main motor speed set point, rad/s (spindle set point times
  ``motor_per_spindle`` = i_B i_G);
* ``nc.v_set``: NC feed velocity set point of x, m/s;
* optional ``spindle.omega_SH`` (spindle speed as the drive measures it, rad/s; else it is
  estimated from the angle increments).

**Algorithm** (state of the art: Altintas & Yellowley 1989 / Altintas 1992 tooth-period
averaging and time-series residuals of the feed-drive current; Tarng & Lee 1992
model-based thresholds; revolution-synchronous averaging against run-out):

1. *Angle-synchronous tooth-period features.* Each current is integrated over the spindle
   angle (trapezoidal, linear interpolation between samples) in sectors one tooth pitch
   ``w = 2 pi / z`` wide: ``F_k = (1 / w) * integral of I dphi over sector k``. The grid
   of a channel is centred ``theta = lag_*_deg + omega_set * lag_*_s`` past the angle at
   which a tooth is in the middle of its engagement arc (``engage_center_deg``): the
   current responds to a tooth's load with a lag (drive dynamics). Averaging over the
   angle, not over a number of samples, makes the feature independent of where the
   1 kHz samples fall.
2. *Run-out cancellation.* ``r_k = F_k - F_(k-z)``: the same tooth one revolution earlier.
   Radial run-out is a static per-tooth pattern and cancels.
3. *Transient cancellation.* Entry and exit transients, flux weakening and the settling
   tails after set-point changes move all teeth alike: the robust one-revolution trend
   ``m_k = median(r_(k-z) .. r_(k-1))`` is removed, ``d_k = r_k - m_k``. Together,
   ``F_(k-z) + m_k`` is a robust revolution-periodic predictor of ``F_k`` and ``d_k`` its
   residual (the role of the first-order adaptive AR filter of Altintas 1992, with a
   median so that one broken tooth does not pull the trend). A tooth that breaks in the
   middle of a pass spoils the reference of its next pass: when the reference sector
   itself dropped (score >= ``ref_suspect``), the sector is also compared with the same
   tooth two revolutions back and the larger drop counts.
4. *Threshold* per channel: ``thr = max(k_sigma * sigma, rel * G(f_tooth) * L, abs_min)``.
   ``sigma`` is the residual's robust scale: learned in the air (spindle steady at speed,
   feed at rest: 1.4826 x median ``|d|``, scaled to the sector length, a floor), then at
   the first arming and while cutting 1.4826 x the median ``|d|`` of the last
   ``sigma_window`` sectors below the warning level (a run-up or entry transient in the
   first sectors does not inflate it for long). ``L`` is the cutting share of the current
   (last revolution's mean minus the idle current) and ``rel`` a model-based fraction: a
   lost tooth takes away about one tooth's share of the load, i.e. of ``L`` in its sector
   (Tarng & Lee), seen through the drive's response ``G(f) = 1 / sqrt(1 + (f /
   resp_f)^2)`` at the tooth-passing frequency (the 300 Hz anti-alias filter and the
   drive loops smear a tooth's drop into its neighbours' sectors). A breakage is a
   **drop**: score ``s = -d / thr``.

   *Idle current*: measured in steady air only (every sector of a full history with the
   spindle within ``air_speed_tol`` of its set point and the feed at rest, at least one
   revolution; not in the spindle's run-up and flux-weakening transient, nor during a
   retract; the history must begin ``air_settle_s`` after the speed came on target, as the
   field still settles) and carried to another spindle speed by the ratio of a fitted no-load model
   ``I_0(n) = (idle_I_A_0 + idle_I_A_per_rpm n) max(1, n / idle_fw_rpm)`` (friction,
   flux weakening); without a measurement (the feed started during the spindle run-up)
   the model itself, and ``idle_I_MF`` for the feed.
5. *Decision.* An alarm when ``s >= 1`` on either channel, or when the scores of both
   channels for the same tooth pass sum to ``k_combined`` or more (independent noise).
   Sector ``k`` of a channel shows the tooth pass ``q = k + round((theta - delta) / w)``
   and tooth ``1 + (-q mod z)`` (spec A.3.1 numbering), where ``delta = drop_*_deg +
   omega_set * drop_*_s`` is where a lost tooth's drop peaks in that current (fitted).
   The tooth is named about one revolution after the alarm (:class:`DetectionEvent`):
   for every tooth, the spindle current averaged over one pitch centred where its loss
   shows (``drop_I_A_*``) in its passes from ``name_margin`` passes before the alarm's
   pass to ``name_margin - 1`` passes after one revolution, against its pass one
   revolution before that span; the largest drop names the tooth (a tooth that breaks
   inside its arc loses only part of its first pass). Only the spindle
   current names it: the torque of a tooth is symmetric about the middle of its arc, the
   x force is not (its drop moves with the cutter radius, i.e. the arc width).
6. *NC awareness.* Every change of a set point suspends the detector (the control knows
   its set points): ``settle_spindle_s`` after a spindle speed change, ``settle_feed_s``
   after a feed change, and until the measured spindle speed is within ``speed_tol``
   of its set point; then the histories refill (two revolutions). Without feed into
   the workpiece (``v_set <= 0``, e.g. a retract) or with the spindle at rest it is
   idle. A channel decides only with a cutting level ``L >= min_level_*``.

The table position (``feed_x.x_T``) may be in the samples; it is not needed.

Limits (see ``benchmarks/bench_detection.py``): blind during ``settle_*`` + two
revolutions after each set-point change and during the first learning revolution(s)
of a cut; the feed level ``L`` includes the table's sliding friction (the idle feed
current is learned at rest), which makes the feed threshold conservative for light cuts.

Outputs: :class:`DetectionEvent` (time, estimated tooth, channel, feature values) and a
:class:`DetectorStatus` (``OK``/``WARN``/``ERROR`` plus key-values) for a
``diagnostic_msgs/DiagnosticStatus``.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import asdict, dataclass, replace
from typing import Any, Mapping, Sequence

import numpy as np

from mc_sim_core.errors import ConfigError
from mc_sim_core.params import from_mapping, param
from mc_sim_diag.detector import ERROR, OK, WARN, Alarm, DetectorMixin, DetectorStatus, MachineInfo

TWO_PI = 2.0 * math.pi
CHANNELS = ("spindle.I_A", "feed_x.I_MF")
SHORT = {"spindle.I_A": "I_A", "feed_x.I_MF": "I_MF", "combined": "I_A+I_MF"}
REQUIRED = ("spindle.I_A", "feed_x.I_MF", "spindle.phi_SH", "nc.omega_M_set", "nc.v_set")



@dataclass(frozen=True)
class BreakageDetectorParams:
    """Detector settings ([PROP]: no paper gives them).

    Tuned on development sets of :mod:`mc_sim_bringup.dataset` (format 2, the wide generator),
    never on the benchmark seed 2024: seed 12345 (160 runs of the default ranges; 80
    shallow, fast cuts at twice the noise: a_p 0.3-0.8 mm, 1600-2400 rpm; 24 long healthy
    passes, 0.51 h), 60 runs of seed 777 all with the feed starting in the run-up, and the
    4 runs of ``test/test_score.py`` (seed 5) for the tooth naming. The no-load model
    ``idle_*`` is a least-squares fit to 40 simulated air runs (seed 99, spindle 3.5 s at
    speed, 445-2285 rpm; rms error 4.5 mA), ``resp_f_I_A`` a fit to the measured drop of a
    lost tooth relative to the cutting current against the tooth frequency, ``drop_I_A_*``
    the position that names the tooth best; ``k_sigma`` and ``k_combined`` hold the largest
    healthy score of the long passes at 0.88 (a breakage scores >= 1), for hours of cutting
    without a false alarm. Checked with ``benchmarks/bench_detection.py``. Also in
    ``config/diagnosis.yaml`` (``detector:``).
    """

    engage_center_deg: float = param("deg", "tooth angle phi_i at the middle of the engagement arc (270: "
                                     "cutter axis centred on the workpiece, spec A.7)", ge=0, lt=360, default=270.0)
    lag_I_A_s: float = param("s", "response lag of the spindle current to a tooth's load, time part [PROP]", ge=0,
                             le=0.05, default=6.0e-3)
    lag_I_MF_s: float = param("s", "response lag of the feed current to a tooth's load, time part [PROP]", ge=0,
                              le=0.05, default=3.0e-3)
    lag_I_A_deg: float = param("deg", "response lag of the spindle current, angle part (spindle angle) [PROP]",
                               ge=0, le=180, default=35.0)
    lag_I_MF_deg: float = param("deg", "response lag of the feed current, angle part (spindle angle) [PROP]",
                                ge=0, le=180, default=20.0)
    drop_I_A_deg: float = param("deg", "where a lost tooth shows in the spindle current: spindle angle past the "
                                "tooth's engagement centre, angle part (names the tooth, pairs the channels) "
                                "[PROP, fitted]", ge=-180, le=180, default=-5.0)
    drop_I_A_s: float = param("s", "the same, time part (times the spindle speed set point) [PROP, fitted]", ge=0,
                              le=0.05, default=10.5e-3)
    drop_I_MF_deg: float = param("deg", "where a lost tooth shows in the feed current, angle part [PROP, fitted]",
                                 ge=-180, le=180, default=-32.5)
    drop_I_MF_s: float = param("s", "the same, time part [PROP, fitted]", ge=0, le=0.05, default=9.0e-3)
    settle_spindle_s: float = param("s", "suspension after a spindle speed set-point change [PROP]", ge=0, le=10,
                                    default=0.3)
    settle_feed_s: float = param("s", "suspension after a feed set-point change [PROP]", ge=0, le=10,
                                 default=0.25)
    speed_tol: float = param("-", "relative spindle speed error below which the spindle counts as settled",
                             gt=0, le=1, default=0.02)
    k_sigma: float = param("-", "threshold in units of the learned residual scale [PROP]", ge=0, default=5.3)
    rel_I_A: float = param("-", "model-based threshold: fraction of the spindle cutting current [PROP]", ge=0,
                           le=2, default=0.42)
    rel_I_MF: float = param("-", "model-based threshold: fraction of the feed cutting current [PROP]", ge=0,
                            le=2, default=0.13)
    k_combined: float = param("-", "alarm also when the two channels' scores of the same tooth pass sum to at "
                              "least this [PROP]", gt=0, default=1.4)
    abs_min_I_A: float = param("A", "smallest threshold, spindle current [PROP]", gt=0, default=0.05)
    abs_min_I_MF: float = param("A", "smallest threshold, feed current [PROP]", gt=0, default=0.01)
    min_level_I_A: float = param("A", "cutting current below which the spindle channel does not decide", ge=0,
                                 default=0.2)
    min_level_I_MF: float = param("A", "cutting current below which the feed channel does not decide", ge=0,
                                  default=0.05)
    sigma_alpha: float = param("-", "EWMA weight of a new |d| in the residual scale (per sector; "
                               "only with sigma_window = 0)", gt=0, le=1,
                               default=0.02)
    learn_rev: float = param("rev", "revolutions of residuals that initialise the scale after the first arming",
                             ge=0, le=20, default=1.0)
    learn_sectors: int = param("-", "residuals of a scale estimate: the last ones in the air, and the fewest at "
                               "the first arming when no air estimate exists [PROP]", ge=1, kind=int, default=12)
    ref_suspect: float = param("-", "one-revolution score of the reference sector above which the sector is also "
                               "compared two revolutions back [PROP]", ge=0, default=0.3)
    air_speed_tol: float = param("-", "relative spindle speed error within which air sectors count for the noise "
                                 "estimate [PROP]", gt=0, le=1, default=0.003)
    air_settle_s: float = param("s", "air sectors (idle current, noise) count only when their whole history began at "
                                "least this long after the spindle came within air_speed_tol of its set point: the "
                                "field's flux-weakening transient goes on after the speed is on target (simulated MC5: "
                                "idle current off by up to 1.2 A in the first 0.1 s, within 0.05 A after 0.3 s) "
                                "[PROP, measured]", ge=0, le=10, default=0.3)
    idle_I_A_0: float = param("A", "no-load model of the spindle current (idle current of the spindle at speed, no "
                              "cut): I_0 = (idle_I_A_0 + idle_I_A_per_rpm n) max(1, n / idle_fw_rpm), n the spindle "
                              "speed set point; the current at zero speed [PROP, fitted from simulated air runs of "
                              "the MC5]", ge=0, le=20, default=0.8414)
    idle_I_A_per_rpm: float = param("A/rpm", "no-load model: rise of the idle current with the spindle speed (viscous "
                                    "friction) [PROP, fitted]", ge=0, le=0.01, default=5.576e-4)
    idle_fw_rpm: float = param("rpm", "no-load model: spindle speed above which flux weakening raises the idle "
                               "current in proportion to the speed [PROP, fitted]", gt=0, le=20000, default=1053.0)
    idle_I_MF: float = param("A", "feed current with the feed at rest, used when no air measurement exists (feed "
                             "started during the spindle run-up) [PROP]", ge=-5, le=5, default=0.0)
    resp_f_I_A: float = param("Hz", "corner of the spindle current's response to a tooth's load: the model-based "
                              "threshold rel_I_A L is scaled by 1 / sqrt(1 + (f_tooth / resp_f_I_A)^2), f_tooth the "
                              "tooth-passing frequency (anti-alias filter and drive loops attenuate the drop) "
                              "[PROP, fitted]", gt=0, le=10000, default=47.0)
    resp_f_I_MF: float = param("Hz", "the same for the feed current (its drop relative to its level, which holds "
                               "the table friction, was found flat up to 200 Hz) [PROP, fitted]", gt=0, le=10000,
                               default=1000.0)
    sigma_window: int = param("-", "residuals of the running scale: median |d| of the last sigma_window sectors "
                              "below the warning level (0: EWMA with sigma_alpha) [PROP]", ge=0, le=10000, kind=int,
                              default=200)
    name_margin: int = param("-", "tooth naming: every tooth's passes from name_margin passes before the alarm's "
                             "pass q0 to name_margin - 1 passes after q0 + z (about one revolution after the alarm) "
                             "are compared with its pass one revolution before that span, in the spindle current "
                             "averaged over one pitch centred where a lost tooth's drop shows (drop_I_A_*); the "
                             "largest drop names the tooth [PROP]", ge=1, le=8, kind=int, default=2)
    warn_ratio: float = param("-", "score above which the status is WARN", gt=0, le=1, default=0.6)
    latch: bool = param("-", "stay in ERROR after the first detection (false: re-learn and go on; "
                        "benchmarks count every alarm)", kind=bool, default=True)

    def lag(self, ch: str) -> float:
        return self.lag_I_A_s if ch == "spindle.I_A" else self.lag_I_MF_s

    def lag_angle(self, ch: str) -> float:
        return math.radians(self.lag_I_A_deg if ch == "spindle.I_A" else self.lag_I_MF_deg)

    def drop_angle(self, ch: str, omega: float) -> float:
        """Spindle angle (rad) past a tooth's engagement centre at which its loss shows in ``ch``."""
        if ch == "spindle.I_A":
            return math.radians(self.drop_I_A_deg) + omega * self.drop_I_A_s
        return math.radians(self.drop_I_MF_deg) + omega * self.drop_I_MF_s

    def rel(self, ch: str) -> float:
        return self.rel_I_A if ch == "spindle.I_A" else self.rel_I_MF

    def abs_min(self, ch: str) -> float:
        return self.abs_min_I_A if ch == "spindle.I_A" else self.abs_min_I_MF

    def min_level(self, ch: str) -> float:
        return self.min_level_I_A if ch == "spindle.I_A" else self.min_level_I_MF

    def response(self, ch: str, f_tooth: float) -> float:
        """Relative response (0, 1] of the channel's current to a tooth's load at ``f_tooth`` Hz."""
        fc = self.resp_f_I_A if ch == "spindle.I_A" else self.resp_f_I_MF
        return 1.0 / math.sqrt(1.0 + (f_tooth / fc) ** 2)

    def idle_model(self, ch: str, omega: float) -> float:
        """No-load current (A) of the channel at the spindle speed ``omega`` (rad/s)."""
        if ch != "spindle.I_A":
            return self.idle_I_MF
        n = abs(omega) * 60.0 / TWO_PI
        return (self.idle_I_A_0 + self.idle_I_A_per_rpm * n) * max(1.0, n / self.idle_fw_rpm)


def load_params(data: Any, source: str = "detector", prefix: str = "detector") -> BreakageDetectorParams:
    """Validate a mapping of detector settings (unknown / out-of-range keys: ConfigError)."""
    return from_mapping(BreakageDetectorParams, data, source, prefix)


def load_params_file(path: str, section: str = "detector") -> BreakageDetectorParams:
    """Detector settings from section ``section`` of a YAML file (``config/diagnosis.yaml``)."""
    from mc_sim_core.yamlio import load_yaml, require_mapping

    data = require_mapping(load_yaml(path), str(path), "")
    if section not in data:
        raise ConfigError(str(path), section, "missing section with the breakage detector settings")
    return load_params(data[section] or {}, str(path), section)


@dataclass(frozen=True)
class DetectionEvent:
    """One detected breakage.

    Attributes:
        t: time of the sample at which it was detected, s.
        t_sector: end of the tooth sector that showed the drop, s (interpolated).
        tooth: estimated broken tooth (1-based, spec A.3.1 numbering): the tooth with the
            largest drop of the spindle current over about one revolution after the alarm
            (module docstring, step 5); refined in :attr:`BreakageDetector.events` and the
            status once that revolution is seen. The event returned by ``update`` at the
            moment of detection carries ``tooth_at_detection``.
        tooth_at_detection: estimate at the moment of detection (the detecting pass).
        channel: signal that decided (``spindle.I_A`` or ``feed_x.I_MF``).
        score: ``-d / threshold`` (>= 1).
        d: trend-free revolution residual of the sector feature, A.
        threshold: the threshold used, A.
        level: cutting share of the current, A.
        sigma: learned residual scale, A.
        phi_SH: spindle angle at detection, rad.
        sector: sector counter of the channel.
    """

    t: float
    t_sector: float
    tooth: int
    channel: str
    score: float
    d: float
    threshold: float
    level: float
    sigma: float
    phi_SH: float
    sector: int
    tooth_at_detection: int = 0

    def as_dict(self) -> dict:
        return asdict(self)


def _median(values: deque) -> float:
    srt = sorted(values)
    n = len(srt)
    return srt[n // 2] if n % 2 else 0.5 * (srt[n // 2 - 1] + srt[n // 2])


class _Channel:
    """Sector integration and residual logic of one current channel."""

    def __init__(self, name: str, z: int, p: BreakageDetectorParams) -> None:
        self.name = name
        self.z = z
        self.p = p
        self.w = TWO_PI / z
        self.idle: float | None = None  # idle current measured in steady air, A
        self.idle_w = 0.0  # spindle speed set point of that measurement, rad/s
        self.air_sum = 0.0  # steady air sectors at the set point air_w: sum of F and count
        self.air_n = 0
        self.air_w = math.nan
        self.abs_mean: float | None = None  # EWMA of |d| (sigma / 1.2533)
        self.n_learn = 0
        self.air: deque = deque(maxlen=p.learn_sectors)  # last |d| in the air (spindle at speed, no feed)
        self.air_T = 0.0  # their sector duration, s
        self.learn: list[float] = []  # |d| of the first arming
        self.absw: deque = deque(maxlen=max(1, p.sigma_window))  # last |d| while cutting (robust scale)
        self.reset_grid(0.0, 0)

    # --- sector grid ---
    def reset_grid(self, b0: float, shift: int = 0) -> None:
        """New sector grid with boundaries at b0 + k w; histories and the partial sector dropped.
        Sector k belongs to tooth 1 + (-(k + shift) mod z)."""
        self.b0 = b0
        self.shift = shift
        self.k_next: int | None = None  # index of the next boundary
        self.acc = 0.0
        self.complete = False
        self.F: deque = deque(maxlen=3 * self.z + 1)
        self.r: deque = deque(maxlen=self.z)
        self.r2: deque = deque(maxlen=self.z)
        self.s1: deque = deque(maxlen=self.z)  # one-revolution scores of the last z sectors
        self.last: dict[str, float] = {}

    def feed(self, t0: float, phi0: float, x0: float, t1: float, phi1: float, x1: float) -> list:
        """Integrate the interval; returns closed sectors as (k, F, t_end)."""
        out = []
        if not phi1 > phi0:
            return out
        if self.k_next is None:
            self.k_next = int(math.floor((phi0 - self.b0) / self.w)) + 1
        while True:
            pb = self.b0 + self.k_next * self.w
            if pb > phi1:
                break
            frac = (pb - phi0) / (phi1 - phi0)
            xb = x0 + (x1 - x0) * frac
            tb = t0 + (t1 - t0) * frac
            self.acc += 0.5 * (x0 + xb) * (pb - phi0)
            if self.complete:
                out.append((self.k_next - 1, self.acc / self.w, tb))
            self.complete = True
            self.acc = 0.0
            phi0, x0, t0 = pb, xb, tb
            self.k_next += 1
        self.acc += 0.5 * (x0 + x1) * (phi1 - phi0)
        return out

    # --- residuals ---
    def idle_at(self, w_set: float) -> float:
        """Idle (no-load) current at the spindle speed set point ``w_set`` (rad/s), A: the one
        measured in steady air, carried to ``w_set`` by the no-load model's ratio, else the
        no-load model itself (e.g. the feed started during the spindle run-up)."""
        model = self.p.idle_model(self.name, w_set)
        if self.idle is None:
            return model
        if self.name != "spindle.I_A":
            return self.idle
        ref = self.p.idle_model(self.name, self.idle_w)
        return self.idle * model / ref if ref > 0 else self.idle

    def level(self, w_set: float) -> float:
        if len(self.F) < self.z + 1:
            return float("nan")
        prev = list(self.F)[-self.z - 1:-1]
        return abs(sum(prev) / self.z - self.idle_at(w_set))

    def sigma(self) -> float:
        return 1.2533 * self.abs_mean if self.abs_mean is not None else 0.0

    def air_sigma(self, T_sector: float) -> float:
        """Residual scale of the noise measured in the air (robust: 1.4826 x the median |d|
        of the last ``learn_sectors`` air sectors, after the spindle's start-up transient),
        scaled to sectors of ``T_sector`` s (a sector mean of white noise scales with
        1 / sqrt(samples per sector))."""
        if len(self.air) < self.p.learn_sectors:
            return 0.0
        return 1.4826 * _median(self.air) * math.sqrt(self.air_T / T_sector)


class BreakageDetector(DetectorMixin):
    """Streaming tool-breakage detector for a z-tooth cutter.

    Implements :class:`mc_sim_diag.detector.Detector`; its :attr:`score` is the largest
    decision value of the sectors closed by the last sample: ``max(s, total / k_combined)``
    of every deciding sector (``s`` its channel's score, ``total`` the two channels' sum for
    the same tooth pass once both are scored), so ``score >= 1`` is the alarm rule.

    Args:
        params: detector settings.
        z: number of teeth (equally spaced).
        motor_per_spindle: ratio main motor speed / spindle speed (i_B i_G; 1.5 for the MC5).
        trace: keep every sector's values in :attr:`trace` (tuning, plots).
    """

    requires = REQUIRED
    optional = ("spindle.omega_SH",)
    params_class = BreakageDetectorParams
    config_section = "detector"
    tool_kind = "cutter"
    machine_data = ("z", "gear_ratio")

    @classmethod
    def create(cls, params: BreakageDetectorParams | None, machine: MachineInfo) -> "BreakageDetector":
        """A detector for the cutter ``machine.z`` on a spindle with ``machine.gear_ratio``."""
        if machine.z is None or machine.gear_ratio is None:
            raise ConfigError("detector", "z" if machine.z is None else "gear_ratio",
                              "missing: the tooth breakage detector needs the tooth count and the gear ratio")
        return cls(params, machine.z, machine.gear_ratio)

    def __init__(self, params: BreakageDetectorParams | None = None, z: int = 6, motor_per_spindle: float = 1.5,
                 *, trace: bool = False) -> None:
        if not (isinstance(z, (int, np.integer)) and 1 <= int(z) <= 64):
            raise ConfigError("detector", "z", f"{z!r}: expected a whole number of teeth in [1, 64]")
        if not motor_per_spindle > 0:
            raise ConfigError("detector", "motor_per_spindle", f"{motor_per_spindle!r}: expected a ratio > 0")
        self.p = params or BreakageDetectorParams()
        self.z = int(z)
        self.ratio = float(motor_per_spindle)
        self.trace: list[dict] | None = [] if trace else None
        self.reset()

    def reset(self) -> None:
        """Forget everything (histories, idle currents, learned scales, alarms)."""
        self.ch = {c: _Channel(c, self.z, self.p) for c in CHANNELS}
        self.prev: tuple | None = None  # (t, phi, {channel: value})
        self.sp: tuple | None = None  # (omega_M_set, v_set)
        self.suspend_until = -math.inf
        self._stale = True
        self._settled = False
        self.state = "IDLE"
        self.events: list[DetectionEvent] = []
        self._t = 0.0
        self._event_now: DetectionEvent | None = None
        self.learned = False
        self._pending: dict[int, dict[str, float]] = {}
        self._ident: dict | None = None  # tooth identification after a detection
        self._relearn = False
        self._w_set = 0.0
        self._t_unsteady = math.inf
        self._score_now = math.nan
        self._v_set = 0.0
        self._buf_phi: deque = deque()
        self._buf_x: deque = deque()

    # ------------------------------------------------------------------
    def _rearm(self, w_set: float) -> None:
        self._w_set = w_set
        c0 = math.radians(self.p.engage_center_deg)
        w = TWO_PI / self.z
        for name, ch in self.ch.items():
            theta = self.p.lag_angle(name) + w_set * self.p.lag(name)  # sector centre past a tooth's centre
            # sector k shows the tooth whose centre + drop angle is nearest to the sector centre
            ch.reset_grid(c0 + theta - 0.5 * w, int(round((theta - self.p.drop_angle(name, w_set)) / w)))
        self._pending.clear()

    def _pass_centre(self, q: int) -> float:
        """Spindle angle (rad, in the encoder's count) at which pass q's loss shows in the spindle current."""
        return math.radians(self.p.engage_center_deg) + q * TWO_PI / self.z + \
            self.p.drop_angle("spindle.I_A", self._w_set)

    def _name_tooth(self) -> int | None:
        """The tooth with the largest drop of the spindle current in one of its passes of the
        naming span against its pass one revolution before the span (``name_margin``); None
        if the buffered samples do not cover the span."""
        if len(self._buf_phi) < 2:
            return None
        z, m, q0 = self.z, self.p.name_margin, self._ident["q"]
        w = TWO_PI / z
        P = np.fromiter(self._buf_phi, float)
        X = np.fromiter(self._buf_x, float)
        lo = self._pass_centre(q0 - m - z) - 0.5 * w
        hi = self._pass_centre(q0 + z + m - 1) + 0.5 * w
        if P[0] > lo or P[-1] < hi:
            return None
        g = np.linspace(-0.5 * w, 0.5 * w, 17)

        def mean(q: int) -> float:  # pitch mean around pass q's drop position (linear interpolation)
            return float(np.mean(np.interp(self._pass_centre(q) + g, P, X)))

        best, best_drop = None, -math.inf
        for q_ref in range(q0 - m - z, q0 - m):
            ref = mean(q_ref)
            # its largest drop: a tooth that broke inside its arc lost only part of that pass
            drop = max(ref - mean(q) for q in range(q_ref + z, q0 + z + m, z))
            if drop > best_drop:
                best, best_drop = int(1 + ((-q_ref) % z)), drop
        return best

    def _finish_naming(self) -> None:
        """Name the tooth of the pending detection (keep the estimate at detection if the
        span was not observed)."""
        i = self._ident["index"]
        if i < len(self.events):
            tooth = self._name_tooth()
            if tooth is not None:
                self.events[i] = replace(self.events[i], tooth=tooth)
        self._ident = None
        self._relearn = not self.p.latch  # fresh histories at the end of this update

    def update(self, t: float, sample: Mapping[str, float]) -> DetectionEvent | None:
        """Process one sample (time ``t`` in s); returns an event on a new detection."""
        try:
            phi = float(sample["spindle.phi_SH"])
            w_m_set = float(sample["nc.omega_M_set"])
            v_set = float(sample["nc.v_set"])
            x = {c: float(sample[c]) for c in CHANNELS}
        except KeyError as exc:
            raise KeyError(f"sample lacks {exc.args[0]!r}; needed: {', '.join(REQUIRED)}") from None
        p = self.p
        self._score_now = math.nan
        w_set = w_m_set / self.ratio  # spindle speed set point, rad/s
        self._v_set = v_set
        omega = sample.get("spindle.omega_SH")
        if omega is None and self.prev is not None and t > self.prev[0]:
            omega = (phi - self.prev[1]) / (t - self.prev[0])
        omega = float(omega) if omega is not None else 0.0
        # --- set-point changes -> suspend; a new sector grid when monitoring resumes
        sp = (w_m_set, v_set)
        if sp != self.sp:
            spindle_changed = self.sp is None or sp[0] != self.sp[0]
            settle = p.settle_spindle_s if spindle_changed else p.settle_feed_s
            self.suspend_until = max(self.suspend_until, t + settle)
            self.sp = sp
            self._stale = True
            self._settled = False
        # settled: once per change, when the settling time is over and the speed is on target
        # (afterwards speed deviations, e.g. from a breakage itself, do not suspend)
        if not self._settled and w_set > 0 and t >= self.suspend_until and abs(omega - w_set) <= p.speed_tol * w_set:
            self._settled = True
        settled = self._settled and w_set > 0
        if not (w_set > 0 and abs(omega - w_set) <= p.air_speed_tol * w_set):
            self._t_unsteady = t
        if self.state == "ALARM" and p.latch:
            mode = "ALARM"
        elif not settled:
            mode = "SUSPENDED" if w_set > 0 else "IDLE"
        elif v_set <= 0:
            mode = "IDLE_SPINDLE"  # spindle at speed, no feed into the workpiece: learn idle currents
        else:
            mode = "ARMED"
        if mode == "ALARM" and self._ident is not None and not self._stale:
            mode = "ARMED"  # keep integrating until the tooth is named
        feeding = mode in ("ARMED", "IDLE_SPINDLE")
        if feeding and (self._stale or self.state not in ("ARMED", "IDLE_SPINDLE", "ALARM")):
            self._rearm(w_set)
            self._stale = False
        if mode != "ALARM" and not (self.state == "ALARM" and p.latch):
            self.state = mode
        if self._ident is not None and mode != "ARMED":  # suspended before the span's end: name it now
            self._finish_naming()
        event = None
        if self.prev is not None and feeding:
            t0, phi0, x0 = self.prev
            for name, ch in self.ch.items():
                for k, F, t_end in ch.feed(t0, phi0, x0[name], t, phi, x[name]):
                    ev = self._sector(ch, k, F, t_end, t, phi, mode)
                    if ev is not None and event is None:
                        event = ev
        self.prev = (t, phi, x)
        if feeding:  # spindle current and angle of the last revolutions, for naming the tooth
            self._buf_phi.append(phi)
            self._buf_x.append(x["spindle.I_A"])
            keep = phi - (4.0 + 3.0 / self.z) * TWO_PI
            while self._buf_phi and self._buf_phi[0] < keep:
                self._buf_phi.popleft()
                self._buf_x.popleft()
        else:
            self._buf_phi.clear()
            self._buf_x.clear()
        if self._ident is not None and phi >= self._ident["phi_end"]:
            self._finish_naming()
        if self._relearn:  # not latched: re-learn the new pattern (fresh histories, same grid)
            self._relearn = False
            for ch in self.ch.values():
                ch.reset_grid(ch.b0, ch.shift)
            self._pending.clear()
        if event is not None:
            self.events.append(event)
            if p.latch:
                self.state = "ALARM"
        self._t = float(t)
        self._event_now = event
        return event

    @property
    def status(self) -> DetectorStatus:
        """Current diagnostic status (built on demand: level, message, key-values)."""
        return self._build_status(self._t, self._event_now)

    @property
    def score(self) -> float:
        """Decision score of the last sample (alarm at >= 1); NaN if it closed no deciding sector."""
        return self._score_now

    def alarms(self) -> list[Alarm]:
        """The detections as :class:`~mc_sim_diag.detector.Alarm` (tooth as refined)."""
        return [Alarm(t=e.t, score=e.score, tooth=e.tooth, channel=e.channel)
                for e in self.events]

    def _sector(self, ch: _Channel, k: int, F: float, t_end: float, t: float, phi: float, mode: str):
        p = self.p
        z = self.z
        if mode == "IDLE_SPINDLE":
            # spindle at speed in the air: idle current, and the residual scale of pure noise,
            # only from sectors whose whole history (2 revolutions + 1 sector) had the spindle
            # within air_speed_tol of its set point and the feed at rest: after the run-up and
            # the flux-weakening transient (not during a retract)
            ch.F.append(F)
            T_sec = TWO_PI / self.z / self._w_set
            steady = self._v_set == 0.0 and t_end - (2 * z + 1) * T_sec - self._t_unsteady >= p.air_settle_s
            if steady:
                if ch.air_w != self._w_set:
                    ch.air_sum, ch.air_n, ch.air_w = 0.0, 0, self._w_set
                ch.air_sum += F
                ch.air_n += 1
                if ch.air_n >= z:  # at least one steady revolution
                    ch.idle, ch.idle_w = ch.air_sum / ch.air_n, self._w_set
            if len(ch.F) > z:
                r = F - ch.F[-1 - z]
                if len(ch.r) == z and steady:
                    ch.air.append(abs(r - _median(ch.r)))
                    ch.air_T = T_sec
                ch.r.append(r)
            return None
        ch.F.append(F)
        if len(ch.F) <= z:
            return None
        r = F - ch.F[-1 - z]
        r2 = F - ch.F[-1 - 2 * z] if len(ch.F) > 2 * z else None
        event = None
        rec = None
        if len(ch.r) == z:
            d1 = r - _median(ch.r)
            L = ch.level(self._w_set)
            sig = max(ch.sigma(), ch.air_sigma(TWO_PI / z / self._w_set))
            resp = p.response(ch.name, self._w_set * z / TWO_PI)
            thr = max(p.k_sigma * sig, p.rel(ch.name) * resp * L, p.abs_min(ch.name))
            d = d1
            # a breakage during a pass spoils the one-revolution reference of the next pass:
            # if that reference sector already dropped, compare two revolutions back as well
            if r2 is not None and len(ch.r2) == z and len(ch.s1) == z and ch.s1[0] >= p.ref_suspect:
                d = min(d1, r2 - _median(ch.r2))
            score = -d / thr
            ch.s1.append(-d1 / thr)
            deciding = self.learned and L >= p.min_level(ch.name)
            ch.last = rec = {"F": F, "d": d, "d1": d1, "thr": thr, "L": L, "sigma": sig, "score": score, "t": t_end,
                             "k": k}
            if deciding:
                q = k + ch.shift  # tooth pass index: the same tooth pass in both channels
                pend = self._pending.setdefault(q, {})
                pend[ch.name] = score
                total = sum(pend.values()) if len(pend) == len(CHANNELS) else -math.inf
                value = max(score, total / p.k_combined)
                if not value <= self._score_now:  # also replaces NaN
                    self._score_now = value
                for old_q in [j for j in self._pending if j < q - z]:
                    del self._pending[old_q]
                if self._ident is None and (score >= 1.0 or total >= p.k_combined):
                    name = ch.name if score >= 1.0 else "combined"
                    tooth = int(1 + ((-q) % z))
                    event = DetectionEvent(t=float(t), t_sector=float(t_end), tooth=tooth, channel=name,
                                           score=float(score if score >= 1.0 else total / p.k_combined), d=float(d),
                                           threshold=float(thr), level=float(L), sigma=float(sig),
                                           phi_SH=float(phi), sector=int(k), tooth_at_detection=tooth)
                    self._ident = {"q": q, "index": len(self.events),
                                   "phi_end": self._pass_centre(q + z + p.name_margin - 1) + 0.5 * TWO_PI / z}
            # residual scale: learn while below the warning level
            if abs(-d1 / thr) < p.warn_ratio or not self.learned:
                a = abs(d1)
                if not self.learned:
                    ch.learn.append(a)  # robust start: 1.4826 x median |d| (as sigma = 1.2533 x mean |d|)
                    ch.n_learn = len(ch.learn)
                    ch.abs_mean = 1.4826 / 1.2533 * _median(ch.learn)
                elif p.sigma_window > 0:  # robust running scale: median |d| of the last sigma_window
                    if not ch.absw:
                        ch.absw.extend(ch.learn[-p.sigma_window:])
                    ch.absw.append(a)
                    ch.abs_mean = 1.4826 / 1.2533 * _median(ch.absw)
                else:
                    ch.abs_mean = a if ch.abs_mean is None else (1 - p.sigma_alpha) * ch.abs_mean + p.sigma_alpha * a
            if not self.learned and all(c.n_learn >= max(p.learn_rev * z, 0 if len(c.air) >= p.learn_sectors
                                                         else p.learn_sectors) for c in self.ch.values()):
                self.learned = True
        ch.r.append(r)
        if r2 is not None:
            ch.r2.append(r2)
        if self.trace is not None and rec is not None:
            self.trace.append({"channel": ch.name, **rec})
        return event

    def _build_status(self, t: float, event: DetectionEvent | None) -> DetectorStatus:
        vals: dict[str, Any] = {"state": self.state, "t": float(t)}
        for name, ch in self.ch.items():
            s = SHORT[name]
            if ch.last:
                vals[f"score_{s}"] = ch.last["score"]
                vals[f"threshold_{s}"] = ch.last["thr"]
                vals[f"level_{s}"] = ch.last["L"]
            if self._w_set > 0:  # the idle current in use at the set speed, and where it comes from
                vals[f"idle_{s}"] = ch.idle_at(self._w_set)
                vals[f"idle_source_{s}"] = "air" if ch.idle is not None else "model"
        if self.events:
            e = self.events[-1]
            vals.update({"t_detect": e.t, "tooth": e.tooth, "channel": e.channel, "detections": len(self.events)})
        if self.state == "ALARM":
            e = self.events[-1]
            return DetectorStatus(ERROR, f"tool breakage: tooth {e.tooth} at t = {e.t:.4f} s "
                                  f"({SHORT[e.channel]} score {e.score:.2f})", vals)
        if event is not None:  # not latched: report this sample, then go on
            return DetectorStatus(ERROR, f"tool breakage: tooth {event.tooth} at t = {event.t:.4f} s", vals)
        top = max((ch.last.get("score", 0.0) for ch in self.ch.values() if ch.last), default=0.0)
        if self.state == "ARMED" and self.learned and top >= self.p.warn_ratio:
            return DetectorStatus(WARN, f"tooth-load drop at {top:.0%} of the threshold", vals)
        msg = {"ARMED": "monitoring" if self.learned else "learning", "SUSPENDED": "suspended after a set-point "
               "change", "IDLE": "idle (spindle at rest)", "IDLE_SPINDLE": "idle (no feed), learning idle "
               "currents"}[self.state]
        return DetectorStatus(OK, msg, vals)


def detect(t: Sequence[float] | np.ndarray, signals: Mapping[str, np.ndarray], z: int,
           params: BreakageDetectorParams | None = None, motor_per_spindle: float = 1.5,
           detector: BreakageDetector | None = None) -> list[DetectionEvent]:
    """Run a fresh detector over recorded arrays; identical to streaming the samples.

    Args:
        t: sample times, s, shape (n,).
        signals: arrays (n,) for the keys in :data:`REQUIRED` (``spindle.omega_SH`` optional).
        z: number of teeth.
        params: detector settings.
        motor_per_spindle: i_B i_G.
        detector: use this (fresh) detector instead, e.g. one with ``trace=True``.
    """
    det = detector or BreakageDetector(params, z, motor_per_spindle)
    keys = [k for k in (*REQUIRED, "spindle.omega_SH") if k in signals]
    missing = [k for k in REQUIRED if k not in signals]
    if missing:
        raise KeyError(f"signals lack {', '.join(missing)}")
    cols = [np.asarray(signals[k], dtype=float).tolist() for k in keys]
    tt = np.asarray(t, dtype=float).tolist()
    for i, ti in enumerate(tt):
        det.update(ti, {k: c[i] for k, c in zip(keys, cols)})
    return list(det.events)
