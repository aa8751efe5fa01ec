"""Scoring a feed-drive detector on a five-axis data set (``mc-sim score`` on a set of
``mc-sim dataset --machine five_axis``; the machine kind's hook ``score``).

The structure of :mod:`mc_sim_diag.scoring` (one pass per run through a fresh detector,
the score trace for the ROC, the same Poisson bound, JSON + Markdown + figures, no wall
times), with the definitions of faults that grow:

* **fault time** ``t_onset``: the labelled tick the fault starts (a ramp starts there too);
* **detection**: the first alarm at or after ``t_onset``; its **delay** ``t_alarm -
  t_onset`` (s); the **axis named right** when the alarm's axis is the labelled one, the
  **side named right** (a twin drive's fault on one side) when its side is;
* **false alarm**: any alarm before ``t_onset`` (any alarm of a healthy run); **healthy
  motion**: the whole of a healthy run, and a faulty run up to ``t_onset``. Rate = false
  alarms per hour of healthy motion with the exact one-sided 95 % Poisson upper bound
  (:func:`~mc_sim_diag.scoring.poisson_upper`);
* **detection curve** per fault kind: the share of the runs detected per magnitude bin
  (quartiles of that kind's magnitudes), and the **magnitude at which 90 % are detected**:
  the smallest labelled magnitude m such that at least 90 % of the runs of that kind with a
  magnitude >= m are detected (None when no such m: a kind the detector does not see);
* **ROC**: the rule ``score >= lambda`` swept over the score trace (:data:`LAMBDAS`): a
  faulty run is detected at ``lambda`` when its score reaches ``lambda`` at or after the
  onset, a healthy run is a false positive when its score reaches it anywhere; false
  decisions per hour of healthy motion.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from mc_sim_core.errors import ConfigError
from mc_sim_diag.detector import Alarm, MachineInfo, class_name
from mc_sim_diag.scoring import LAMBDAS, _clean, _f, _nanmax, _ratio, bag_of, rate_with_bound, stats, stream

#: the share of detected runs the magnitude figure asks for
DETECT_SHARE = 0.9


@dataclass(frozen=True)
class AxisTruth:
    """Ground truth of one five-axis run (from its label row)."""

    index: int
    fault: str  #: kind or ``none``
    axis: str | None
    side: int
    t_onset: float | None
    magnitude: float | None
    unit: str
    duration: float
    conditions: dict = field(default_factory=dict)

    @property
    def broken(self) -> bool:
        return self.fault != "none"


def truth_of(row: Mapping[str, Any]) -> AxisTruth:
    """:class:`AxisTruth` of a ``labels.json`` row of a five-axis set."""
    broken = bool(row["broken"])
    return AxisTruth(index=int(row["index"]), fault=str(row["fault"]) if broken else "none",
                     axis=row.get("axis") if broken else None, side=int(row.get("side") or 0),
                     t_onset=float(row["t_onset"]) if broken else None,
                     magnitude=float(row["magnitude"]) if broken and row.get("magnitude") is not None else None,
                     unit=str(row.get("magnitude_unit") or ""), duration=float(row["duration"]),
                     conditions={k: row.get(k) for k in ("path", "noise_scale", "ramp", "values")})


@dataclass
class AxisRunResult:
    """Outcome of one run (module docstring)."""

    truth: AxisTruth
    alarms: list[Alarm]
    false: list[Alarm]
    healthy_s: float
    detected: dict | None
    healthy_max: float
    fault_max: float
    fa_counts: list[int]


def evaluate(detector: Any, t: np.ndarray, signals: Mapping[str, np.ndarray], truth: AxisTruth,
             lambdas: Sequence[float] = LAMBDAS, *, source: str = "", where: str = "") -> AxisRunResult:
    """Stream one run through a fresh ``detector`` and score it against ``truth``."""
    tt, score, alarms = stream(detector, t, signals, source, where)
    t_ok = truth.t_onset if truth.broken else math.inf
    false = [a for a in alarms if a.t < t_ok]
    healthy_s = max(0.0, min(float(tt[-1]) if tt.size else 0.0, t_ok) - (float(tt[0]) if tt.size else 0.0))
    detected = None
    fault_max = math.nan
    if truth.broken:
        hits = [a for a in alarms if a.t >= truth.t_onset]
        if hits:
            a = hits[0]
            detected = {"alarm": a, "delay_s": a.t - truth.t_onset,
                        "axis_ok": a.axis == truth.axis if a.axis is not None else None,
                        "side_ok": None if not truth.side or a.side is None else a.side == truth.side}
        fault_max = _nanmax(score[tt >= truth.t_onset])
    healthy = score[tt < t_ok]
    healthy = healthy[~np.isnan(healthy)]
    return AxisRunResult(truth=truth, alarms=alarms, false=false, healthy_s=healthy_s, detected=detected,
                         healthy_max=_nanmax(healthy), fault_max=fault_max,
                         fa_counts=[int(np.count_nonzero(healthy >= lam)) for lam in lambdas])


def magnitude_90(mags: Sequence[float], hit: Sequence[bool], share: float = DETECT_SHARE) -> float | None:
    """The smallest magnitude m with at least ``share`` of the runs of magnitude >= m detected."""
    order = np.argsort(np.asarray(mags, dtype=float), kind="stable")
    m = np.asarray(mags, dtype=float)[order]
    h = np.asarray(hit, dtype=bool)[order]
    for i in range(m.size):
        if h[i:].mean() >= share:
            return float(m[i])
    return None


def curve(results: Sequence[AxisRunResult], bins: int = 4) -> list[dict]:
    """Detection share per magnitude bin (quantiles of the kind's magnitudes)."""
    mags = np.array([r.truth.magnitude for r in results], dtype=float)
    if not mags.size:
        return []
    edges = np.unique(np.quantile(mags, np.linspace(0, 1, bins + 1)))
    rows = []
    for j, (lo, hi) in enumerate(zip(edges[:-1], edges[1:])):
        last = j == len(edges) - 2
        sel = [r for r in results if lo <= r.truth.magnitude < hi or (last and r.truth.magnitude == hi)]
        if sel:
            k = sum(r.detected is not None for r in sel)
            rows.append({"lo": float(lo), "hi": float(hi), "runs": len(sel), "detected": k,
                         "share": _ratio(k, len(sel))})
    if len(edges) == 1:
        k = sum(r.detected is not None for r in results)
        rows.append({"lo": float(edges[0]), "hi": float(edges[0]), "runs": len(results), "detected": k,
                     "share": _ratio(k, len(results))})
    return rows


def per_kind(results: Sequence[AxisRunResult]) -> list[dict]:
    """The figures per fault kind (the kinds of the set's faulty runs, in the order of
    :data:`mc_sim_process.axis_faults.KINDS`; a kind whose magnitudes come in two units, a
    compensator error in um on X, Y, Z and in urad on B, C, has a row per unit)."""
    from mc_sim_process.axis_faults import KINDS

    rows = []
    groups = [(kind, unit) for kind in KINDS for unit in dict.fromkeys(r.truth.unit for r in results
                                                                         if r.truth.fault == kind)]
    for kind, unit in groups:
        rs = [r for r in results if r.truth.fault == kind and r.truth.unit == unit]
        many = sum(1 for k, _ in groups if k == kind) > 1  # one row per unit (a compensator's um and urad)
        det = [r for r in rs if r.detected is not None]
        named = [r for r in det if r.detected["axis_ok"] is not None]
        sided = [r for r in det if r.detected["side_ok"] is not None]
        m90 = magnitude_90([r.truth.magnitude for r in rs], [r.detected is not None for r in rs])
        rows.append({"fault": f"{kind} ({unit})" if many else kind, "unit": unit, "runs": len(rs), "detected": len(det),
                     "detection_rate": _ratio(len(det), len(rs)),
                     "delay_s": stats([r.detected["delay_s"] for r in det]),
                     "axis_named": len(named), "axis_correct": sum(bool(r.detected["axis_ok"]) for r in named),
                     "side_named": len(sided), "side_correct": sum(bool(r.detected["side_ok"]) for r in sided),
                     "magnitude_90": m90,
                     "magnitude_90_runs": None if m90 is None else sum(r.truth.magnitude >= m90 for r in rs),
                     "magnitude_range": [min(r.truth.magnitude for r in rs), max(r.truth.magnitude for r in rs)],
                     "curve": curve(rs)})
    return rows


def summarize(results: Sequence[AxisRunResult]) -> dict:
    """The figures over all runs."""
    broken = [r for r in results if r.truth.broken]
    det = [r for r in broken if r.detected is not None]
    named = [r for r in det if r.detected["axis_ok"] is not None]
    sided = [r for r in det if r.detected["side_ok"] is not None]
    fa = sum(len(r.false) for r in results)
    healthy_s = sum(r.healthy_s for r in results)
    rate, upper = rate_with_bound(fa, healthy_s / 3600.0)
    return {"runs": len(results), "healthy": len(results) - len(broken), "broken": len(broken),
            "detected": len(det), "detection_rate": _ratio(len(det), len(broken)),
            "delay_s": stats([r.detected["delay_s"] for r in det]),
            "axis_named": len(named), "axis_correct": sum(bool(r.detected["axis_ok"]) for r in named),
            "side_named": len(sided), "side_correct": sum(bool(r.detected["side_ok"]) for r in sided),
            "false_alarms": fa, "false_alarm_runs": sum(1 for r in results if r.false),
            "healthy_motion_s": healthy_s, "healthy_motion_h": healthy_s / 3600.0,
            "false_alarms_per_h": rate, "false_alarms_per_h_upper95": upper}


def roc(results: Sequence[AxisRunResult], lambdas: Sequence[float] = LAMBDAS) -> list[dict]:
    """One row per threshold factor (module docstring)."""
    broken = [r for r in results if r.truth.broken]
    healthy = [r for r in results if not r.truth.broken]
    hours = sum(r.healthy_s for r in results) / 3600.0
    rows = []
    for j, lam in enumerate(lambdas):
        tp = sum(1 for r in broken if r.fault_max >= lam)
        fp = sum(1 for r in healthy if r.healthy_max >= lam)
        k = sum(r.fa_counts[j] for r in results)
        rate, upper = rate_with_bound(k, hours)
        rows.append({"lambda": lam, "detected": tp, "tpr": _ratio(tp, len(broken)), "healthy_runs_alarmed": fp,
                     "fpr": _ratio(fp, len(healthy)), "false_decisions": k, "false_decisions_per_h": rate,
                     "false_decisions_per_h_upper95": upper})
    return rows


def build_report(results: Sequence[AxisRunResult], detector: str, params: Any, dataset: Mapping[str, Any]) -> dict:
    """The report (JSON-able, no wall times: the same input gives the same report)."""
    import dataclasses

    runs = []
    for r in results:
        d = r.detected
        runs.append({"index": r.truth.index, "fault": r.truth.fault, "axis": r.truth.axis, "side": r.truth.side,
                     "t_onset": r.truth.t_onset, "magnitude": r.truth.magnitude, "alarms": len(r.alarms),
                     "false_alarms": [a.t for a in r.false], "healthy_s": r.healthy_s,
                     "detected_t": d["alarm"].t if d else None, "delay_s": d["delay_s"] if d else None,
                     "axis_named": d["alarm"].axis if d else None, "side_named": d["alarm"].side if d else None,
                     "healthy_max_score": r.healthy_max, "fault_max_score": r.fault_max,
                     **{f"label_{k}": v for k, v in r.truth.conditions.items()}})
    s = summarize(results)
    rep = {"detector": detector,
           "settings": dataclasses.asdict(params) if dataclasses.is_dataclass(params) else None,
           "dataset": dict(dataset), "summary": s, "by_fault": per_kind(results), "roc": roc(results), "runs": runs,
           "headline": f"{detector}: {s['detected']}/{s['broken']} faulty runs detected, {s['false_alarms']} false "
                       f"alarms in {s['healthy_motion_h']:.4f} h of healthy motion (95 % upper bound "
                       f"{_f(s['false_alarms_per_h_upper95'], '.3g')} /h)"}
    return _clean(rep)


def markdown(rep: dict) -> str:
    """The report as Markdown."""
    s = rep["summary"]
    ds = rep["dataset"]
    lines = [f"# Detector score: `{rep['detector']}` (five-axis feed drives)", "",
             f"Data set `{ds.get('path')}` (seed {ds.get('seed')}), split {ds.get('split')}: {s['runs']} runs, "
             f"{s['healthy']} healthy, {s['broken']} with an axis fault. Definitions: docs/diagnosis.md (Five-axis "
             "feed drives).", ""]
    if rep.get("settings") is not None:
        lines += ["Settings: " + ", ".join(f"{k} = {v}" for k, v in rep["settings"].items()), ""]

    def st(d: dict) -> str:
        return f"{_f(d['median'], '.3f')} / {_f(d['p95'], '.3f')} / {_f(d['max'], '.3f')}"

    lines += ["| metric | value |", "|---|---|",
              f"| detected (first alarm at or after the onset) | {s['detected']}/{s['broken']} |",
              f"| delay after the onset, s (median / p95 / max) | {st(s['delay_s'])} |",
              f"| axis named right | {s['axis_correct']}/{s['axis_named']} |",
              f"| side named right (one-sided faults of a twin drive) | {s['side_correct']}/{s['side_named']} |",
              f"| false alarms | {s['false_alarms']} in {s['false_alarm_runs']} runs |",
              f"| healthy motion monitored | {_f(s['healthy_motion_s'], '.1f')} s = {_f(s['healthy_motion_h'], '.4f')} h |",
              f"| false alarms per hour of healthy motion (95 % upper bound) | {_f(s['false_alarms_per_h'], '.2f')} /h "
              f"({_f(s['false_alarms_per_h_upper95'], '.3g')} /h) |", "",
              "## By fault kind", "", "![detection](detection.png)", "",
              "| fault | runs | detected | median delay, s | axis right | side right | magnitude range | magnitude "
              "at 90 % detected | detected per magnitude bin |", "|---|---|---|---|---|---|---|---|---|"]
    for k in rep["by_fault"]:
        u = k["unit"]
        bins = ", ".join(f"[{_f(c['lo'], '.3g')}, {_f(c['hi'], '.3g')}]: {c['detected']}/{c['runs']}" for c in k["curve"])
        lines.append(f"| {k['fault']} | {k['runs']} | {k['detected']} | {_f(k['delay_s']['median'], '.3f')} | "
                     f"{k['axis_correct']}/{k['axis_named']} | {k['side_correct']}/{k['side_named']} | "
                     f"{_f(k['magnitude_range'][0], '.3g')}-{_f(k['magnitude_range'][1], '.3g')} {u} | "
                     + (f"{_f(k['magnitude_90'], '.3g')} {u} ({k['magnitude_90_runs']} runs at or above) |"
                        if k["magnitude_90"] is not None else "not reached |") + f" {bins} |")
    lines += ["", "## ROC over the threshold (score >= lambda, one pass)", "", "![ROC](roc.png)", "",
              "| lambda | detected | TPR | healthy runs alarmed | FPR | false decisions | per h (95 % upper) |",
              "|---|---|---|---|---|---|---|"]
    for r in rep["roc"]:
        lines.append(f"| {r['lambda']:g} | {r['detected']} | {_f(r['tpr'], '.2f')} | {r['healthy_runs_alarmed']} | "
                     f"{_f(r['fpr'], '.2f')} | {r['false_decisions']} | {_f(r['false_decisions_per_h'], '.1f')} "
                     f"({_f(r['false_decisions_per_h_upper95'], '.3g')}) |")
    fa = [r for r in rep["runs"] if r["false_alarms"]]
    if fa:
        lines += ["", "## False alarms", ""]
        lines += [f"- run {r['index']} ({r['fault']}): at {', '.join(f'{t:.3f}' for t in r['false_alarms'][:10])} s"
                  + (" ..." if len(r["false_alarms"]) > 10 else "") for r in fa]
    return "\n".join(lines) + "\n"


def figures(rep: dict, out: Path) -> list[Path]:
    """``roc.png`` and ``detection.png`` (share detected against magnitude, per fault kind)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    r = rep["roc"]
    fig, ax = plt.subplots(figsize=(5, 4))
    ax.plot([x["fpr"] or 0.0 for x in r], [x["tpr"] or 0.0 for x in r], "o-")
    ax.set(xlabel="healthy runs with an alarm (FPR)", ylabel="faulty runs detected (TPR)", xlim=(-0.05, 1.05),
           ylim=(-0.05, 1.05), title="ROC over the threshold factor λ")
    ax.grid(True, alpha=0.3)
    paths.append(out / "roc.png")
    fig.tight_layout()
    fig.savefig(paths[-1], dpi=100)
    plt.close(fig)
    kinds = rep["by_fault"]
    fig, axes = plt.subplots(1, max(1, len(kinds)), figsize=(2.6 * max(1, len(kinds)), 3), squeeze=False)
    for ax, k in zip(axes[0], kinds):
        xs = [0.5 * (c["lo"] + c["hi"]) for c in k["curve"]]
        ax.plot(xs, [c["share"] or 0.0 for c in k["curve"]], "o-")
        ax.set(title=k["fault"], xlabel=f"magnitude ({k['unit']})", ylim=(-0.05, 1.05))
        ax.axhline(DETECT_SHARE, color="k", lw=0.6, ls=":")
    axes[0][0].set_ylabel("share detected")
    paths.append(out / "detection.png")
    fig.tight_layout()
    fig.savefig(paths[-1], dpi=100)
    plt.close(fig)
    return paths


def score_run(cls: type, params: Any, root: Path, row: Mapping[str, Any], spec: str | None = None) -> AxisRunResult:
    """Read one run's bag (only the detector's topics), build a fresh detector, evaluate it."""
    from mc_sim_diag.bagio import read_bag
    from mc_sim_diag.detector import CHANNELS

    topics = sorted({CHANNELS[c].topic for c in (*cls.requires, *cls.optional)})
    bag = bag_of(root, row)
    data = read_bag(bag, topics=topics)
    det = cls.create(params, MachineInfo(sample_rate_hz=1.0 / data.tick_period()))
    keys = [k for k in (*det.requires, *det.optional) if k in data]
    data.require(*det.requires)
    n = data.n_ticks()
    base = data.t(det.requires[0])
    if all(data.t(k).shape == base.shape and np.array_equal(data.t(k), base) for k in keys):
        t, sig = base, {k: data[k] for k in keys}
    else:
        grid = {k: data.on_grid(k, n) for k in keys}
        ok = np.all([~np.isnan(v) for v in grid.values()], axis=0)
        t = (np.arange(n) * data.tick_period())[ok]
        sig = {k: v[ok] for k, v in grid.items()}
    return evaluate(det, t, sig, truth_of(row), source=spec or class_name(cls), where=f"in run {row['index']} ({bag})")


def score_dataset(root: Path, doc: Mapping[str, Any], rows: list[dict], cls: type, params: Any, detector: str,
                  dest: Path, *, figs: bool, split: str, quiet: bool) -> dict:
    """Score ``cls`` on the runs ``rows`` of the five-axis set ``root``; write the report
    into ``dest`` (the caller has checked it); the report."""
    from mc_sim_core.progress import progress

    if any("fault" not in r for r in rows):
        raise ConfigError(str(root / "labels.json"), "runs[].fault", "not a five-axis data set (no fault labels)")
    results = [score_run(cls, params, root, row, detector) for row in progress(rows, desc="score", unit="run",
                                                                                quiet=quiet)]
    name = detector if detector.rpartition(":")[0].endswith(".py") else class_name(cls)
    rep = build_report(results, name, params, {"path": str(root), "seed": doc.get("seed"), "n": len(doc["runs"]),
                                               "split": split, "runs_in_split": len(rows),
                                               "test_fraction": (doc.get("split") or {}).get("test_fraction"),
                                               "generator_version": doc.get("generator_version"),
                                               "generator_format": doc.get("generator_format"),
                                               "machine": doc.get("machine")})
    dest.mkdir(parents=True, exist_ok=True)
    (dest / "report.json").write_text(json.dumps(rep, indent=1) + "\n")
    (dest / "report.md").write_text(markdown(rep))
    if figs:
        figures(rep, dest)
    return rep
