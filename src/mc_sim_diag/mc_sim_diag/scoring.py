"""Score any detector (:mod:`mc_sim_diag.detector`) on a labelled data set: ``mc-sim score``.

Pure numpy (matplotlib only for the figures), no rclpy. The per-run evaluation
(:func:`evaluate_run`) is the one the benchmarks use (``benchmarks/bench_detection.py``,
``bench_lathe_detection.py``), so a score and a benchmark agree. Definitions (also in
docs/diagnosis.md):

* **fault time** ``t_fault``: the labelled breakage (fracture) time; **onset** ``t_onset``:
  milling: the start of the first pass the broken tooth misses completely (label
  ``t_onset``), turning: the fracture time.
* **detection**: the first alarm at or after ``t_fault``. Its **delay** in spindle
  revolutions is ``max(0, (phi(t_alarm) - phi(t_onset)) / 2 pi)`` (``phi``: the encoder's
  spindle angle, interpolated), in tooth passes ``z`` times that, in seconds ``max(0,
  t_alarm - t_onset)``; an alarm before the onset (in the partially missed pass) has delay
  0 and counts as *partial*. The same from ``t_fault`` are reported for information.
  **Detected within one revolution**: delay <= 1 revolution.
* **false alarm**: any alarm before ``t_fault`` (any alarm of a healthy run). **Cutting
  time** of a run: from the first contact (else the feed start) to the end of the cut (else
  the run's end), cut short at ``t_fault``. Rate = false alarms / cutting hours, with the
  exact one-sided 95 % Poisson upper bound (:func:`poisson_upper`; 0 events in T hours:
  -ln(0.05) / T = 3.0 / T).
* **SNR** of a breakage (from the data set's bags, :func:`breakage_snr`): ``dI / (sigma /
  sqrt(N))`` with ``dI`` the step of the revolution-mean spindle current that losing the
  tooth causes (its mean torque ``r_i F_c,i`` over the revolution before ``t_break``, ground
  truth, referred to the motor by the gear ratio and to the current by ``mean I_A / mean
  M_M`` over that revolution), ``sigma`` the rms of the spindle current sensor's noise and
  quantisation (``sqrt(noise_rms^2 + lsb^2 / 12)``, the bag's sensor metadata) and ``N`` the
  samples per revolution: the visibility of the lost load in one revolution's mean.
* **ROC**: the alarm rule ``score >= lambda`` swept over the score trace of one pass
  (:attr:`Detector.score`; ``lambda = 1`` is the detector's own threshold, ``lambda``
  scales it): a broken run is detected at ``lambda`` when its score reaches ``lambda``
  between ``t_fault`` and one revolution after the onset; a healthy run is a false positive
  when its score reaches ``lambda`` anywhere; false alarms per hour count the decisions
  with ``score >= lambda`` before ``t_fault``. Exact for a detector whose state does not
  depend on its own alarms (the baseline); for the built-ins an approximation away from
  ``lambda = 1`` (after an alarm they re-learn, and their noise estimates freeze above the
  warning level).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from mc_sim_core.errors import ConfigError
from mc_sim_diag.detector import BUILTIN, Alarm, Detector, MachineInfo, class_name, load_detector_class, \
    params_from_file, undeclared_channel, without_latch

#: thresholds of the ROC sweep, as factors on the detector's own threshold
LAMBDAS = (0.25, 0.35, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.1, 1.25, 1.5, 2.0, 2.5, 3.0, 4.0, 6.0, 10.0)
#: SNR bins of the detection-probability curve, dB
SNR_EDGES_DB = (-math.inf, 10.0, 20.0, 25.0, 30.0, 35.0, 40.0, 45.0, 50.0, math.inf)


# ---------------------------------------------------------------------------------------
# statistics
# ---------------------------------------------------------------------------------------
def poisson_upper(k: int, conf: float = 0.95) -> float:
    """Exact one-sided upper confidence limit of a Poisson mean after ``k`` events: the ``mu``
    with ``P(X <= k | mu) = 1 - conf`` (= half the ``conf`` quantile of chi-square with
    ``2 k + 2`` degrees of freedom; -ln(1 - conf) for k = 0, 3.0 at 95 %)."""
    if k < 0 or int(k) != k:
        raise ValueError(f"k = {k!r}: expected a whole number >= 0")
    if not 0.0 < conf < 1.0:
        raise ValueError(f"conf = {conf!r}: expected a value in (0, 1)")
    target = 1.0 - conf

    def cdf(mu: float) -> float:
        term = math.exp(-mu)
        s = term
        for j in range(1, int(k) + 1):
            term *= mu / j
            s += term
        return s

    lo, hi = 0.0, max(4.0, 2.0 * k + 4.0)
    while cdf(hi) > target:
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if cdf(mid) > target:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def rate_with_bound(k: int, hours: float, conf: float = 0.95) -> tuple[float, float]:
    """(events per hour, its one-sided ``conf`` upper bound); NaN for no time."""
    if not hours > 0:
        return math.nan, math.nan
    return k / hours, poisson_upper(k, conf) / hours


def stats(values: Sequence[float]) -> dict[str, float | None]:
    """Median, 95th percentile (linear interpolation) and max; None for no values."""
    a = np.asarray(list(values), dtype=float)
    if not a.size:
        return {"median": None, "p95": None, "max": None}
    return {"median": float(np.median(a)), "p95": float(np.percentile(a, 95)), "max": float(a.max())}


# ---------------------------------------------------------------------------------------
# one run
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RunTruth:
    """Ground truth and conditions of one run (times in s).

    Attributes:
        index: run number.
        broken: the run has a fault.
        t_fault: fault time (breakage / fracture), None for a healthy run.
        t_onset: reference of the delay (milling: first completely missed pass; turning:
            ``t_fault``).
        tooth: broken tooth (1-based) if labelled.
        z: teeth of the cutter (1 for a turning insert): passes per revolution.
        t_cut_start, t_cut_end: the run's cutting time (false-alarm exposure).
        conditions: labels for the breakdowns (``z``, ``rpm``, ``a_p_mm``, ...).
        snr: SNR of the fault (see the module docstring), None if not known.
    """

    index: int
    broken: bool
    t_fault: float | None
    t_onset: float | None
    tooth: int | None
    z: int
    t_cut_start: float
    t_cut_end: float
    conditions: dict = field(default_factory=dict)
    snr: float | None = None


#: the splits ``mc-sim score --split`` takes (``labels.json`` runs carry ``train`` or ``test``)
SPLITS = ("all", "train", "test")
#: what a report records of its data set
DATASET_KEYS = ("path", "seed", "n", "split", "runs_in_split", "test_fraction", "generator_version",
                "generator_format", "machine")

#: label columns of ``mc-sim dataset`` kept as conditions of a run
CONDITION_KEYS = ("z", "rpm", "rpm_after", "a_p_mm", "fz_mm", "noise_scale", "change", "t_change", "exit",
                  "radius_mm", "material", "feed_in_runup", "long",
                  # the lathe's (``mc-sim dataset --machine lathe``)
                  "d_mm", "f_mm", "force_factor")


def truth_from_labels(row: Mapping[str, Any], snr: float | None = None) -> RunTruth:
    """:class:`RunTruth` of a row of ``labels.json`` (or ``asdict`` of a ``RunSpec``)."""
    broken = bool(row["broken"])
    c0 = row.get("t_first_contact")
    c1 = row.get("t_cut_end")
    onset = row.get("t_onset")
    return RunTruth(index=int(row["index"]), broken=broken, t_fault=float(row["t_break"]) if broken else None,
                    t_onset=(float(onset) if onset is not None else float(row["t_break"])) if broken else None,
                    tooth=int(row["tooth"]) if broken and row.get("tooth") is not None else None, z=int(row["z"]),
                    t_cut_start=float(c0 if c0 is not None else row["t_feed"]),
                    t_cut_end=float(c1 if c1 is not None else row["duration"]),
                    conditions={k: row[k] for k in CONDITION_KEYS if k in row}, snr=snr)


@dataclass
class RunResult:
    """Outcome of one run (see the module docstring for the definitions).

    Attributes:
        truth: the run's :class:`RunTruth`.
        alarms: every alarm (:meth:`Detector.alarms`).
        events: the detector's own event objects (``detector.events`` if it has them).
        false: alarms before ``t_fault``.
        cut_s: false-alarm exposure, s.
        detected: the first alarm at or after ``t_fault``: ``alarm``, ``index`` (in
            ``alarms``), ``delay_s``, ``rev``, ``passes``, ``delay_from_fault_s``,
            ``rev_from_fault``, ``passes_from_fault``, ``partial``, ``tooth_ok``; None if none.
        healthy_max: largest score before ``t_fault`` (NaN: none).
        window_max: largest score from ``t_fault`` to one revolution after the onset.
        fa_counts: decisions with ``score >= lambda`` before ``t_fault``, per ``LAMBDAS`` value.
        info: the caller's own data about the run (e.g. a benchmark's run spec).
    """

    truth: RunTruth
    alarms: list[Alarm]
    events: list
    false: list[Alarm]
    cut_s: float
    detected: dict | None
    healthy_max: float
    window_max: float
    fa_counts: list[int]
    info: Any = None

    @property
    def within_1_rev(self) -> bool:
        return self.detected is not None and self.detected["rev"] <= 1.0


def spindle_angle(t: np.ndarray, signals: Mapping[str, np.ndarray]) -> np.ndarray:
    """Cumulative spindle angle, rad: ``spindle.phi_SH`` (milling encoder), else the speed
    ``spindle.omega_S`` / ``spindle.omega_SH`` integrated (trapezoidal, from 0)."""
    if "spindle.phi_SH" in signals:
        return np.asarray(signals["spindle.phi_SH"], dtype=float)
    for k in ("spindle.omega_S", "spindle.omega_SH"):
        if k in signals:
            w = np.asarray(signals[k], dtype=float)
            return np.concatenate([[0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * np.diff(t))])
    raise KeyError("signals lack a spindle angle or speed (spindle.phi_SH, spindle.omega_S or spindle.omega_SH)")



def stream(detector: Any, t: np.ndarray, signals: Mapping[str, np.ndarray], source: str = "",
           where: str = "") -> tuple[np.ndarray, np.ndarray, list]:
    """Feed one run, sample by sample, to ``detector`` (each sample holds the channels it
    declares: ``requires`` and the ``optional`` ones present). Returns the times (n,), its
    score after each sample (n,) and its alarms.

    Raises:
        KeyError: ``signals`` lack a required channel.
        ConfigError: the detector read a channel it did not declare (naming ``source``, the
            detector as given, and ``where``, the run; :func:`~mc_sim_diag.detector.undeclared_channel`).
    """
    keys = [k for k in (*detector.requires, *detector.optional) if k in signals]
    missing = [k for k in detector.requires if k not in signals]
    if missing:
        raise KeyError(f"signals lack {', '.join(missing)}")
    tt = np.asarray(t, dtype=float)
    cols = [np.asarray(signals[k], dtype=float).tolist() for k in keys]
    score = np.full(tt.size, np.nan)
    ti, sample = math.nan, {}
    try:
        for i, ti in enumerate(tt.tolist()):
            sample = {k: c[i] for k, c in zip(keys, cols)}
            detector.update(ti, sample)
            score[i] = detector.score
    except KeyError as exc:
        err = undeclared_channel(exc, detector, sample, ti, source or class_name(type(detector)), where)
        if err is None:
            raise
        raise err from None
    alarms = list(detector.alarms())
    return tt, score, alarms


def evaluate_run(detector: Detector, t: Sequence[float] | np.ndarray, signals: Mapping[str, np.ndarray],
                 truth: RunTruth, lambdas: Sequence[float] = LAMBDAS, *, source: str = "",
                 where: str = "") -> RunResult:
    """Stream one run through a fresh ``detector`` and score it against ``truth``.

    Args:
        detector: a fresh detector (non-latching, so that every alarm counts).
        t: sample times, s, shape (n,).
        signals: arrays (n,) holding the detector's ``requires`` (and ``optional``) channels
            and a spindle angle or speed.
        truth: the run's ground truth.
        lambdas: thresholds of the ROC sweep (factors on the detector's own threshold).
        source, where: the detector as given (``--detector``) and the run (``run 3 (bag)``),
            named by the ConfigError raised when the detector reads a channel it did not
            declare (:func:`~mc_sim_diag.detector.undeclared_channel`).
    """
    tt, score, alarms = stream(detector, t, signals, source, where)
    phi = spindle_angle(tt, signals)

    def angle(x: float) -> float:
        return float(np.interp(x, tt, phi))

    t_end_ok = truth.t_fault if truth.broken else math.inf
    false = [a for a in alarms if a.t < t_end_ok]
    cut_s = max(0.0, min(truth.t_cut_end, t_end_ok) - truth.t_cut_start)
    detected = None
    window_max = math.nan
    if truth.broken:
        hits = [i for i, a in enumerate(alarms) if a.t >= truth.t_fault]
        if hits:
            a = alarms[hits[0]]
            raw = (angle(a.t) - angle(truth.t_onset)) / (2 * math.pi)
            rev = max(0.0, raw)
            rev_f = (angle(a.t) - angle(truth.t_fault)) / (2 * math.pi)
            detected = {"alarm": a, "index": hits[0], "rev": rev, "passes": rev * truth.z,
                        "delay_s": max(0.0, a.t - truth.t_onset), "rev_from_fault": rev_f,
                        "passes_from_fault": rev_f * truth.z, "delay_from_fault_s": a.t - truth.t_fault,
                        "partial": raw < 0, "tooth_ok": None if truth.tooth is None or a.tooth is None
                        else a.tooth == truth.tooth}
        win = (tt >= truth.t_fault) & (phi <= angle(truth.t_onset) + 2 * math.pi)
        window_max = _nanmax(score[win])
    healthy = score[tt < t_end_ok]
    healthy = healthy[~np.isnan(healthy)]
    fa_counts = [int(np.count_nonzero(healthy >= lam)) for lam in lambdas]
    return RunResult(truth=truth, alarms=alarms, events=list(getattr(detector, "events", alarms)), false=false,
                     cut_s=cut_s, detected=detected, healthy_max=_nanmax(healthy), window_max=window_max,
                     fa_counts=fa_counts)


def _nanmax(a: np.ndarray) -> float:
    a = np.asarray(a, dtype=float)
    a = a[~np.isnan(a)]
    return float(a.max()) if a.size else math.nan


# ---------------------------------------------------------------------------------------
# many runs
# ---------------------------------------------------------------------------------------
def summarize(results: Sequence[RunResult], lambdas: Sequence[float] = LAMBDAS) -> dict[str, Any]:
    """The figures of a set of runs (JSON-able; see the module docstring)."""
    broken = [r for r in results if r.truth.broken]
    healthy = [r for r in results if not r.truth.broken]
    det = [r for r in broken if r.detected is not None]
    within = [r for r in det if r.within_1_rev]
    named = [r for r in det if r.detected["tooth_ok"] is not None]
    fa = sum(len(r.false) for r in results)
    cut_s = sum(r.cut_s for r in results)
    rate, upper = rate_with_bound(fa, cut_s / 3600.0)
    chans: dict[str, int] = {}
    for r in det:
        c = r.detected["alarm"].channel
        chans[c] = chans.get(c, 0) + 1
    out = {
        "runs": len(results), "healthy": len(healthy), "broken": len(broken),
        "detected": len(det), "detection_rate": _ratio(len(det), len(broken)),
        "detected_within_1_rev": len(within), "within_1_rev_rate": _ratio(len(within), len(broken)),
        "delay_s": stats([r.detected["delay_s"] for r in det]),
        "delay_passes": stats([r.detected["passes"] for r in det]),
        "delay_rev": stats([r.detected["rev"] for r in det]),
        "delay_from_fault_s": stats([r.detected["delay_from_fault_s"] for r in det]),
        "delay_from_fault_passes": stats([r.detected["passes_from_fault"] for r in det]),
        "delay_from_fault_rev": stats([r.detected["rev_from_fault"] for r in det]),
        "partial": sum(bool(r.detected["partial"]) for r in det),
        "tooth_named": len(named), "tooth_correct": sum(bool(r.detected["tooth_ok"]) for r in named),
        "false_alarms": fa, "false_alarm_runs": sum(1 for r in results if r.false),
        "cutting_s": cut_s, "cutting_h": cut_s / 3600.0,
        "false_alarms_per_h": rate, "false_alarms_per_h_upper95": upper,
        "deciding_channel": dict(sorted(chans.items())),
    }
    return out


def roc(results: Sequence[RunResult], lambdas: Sequence[float] = LAMBDAS) -> list[dict[str, Any]]:
    """One row per threshold factor: detection within one revolution, healthy runs with an
    alarm, false alarms per hour (see the module docstring)."""
    broken = [r for r in results if r.truth.broken]
    healthy = [r for r in results if not r.truth.broken]
    hours = sum(r.cut_s for r in results) / 3600.0
    rows = []
    for j, lam in enumerate(lambdas):
        tp = sum(1 for r in broken if r.window_max >= lam)
        fp = sum(1 for r in healthy if r.healthy_max >= lam)
        k = sum(r.fa_counts[j] for r in results)
        rate, upper = rate_with_bound(k, hours)
        rows.append({"lambda": lam, "detected_within_1_rev": tp, "tpr": _ratio(tp, len(broken)),
                     "healthy_runs_alarmed": fp, "fpr": _ratio(fp, len(healthy)), "false_alarms": k,
                     "false_alarms_per_h": rate, "false_alarms_per_h_upper95": upper})
    return rows


def snr_curve(results: Sequence[RunResult], edges_db: Sequence[float] = SNR_EDGES_DB) -> list[dict[str, Any]]:
    """Detection within one revolution per SNR bin (dB) of the broken runs with a known SNR."""
    rows = []
    for lo, hi in zip(edges_db[:-1], edges_db[1:]):
        sel = [r for r in results if r.truth.broken and r.truth.snr is not None and r.truth.snr > 0
               and lo <= 20 * math.log10(r.truth.snr) < hi]
        if not sel:
            continue
        k = sum(r.within_1_rev for r in sel)
        rows.append({"snr_db": _bin_label(lo, hi), "lo_db": _finite(lo), "hi_db": _finite(hi), "runs": len(sel),
                     "detected_within_1_rev": k, "probability": _ratio(k, len(sel))})
    return rows


def breakdown(results: Sequence[RunResult], key: str, edges: Sequence[float] | None = None) -> list[dict[str, Any]]:
    """The main figures per group of runs: per value of label ``key`` (``edges`` None), or per
    bin ``[edges[i], edges[i+1])`` (the last bin closed)."""
    groups: dict[str, list[RunResult]] = {}
    order: list[str] = []
    for r in results:
        v = r.truth.conditions.get(key)
        if v is None:
            continue
        if edges is None:
            label = str(v).lower() if isinstance(v, bool) else str(v)
        else:
            i = int(np.searchsorted(np.asarray(edges[1:-1], dtype=float), float(v), side="right"))
            label = _bin_label(edges[i], edges[i + 1], closed=i == len(edges) - 2)
        groups.setdefault(label, []).append(r)
    if edges is None:
        order = sorted(groups, key=lambda s: (not s.lstrip("-").replace(".", "", 1).isdigit(),
                                              float(s) if s.lstrip("-").replace(".", "", 1).isdigit() else 0.0, s))
    else:
        order = [g for g in (_bin_label(a, b, closed=i == len(edges) - 2)
                             for i, (a, b) in enumerate(zip(edges[:-1], edges[1:]))) if g in groups]
    rows = []
    for g in order:
        rs = groups[g]
        s = summarize(rs)
        rows.append({"group": g, "runs": s["runs"], "broken": s["broken"], "detected": s["detected"],
                     "detected_within_1_rev": s["detected_within_1_rev"], "delay_rev_median": s["delay_rev"]["median"],
                     "delay_rev_max": s["delay_rev"]["max"], "delay_passes_median": s["delay_passes"]["median"],
                     "delay_s_median": s["delay_s"]["median"],
                     "tooth_correct": s["tooth_correct"], "tooth_named": s["tooth_named"],
                     "false_alarms": s["false_alarms"], "cutting_h": s["cutting_h"],
                     "false_alarms_per_h": s["false_alarms_per_h"],
                     "false_alarms_per_h_upper95": s["false_alarms_per_h_upper95"]})
    return rows


def _ratio(a: int, b: int) -> float | None:
    return a / b if b else None


def _finite(x: float) -> float | None:
    return x if math.isfinite(x) else None


def _bin_label(lo: float, hi: float, closed: bool = False) -> str:
    a = "-inf" if lo == -math.inf else f"{lo:g}"
    b = "inf" if hi == math.inf else f"{hi:g}"
    return f"[{a}, {b}{']' if closed else ')'}"


# ---------------------------------------------------------------------------------------
# data sets of `mc-sim dataset`
# ---------------------------------------------------------------------------------------
def breakage_snr(data: Any, row: Mapping[str, Any]) -> float | None:
    """SNR of a labelled breakage from its bag (:class:`~mc_sim_diag.bagio.BagData`) and
    label row; None for a healthy run or a bag without ground truth (module docstring)."""
    if not row.get("broken"):
        return None
    from mc_sim_diag.bagio import BagError

    try:
        tt, fc = data.truth_t, data.truth_F_c
        sens = json.loads(data.metadata.get("mc_sim.sensors", "{}")).get("spindle.I_A")
        drive = (data.machine or {}).get("main_drive") or {}
        ratio = float(drive["i_B"]) * float(drive["i_G"])
        i_a, m_m = data["spindle.I_A"], data["spindle.M_M"]
        t_i = data.t("spindle.I_A")
    except (BagError, KeyError, TypeError, ValueError):
        return None
    if not sens:
        return None
    return snr_of_breakage(row, tt, fc, t_i, i_a, m_m, ratio, float(sens["noise_rms"]), float(sens["lsb"]),
                           float(sens.get("sample_rate", 1.0 / data.tick_period())))


def snr_of_breakage(row: Mapping[str, Any], t_truth: np.ndarray, F_c: np.ndarray, t_i: np.ndarray, i_a: np.ndarray,
                    m_m: np.ndarray, gear_ratio: float, noise_rms: float, lsb: float,
                    sample_rate: float) -> float | None:
    """SNR (linear) of the breakage of label row ``row`` from arrays: ground-truth times
    ``t_truth`` (s, (n,)) and tooth forces ``F_c`` (N, (n, z)), the spindle current
    ``i_a`` (A) and motor torque ``m_m`` (N m) at times ``t_i`` (s), the gear ratio i_B i_G,
    and the current sensor's ``noise_rms`` and ``lsb`` (A) at ``sample_rate`` (Hz); None
    when the revolution before the breakage is not covered or carries no torque."""
    t_b = float(row["t_break"])
    rpm = float(row["rpm_after"]) if row.get("change") == "speed" and row.get("t_change") is not None \
        and t_b > float(row["t_change"]) else float(row["rpm"])
    T = 60.0 / rpm
    tooth = int(row["tooth"])
    r_i = float(row["radius_mm"]) * 1e-3 + float(row["runout_um"][tooth - 1]) * 1e-6
    m = (t_truth >= t_b - T) & (t_truth < t_b)
    mi = (t_i >= t_b - T) & (t_i < t_b)
    if not m.any() or not mi.any() or not np.mean(m_m[mi]) > 0:
        return None
    dM = float(np.mean(r_i * F_c[m, tooth - 1]))
    dI = dM / gear_ratio * float(np.mean(i_a[mi])) / float(np.mean(m_m[mi]))
    sigma = math.sqrt(noise_rms ** 2 + lsb ** 2 / 12.0)
    return dI / (sigma / math.sqrt(T * sample_rate))


def bag_of(root: Path, row: Mapping[str, Any]) -> Path:
    """The bag of a label row: ``root/bags/run_NNNN`` (the data set may have moved), else
    the path the labels name."""
    local = root / "bags" / f"run_{int(row['index']):04d}"
    if local.is_dir():
        return local
    if row.get("bag") and Path(row["bag"]).is_dir():
        return Path(row["bag"])
    raise ConfigError(str(root / "labels.json"), f"runs[{row['index']}].bag",
                      f"no bag at {local}: make the data set without --no-bags")


def score_run(cls: type, params: Any, root: Path, row: Mapping[str, Any], spec: str | None = None,
              snr: bool = True) -> RunResult:
    """Read one run's bag, build a fresh detector and evaluate it (``spec``: the detector as
    given, for the error messages; ``snr``: the bags hold per-tooth ground truth, so a
    breakage's SNR is computed)."""
    from mc_sim_diag.bagio import read_bag
    from mc_sim_diag.detector import CHANNELS

    # only the topics the detector, the spindle angle and (broken runs) the SNR need
    topics = {CHANNELS[c].topic for c in (*cls.requires, *cls.optional)} | {"spindle/joint_states"}
    if row.get("broken") and snr:
        topics |= {"spindle/current", "process/teeth"}
    bag = bag_of(root, row)
    data = read_bag(bag, topics=sorted(topics))
    drive = (data.machine or {}).get("main_drive") or {}
    ratio = float(drive["i_B"]) * float(drive["i_G"]) if "i_B" in drive and "i_G" in drive else None
    machine = MachineInfo(z=int(row["z"]), gear_ratio=ratio, sample_rate_hz=1.0 / data.tick_period())
    det = cls.create(params, machine)
    keys = [k for k in (*det.requires, *det.optional, "spindle.phi_SH", "spindle.omega_SH") if k in data]
    data.require(*det.requires)
    n = data.n_ticks()
    base = data.t(det.requires[0])
    same = all(data.t(k).shape == base.shape and np.array_equal(data.t(k), base) for k in keys)
    if same:
        t, sig = base, {k: data[k] for k in keys}
    else:  # align on the tick grid, keep the ticks every channel has
        grid = {k: data.on_grid(k, n) for k in keys}
        ok = np.all([~np.isnan(v) for v in grid.values()], axis=0)
        t = (np.arange(n) * data.tick_period())[ok]
        sig = {k: v[ok] for k, v in grid.items()}
    return evaluate_run(det, t, sig, truth_from_labels(row, breakage_snr(data, row) if snr else None),
                        source=spec or class_name(cls),
                        where=f"in run {row['index']} ({bag})")


def load_labels(root: Path) -> dict:
    """``labels.json`` of a data set (ConfigError if absent or malformed)."""
    path = root / "labels.json"
    if not path.is_file():
        raise ConfigError(str(path), "", "no labels.json: not a data set of `mc-sim dataset`")
    try:
        doc = json.loads(path.read_text())
    except ValueError as exc:
        raise ConfigError(str(path), "", f"not valid JSON: {exc}") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("runs"), list) or not doc["runs"]:
        raise ConfigError(str(path), "runs", "expected a non-empty list of labelled runs")
    return doc


