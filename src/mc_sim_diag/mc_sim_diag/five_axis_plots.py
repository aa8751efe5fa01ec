"""PNG figures of a five-axis run in the style of paper C (Sato et al. 2014), Figs. 9-11.

From the recorded actual axis positions (``feed/<a>/joint_states``) through the forward
kinematics (:mod:`mc_sim_process.five_axis_path`), with the path parameters the bag's
metadata carries (``mc_sim.material``):

* ``a_ball_bar``: the ball-bar deviation dL = |P_W| - R_TCP polar against the path angle,
  5 um per division around the nominal circle, each axis's reversal angles marked (paper
  Fig. 10);
* ``b_tcp_deviation``: dL and the TCP deviation along the surface normal d_n against the
  path angle, with the commanded reversal angles of X, Y, Z and B marked;
* ``c_following``: the following error of each axis against time (the start of each axis
  fault, ``process/events``, marked on its axis);
* ``d_tool_marks``: the machined surface's marks in the bottom and upper profile planes:
  spacing against the angle about the cone axis, disturbed marks highlighted;
* ``e_axis_velocities``: the velocity of each axis against the path angle (paper Fig. 9);
* ``f_torques``: the torque of every motor against time (twin drives: both and their
  difference tau_2 - tau_1), axis faults marked;
* ``g_reversals``: one zoom per reversal, d_n against the path angle and the marks there
  (paper Fig. 11);
* ``h_surface_map``: the unrolled surface (angle about the cone axis by z_W), every tool
  mark a line from the bottom to the upper plane, disturbed marks in red.

Window: the run summary's, one revolution from the path's ``t_eval`` (the start ramp and
the path's final stop left out, as the paper evaluates; a run that ends before ``t_eval``
is shown whole), or the ``--window`` given; the figure titles say which window they
show. Positions are the recorded ones minus each axis's static deflection at the start
(the bag's ``reference``; the machine is referenced at rest, spec C.7).
"""

from __future__ import annotations

import dataclasses
import json
import math
from typing import Any

import numpy as np

from mc_sim_diag.bagio import BagData, BagError

JOINTS = ("x", "y", "z", "b", "c")
Window = tuple[float, float]


def path_params(data: BagData) -> Any:
    """The :class:`~mc_sim_process.five_axis_path.FiveAxisParams` of the run (bag metadata)."""
    from mc_sim_core.errors import ConfigError
    from mc_sim_process.five_axis_path import FiveAxisParams

    try:
        raw = json.loads(data.metadata.get("mc_sim.material", ""))
        fields = {f.name for f in dataclasses.fields(FiveAxisParams)}
        return FiveAxisParams.from_config({k: v for k, v in raw.items() if k in fields}, "bag metadata",
                                          "mc_sim.material")
    except (ValueError, AttributeError, ConfigError) as exc:
        raise BagError(data.path, f"no five-axis path parameters in the metadata (mc_sim.material): {exc}") from None


def reference(data: BagData) -> np.ndarray:
    """Each axis's static deflection at the start (5,), m or rad, from the bag metadata
    (``mc_sim.material`` ``reference``): what the machine, referenced at rest, has in its
    zero (spec C.7); zeros for a bag written before it was recorded."""
    try:
        ref = json.loads(data.metadata.get("mc_sim.material", "")).get("reference", {})
    except (ValueError, AttributeError):
        ref = {}
    return np.array([float(ref.get(a, 0.0)) for a in JOINTS])


def _axes(data: BagData, win: Window) -> tuple[np.ndarray, np.ndarray]:
    """Sample times (s) and actual axis positions (n, 5) inside ``win``, on common ticks,
    each minus its static deflection at the start (:func:`reference`)."""
    t = data.t("feed_x.position")
    q = [data["feed_x.position"]]
    for a in JOINTS[1:]:
        ta = data.t(f"feed_{a}.position")
        if ta.shape != t.shape or not np.array_equal(ta, t):
            raise BagError(data.path, f"feed/{a}/joint_states and feed/x/joint_states are not on the same ticks")
        q.append(data[f"feed_{a}.position"])
    m = (t >= win[0]) & (t <= win[1])
    return t[m], np.column_stack(q)[m] - reference(data)


