"""Insert-fracture detection for the CNC lathe (spec part B) from the spindle motor current.

Pure Python / numpy, no rclpy: a diagnosis node feeds :meth:`FractureDetector.update` one
sample per message; :func:`detect_fracture` runs the very same code over recorded arrays, so
streaming and offline results are identical. Like the milling tool-breakage detector
(:mod:`mc_sim_diag.breakage`) it implements the detector interface
(:class:`mc_sim_diag.detector.Detector`): ``update(t, sample) -> event | None``, ``.status``
(a :class:`~mc_sim_diag.detector.DetectorStatus`, OK / WARN / ERROR with key-values),
``.score``, ``.alarms()``, ``.events``, ``.reset()``; so a ROS node drives either the same way.

**Inputs** (what a CNC monitor knows; never forces or ground truth), keyed by signal name:

* ``spindle.I_S``: spindle motor (armature) current, measured, A (1 kHz);
* ``spindle.omega_S``: spindle speed from the spindle encoder, rad/s;
* ``nc.omega_M_set``: NC motor speed set point, rad/s (spindle set point / Gamma);
* ``nc.d``: depth-of-cut set point, m (``<= 0``: tool out of the workpiece);
* ``nc.f``: feed set point, m/rev.

**What a fracture looks like.** A turning insert cuts continuously: no tooth periodicity.
A fracture is a sudden, lasting step of the tangential force: a chipped edge cuts harder
(force factor about 1.1 .. 1.6), a lost edge stops cutting (factor 0). The spindle drive
answers a load step with the dynamics of its speed loop: the current lags, overshoots by
~20 % after ~30 ms and settles in ~0.15 s, with the 118 Hz belt mode on top; if the drive
is at its voltage limit (high speed or heavy cut) the current follows a load step only with
the mechanical time constant (~0.5 s) while the speed droops instead.

**Method.**

1. *Load-current observer.* ``I_L = I_S - k_J domega_S/dt - k_v omega_S``: the motor current
   minus the share that accelerates the drive train (``k_J = (J_SM / Gamma + Gamma J_S) / K_T``,
   the inertia referred to the spindle speed) and the viscous friction (``k_v = (Gamma B_S +
   B_SM / Gamma) / K_T``); machine data, the defaults are the lathe's spec B.7 values. What
   remains is the cutting load plus a constant (Coulomb) friction. This is the classic
   disturbance-observer view of the load: a load step is a step in ``I_L`` within a few ms,
   whatever the speed loop does (no overshoot, no 0.15 s settling, also at the voltage limit
   and during speed changes), so detection is faster and the blind windows after set-point
   changes are shorter than with the bare current. ``k_J = k_v = 0`` gives the bare current
   (then use ``settle_load_s`` >= 0.15 s).
2. *Moving mean* of ``I_L`` over ``window_s`` (17 ms = two periods of the 118 Hz belt mode,
   which therefore averages out, and 17 samples of sensor noise). With the telescoped
   derivative the window mean is ``mean(I_S) - k_J (omega_end - omega_start) / T - k_v
   mean(omega_S)``: no noisy per-sample differentiation.
3. *NC awareness.* Any change of a set point (speed, depth, feed; the tool's entry and exit
   are changes of ``d``) starts a new segment: the detector is blind for ``settle_load_s``
   (depth / feed / entry / exit) or ``settle_speed_s`` (speed) and whenever the current is
   clipped (``|I_S| >= I_max_A``: ADC range or current limit, e.g. while braking after a
   speed step), then learns the segment's baseline. The spindle speed need not be on its
   set point (the observer removes the acceleration current; at the voltage limit it never
   is); only the idle level in the air is learned with the spindle within ``speed_tol``.
4. *Baseline and noise.* The baseline is the mean of the settled window means that ended one
   window length ago or earlier (the current window and the baseline never share samples;
   whole windows, so the belt ripple of the speed derivative cancels in the baseline too),
   over a sliding reference of ``ref_s`` (growing at the start of a segment; decisions start
   once ``learn_min_s`` of it exist). It is frozen while the score is above ``warn_ratio``,
   for at most ``hold_s``: a fracture is a step that crosses the threshold within about one
   window, whereas slow drifts (wear; an error of the observer's inertia while the drive
   creeps at its voltage limit, a few A/s) must be followed. A sliding reference instead of
   a long learned mean: with a 20 % inertia error and the drive at its voltage limit a
   learned baseline drifted into false alarms in ``bench_lathe_detection.py``. The noise is
   a robust sigma of the raw samples, ``1.4826 median |Delta I_S| / sqrt(2)`` over the last
   ``sigma_window_s`` of settled samples (first differences remove the level), so the moving
   mean's deviation from the baseline has ``sigma_x = sigma sqrt(1/W + 1/N_baseline)``.
5. *Decision.* ``dev = mean - baseline`` against
   ``thr = max(k_sigma sigma_x, rel_min L, abs_min_A) + inertia_tol k_J |alpha - alpha_ref|``.
   ``L`` is the cutting share of the current (baseline minus the idle level learned in the
   air); the model-based part ``rel_min L``: a fracture changes the cutting force by a
   *fraction* of itself (>= 15 %), so the threshold scales with the cutting load. The last
   term is the observer's uncertainty: an inertia error of ``inertia_tol`` (25 %: chuck and
   workpiece vary) leaves that share of the change of the acceleration current between the
   reference and the window (``alpha``: the windows' mean spindle accelerations) in
   ``dev``; it matters only where the drive accelerates, e.g. when it leaves its voltage
   limit. An alarm when ``|dev| >= thr`` for ``persist_s``; both directions count: ``up``
   (harder cutting) and ``down`` (less or no cutting while the NC still cuts). WARN while
   ``|dev| >= warn_ratio thr``, ERROR on an alarm.
6. *No-cut check* (model-based, covers the blind windows): when a cutting segment's
   baseline is first available, its cutting share must be at least ``no_cut_rel`` times the
   share expected from the previous cutting segment scaled with the NC set points,
   ``L_prev (d / d_prev)^a_d (f / f_prev)^a_f`` (Kienzle-type power law; the force does not
   depend on the speed), and at least ``no_cut_abs_A`` after an entry without a previous
   cut. This finds an insert lost at the entry or during a set-point change; smaller steps
   within a blind window are not found (the power law is too coarse for them).

Outputs: :class:`FractureEvent` (detection time, onset estimate, direction, step in A and
relative to the cutting share, estimated force factor) and the status.

Limits: blind for ``settle_* + 2 window_s + learn_min_s`` (0.11 s after a depth / feed
change, the entry or the exit, 0.17 s after a speed change, longer while the current is
clipped) except for the no-cut check; a fracture within the last ~10 ms before the NC
ends the cut is not seen; the observer needs the drive-train inertia to within
``inertia_tol`` (checked with k_J 20 % off in the benchmark: no false alarm, no extra miss).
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

__all__ = ["ERROR", "OK", "WARN", "REQUIRED", "DetectorStatus", "FractureDetector", "FractureDetectorParams",
           "FractureEvent", "detect_fracture", "load_params", "load_params_file"]

#: the step estimate is refined when the moving window lies this long past the onset (the
#: belt mode and the sensor filter have decayed), s
REFINE_S = 0.01

REQUIRED = ("spindle.I_S", "spindle.omega_S", "nc.omega_M_set", "nc.d", "nc.f")


@dataclass(frozen=True)
class FractureDetectorParams:
    """Insert-fracture detector settings ([PROP]: no paper gives them).

    The observer gains are machine data of the lathe (spec B.7); the thresholds were set on
    the B.8 cases of ``test_fracture.py`` and checked on randomized runs with
    ``benchmarks/bench_lathe_detection.py``.
    """

    sample_rate_hz: float = param("Hz", "rate of the samples fed in (sets the window lengths in samples)", gt=0,
                                  default=1000.0)
    window_s: float = param("s", "moving-mean window (two periods of the 118 Hz belt mode) [PROP]", gt=0, le=0.2,
                            default=0.017)
    k_J: float = param("A·s²/rad", "inertia compensation (J_SM / Gamma + Gamma J_S) / K_T: current per spindle "
                       "acceleration; 0: off", ge=0, default=0.155)
    k_v: float = param("A·s/rad", "viscous-friction compensation (Gamma B_S + B_SM / Gamma) / K_T: current per "
                       "spindle speed; 0: off", ge=0, default=0.02)
    inertia_tol: float = param("-", "relative uncertainty of k_J: the threshold grows by inertia_tol k_J |change of "
                               "the acceleration between the reference and the window| [PROP]", ge=0, le=2,
                               default=0.25)
    spindle_per_motor: float = param("-", "spindle speed / motor speed (Gamma; reports the spindle set point)",
                                     gt=0, default=0.5)
    settle_load_s: float = param("s", "blind time after a depth / feed set-point change, the entry and the exit "
                                 "[PROP]", ge=0, le=10, default=0.06)
    settle_speed_s: float = param("s", "blind time after a spindle speed set-point change [PROP]", ge=0, le=10,
                                  default=0.12)
    speed_tol: float = param("-", "relative spindle speed error within which the idle current is learned in the "
                             "air", gt=0, le=1, default=0.02)
    learn_min_s: float = param("s", "baseline length before the first decision of a segment [PROP]", gt=0, le=5,
                               default=0.02)
    ref_s: float = param("s", "length of the sliding baseline (reference) window [PROP]", gt=0, le=10,
                         default=0.06)
    hold_s: float = param("s", "longest time the baseline stays frozen while the score is above warn_ratio "
                          "(then it tracks again: slow drifts are no fracture) [PROP]", gt=0, le=10, default=0.05)
    k_sigma: float = param("-", "threshold in units of the noise of the moving mean vs. the baseline [PROP]",
                           ge=0, default=6.0)
    rel_min: float = param("-", "model-based threshold: fraction of the cutting share of the current [PROP]",
                           ge=0, le=2, default=0.06)
    abs_min_A: float = param("A", "smallest threshold [PROP]", gt=0, default=0.1)
    persist_s: float = param("s", "time the step must stay above the threshold [PROP]", ge=0, le=1,
                             default=0.003)
    warn_ratio: float = param("-", "score above which the status is WARN and the baseline / noise freeze", gt=0,
                              le=1, default=0.6)
    sigma_window_s: float = param("s", "settled samples of the robust noise estimate", gt=0, le=10, default=0.5)
    sigma_floor_A: float = param("A", "smallest noise sigma of one sample (quantisation)", ge=0, default=0.005)
    I_max_A: float = param("A", "|I_S| at or above this counts as clipped (ADC range / current limit): blind",
                           gt=0, default=45.0)
    no_cut_rel: float = param("-", "no-cut check: alarm when a new cutting segment's share is below this times "
                              "the share expected from the previous cut [PROP]", ge=0, le=1, default=0.35)
    no_cut_abs_A: float = param("A", "no-cut check after an entry without a previous cut: smallest cutting share "
                                "[PROP]", ge=0, default=0.3)
    a_d: float = param("-", "no-cut check: exponent of the depth of cut in the expected cutting force", ge=0,
                       le=3, default=1.0)
    a_f: float = param("-", "no-cut check: exponent of the feed in the expected cutting force", ge=0, le=3,
                       default=0.8)
    latch: bool = param("-", "stay in ERROR after the first detection (false: re-learn and go on; benchmarks "
                        "count every alarm)", kind=bool, default=True)

    def check(self, source: str, prefix: str) -> None:
        """Cross-field checks (called by ``from_mapping`` and the detector)."""
        key = f"{prefix}.ref_s" if prefix else "ref_s"
        if self.ref_s < self.learn_min_s:
            raise ConfigError(source, key, f"{self.ref_s!r} s must be at least learn_min_s = {self.learn_min_s!r} s")
        if round(self.window_s * self.sample_rate_hz) < 2:
            raise ConfigError(source, f"{prefix}.window_s" if prefix else "window_s",
                              f"{self.window_s!r} s holds fewer than 2 samples at {self.sample_rate_hz:g} Hz")


def load_params(data: Any, source: str = "fracture_detector", prefix: str = "fracture_detector"
                ) -> FractureDetectorParams:
    """Validate a mapping of detector settings (unknown / out-of-range keys: ConfigError)."""
    return from_mapping(FractureDetectorParams, data, source, prefix)


def load_params_file(path: str, section: str = "fracture_detector") -> FractureDetectorParams:
    """Detector settings from section ``section`` of a YAML file (all keys optional)."""
    from mc_sim_core.yamlio import load_yaml, require_mapping

    data = require_mapping(load_yaml(path), str(path), "")
    if section not in data:
        raise ConfigError(str(path), section, "missing section with the fracture detector settings")
    return load_params(data[section] or {}, str(path), section)


@dataclass(frozen=True)
class FractureEvent:
    """One detected insert fracture.

    Attributes:
        t: time of the sample at which it was detected, s.
        t_onset: estimated onset: start of the excursion of the moving mean above a quarter
            of the threshold, minus the sample period, s.
        direction: ``"up"`` (harder cutting) or ``"down"`` (less or no cutting).
        check: ``"step"`` (step against the segment baseline) or ``"no_cut"`` (a new
            segment's cutting share far below the expected one).
        step_A: step of the load current (moving mean minus baseline), A. Refined in
            :attr:`FractureDetector.events` (and the status) once the moving window lies
            entirely after the onset and the first ringing (``window_s`` + 10 ms after the onset); the event
            returned by ``update`` carries the value at detection, as ``step_at_detection_A``.
        step_rel: ``step_A`` relative to the cutting share ``level_A``.
        factor_est: estimated force factor ``1 + step_rel`` (0: the tool stopped cutting).
        level_A: cutting share of the current before the fracture (baseline minus idle), A.
        baseline_A: baseline of the load current, A.
        threshold_A: threshold used, A.
        sigma_A: noise sigma of the moving mean vs. the baseline, A.
        score: ``step / threshold`` at detection (signed).
        d, f: NC depth of cut (m) and feed (m/rev) set points.
        omega_S_set: NC spindle speed set point, rad/s.
        omega_S: measured spindle speed, rad/s.
        step_at_detection_A: ``step_A`` at the moment of detection, A.
    """

    t: float
    t_onset: float
    direction: str
    check: str
    step_A: float
    step_rel: float
    factor_est: float
    level_A: float
    baseline_A: float
    threshold_A: float
    sigma_A: float
    score: float
    d: float
    f: float
    omega_S_set: float
    omega_S: float
    step_at_detection_A: float = 0.0

    def as_dict(self) -> dict:
        return asdict(self)


def _median(values) -> float:
    srt = sorted(values)
    n = len(srt)
    return srt[n // 2] if n % 2 else 0.5 * (srt[n // 2 - 1] + srt[n // 2])


class FractureDetector(DetectorMixin):
    """Streaming insert-fracture detector for a lathe spindle (see the module docstring).

    Implements :class:`mc_sim_diag.detector.Detector`. Its :attr:`score` is the persisted
    step score: ``max(min(s), min(-s))`` over the last ``persist_s`` of step scores ``s =
    dev / thr`` (so ``score >= 1`` is the step alarm rule), or, at the no-cut check, the
    ratio ``limit / L`` of the expected to the found cutting share (alarm at >= 1, at most
    1000); NaN for a sample without a decision.

    Args:
        params: detector settings (default :class:`FractureDetectorParams`).
        trace: keep every decision sample's values in :attr:`trace` (tuning, plots).
    """

    requires = REQUIRED
    optional = ()
    params_class = FractureDetectorParams
    config_section = "fracture_detector"
    tool_kind = "insert"
    machine_data = ()

    @classmethod
    def create(cls, params: FractureDetectorParams | None, machine: MachineInfo) -> "FractureDetector":
        """A detector with settings ``params`` (the machine data are settings of its own: k_J, k_v)."""
        return cls(params)

    def __init__(self, params: FractureDetectorParams | None = None, *, trace: bool = False) -> None:
        self.p = params or FractureDetectorParams()
        self.p.check("fracture_detector", "")
        p = self.p
        self.W = int(round(p.window_s * p.sample_rate_hz))
        self.n_min = max(1, int(round(p.learn_min_s * p.sample_rate_hz)))
        self.n_ref = max(self.n_min, int(round(p.ref_s * p.sample_rate_hz)))
        self.persist_n = max(1, int(round(p.persist_s * p.sample_rate_hz)))
        self.sigma_n = max(10, int(round(p.sigma_window_s * p.sample_rate_hz)))
        self.trace: list[dict] | None = [] if trace else None
        self.reset()

    # ------------------------------------------------------------------
    def reset(self) -> None:
        """Forget everything (windows, baselines, idle level, noise, alarms)."""
        self.state = "IDLE"
        self.events: list[FractureEvent] = []
        self.sp: tuple[float, float, float] | None = None
        self.win: deque = deque(maxlen=self.W + 1)  # (t, I, omega): window + the sample before it
        self.xhist: deque = deque(maxlen=self.W + 1)  # (t, window mean, window start, acceleration)
        self.dI: deque = deque(maxlen=self.sigma_n)  # |I_k - I_(k-1)| of settled samples
        self._sigma: float | None = None
        self._dI_new = 0
        self.prev_valid: tuple[float, float] | None = None  # (t, I) of the previous valid sample
        self.t_blind_until = -math.inf
        self._t_air_blind = -math.inf  # idle learning: spindle at speed since the settling time
        self.idle: float | None = None
        self.cut_ref: tuple[float, float, float] | None = None  # (L, d, f) of the last verified cut
        self._t = 0.0
        self._event_now: FractureEvent | None = None
        self._last: dict[str, float] = {}
        self._refine: dict | None = None
        self._score_now = math.nan
        self._new_segment()

    def _new_segment(self) -> None:
        self._recent: deque = deque(maxlen=self.persist_n)  # last step scores (the persistence rule)
        self.base: float | None = None
        self.n_base = 0
        self.ref: deque = deque(maxlen=self.n_ref)  # (window mean, acceleration)
        self.alpha_ref = 0.0
        self._t_freeze: float | None = None
        self._run = 0
        self._run_sign = 0
        self._t_exc: float | None = None
        self._checked = False
        self._alarmed_segment = False
        self._last = {}

    # ------------------------------------------------------------------
    def _sigma_raw(self) -> float:
        """Robust noise sigma of one sample (recomputed every 10 new differences: cheaper, and
        as deterministic as the sample stream)."""
        if self._sigma is None or self._dI_new >= 10 or (self._dI_new and len(self.dI) < 100):
            s = 1.4826 * _median(self.dI) / math.sqrt(2.0) if len(self.dI) >= 10 else 0.0
            self._sigma = max(s, self.p.sigma_floor_A)
            self._dI_new = 0
        return self._sigma

    def _window_mean(self) -> tuple[float, float]:
        """Load current over the moving window (telescoped derivative) and the window's mean
        spindle acceleration (rad/s²)."""
        p = self.p
        w = self.win
        t0, _, w0 = w[0]
        t1, _, w1 = w[-1]
        sI = 0.0
        sw = 0.0
        for i in range(1, len(w)):
            sI += w[i][1]
            sw += w[i][2]
        n = len(w) - 1
        alpha = (w1 - w0) / (t1 - t0) if t1 > t0 else 0.0
        return sI / n - p.k_J * alpha - p.k_v * sw / n, alpha

    def _baseline_add(self, x: float, alpha: float) -> None:
        """Add the window mean that ended one window length ago (its samples are disjoint from
        the current window) to the sliding reference. Means of whole windows, not single
        compensated samples: the derivative of the belt-mode ripple of the speed would not
        cancel over an arbitrary number of samples."""
        self.n_base += 1
        self.ref.append((x, alpha))
        n = len(self.ref)
        self.base = sum(r[0] for r in self.ref) / n
        self.alpha_ref = sum(r[1] for r in self.ref) / n

    # ------------------------------------------------------------------
    def update(self, t: float, sample: Mapping[str, float]) -> FractureEvent | None:
        """Process one sample (time ``t`` in s); returns an event on a new detection."""
        try:
            I = float(sample["spindle.I_S"])
            omega = float(sample["spindle.omega_S"])
            w_m_set = float(sample["nc.omega_M_set"])
            d = float(sample["nc.d"])
            f = float(sample["nc.f"])
        except KeyError as exc:
            raise KeyError(f"sample lacks {exc.args[0]!r}; needed: {', '.join(REQUIRED)}") from None
        p = self.p
        t = float(t)
        event = None
        self._score_now = math.nan
        # --- set-point changes: a new segment, blind for the settling time
        sp = (w_m_set, d, f)
        if sp != self.sp:
            old = self.sp
            speed_changed = old is None or old[0] != w_m_set
            settle = p.settle_speed_s if speed_changed else p.settle_load_s
            if old is not None and old[1] > 0 and old[2] > 0 and self._verified_level() is not None:
                self.cut_ref = (self._verified_level(), old[1], old[2])
            self.sp = sp
            self.t_blind_until = max(self.t_blind_until, t + settle)
            self._refine = None
            self._new_segment()
        spindle_on = w_m_set > 0
        cutting = spindle_on and d > 0 and f > 0
        valid = math.isfinite(I) and math.isfinite(omega) and abs(I) < p.I_max_A
        if not valid:
            # clipped / missing: restart settling, drop the window
            self.t_blind_until = max(self.t_blind_until, t + p.settle_speed_s)
            self.win.clear()
            self.xhist.clear()
            self.prev_valid = None
            self._refine = None
            keep = self._alarmed_segment
            self._new_segment()
            self._alarmed_segment = keep
        settled = spindle_on and t >= self.t_blind_until
        if self.state == "ALARM" and p.latch:
            mode = "ALARM"
        elif not spindle_on:
            mode = "IDLE"
        elif not settled:
            mode = "SETTLING"
        elif cutting:
            mode = "MONITORING" if self.n_base >= self.n_min else "LEARNING"
        elif d <= 0:
            mode = "AIR"
        else:
            mode = "DWELL"  # in the workpiece without feed: neither cut nor air
        if valid:
            self.win.append((t, I, omega))
            x = None
            old = None  # the window mean of one window length ago, for the baseline
            if len(self.win) == self.win.maxlen:
                x, alpha = self._window_mean()
                self.xhist.append((t, x, self.win[1][0], alpha))
                if len(self.xhist) == self.xhist.maxlen and self.xhist[0][2] >= self.t_blind_until:
                    old = (self.xhist[0][1], self.xhist[0][3])
            if settled and self.prev_valid is not None and mode != "ALARM":
                score_ok = abs(self._last.get("score", 0.0)) < p.warn_ratio
                if score_ok:
                    self.dI.append(abs(I - self.prev_valid[1]))
                    self._dI_new += 1
            self.prev_valid = (t, I)
            if mode in ("MONITORING", "LEARNING") and x is not None:
                event = self._decide(t, x, alpha, omega, old, sp, mode)
            elif mode == "AIR" and abs(omega - w_m_set * p.spindle_per_motor) > p.speed_tol * w_m_set * \
                    p.spindle_per_motor:
                # spindle not at speed (run-up, voltage limit): no idle level until it has been at
                # speed for the settling time (cutting segments are not affected)
                self._t_air_blind = t + p.settle_speed_s
                self._new_segment()
            elif mode == "AIR" and old is not None and self.xhist[0][2] >= self._t_air_blind:
                self._baseline_add(*old)
                if self.n_base >= self.n_min:
                    self.idle = self.base
                    self._last = {"baseline": self.base, "mean": x}
            if self._refine is not None and x is not None:
                self._do_refine(t, x)
        if mode != "ALARM" or not p.latch:
            self.state = mode
        if event is not None:
            self.events.append(event)
            if p.latch:
                self.state = "ALARM"
            else:  # re-learn the new level as a new segment (no second alarm for it)
                self.t_blind_until = max(self.t_blind_until, t + p.settle_load_s)
                keep = self._alarmed_segment
                self._new_segment()
                self._alarmed_segment = keep
        self._t = t
        self._event_now = event
        return event

    def _verified_level(self) -> float | None:
        """Cutting share of the current segment if it was monitored without an alarm."""
        if self.base is None or self.n_base < self.n_min or self._alarmed_segment:
            return None
        return self._level(self.base)

    def _level(self, base: float) -> float:
        return max(base - self.idle, 0.0) if self.idle is not None else max(base, 0.0)

    def _decide(self, t: float, x: float, alpha: float, omega: float, old: tuple[float, float] | None, sp,
                mode: str) -> FractureEvent | None:
        p = self.p
        event = None
        if self.n_base >= self.n_min and self.base is not None:
            base = self.base
            L = self._level(base)
            sig = self._sigma_raw() * math.sqrt(1.0 / self.W + 1.0 / len(self.ref))
            # observer uncertainty: an inertia error of inertia_tol leaves that share of the
            # change of the acceleration current between the reference and the window
            thr = (max(p.k_sigma * sig, p.rel_min * L, p.abs_min_A)
                   + p.inertia_tol * p.k_J * abs(alpha - self.alpha_ref))
            dev = x - base
            score = dev / thr
            self._last = {"mean": x, "baseline": base, "level": L, "threshold": thr, "sigma": sig, "score": score}
            if self.trace is not None:
                self.trace.append({"t": t, **self._last})
            # onset: start of the excursion above a quarter of the threshold
            if abs(score) >= 0.25:
                if self._t_exc is None:
                    self._t_exc = t - 1.0 / p.sample_rate_hz
            else:
                self._t_exc = None
            self._recent.append(score)
            if len(self._recent) == self.persist_n:
                self._score_now = max(min(self._recent), -max(self._recent))
            sign = 1 if score >= 1.0 else (-1 if score <= -1.0 else 0)
            if sign != 0 and sign == self._run_sign:
                self._run += 1
            else:
                self._run = 1 if sign != 0 else 0
                self._run_sign = sign
            if not self._checked:
                self._checked = True
                if not self._alarmed_segment:
                    event = self._no_cut_check(t, omega, sp, base, L, thr, sig)
            if event is None and self._run >= self.persist_n:
                if not self._alarmed_segment:  # the level before the fracture is the reference of the
                    self.cut_ref = (L, sp[1], sp[2])  # no-cut check of later segments
                rel = dev / L if L > 0 else math.inf * (1 if dev > 0 else -1)
                event = self._event(t, self._t_exc if self._t_exc is not None else t, "step", dev, rel, L, base, thr,
                                    sig, score, sp, omega)
                self._refine = {"index": len(self.events), "t_onset": event.t_onset, "base": base, "L": L}
            # freeze the baseline during an excursion, but not for longer than hold_s: a
            # fracture crosses the threshold within about one window; a slower excursion is
            # a drift (e.g. an inertia error of the observer while the drive creeps at its
            # voltage limit), which the baseline must follow
            if abs(score) >= p.warn_ratio:
                if self._t_freeze is None:
                    self._t_freeze = t
                frozen = t - self._t_freeze <= p.hold_s
            else:
                self._t_freeze = None
                frozen = False
        else:
            frozen = False
        if not frozen and old is not None:
            self._baseline_add(*old)
        if mode == "LEARNING" and self.base is not None and self.n_base >= self.n_min and not self._last:
            self._last = {"mean": x, "baseline": self.base, "level": self._level(self.base)}
        return event

    def _no_cut_check(self, t, omega, sp, base, L, thr, sig) -> FractureEvent | None:
        p = self.p
        if self.idle is None:
            return None
        _, d, f = sp
        if self.cut_ref is not None:
            L0, d0, f0 = self.cut_ref
            expected = L0 * (d / d0) ** p.a_d * (f / f0) ** p.a_f
            limit = p.no_cut_rel * expected
        else:
            expected = math.nan
            limit = p.no_cut_abs_A
        value = min(limit / L, 1000.0) if L > 0 else 1000.0
        if not value <= self._score_now:
            self._score_now = value
        if not L < limit:
            return None
        step = L - expected if math.isfinite(expected) else -limit
        rel = step / expected if math.isfinite(expected) and expected > 0 else -1.0
        return self._event(t, t, "no_cut", step, rel, expected if math.isfinite(expected) else L, base, thr, sig,
                           step / thr, sp, omega, factor=L / expected if math.isfinite(expected) and expected > 0
                           else 0.0)

    def _event(self, t, t_onset, check, step, rel, L, base, thr, sig, score, sp, omega, factor=None) -> FractureEvent:
        self._alarmed_segment = True
        if factor is None:
            factor = max(0.0, 1.0 + rel) if math.isfinite(rel) else math.inf
        return FractureEvent(t=float(t), t_onset=float(t_onset), direction="up" if step > 0 else "down", check=check,
                             step_A=float(step), step_rel=float(rel), factor_est=float(factor), level_A=float(L),
                             baseline_A=float(base), threshold_A=float(thr), sigma_A=float(sig), score=float(score),
                             d=float(sp[1]), f=float(sp[2]), omega_S_set=float(sp[0] * self.p.spindle_per_motor),
                             omega_S=float(omega), step_at_detection_A=float(step))

    def _do_refine(self, t: float, x: float) -> None:
        r = self._refine
        if r["index"] >= len(self.events):  # the event is appended after _decide returns
            return
        if t < r["t_onset"] + self.p.window_s + REFINE_S:
            return
        ev = self.events[r["index"]]
        step = x - r["base"]
        L = r["L"]
        rel = step / L if L > 0 else ev.step_rel
        self.events[r["index"]] = replace(ev, step_A=float(step), step_rel=float(rel),
                                          factor_est=float(max(0.0, 1.0 + rel)),
                                          direction="up" if step > 0 else "down")
        self._refine = None

    # ------------------------------------------------------------------
    @property
    def score(self) -> float:
        """Decision score of the last sample (alarm at >= 1); NaN if it decided nothing."""
        return self._score_now

    def alarms(self) -> list[Alarm]:
        """The detections as :class:`~mc_sim_diag.detector.Alarm` (insert 1, onset estimate)."""
        return [Alarm(t=e.t, score=abs(e.score), tooth=1, channel=e.check, t_onset=e.t_onset) for e in self.events]

    @property
    def status(self) -> DetectorStatus:
        """Current diagnostic status (built on demand: level, message, key-values)."""
        vals: dict[str, Any] = {"state": self.state, "t": float(self._t)}
        for k in ("score", "threshold", "baseline", "level", "sigma", "mean"):
            if k in self._last:
                vals[k] = float(self._last[k])
        if self.idle is not None:
            vals["idle"] = float(self.idle)
        if self.events:
            e = self.events[-1]
            vals.update({"t_detect": e.t, "t_onset": e.t_onset, "direction": e.direction, "check": e.check,
                         "step_A": e.step_A, "step_rel": e.step_rel, "factor_est": e.factor_est,
                         "detections": len(self.events)})
        ev = self.events[-1] if self.state == "ALARM" else self._event_now
        if ev is not None:
            return DetectorStatus(ERROR, _describe(ev), vals)
        score = abs(self._last.get("score", 0.0))
        if self.state == "MONITORING" and score >= self.p.warn_ratio:
            return DetectorStatus(WARN, f"cutting-load step at {score:.0%} of the threshold", vals)
        msg = {"MONITORING": "monitoring", "LEARNING": "learning the cutting level", "SETTLING": "blind after a "
               "set-point change", "IDLE": "idle (spindle at rest)", "AIR": "idle (tool out of the workpiece), "
               "learning the idle current", "DWELL": "in the workpiece without feed: not monitored",
               "ALARM": "insert fracture"}[self.state]
        return DetectorStatus(OK, msg, vals)


def _describe(e: FractureEvent) -> str:
    if e.check == "no_cut":
        what = "tool not cutting (cutting load far below the expected one)"
    elif e.direction == "down" and e.factor_est < 0.35:
        what = "tool stopped cutting"
    else:
        what = f"cutting load {e.step_rel:+.0%}"
    return f"insert fracture at t = {e.t:.4f} s: {what} ({e.step_A:+.2f} A)"


def detect_fracture(t: Sequence[float] | np.ndarray, signals: Mapping[str, np.ndarray],
                    params: FractureDetectorParams | None = None,
                    detector: FractureDetector | None = None) -> list[FractureEvent]:
    """Run a fresh detector over recorded arrays; identical to streaming the samples.

    Args:
        t: sample times, s, shape (n,).
        signals: arrays (n,) for the keys in :data:`REQUIRED`.
        params: detector settings.
        detector: use this (fresh) detector instead, e.g. one with ``trace=True``.
    """
    missing = [k for k in REQUIRED if k not in signals]
    if missing:
        raise KeyError(f"signals lack {', '.join(missing)}")
    det = detector or FractureDetector(params)
    cols = [np.asarray(signals[k], dtype=float).tolist() for k in REQUIRED]
    tt = np.asarray(t, dtype=float).tolist()
    for i, ti in enumerate(tt):
        det.update(ti, {k: c[i] for k, c in zip(REQUIRED, cols)})
    return list(det.events)