def _edges(cfg: Mapping[str, Any], lo: str, hi: str, n: int, values: list[float]) -> list[float] | None:
    a = cfg.get(lo, min(values) if values else None)
    b = cfg.get(hi, max(values) if values else None)
    if a is None or b is None or not b > a:
        return None
    return [float(x) for x in np.round(np.linspace(float(a), float(b), n + 1), 6)]


def build_report(results: Sequence[RunResult], detector: str, params: Any, dataset: Mapping[str, Any]) -> dict:
    """The report of a scoring (JSON-able, no wall times: the same input gives the same report)."""
    cfg = dataset.get("config") or {}
    conds = [r.truth.conditions for r in results]

    def vals(k: str) -> list[float]:
        return [float(c[k]) for c in conds if c.get(k) is not None]

    by = {"z": breakdown(results, "z"),
          "rpm": breakdown(results, "rpm", _edges(cfg, "rpm_min", "rpm_max", 4, vals("rpm"))),
          "a_p_mm": breakdown(results, "a_p_mm", _edges(cfg, "a_p_min_mm", "a_p_max_mm", 3, vals("a_p_mm"))),
          "noise_scale": breakdown(results, "noise_scale",
                                   _edges(cfg, "noise_scale_min", "noise_scale_max", 4, vals("noise_scale"))),
          "change": breakdown(results, "change"),
          # conditions of the wider generator (format >= 2); empty groups are dropped below
          "radius_mm": breakdown(results, "radius_mm",
                                 _edges(cfg, "radius_min_mm", "radius_max_mm", 3, vals("radius_mm"))),
          "material": breakdown(results, "material"),
          "feed_in_runup": breakdown(results, "feed_in_runup"),
          # the lathe's conditions
          "d_mm": breakdown(results, "d_mm", _edges(cfg, "d_min_mm", "d_max_mm", 3, vals("d_mm"))),
          "f_mm": breakdown(results, "f_mm", _edges(cfg, "f_min_mm", "f_max_mm", 3, vals("f_mm")))}
    runs = []
    for r in results:
        d = r.detected
        runs.append({"index": r.truth.index, "broken": r.truth.broken, "t_fault": r.truth.t_fault,
                     "t_onset": r.truth.t_onset, "tooth": r.truth.tooth, "snr_db": _db(r.truth.snr),
                     "alarms": len(r.alarms), "false_alarms": [a.t for a in r.false], "cut_s": r.cut_s,
                     "detected_t": d["alarm"].t if d else None, "delay_rev": d["rev"] if d else None,
                     "delay_s": d["delay_s"] if d else None, "tooth_named": d["alarm"].tooth if d else None,
                     "healthy_max_score": r.healthy_max, "window_max_score": r.window_max,
                     **{f"label_{k}": v for k, v in r.truth.conditions.items()}})
    report = {
        "detector": detector,
        "settings": dataclasses.asdict(params) if dataclasses.is_dataclass(params) else None,
        "dataset": {k: dataset[k] for k in DATASET_KEYS if k in dataset},
        "summary": summarize(results),
        "by": {k: v for k, v in by.items() if v},
        "snr_curve": snr_curve(results),
        "roc": roc(results),
        "runs": runs,
    }
    return _clean(report)