def _figure(nrows: int, height: float, polar: bool = False) -> tuple[Any, list[Any]]:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10.0, height), dpi=110, layout="constrained")
    axes = fig.subplots(nrows, 1, subplot_kw={"projection": "polar"} if polar else None)
    return fig, list(np.atleast_1d(axes))


def _title(fig: Any, data: BagData, what: str, win: Window) -> None:
    name = (data.scenario or {}).get("name") or data.path.name
    fig.suptitle(f"{name}: {what} ({win[0]:.3g}-{win[1]:.3g} s)", fontsize=12, fontweight="bold")


def fig_ball_bar(data: BagData, p: Any, t: np.ndarray, q: np.ndarray, win: Window) -> Any:
    """Ball-bar trace, polar: radius = 25 um + dL at 5 um per division (paper Fig. 10)."""
    from mc_sim_process.five_axis_path import ball_bar

    bb = ball_bar(p, *q.T)
    fig, (ax,) = _figure(1, 8.0, polar=True)
    base = 25.0
    ax.plot(bb.theta, base + bb.dL * 1e6, color="C0", lw=0.8, label="measured L - R$_{TCP}$")
    ax.plot(np.linspace(0, 2 * math.pi, 361), np.full(361, base), color="0.5", lw=0.6, ls="--", label="nominal")
    ax.set_ylim(0.0, base + 25.0)
    ax.set_yticks(np.arange(0.0, base + 26.0, 5.0))
    ax.set_yticklabels([f"{v - base:+.0f}" if v >= base - 20 else "" for v in np.arange(0.0, base + 26.0, 5.0)])
    _mark_reversals_polar(ax, p, base + 25.0)
    ax.set_title("ball-bar deviation dL (um, 5 um/div) against the path angle; reversal angles marked", fontsize=10)
    ax.legend(loc="lower left", fontsize=8)
    _title(fig, data, "ball bar", win)
    return fig


def _reversals(p: Any) -> dict[str, np.ndarray]:
    """Commanded reversal angles (rad, as run) of X, Y, Z and B."""
    from mc_sim_process.five_axis_path import commands, reversal_angles

    cmd = commands(p)
    return {a: reversal_angles(cmd.theta, cmd.q[:, j]) for j, a in enumerate(JOINTS[:4])}


def _mark_reversals_polar(ax: Any, p: Any, r: float) -> None:
    for j, (a, ths) in enumerate(_reversals(p).items()):
        for th in ths:
            ax.plot([th, th], [0.0, r], color=f"C{j + 4}", lw=0.6, ls=":")
            ax.text(th, r * 1.02, a.upper(), color=f"C{j + 4}", fontsize=8, ha="center", va="center")


def fig_tcp_deviation(data: BagData, p: Any, t: np.ndarray, q: np.ndarray, win: Window) -> Any:
    """dL and d_n against the path angle with the commanded reversals of X, Y, Z, B."""
    from mc_sim_process.five_axis_path import ball_bar, commands, reversal_angles

    bb = ball_bar(p, *q.T)
    cmd = commands(p)
    fig, (ax1, ax2) = _figure(2, 6.5)
    deg = np.degrees(bb.theta)
    ax1.plot(deg, bb.dL * 1e6, color="C0", lw=0.8, label="ball bar dL")
    ax2.plot(deg, bb.d_n * 1e6, color="C3", lw=0.8, label="deviation along the surface normal d_n")
    lo, hi = float(deg.min()), float(deg.max())
    for j, a in enumerate(JOINTS[:4]):
        for th in np.degrees(reversal_angles(cmd.theta, cmd.q[:, j])):
            for k in range(-3, 4):
                v = th + 360.0 * k
                if lo <= v <= hi:
                    for ax in (ax1, ax2):
                        ax.axvline(v, color=f"C{j + 4}", lw=0.7, ls=":")
                    ax1.text(v, 1.0, a.upper(), transform=ax1.get_xaxis_transform(), ha="center", va="bottom",
                             fontsize=8, color=f"C{j + 4}")
    for ax, lab in ((ax1, "dL (um)"), (ax2, "d_n (um)")):
        ax.set_ylabel(lab)
        ax.legend(loc="best", fontsize=8)
        ax.set_xlim(hi, lo)  # CW: the path angle decreases along the run
    ax2.set_xlabel("path angle theta (deg), in the order run; dotted: commanded reversal of the axis named")
    _title(fig, data, "TCP deviation", win)
    return fig


