"""The short run summary printed by ``mc-sim run``: per phase of the NC timeline."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mc_sim_diag.signals import Window, phases, tail

from mc_sim_bringup.engine import RunResult

STATIONARY_FRACTION = 1.0 / 3.0  # statistics over the last third of each phase


@dataclass(frozen=True)
class PhaseSummary:
    """Statistics of one phase (window between set-point changes), SI units."""

    window: Window
    stats: Window
    rpm_set: float
    v_set: float  # m/s
    fz_set: float  # m, v / (n z)
    fz_sim: float  # m, kinematic feed per tooth: mean table velocity / (spindle speed z)
    M_mean: float
    M_peak: float
    I_A_mean: float
    I_A_peak: float
    I_E_mean: float
    I_MF_mean: float
    I_MF_peak: float
    passes: int  # completed tooth passes in the stats window (-1: no ground truth recorded)


def summarize(res: RunResult) -> list[PhaseSummary]:
    """Per-phase statistics over the stationary tail of each phase."""
    scn = res.scenario
    tl = scn.timeline
    z = len(scn.process.radii)
    s = res.signals
    out = []
    for w in phases(tl.change_times(), scn.duration):
        st = tail(w, STATIONARY_FRACTION)
        m = st.mask(res.t)
        rpm = tl.spindle_rpm(w.t0)
        v = tl.feed_velocity(w.t0)
        if rpm <= 0:
            continue  # spindle not yet commanded: nothing to report
        fz_set = v / (rpm / 60.0 * z) if rpm > 0 else float("nan")
        sel = (res.passes[:, 0] >= st.t0) & (res.passes[:, 0] < st.t1) if res.passes.size else np.zeros(0, bool)
        # kinematic feed per tooth from the drives' measured motion: v_T / (n z)
        w_sh = s["spindle.omega_SH"][m].mean() if m.any() else 0.0
        fz = float(s["feed_x.v_T"][m].mean() / (w_sh / (2 * np.pi) * z)) if w_sh > 0 else float("nan")

        def stat(name: str, fn) -> float:
            x = s[name][m]
            return float(fn(x)) if x.size else float("nan")

        out.append(PhaseSummary(w, st, rpm, v, fz_set, fz, stat("process.M", np.mean), stat("process.M", np.max),
                                stat("spindle.I_A", np.mean), stat("spindle.I_A", np.max),
                                stat("spindle.I_E", np.mean), stat("feed_x.I_MF", np.mean),
                                stat("feed_x.I_MF", np.max), int(sel.sum()) if res.passes.shape[0] else -1))
    return out


def lathe_rows(res: RunResult) -> list[str]:
    """Lathe: per phase the set points, speed, cutting torque and motor current (true and
    measured), with the steady-state current of spec B.9 check 3 for comparison."""
    from mc_sim_drives.pwm_dc_spindle_drive import steady_state_current

    scn = res.scenario
    s = res.signals
    rows = ["phase (stats over last third) | n_set rpm | d mm | f mm/rev | n_S rpm | T_C N·m | I_S A | "
            "I_S meas A | I_S steady formula A"]
    # a run read back from its bag has only the measured current (``nan``: true one not recorded)
    meas = s.get("spindle.I_S_meas", s["spindle.I_S"])
    true = s["spindle.I_S"] if "spindle.I_S_meas" in s else np.full_like(meas, np.nan)
    for w in phases(scn.timeline.change_times(), scn.duration):
        st = tail(w, STATIONARY_FRACTION)
        m = st.mask(res.t)
        if not m.any():
            continue
        d, f = scn.timeline.cut_at(w.t0)
        w_S = float(s["spindle.omega_S"][m].mean())
        T_C = float(s["process.T_C"][m].mean())
        rows.append(f"{w.t0:5.2f}-{w.t1:5.2f} s ({st.t0:4.2f}-{st.t1:4.2f}) | {scn.timeline.spindle_rpm(w.t0):9.0f} | "
                    f"{d * 1e3:4.2f} | {f * 1e3:8.3f} | {w_S * 60 / (2 * np.pi):7.1f} | {T_C:7.2f} | "
                    f"{true[m].mean():5.2f} | {meas[m].mean():10.2f} | "
                    f"{steady_state_current(scn.machine.spindle, w_S, T_C):20.2f}")
    return rows


def format_summary(res: RunResult, engine: str = "direct engine") -> str:
    """Human-readable summary: header, one row per phase, where the bag went."""
    scn = res.scenario
    if scn.kind == "lathe":
        lines = [f"mc-sim: scenario '{scn.name}' ({scn.source}), {engine}, dt = {scn.dt * 1e6:g} us, "
                 f"comm step = {scn.comm_step * 1e3:g} ms, {scn.duration:g} s simulated in {res.wall_s:.3f} s "
                 f"({res.real_time_factor:.2f}x real time)", "", *lathe_rows(res), ""]
        lines.append(f"bag: {res.bag} ({scn.output.storage}, {res.messages} messages)" if res.bag is not None
                     else "bag: none (--no-bag)")
        return "\n".join(lines)
    lines = [
        f"mc-sim: scenario '{scn.name}' ({scn.source}), {engine}, dt = {scn.dt * 1e6:g} us, "
        f"comm step = {scn.comm_step * 1e3:g} ms, {scn.duration:g} s simulated in {res.wall_s:.3f} s "
        f"({res.real_time_factor:.2f}x real time)",
        "",
        "phase (stats over last third) | n_set rpm | v_set mm/s | fz set mm | fz sim mm | tooth passes | "
        "M mean N·m | M peak N·m | I_A mean A | I_A peak A | I_E A | I_x mean A | I_x peak A",
    ]
    for p in summarize(res):
        lines.append(
            f"{p.window.t0:5.2f}-{p.window.t1:5.2f} s ({p.stats.t0:4.2f}-{p.stats.t1:4.2f}) | {p.rpm_set:9.0f} | "
            f"{p.v_set * 1e3:10.2f} | {p.fz_set * 1e3:9.4f} | {p.fz_sim * 1e3:9.4f} | "
            f"{p.passes if p.passes >= 0 else 'n/a':>12} | "
            f"{p.M_mean:10.2f} | {p.M_peak:10.2f} | {p.I_A_mean:10.2f} | {p.I_A_peak:10.2f} | "
            f"{p.I_E_mean:5.3f} | {p.I_MF_mean:10.3f} | {p.I_MF_peak:10.3f}"
        )
    lines.append("")
    if res.bag is not None:
        how = f"written in {res.bag_s:.2f} s" if res.bag_s > 0 else "recorded live by bag_recorder"
        lines.append(f"bag: {res.bag} ({scn.output.storage}, {res.messages} messages, {how})")
    else:
        lines.append("bag: none (--no-bag)")
    return "\n".join(lines)