def _db(x: float | None) -> float | None:
    return 20 * math.log10(x) if x is not None and x > 0 else None


def _clean(x: Any) -> Any:
    """JSON-safe: floats rounded to 6 significant decimals, NaN and inf as None."""
    if isinstance(x, dict):
        return {str(k): _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        v = float(x)
        return float(f"{v:.6g}") if math.isfinite(v) else None
    return x


def _f(x: Any, fmt: str = ".3g") -> str:
    return "n/a" if x is None else format(x, fmt)


def markdown(rep: dict) -> str:
    """The report as Markdown (tables of the JSON report)."""
    s = rep["summary"]
    lines = [f"# Detector score: `{rep['detector']}`", ""]
    ds = rep["dataset"]
    split = ds.get("split", "all")
    which = "all runs" if split == "all" else f"split {split} ({ds.get('runs_in_split')} of {ds.get('n')} runs)"
    lines += [f"Data set `{ds.get('path')}` (seed {ds.get('seed')}), {which}: {s['runs']} runs, {s['healthy']} "
              f"healthy, {s['broken']} with a breakage. Definitions: docs/diagnosis.md (Scoring a detector).", ""]
    if rep.get("settings") is not None:
        lines += ["Settings: " + ", ".join(f"{k} = {v}" for k, v in rep["settings"].items()), ""]

    def st(d: dict, fmt: str) -> str:
        return f"{_f(d['median'], fmt)} / {_f(d['p95'], fmt)} / {_f(d['max'], fmt)}"

    lines += ["| metric | value |", "|---|---|",
              f"| detected (first alarm at or after the breakage) | {s['detected']}/{s['broken']} |",
              f"| detected within 1 spindle revolution of the onset | {s['detected_within_1_rev']}/{s['broken']} |",
              f"| delay from the onset, s (median / p95 / max) | {st(s['delay_s'], '.4f')} |",
              f"| delay from the onset, tooth passes (median / p95 / max) | {st(s['delay_passes'], '.2f')} |",
              f"| delay from the onset, revolutions (median / p95 / max) | {st(s['delay_rev'], '.2f')} |",
              f"| delay from the breakage time, revolutions (median / p95 / max) | "
              f"{st(s['delay_from_fault_rev'], '.2f')} |",
              f"| detected in the partially missed pass (delay 0) | {s['partial']}/{s['detected']} |",
              f"| tooth named right | {s['tooth_correct']}/{s['tooth_named']} |",
              f"| false alarms | {s['false_alarms']} in {s['false_alarm_runs']} runs |",
              f"| cutting time monitored | {_f(s['cutting_s'], '.1f')} s = {_f(s['cutting_h'], '.4f')} h |",
              f"| false alarms per hour of cutting (95 % upper bound) | {_f(s['false_alarms_per_h'], '.1f')} /h "
              f"({_f(s['false_alarms_per_h_upper95'], '.0f')} /h) |",
              f"| deciding channel | {', '.join(f'{k}: {v}' for k, v in s['deciding_channel'].items()) or 'none'} |",
              ""]
    for key, rows in rep["by"].items():
        lines += [f"## By {key}", "", "| group | runs | broken | detected <= 1 rev | median delay, rev | tooth right "
                  "| false alarms | cutting h | false alarms /h (95 % upper) |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for r in rows:
            lines.append(f"| {r['group']} | {r['runs']} | {r['broken']} | {r['detected_within_1_rev']} | "
                         f"{_f(r['delay_rev_median'], '.2f')} | {r['tooth_correct']}/{r['tooth_named']} | "
                         f"{r['false_alarms']} | {_f(r['cutting_h'], '.4f')} | {_f(r['false_alarms_per_h'], '.1f')} "
                         f"({_f(r['false_alarms_per_h_upper95'], '.0f')}) |")
        lines.append("")
    lines += ["## Detection probability against the SNR", "", "![SNR](snr.png)", "",
              "| SNR, dB | broken runs | detected <= 1 rev | probability |", "|---|---|---|---|"]
    for r in rep["snr_curve"]:
        lines.append(f"| {r['snr_db']} | {r['runs']} | {r['detected_within_1_rev']} | {_f(r['probability'], '.2f')} |")
    lines += ["", "## ROC over the threshold (score >= lambda, one pass)", "", "![ROC](roc.png)", "",
              "| lambda | detected <= 1 rev | TPR | healthy runs alarmed | FPR | false alarms | per h (95 % upper) |",
              "|---|---|---|---|---|---|---|"]
    for r in rep["roc"]:
        lines.append(f"| {r['lambda']:g} | {r['detected_within_1_rev']} | {_f(r['tpr'], '.2f')} | "
                     f"{r['healthy_runs_alarmed']} | {_f(r['fpr'], '.2f')} | {r['false_alarms']} | "
                     f"{_f(r['false_alarms_per_h'], '.1f')} ({_f(r['false_alarms_per_h_upper95'], '.0f')}) |")
    miss = [r for r in rep["runs"] if r["broken"] and (r["delay_rev"] is None or r["delay_rev"] > 1.0)]
    fa = [r for r in rep["runs"] if r["false_alarms"]]
    if miss:
        lines += ["", "## Missed or later than one revolution", ""]
        lines += [f"- run {r['index']}: tooth {r['tooth']} at {r['t_fault']} s, "
                  + ("not detected" if r["delay_rev"] is None else f"{r['delay_rev']:.2f} rev") for r in miss]
    if fa:
        lines += ["", "## False alarms", ""]
        lines += [f"- run {r['index']}: at {', '.join(f'{t:.4f}' for t in r['false_alarms'])} s" for r in fa]
    return "\n".join(lines) + "\n"


def figures(rep: dict, out: Path) -> list[Path]:
    """``roc.png``, ``snr.png`` and ``delay.png`` of a report into ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    r = rep["roc"]
    fig, ax = plt.subplots(figsize=(5, 4))
    ax.plot([x["fpr"] or 0.0 for x in r], [x["tpr"] or 0.0 for x in r], "o-")
    for x in r:
        if x["lambda"] in (0.5, 1.0, 2.0):
            ax.annotate(f"λ={x['lambda']:g}", (x["fpr"] or 0.0, x["tpr"] or 0.0), fontsize=8)
    ax.set(xlabel="healthy runs with an alarm (FPR)", ylabel="detected within 1 rev (TPR)", xlim=(-0.05, 1.05),
           ylim=(-0.05, 1.05), title="ROC over the threshold factor λ")
    ax.grid(True, alpha=0.3)
    paths.append(out / "roc.png")
    fig.tight_layout()
    fig.savefig(paths[-1], dpi=100)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(5, 4))
    c = rep["snr_curve"]
    ax.bar([x["snr_db"] for x in c], [x["probability"] for x in c])
    ax.set(xlabel="SNR of the lost tooth's current step, dB", ylabel="P(detected within 1 rev)", ylim=(0, 1.05))
    ax.tick_params(axis="x", labelrotation=45, labelsize=7)
    paths.append(out / "snr.png")
    fig.tight_layout()
    fig.savefig(paths[-1], dpi=100)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(5, 4))
    d = [x["delay_rev"] for x in rep["runs"] if x["delay_rev"] is not None]
    ax.hist(d, bins=20, range=(0, max(2.0, max(d, default=0.0))))
    ax.axvline(1.0, color="k", lw=0.8)
    ax.set(xlabel="delay from the onset, spindle revolutions", ylabel="runs")
    paths.append(out / "delay.png")
    fig.tight_layout()
    fig.savefig(paths[-1], dpi=100)
    plt.close(fig)
    return paths


def split_runs(doc: Mapping[str, Any], split: str, source: str = "labels.json") -> list[dict]:
    """The label rows of split ``split`` (``train``, ``test`` or ``all``) of a data set's
    ``labels.json`` document. ConfigError for an unknown split, a data set without split
    labels (made before they existed) or an empty split."""
    if split not in SPLITS:
        raise ConfigError("--split", "", f"unknown split {split!r}; allowed: {', '.join(SPLITS)}")
    runs = list(doc["runs"])
    if split == "all":
        return runs
    if any("split" not in r for r in runs):
        raise ConfigError(source, "runs[].split", "this data set has no train/test split labels (made by an older "
                          "mc-sim dataset): regenerate it, or score --split all")
    sel = [r for r in runs if r["split"] == split]
    if not sel:
        frac = (doc.get("split") or {}).get("test_fraction")
        raise ConfigError(source, "runs[].split", f"no run in split {split!r} (test_fraction = {frac}); "
                          f"choose another split")
    return sel


def default_detector(doc: Mapping[str, Any], root: Path) -> str:
    """The detector a data set's generator names for its runs (``labels.json`` key
    ``detector``: ``tooth_breakage`` for the MC5 milling, ``insert_fracture`` for the
    lathe); a set without one is an MC5 set of an earlier version."""
    name = doc.get("detector", "tooth_breakage")
    if not isinstance(name, str) or not name:
        raise ConfigError(str(root / "labels.json"), "detector", f"{name!r}: expected a detector name")
    return name


def report_folder(detector: str, split: str = "all") -> str:
    """The name of a detector's report folder under ``<dataset>/score``: the built-in name
    (``tooth_breakage``), ``module.Class``, or ``file.Class`` for ``path/to/file.py:Class``;
    ``-train`` / ``-test`` appended for a split."""
    spec = detector.strip()
    if spec in BUILTIN:
        name = spec
    else:
        mod, _, cls = spec.rpartition(":")
        name = f"{Path(mod).stem if mod.endswith('.py') else mod}.{cls}"
    name = "".join(c if c.isalnum() or c in "._-" else "_" for c in name)
    return name if split == "all" else f"{name}-{split}"


def default_out(dataset: str | Path, detector: str, split: str = "all") -> Path:
    """``<dataset>/score/<report folder>`` (:func:`report_folder`): one folder per detector
    (and split), so that the reports of several detectors stand side by side."""
    return Path(dataset) / "score" / report_folder(detector, split)


REPORT_FILES = ("report.json", "report.md")


def check_out(dest: Path, overwrite: bool) -> None:
    """Refuse (ConfigError naming the folder) to replace an existing report without
    ``overwrite``."""
    if not overwrite and any((dest / name).exists() for name in REPORT_FILES):
        raise ConfigError(str(dest), "--out", "holds a report already (report.json); pass --overwrite to replace "
                          "it, or choose another --out")


def score_dataset(dataset: str | Path, detector: str | None = None, config: str | Path | None = None,
                  out: str | Path | None = None, *, figs: bool = True, split: str = "all",
                  quiet: bool = False, overwrite: bool = False) -> dict:
    """Score detector ``detector`` (``module:Class``, file path or built-in name) with the
    settings of ``config`` (its section ``config_section``; default settings without a
    file) on the runs of split ``split`` (``train``, ``test`` or ``all``) of the data set
    ``dataset``; write ``report.json``, ``report.md`` and the figures into ``out`` (default
    :func:`default_out`: ``<dataset>/score/<detector>``). An existing report there is a
    ConfigError unless ``overwrite`` (checked before anything is scored). Returns the
    report. A progress bar goes to stderr when it is a terminal, unless ``quiet``."""
    from mc_sim_core.progress import progress

    from mc_sim_core.machines import DEFAULT_KIND, machine_kind

    root = Path(dataset)
    doc = load_labels(root)
    rows = split_runs(doc, split, str(root / "labels.json"))
    kind = machine_kind(doc.get("machine", DEFAULT_KIND), str(root / "labels.json"), "machine")
    detector = detector or default_detector(doc, root)
    cls = load_detector_class(detector, "--detector", "")
    params = without_latch(params_from_file(cls, config))
    dest = Path(out) if out is not None else default_out(root, detector, split)
    check_out(dest, overwrite)
    if "score" in kind.hooks:  # a kind with its own scoring (five-axis feed drives)
        return kind.hook("score")(root, doc, rows, cls, params, detector, dest, figs=figs, split=split, quiet=quiet)
    results = [score_run(cls, params, root, row, detector, snr=kind.truth_teeth)
               for row in progress(rows, desc="score", unit="run", quiet=quiet)]
    name = detector if detector.rpartition(":")[0].endswith(".py") else class_name(cls)
    rep = build_report(results, name, params, {"path": str(dataset), "seed": doc.get("seed"),
                                               "n": len(doc["runs"]), "split": split, "runs_in_split": len(rows),
                                               "test_fraction": (doc.get("split") or {}).get("test_fraction"),
                                               "generator_version": doc.get("generator_version"),
                                               "generator_format": doc.get("generator_format"),
                                               "machine": kind.name, "config": doc.get("config")})
    dest.mkdir(parents=True, exist_ok=True)
    (dest / "report.json").write_text(json.dumps(rep, indent=1) + "\n")
    (dest / "report.md").write_text(markdown(rep))
    if figs:
        figures(rep, dest)
    return rep


# ---------------------------------------------------------------------------------------
# command line
# ---------------------------------------------------------------------------------------
def cmd_score(args: argparse.Namespace) -> int:
    """``mc-sim score``: score a detector, print the summary lines."""
    import time

    t0 = time.perf_counter()
    detector = args.detector or default_detector(load_labels(Path(args.dataset)), Path(args.dataset))
    rep = score_dataset(args.dataset, detector, args.config, args.out, figs=not args.no_figures,
                        split=args.split, quiet=args.quiet, overwrite=args.overwrite)
    s = rep["summary"]
    dest = args.out if args.out is not None else default_out(args.dataset, detector, args.split)
    if "headline" in rep:  # a kind's own report (five-axis)
        print(f"{rep['headline']}; report in {dest}/report.md ({time.perf_counter() - t0:.1f} s)")
        return 0
    which = "" if args.split == "all" else f" (split {args.split}: {s['runs']} runs)"
    print(f"{rep['detector']}{which}: {s['detected_within_1_rev']}/{s['broken']} detected within 1 revolution, "
          f"{s['false_alarms']} false alarms in {s['cutting_h']:.4f} h of cutting "
          f"(95 % upper bound {_f(s['false_alarms_per_h_upper95'], '.0f')} /h); report in {dest}/report.md "
          f"({time.perf_counter() - t0:.1f} s)")
    return 0


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``score`` to an ``argparse`` sub-parser set (as ``mc-sim score``)."""
    p = subparsers.add_parser("score", help="score a detector (module:Class) on a data set of `mc-sim dataset`",
                              description=__doc__.split("\n\n")[0])
    p.add_argument("--dataset", type=Path, required=True, help="data set directory (labels.json, bags/)")
    p.add_argument("--detector",
                   help="default: the data set's own (labels.json: tooth_breakage for mc5 sets, insert_fracture for "
                   "lathe sets, lost_motion for five_axis sets); module:Class, path/to/file.py:Class or a built-in name: "
                   + "; ".join(f"{k} ({v})" for k, v in BUILTIN.items()))
    p.add_argument("--config", type=Path, help="YAML file with the detector's section (e.g. config/diagnosis.yaml; "
                   "default: the detector's defaults)")
    p.add_argument("--out", type=Path, help="output directory (default: <dataset>/score/<detector>, e.g. "
                   "score/tooth_breakage, score/my_detector.RevolutionRippleRise; -train or -test appended for a "
                   "--split); an existing report there is refused without --overwrite")
    p.add_argument("--overwrite", action="store_true", help="replace the report in --out")
    p.add_argument("--no-figures", action="store_true", help="reports only, no PNG figures")
    p.add_argument("--split", choices=SPLITS, default="all",
                   help="score only the runs of this split of labels.json (default: all runs)")
    p.add_argument("--quiet", action="store_true", help="no progress bar (there is none when stderr is not a "
                   "terminal)")
    p.set_defaults(fn=cmd_score)
    return p