def _axis_faults(data: BagData) -> list[dict[str, Any]]:
    """The axis faults' ground-truth events of the bag (none if it has no ``process/events``)."""
    try:
        return [e for e in data.fault_events() if "axis" in e]
    except BagError:
        return []


def _mark_faults(ax: Any, faults: list[dict[str, Any]], axis: str, win: Window) -> None:
    """A dotted line at the start of each fault of ``axis`` inside ``win``, with its type."""
    for e in faults:
        if e["axis"] == axis and win[0] <= e["t"] <= win[1]:
            ax.axvline(e["t"], color="C3", ls=":", lw=0.9)
            ax.annotate(e["type"], (e["t"], 1.0), xycoords=("data", "axes fraction"), xytext=(2, -2),
                        textcoords="offset points", va="top", fontsize=7, color="C3")


def fig_following(data: BagData, t_all: np.ndarray, win: Window) -> Any:
    """Following error (command - position) of each axis against time, axis faults marked."""
    fig, axes = _figure(5, 9.0)
    faults = _axis_faults(data)
    for ax, a in zip(axes, JOINTS):
        sig = f"feed_{a}.following_error"
        ts = data.t(sig)
        m = (ts >= win[0]) & (ts <= win[1])
        rot = a in ("b", "c")
        ax.plot(ts[m], data[sig][m] * (1e3 if rot else 1e6), color="C0", lw=0.7)
        ax.set_ylabel(f"{a.upper()} ({'mrad' if rot else 'um'})")
        _mark_faults(ax, faults, a, win)
    axes[-1].set_xlabel("time t (s); dotted: start of an axis fault")
    _title(fig, data, "following errors", win)
    return fig


def fig_tool_marks(data: BagData, p: Any, marks: Any, win: Window) -> Any:
    """Mark spacing in both profile planes against the angle about the cone axis."""
    fig, axes = _figure(2, 6.5)
    for ax, prof, lab in ((axes[0], marks.bottom, "bottom z_W = 0"),
                          (axes[1], marks.upper, f"upper z_W = {p.a_p * 1e3:g} mm")):
        psi = np.degrees(prof.psi[:-1])
        ax.plot(psi, prof.spacing * 1e6, color="C0", lw=0.6, label=f"mark spacing ({lab})")
        bad = prof.disturbed[:-1]
        ax.plot(psi[bad], prof.spacing[bad] * 1e6, "o", ms=3, color="C3",
                label=f"disturbed ({prof.n_disturbed} of {prof.psi.size})")
        ax.axhline(prof.spacing_nominal * 1e6, color="0.5", lw=0.6, ls="--", label="nominal")
        ax.set_ylabel("spacing (um)")
        ax.legend(loc="best", fontsize=8)
        if psi.size:
            ax.set_xlim(psi.max(), psi.min())
    axes[1].set_xlabel("angle about the cone axis psi (deg), in the order cut")
    _title(fig, data, "tool marks on the machined surface", win)
    return fig


