"""PNG figures of a recorded run in the style of paper A (Konrad & Isermann 1994), Figs. 9-13.

:func:`render` reads a bag (:func:`mc_sim_diag.bagio.read_bag`) and writes, 150 dpi:

``<name>_a_speed_feed.png``
    spindle speed (rpm) and table feed velocity (mm/s), each with its set point (Fig. 9).
``<name>_b_torque_force.png``
    spindle load torque M (N·m) and cutting force F_x (N) (Fig. 10).
``<name>_c_currents.png``
    armature current I_A (with I_A,s), feed motor current I_MF with its set point, and
    the field current I_E on a small panel (Fig. 9/11 signals).
``<name>_d_zoom.png``
    a few tooth passes of M, I_A and I_MF (Fig. 11): ``zoom=(t0, t1)``, or by default the
    last 5 tooth periods of the longest stationary, fault-free cutting phase (see
    :func:`default_zoom`; for Example 1 this is the paper's 1.3-1.4 s detail window).
``<name>_e_diagnosis.png``
    only if the bag has a ``diagnostic_msgs/msg/DiagnosticArray`` topic: the level
    (OK / WARN / ERROR / STALE) of every status name over time, with the true fault
    time(s) and the detection delay.
``<name>_f_fault_window.png``
    only if the scenario has faults: M, F_x, I_A, I_MF in +-0.2 s around the first
    fault (Figs. 12-13, 0.8-1.2 s for Example 2).

The true fault times (scenario ``faults`` in the bag metadata) are marked on every time
plot. ``<name>`` is the scenario name (else the bag directory name). Figures are built
with :class:`matplotlib.figure.Figure` directly (Agg, no pyplot, no screen needed).

Command line: ``mc-sim plot BAG [--out DIR] [--zoom T0 T1] [--window T0 T1]``, or
``python -m mc_sim_diag.plots BAG ...``.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from mc_sim_diag.bagio import LEVEL_NAMES, BagData, BagError, read_bag

DPI = 150
ZOOM_TOOTH_PERIODS = 5
FAULT_HALF_WINDOW = 0.2  # s, half width of the fault window figure
RAD_S_TO_RPM = 60.0 / (2.0 * math.pi)

_STYLE = {
    "font.size": 10,
    "axes.titlesize": 11,
    "axes.labelsize": 10,
    "legend.fontsize": 8.5,
    "xtick.labelsize": 9,
    "ytick.labelsize": 9,
    "axes.grid": True,
    "grid.alpha": 0.35,
    "grid.linewidth": 0.6,
    "lines.linewidth": 1.0,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "legend.framealpha": 0.85,
}
_SET = {"color": "0.15", "ls": "--", "lw": 1.0, "drawstyle": "steps-post"}
_FAULT = {"color": "#c0392b", "ls": (0, (4, 2)), "lw": 1.3}
_LEVEL_COLORS = {0: "#2e9e44", 1: "#f0a020", 2: "#d62728", 3: "#8c8c8c"}

Window = tuple[float, float]


# --------------------------------------------------------------------------- helpers


def _name(data: BagData) -> str:
    return str((data.scenario or {}).get("name") or data.path.name)


def _spindle_ratio(data: BagData) -> float | None:
    """i_B i_G (motor speed / spindle speed) from the machine metadata, or None."""
    machine = data.machine or {}
    try:
        if "spindle_drive" in machine:  # the lathe: 1 / Gamma = r_S2 / r_S1
            ratio = float(machine["spindle_drive"]["r_S2"]) / float(machine["spindle_drive"]["r_S1"])
        else:
            md = machine.get("main_drive") or {}
            ratio = float(md["i_B"]) * float(md["i_G"])
    except (KeyError, TypeError, ValueError, ZeroDivisionError):
        return None
    return ratio if ratio > 0 else None


def _fault_label(f: dict[str, Any]) -> str:
    what = str(f.get("type", "fault")).replace("_", " ")
    extra = f" of tooth {f['tooth']}" if "tooth" in f else ""
    return f"true fault: {what}{extra} at {float(f['t']):.3f} s"


def _mark_faults(axes: Sequence[Any], data: BagData, xlim: Window, legend_ax: Any = None) -> None:
    """Vertical fault-time markers on all ``axes``; labelled (legend) on ``legend_ax``."""
    for f in data.faults:
        t = float(f["t"])
        if not xlim[0] <= t <= xlim[1]:
            continue
        for ax in axes:
            ax.axvline(t, **_FAULT, zorder=5, label=_fault_label(f) if ax is legend_ax else None)


def _sel(t: np.ndarray, win: Window, pad: int = 1) -> slice:
    """Index slice of ``t`` covering ``win`` plus ``pad`` samples either side."""
    i0 = max(int(np.searchsorted(t, win[0], "left")) - pad, 0)
    i1 = min(int(np.searchsorted(t, win[1], "right")) + pad, t.size)
    return slice(i0, i1)


def _plot(ax: Any, data: BagData, signal: str, win: Window, scale: float = 1.0, **kw: Any) -> bool:
    """Plot ``signal`` x ``scale`` inside ``win``; False if the bag lacks it."""
    if signal not in data:
        return False
    t = data.t(signal)
    s = _sel(t, win)
    t, y = t[s], data[signal][s] * scale
    d = np.diff(t)
    if d.size > 1:  # a gap of missing messages is drawn as a gap, not as a straight line across it
        cut = np.flatnonzero(d > 1.5 * float(np.median(d))) + 1
        t, y = np.insert(t, cut, np.nan), np.insert(y, cut, np.nan)
    ax.plot(t, y, **kw)
    return True


def _data_range(data: BagData) -> Window:
    ts = [data.t(s) for s in data.signals if data.t(s).size]
    if not ts:
        raise BagError(data.path, "no samples on any topic of the topic table")
    return float(min(t[0] for t in ts)), float(max(t[-1] for t in ts))


def _check_window(data: BagData, win: Window | None, what: str) -> Window | None:
    if win is None:
        return None
    t0, t1 = float(win[0]), float(win[1])
    if not (math.isfinite(t0) and math.isfinite(t1) and t1 > t0):
        raise ValueError(f"{what} must be two finite times T0 < T1 in s, got {win!r}")
    lo, hi = _data_range(data)
    if t1 < lo or t0 > hi:
        raise BagError(data.path, f"{what} {t0:g}..{t1:g} s holds no samples (the bag covers {lo:g}..{hi:g} s)")
    return t0, t1


def _finish(fig: Any, axes: Sequence[Any], title: str, data: BagData, xlim: Window, *, align: bool = True) -> None:
    for ax in axes:
        ax.set_xlim(*xlim)
        ax.margins(y=0.08)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="best")
    for ax in axes[:-1]:
        ax.tick_params(labelbottom=False)
    axes[-1].set_xlabel("time t (s)")
    desc = (data.scenario or {}).get("description")
    fig.suptitle(f"{_name(data)}: {title}", fontsize=12, fontweight="bold")
    if desc:
        fig.text(0.5, 0.935, str(desc), ha="center", va="top", fontsize=8.5, color="0.35")
    if align:
        fig.align_ylabels(axes)


def _new_figure(nrows: int, height: float, ratios: Sequence[float] | None = None):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10.0, height), dpi=DPI, layout="constrained")
    fig.get_layout_engine().set(rect=(0.0, 0.0, 1.0, 0.92), h_pad=0.06)
    axes = fig.subplots(nrows, 1, sharex=True, gridspec_kw={"height_ratios": ratios} if ratios else None)
    return fig, list(np.atleast_1d(axes))


# --------------------------------------------------------------------------- windows


def _steps(entries: Any, key: str) -> list[tuple[float, float]]:
    out = []
    for e in entries or []:
        try:
            out.append((float(e["t"]), float(e[key])))
        except (KeyError, TypeError, ValueError):
            continue
    return sorted(out)


def _value_at(steps: list[tuple[float, float]], t: float) -> float:
    v = 0.0
    for ts, val in steps:
        if ts <= t + 1e-12:
            v = val
    return v


def default_zoom(data: BagData, periods: int = ZOOM_TOOTH_PERIODS) -> Window:
    """Default detail window: the last ``periods`` tooth periods of a stationary cut.

    From the scenario in the bag metadata: the run is split at every set-point change and
    fault; of the phases with spindle and feed running, before the first fault, the one
    with the longest stationary part (cutter fully engaged over the workpiece width, as
    seen in the recorded table travel x_T, plus one revolution) is taken, the earliest on
    a tie, and the window ends at that phase's end. The tooth period is 60 / (n z) with
    the phase's spindle set point n (rpm) and the number of teeth z. Example 1 gives
    1.296-1.4 s (the paper's detail window 1.3-1.4 s), Example 2 0.958-1.0 s.

    Without scenario metadata, or without a long enough phase: the last ``periods``
    tooth periods (or, without z and n, the last 50 ms) of the run.
    """
    lo, hi = _data_range(data)
    scn = data.scenario or {}
    sp = scn.get("setpoints") or {}
    spindle = _steps(sp.get("spindle_speed"), "rpm")
    feed = _steps(sp.get("feed_x"), "velocity")
    proc = scn.get("process") or {}
    radii = [float(r) for r in proc.get("radii") or [] if float(r) > 0]
    z = len(proc.get("radii") or [])
    faults = [float(f["t"]) for f in data.faults]
    t_end = min(hi, float(scn.get("duration", hi)))
    if not (spindle and feed and z):
        n_last = _value_at(spindle, t_end)
        if n_last > 0 and z:
            return max(lo, t_end - periods * 60.0 / (n_last * z)), t_end
        return max(lo, t_end - 0.05), t_end

    # when the cutter covers the whole workpiece width (all teeth cut the full arc)
    t_full = lo
    try:
        x_a0, y_a0, y_w = float(proc["x_A0"]), float(proc["y_A0"]), float(proc["y_W"])
        r = min(radii)
        d = max(y_a0, y_w - y_a0)
        x_full = -math.sqrt(max(r * r - d * d, 0.0))
        if "feed_x.x_T" in data:
            x_a = x_a0 + data["feed_x.x_T"]
            idx = np.flatnonzero(x_a >= x_full)
            t_full = float(data.t("feed_x.x_T")[idx[0]]) if idx.size else math.inf
        else:  # kinematic estimate from the first feed set point
            t0, v0 = next(((t, v) for t, v in feed if v > 0), (math.inf, 0.0))
            t_full = t0 + (x_full - x_a0) / v0 if v0 > 0 else math.inf
    except (KeyError, TypeError, ValueError):
        pass

    edges = sorted({lo, t_end, *(t for t, _ in spindle + feed if lo < t < t_end), *(t for t in faults if lo < t < t_end)})
    first_fault = min(faults) if faults else math.inf
    best: tuple[float, Window] | None = None
    for a, b in zip(edges[:-1], edges[1:]):
        if a >= first_fault - 1e-9:
            break
        n, v = _value_at(spindle, a), _value_at(feed, a)
        if n <= 0 or v <= 0:
            continue
        period = 60.0 / (n * z)
        start = max(a, t_full + z * period)
        length = b - start
        if length < periods * period:
            continue
        key = round(length, 3)
        if best is None or key > best[0]:
            best = (key, (b - periods * period, b))
    if best is not None:
        return best[1]
    n_last = _value_at(spindle, t_end)
    if n_last > 0:
        return max(lo, t_end - periods * 60.0 / (n_last * z)), t_end
    return max(lo, t_end - 0.05), t_end


def _tooth_note(data: BagData, win: Window) -> str:
    """``", n_s = 960 rpm, z = 3: tooth period 20.8 ms (4.8 in the window)"`` or ``""``."""
    scn = data.scenario or {}
    n = _value_at(_steps((scn.get("setpoints") or {}).get("spindle_speed"), "rpm"), 0.5 * (win[0] + win[1]))
    z = len((scn.get("process") or {}).get("radii") or [])
    if n <= 0 or z == 0:
        return ""
    period = 60.0 / (n * z)
    return (f"  (n$_s$ = {n:g} rpm, z = {z}: tooth period {1e3 * period:.1f} ms, "
            f"{(win[1] - win[0]) / period:.1f} in the window)")


def fault_window(data: BagData, half: float = FAULT_HALF_WINDOW) -> Window | None:
    """``t_fault -+ half`` around the first fault, clipped to the bag; None without faults."""
    if not data.faults:
        return None
    lo, hi = _data_range(data)
    t = float(data.faults[0]["t"])
    return max(lo, t - half), min(hi, t + half)


# --------------------------------------------------------------------------- figures


def fig_speed_feed(data: BagData, win: Window):
    """(a) spindle speed (rpm) and feed velocity (mm/s) with their set points."""
    fig, (ax1, ax2) = _new_figure(2, 6.0)
    _plot(ax1, data, "spindle.omega_SH", win, RAD_S_TO_RPM, color="C0", label="spindle speed n")
    ratio = _spindle_ratio(data)
    if ratio is not None:
        _plot(ax1, data, "nc.omega_M_set", win, RAD_S_TO_RPM / ratio, **_SET,
              label="set point n$_s$ (NC motor set point / i$_B$i$_G$)")
    ax1.set_ylabel("spindle speed n (rpm)")
    ax1.set_title("spindle speed")
    _plot(ax2, data, "feed_x.v_T", win, 1e3, color="C2", label="table feed velocity v$_f$")
    _plot(ax2, data, "nc.v_set", win, 1e3, **_SET, label="set point v$_{f,s}$")
    ax2.set_ylabel("feed velocity v$_f$ (mm/s)")
    ax2.set_title("x feed velocity")
    _mark_faults([ax1, ax2], data, win, ax1)
    _finish(fig, [ax1, ax2], "spindle speed and feed velocity", data, win)
    return fig


def fig_torque_force(data: BagData, win: Window):
    """(b) spindle load torque M (N·m) and cutting force F_x (N)."""
    fig, (ax1, ax2) = _new_figure(2, 6.0)
    _plot(ax1, data, "process.M", win, color="C3", label="spindle load torque M")
    ax1.set_ylabel("torque M (N·m)")
    ax1.set_title("spindle torque from the milling process")
    _plot(ax2, data, "process.Fx", win, color="C1", label="cutting force F$_x$ (feed direction)")
    ax2.set_ylabel("force F$_x$ (N)")
    ax2.set_title("cutting force in x direction")
    _mark_faults([ax1, ax2], data, win, ax1)
    _finish(fig, [ax1, ax2], "spindle torque and force in x direction", data, win)
    return fig


def fig_currents(data: BagData, win: Window):
    """(c) armature current I_A, feed motor current I_MF with set point, field current I_E."""
    fig, (ax1, ax2, ax3) = _new_figure(3, 7.5, (3.0, 3.0, 1.6))
    _plot(ax1, data, "spindle.I_A_set", win, color="0.6", lw=0.8, label="set point I$_{A,s}$")
    _plot(ax1, data, "spindle.I_A", win, color="C0", label="armature current I$_A$")
    ax1.set_ylabel("I$_A$ (A)")
    ax1.set_title("main drive armature current")
    _plot(ax2, data, "feed_x.I_MF", win, color="C2", label="feed motor current I$_{MF}$")
    _plot(ax2, data, "feed_x.I_set", win, color="0.15", ls="--", lw=0.9, label="current set point I$_s$")
    ax2.set_ylabel("I$_{MF}$ (A)")
    ax2.set_title("x feed drive current")
    _plot(ax3, data, "spindle.I_E", win, color="C4", label="field current I$_E$")
    ax3.set_ylabel("I$_E$ (A)")
    ax3.set_title("main drive field (exciting) current", fontsize=10)
    _mark_faults([ax1, ax2, ax3], data, win, ax1)
    _finish(fig, [ax1, ax2, ax3], "motor currents", data, win)
    return fig


def fig_zoom(data: BagData, win: Window, *, title: str | None = None):
    """(d) detail window: torque M, armature current I_A, feed current I_MF (sample dots)."""
    fig, (ax1, ax2, ax3) = _new_figure(3, 7.5)
    t = data.t("process.M") if "process.M" in data else np.empty(0)
    n = int(np.count_nonzero((t >= win[0]) & (t <= win[1])))
    dots = {"marker": "o", "ms": 2.2} if n <= 300 else {}  # sample dots unless they would clutter
    _plot(ax1, data, "process.M", win, color="C3", label="spindle load torque M", **dots)
    ax1.set_ylabel("M (N·m)")
    _plot(ax2, data, "spindle.I_A", win, color="C0", label="armature current I$_A$", **dots)
    ax2.set_ylabel("I$_A$ (A)")
    _plot(ax3, data, "feed_x.I_MF", win, color="C2", label="feed motor current I$_{MF}$", **dots)
    _plot(ax3, data, "feed_x.I_set", win, color="0.15", ls="--", lw=0.9, label="set point I$_s$")
    ax3.set_ylabel("I$_{MF}$ (A)")
    _mark_faults([ax1, ax2, ax3], data, win, ax1)
    ax1.set_title(title or f"detail {win[0]:.3f}-{win[1]:.3f} s{_tooth_note(data, win)}")
    _finish(fig, [ax1, ax2, ax3], "tooth passes in torque and motor currents", data, win)
    return fig


def fig_fault_window(data: BagData, win: Window):
    """(f) M, F_x, I_A and I_MF around the first fault (paper Figs. 12-13)."""
    fig, axes = _new_figure(4, 8.5)
    specs = (("process.M", 1.0, "M (N·m)", "C3", "spindle load torque M"),
             ("process.Fx", 1.0, "F$_x$ (N)", "C1", "cutting force F$_x$"),
             ("spindle.I_A", 1.0, "I$_A$ (A)", "C0", "armature current I$_A$"),
             ("feed_x.I_MF", 1.0, "I$_{MF}$ (A)", "C2", "feed motor current I$_{MF}$"))
    for ax, (sig, scale, ylabel, color, label) in zip(axes, specs):
        _plot(ax, data, sig, win, scale, color=color, lw=0.8, label=label)
        ax.set_ylabel(ylabel)
    _mark_faults(axes, data, win, axes[0])
    axes[0].set_title(f"{win[0]:.2f}-{win[1]:.2f} s around the fault")
    _finish(fig, axes, "drive signals before and after the fault", data, win)
    return fig


def _diag_topics(data: BagData) -> list[str]:
    from mc_sim_diag.bagio import DIAGNOSTIC_ARRAY

    return sorted(tp for tp, typ in data.topics.items()
                  if typ == DIAGNOSTIC_ARRAY and data.raw.get(tp) and not tp.endswith("/process/events"))


def fig_diagnosis(data: BagData, win: Window):
    """(e) diagnosis status (DiagnosticArray levels) per status name over time, or None."""
    diags = {name: d for tp in _diag_topics(data) for name, d in data.diagnostics(tp).items()}
    if not diags:
        return None
    names = sorted(diags)
    fig, (ax1, ax2) = _new_figure(2, 3.2 + 0.45 * len(names), (max(1.2, 0.55 * len(names)), 2.2))
    t_stop = win[1]
    for row, name in enumerate(names):
        d = diags[name]
        ends = np.append(d.t[1:], max(t_stop, d.t[-1]))
        for level, color in _LEVEL_COLORS.items():
            segs = [(a, b - a) for a, b, lv in zip(d.t, ends, d.level) if lv == level and b > a]
            if segs:
                ax1.broken_barh(segs, (row - 0.35, 0.7), facecolors=color, edgecolor="none")
    ax1.set_yticks(range(len(names)), names)
    ax1.set_ylim(len(names) - 0.5, -0.5)
    ax1.grid(axis="y", visible=False)
    from matplotlib.patches import Patch

    handles = [Patch(color=c, label=LEVEL_NAMES[lv]) for lv, c in _LEVEL_COLORS.items()
               if any((diags[n].level == lv).any() for n in names)]
    # detection delay: first WARN or worse at or after the first true fault
    note = ""
    if data.faults:
        tf = float(data.faults[0]["t"])
        hits = [float(d.t[(d.t >= tf) & (d.level >= 1)][0]) for d in diags.values()
                if ((d.t >= tf) & (d.level >= 1)).any()]
        note = (f"first WARN/ERROR after the fault: {min(hits):.3f} s (delay {1e3 * (min(hits) - tf):.0f} ms)"
                if hits else "no WARN/ERROR after the fault")
        false = [float(d.t[(d.t < tf) & (d.level >= 1)][0]) for d in diags.values()
                 if ((d.t < tf) & (d.level >= 1)).any()]
        if false:
            note += f"; WARN/ERROR already from {min(false):.3f} s (before the fault)"
    if "spindle.I_S" in data:  # the lathe
        _plot(ax2, data, "spindle.I_S", win, color="C0", lw=0.8, label="motor current I$_S$ (measured)")
        ax2.set_ylabel("I$_S$ (A)")
    else:
        _plot(ax2, data, "spindle.I_A", win, color="C0", lw=0.8, label="armature current I$_A$")
        ax2.set_ylabel("I$_A$ (A)")
    _mark_faults([ax1, ax2], data, win, ax2)
    _finish(fig, [ax1, ax2], "diagnosis status", data, win, align=False)
    ax1.set_title("diagnosis status (DiagnosticArray level)", loc="left")
    ax1.legend(handles=handles, loc="lower right", bbox_to_anchor=(1.0, 1.0), ncols=len(handles),
               frameon=False, borderaxespad=0.2, handlelength=1.2)
    ax1.set_axisbelow(True)
    if note:
        ax2.set_title(note, fontsize=9.5)
    return fig


# --------------------------------------------------------------------------- the lathe (paper B)


def fig_lathe_speed_current(data: BagData, win: Window):
    """Lathe (a): spindle speed (rpm) with its set point, and the motor current I_S (paper B
    Figs. 10 and 11)."""
    fig, (ax1, ax2) = _new_figure(2, 6.0)
    _plot(ax1, data, "spindle.omega_S", win, RAD_S_TO_RPM, color="C0", label="spindle speed n$_S$")
    ratio = _spindle_ratio(data)
    if ratio is not None:
        _plot(ax1, data, "nc.omega_M_set", win, RAD_S_TO_RPM / ratio, **_SET, label="set point (motor set point x Γ)")
    ax1.set_ylabel("spindle speed (rpm)")
    ax1.set_title("spindle speed")
    _plot(ax2, data, "spindle.I_S", win, color="C0", label="motor current I$_S$ (measured)")
    ax2.set_ylabel("I$_S$ (A)")
    ax2.set_title("spindle motor current")
    _mark_faults([ax1, ax2], data, win, ax1)
    _finish(fig, [ax1, ax2], "spindle speed and motor current", data, win)
    return fig


def fig_lathe_cut(data: BagData, win: Window):
    """Lathe (b): cutting torque T_C and tangential force F_t, with the cut set points d, f."""
    fig, (ax1, ax2) = _new_figure(2, 6.0)
    _plot(ax1, data, "process.T_C", win, color="C3", label="cutting torque T$_C$ = r$_{WP}$ F$_t$")
    ax1b = ax1.twinx()
    _plot(ax1b, data, "process.F_t", win, color="C1", lw=0.8, ls=":", label="F$_t$ (right)")
    ax1b.set_ylabel("F$_t$ (N)")
    ax1.set_ylabel("T$_C$ (N·m)")
    ax1.set_title("cutting torque and tangential force (eq. (28))")
    _plot(ax2, data, "nc.d", win, 1e3, color="C2", label="depth of cut d (mm)")
    _plot(ax2, data, "nc.f", win, 1e3, color="C4", label="feed f (mm/rev)")
    ax2.set_ylabel("d (mm), f (mm/rev)")
    ax2.set_title("NC cut set points")
    _mark_faults([ax1, ax2], data, win, ax1)
    _finish(fig, [ax1, ax2], "cutting torque and NC cut set points", data, win)
    return fig


def lathe_zoom(data: BagData, span: float = 0.1) -> Window:
    """Default lathe detail window: ``span`` s from the first tool engagement (the load
    step that rings the belt mode), else the start."""
    t, d = data.t("nc.d"), data["nc.d"]
    on = np.flatnonzero(d > 0)
    t0 = float(t[on[0]]) - 0.01 if on.size else float(t[0])
    return t0, t0 + span


def fig_lathe_zoom(data: BagData, win: Window):
    """Lathe (d): speed and current just after the tool engages: the two-mass belt mode."""
    fig, (ax1, ax2) = _new_figure(2, 6.0)
    _plot(ax1, data, "spindle.omega_S", win, RAD_S_TO_RPM, color="C0", marker=".", ms=2, label="spindle speed")
    ax1.set_ylabel("n$_S$ (rpm)")
    ax1.set_title("load step: spindle speed dip and belt-mode ringing")
    _plot(ax2, data, "spindle.I_S", win, color="C0", marker=".", ms=2, label="motor current I$_S$ (measured)")
    ax2.set_ylabel("I$_S$ (A)")
    _finish(fig, [ax1, ax2], f"tool engagement, {win[0]:.3f}-{win[1]:.3f} s", data, win)
    return fig


def build_lathe_figures(data: BagData, *, window: Window | None = None, zoom: Window | None = None) -> dict[str, Any]:
    """The lathe's figures (speed and current, cut, zoom, diagnosis if recorded)."""
    window = _check_window(data, window, "window") or _data_range(data)
    zoom = _check_window(data, zoom, "zoom") or lathe_zoom(data)
    figs: dict[str, Any] = {"a_speed_current": fig_lathe_speed_current(data, window),
                            "b_cut": fig_lathe_cut(data, window), "d_zoom": fig_lathe_zoom(data, zoom)}
    diag = fig_diagnosis(data, window)
    if diag is not None:
        figs["e_diagnosis"] = diag
    return figs


def build_figures(data: BagData, *, window: Window | None = None, zoom: Window | None = None) -> dict[str, Any]:
    """All figures of ``data`` as ``{key: matplotlib Figure}``, in the order of the module doc.

    Args:
        data: a read bag.
        window: time range (s) of the overview figures; default: the whole run.
        zoom: detail window (s); default: :func:`default_zoom`.
    """
    window = _check_window(data, window, "window") or _data_range(data)
    zoom = _check_window(data, zoom, "zoom") or default_zoom(data)
    figs: dict[str, Any] = {
        "a_speed_feed": fig_speed_feed(data, window),
        "b_torque_force": fig_torque_force(data, window),
        "c_currents": fig_currents(data, window),
        "d_zoom": fig_zoom(data, zoom),
    }
    diag = fig_diagnosis(data, window)
    if diag is not None:
        figs["e_diagnosis"] = diag
    fw = fault_window(data)
    if fw is not None:
        figs["f_fault_window"] = fig_fault_window(data, fw)
    return figs


_SIGNALS = ("spindle.omega_SH", "nc.omega_M_set", "nc.v_set", "feed_x.v_T", "feed_x.x_T", "process.M",
            "process.Fx", "spindle.I_A", "spindle.I_A_set", "spindle.I_E", "feed_x.I_MF", "feed_x.I_set")


def render(bag_path: str | Path, out_dir: str | Path, *, window: Window | None = None,
           zoom: Window | None = None, gaps: list[str] | None = None) -> list[Path]:
    """Write the PNG figures of a bag (see the module doc) into ``out_dir``.

    Args:
        bag_path: rosbag2 bag directory written by mc-sim.
        out_dir: output directory (created).
        window: time range (s) of the overview figures; default: the whole run.
        zoom: detail window (s) of the zoom figure; default: :func:`default_zoom`.

        gaps: if given, receives one line per per-tick topic with missing ticks
            (:meth:`BagData.gaps`); a bag with gaps is plotted with the gaps left blank.

    Returns:
        The written files, in figure order.

    Raises:
        BagError: unreadable bag, a signal needed for the figures missing, or a window
            outside the recorded time.
        ValueError: a window with T1 <= T0.
    """
    import matplotlib

    data = read_bag(bag_path)
    if gaps is not None:
        try:
            gaps.extend(data.gaps())
        except BagError as exc:
            gaps.append(exc.message)
    from mc_sim_core.machines import DEFAULT_KIND, machine_kind

    from mc_sim_core.errors import ConfigError

    try:
        kind = machine_kind(data.metadata.get("mc_sim.kind", DEFAULT_KIND), "metadata", "mc_sim.kind")
    except ConfigError as exc:
        raise BagError(bag_path, f"no figures for this bag: {exc}") from None
    data.require(*kind.figure_signals)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    name = _name(data)
    written = []
    with matplotlib.rc_context(_STYLE):
        figs = kind.hook("figures")(data, window=window, zoom=zoom)
        for key, fig in figs.items():
            path = out / f"{name}_{key}.png"
            xlim = fig.axes[-1].get_xlim()
            fig.savefig(path, dpi=DPI, metadata={
                "Title": f"{name} {key}",
                "Software": f"mc-sim (matplotlib {matplotlib.__version__})",
                "Source": str(data.path),
                "mc_sim.xlim": f"{xlim[0]:.9g} {xlim[1]:.9g}",
            })
            written.append(path)
    return written


# --------------------------------------------------------------------------- command line


def _configure(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    p.add_argument("bag", type=Path, help="rosbag2 bag directory written by mc-sim")
    p.add_argument("--out", type=Path, help="output directory (default: <bag>/plots)")
    p.add_argument("--zoom", type=float, nargs=2, metavar=("T0", "T1"),
                   help="detail window in s (default: last 5 tooth periods of the longest stationary cut)")
    p.add_argument("--window", type=float, nargs=2, metavar=("T0", "T1"),
                   help="time range in s of the overview figures (default: whole run)")
    return p


def cmd_plot(args: argparse.Namespace) -> int:
    """``mc-sim plot``: write the figures, print their paths; returns 0."""
    out = args.out if args.out is not None else Path(args.bag) / "plots"
    gaps: list[str] = []
    for path in render(args.bag, out, window=tuple(args.window) if args.window else None,
                       zoom=tuple(args.zoom) if args.zoom else None, gaps=gaps):
        print(path)
    for line in gaps:
        print(f"mc-sim plot: {args.bag}: warning: {line} (left blank in the figures)", file=sys.stderr)
    return 0


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``plot`` sub-command to an ``add_subparsers()`` object (sets ``fn=cmd_plot``)."""
    p = subparsers.add_parser("plot", help="write PNG figures (paper A Figs. 9-13 style) of a bag",
                              description="Write PNG figures of a bag: speeds, torque/force, currents, "
                                          "a zoom on tooth passes, diagnosis status and the fault window.")
    _configure(p)
    p.set_defaults(fn=cmd_plot)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Stand-alone entry point; exit code 0, 2 for bad arguments or an unusable bag."""
    args = _configure(argparse.ArgumentParser(prog="mc-sim-plot", description="Write PNG figures of an mc-sim bag.")).parse_args(argv)
    try:
        return cmd_plot(args)
    except (BagError, ValueError) as exc:
        print(f"mc-sim plot: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