def fig_axis_velocities(data: BagData, p: Any, t: np.ndarray, q: np.ndarray, win: Window) -> Any:
    """Velocity of every axis against the path angle (paper Fig. 9)."""
    from mc_sim_process.five_axis_path import ball_bar

    theta = np.degrees(ball_bar(p, *q.T).theta)
    fig, axes = _figure(5, 9.0)
    for ax, a in zip(axes, JOINTS):
        sig = f"feed_{a}.velocity"
        ts = data.t(sig)
        m = (ts >= win[0]) & (ts <= win[1])
        rot = a in ("b", "c")
        ax.plot(theta[: m.sum()], data[sig][m] * (math.degrees(1.0) if rot else 1e3), color="C0", lw=0.7)
        ax.set_ylabel(f"{a.upper()} ({'deg/s' if rot else 'mm/s'})")
        ax.set_xlim(theta.max(), theta.min())
        ax.axhline(0.0, color="0.6", lw=0.5)
    axes[-1].set_xlabel("path angle theta (deg), in the order run")
    _title(fig, data, "axis velocities", win)
    return fig


def fig_torques(data: BagData, win: Window) -> Any:
    """Torque of every motor against time (the twin drives' two motors together, and their
    difference, which a damaged side shows), axis faults marked."""
    fig, axes = _figure(5, 9.0)
    faults = _axis_faults(data)
    for ax, a in zip(axes, JOINTS):
        names = [f"feed_{a}.tau_1", f"feed_{a}.tau_2"] if f"feed_{a}.tau_1" in data.signals else [f"feed_{a}.tau"]
        for k, sig in enumerate(names):
            ts = data.t(sig)
            m = (ts >= win[0]) & (ts <= win[1])
            ax.plot(ts[m], data[sig][m], color=f"C{k}", lw=0.7, label=sig.split(".")[1])
        if len(names) > 1:
            ax.plot(ts[m], (data[names[1]] - data[names[0]])[m], color="C2", lw=0.7, label="tau_2 - tau_1")
            ax.legend(loc="best", fontsize=7)
        ax.set_ylabel(f"{a.upper()} (N·m)")
        _mark_faults(ax, faults, a, win)
    axes[-1].set_xlabel("time t (s); dotted: start of an axis fault")
    _title(fig, data, "motor torques", win)
    return fig


def fig_reversals(data: BagData, p: Any, t: np.ndarray, q: np.ndarray, win: Window, marks: Any) -> Any:
    """One zoom per commanded reversal in the window: d_n and the mark spacing there."""
    from mc_sim_process.five_axis_path import ball_bar

    bb = ball_bar(p, *q.T)
    theta = np.degrees(bb.theta)
    revs = [(a, math.degrees(th)) for a, ths in _reversals(p).items() for th in ths
            if theta.min() + 2 <= math.degrees(th) <= theta.max() - 6]
    if not revs:
        return None
    fig, axes = _figure(len(revs), 2.4 * len(revs) + 1.0)
    psi_b = np.degrees(marks.bottom.psi[:-1]) if marks is not None else np.zeros(0)
    for ax, (a, th) in zip(axes, sorted(revs, key=lambda r: -r[1])):
        sel = (theta <= th + 2) & (theta >= th - 6)
        ax.plot(theta[sel], bb.d_n[sel] * 1e6, color="C3", lw=0.8, label="d_n (um)")
        ax.axvline(th, color="0.4", lw=0.7, ls=":")
        ax.set_ylabel(f"{a.upper()} reversal\nd_n (um)")
        if psi_b.size:
            ax2 = ax.twinx()
            ms = (psi_b <= th + 2) & (psi_b >= th - 6)
            bad = marks.bottom.disturbed[:-1] & ms
            ax2.plot(psi_b[ms], marks.bottom.spacing[ms] * 1e6, color="C0", lw=0.5, label="mark spacing (um)")
            ax2.plot(psi_b[bad], marks.bottom.spacing[bad] * 1e6, "o", ms=2.5, color="C1", label="disturbed")
            ax2.set_ylabel("spacing (um)")
            ax2.legend(loc="upper right", fontsize=7)
        ax.set_xlim(th + 2, th - 6)
        ax.legend(loc="upper left", fontsize=7)
    axes[-1].set_xlabel("path angle theta (deg), in the order run; dotted: the commanded reversal")
    _title(fig, data, "zooms at the reversals", win)
    return fig


def fig_surface_map(data: BagData, p: Any, marks: Any, win: Window) -> Any:
    """The unrolled machined surface: each tool mark from the bottom to the upper plane."""
    from matplotlib.collections import LineCollection

    fig, (ax,) = _figure(1, 4.5)
    b, u = marks.bottom, marks.upper
    ib, iu = marks.joined[:, 0], marks.joined[:, 1]
    segs = np.stack([np.stack([np.degrees(b.psi[ib]), np.zeros(ib.size)], -1),
                     np.stack([np.degrees(u.psi[iu]), np.full(iu.size, p.a_p * 1e3)], -1)], axis=1)
    bad = b.disturbed[ib] | u.disturbed[iu]
    ax.add_collection(LineCollection(segs[~bad], colors="0.55", linewidths=0.3))
    ax.add_collection(LineCollection(segs[bad], colors="C3", linewidths=0.8))
    lone = np.degrees(b.psi[b.disturbed & ~np.isin(np.arange(b.psi.size), ib)])
    ax.plot(lone, np.zeros(lone.size), "v", ms=3, color="C3")
    ax.set_xlim(np.degrees(b.psi).max(), np.degrees(b.psi).min())
    ax.set_ylim(-0.2, p.a_p * 1e3 + 0.2)
    ax.set_xlabel(f"angle about the cone axis psi (deg), in the order cut; red: disturbed ({b.n_disturbed} bottom, "
                  f"{u.n_disturbed} upper of {b.psi.size})")
    ax.set_ylabel("z_W (mm)")
    _title(fig, data, "unrolled surface, tool marks", win)
    return fig


def build_five_axis_figures(data: BagData, *, window: Window | None = None, zoom: Window | None = None) -> dict:
    """The five-axis figures of ``data`` (see the module doc); ``zoom`` is not used."""
    from mc_sim_process.five_axis_path import evaluation_window
    from mc_sim_process.tool_marks import tool_marks_from_axes

    p = path_params(data)
    t_all = data.t("feed_x.position")
    if t_all.size < 2:
        raise BagError(data.path, "fewer than two samples of feed/x/joint_states")
    t_end = float(t_all[-1])
    # the summary's window (one revolution from t_eval: the start ramp and the path's stop
    # left out); a run that ends before t_eval is shown whole
    win = window or (evaluation_window(p, t_end) if t_end > p.t_eval + 0.1 else (float(t_all[0]), t_end))
    t, q = _axes(data, win)
    if t.size < 2:
        raise BagError(data.path, f"window {win[0]:g}..{win[1]:g} s holds fewer than two samples")
    figs = {"a_ball_bar": fig_ball_bar(data, p, t, q, win), "b_tcp_deviation": fig_tcp_deviation(data, p, t, q, win),
            "c_following": fig_following(data, t_all, win)}
    marks = None
    if t[-1] - t[0] > 4 * p.tooth_period:
        marks = tool_marks_from_axes(p, t, q, t_start=float(t[0]), t_end=float(t[-1]))
        figs["d_tool_marks"] = fig_tool_marks(data, p, marks, win)
    figs["e_axis_velocities"] = fig_axis_velocities(data, p, t, q, win)
    figs["f_torques"] = fig_torques(data, win)
    zoom = fig_reversals(data, p, t, q, win, marks)
    if zoom is not None:
        figs["g_reversals"] = zoom
    if marks is not None:
        figs["h_surface_map"] = fig_surface_map(data, p, marks, win)
    return figs
