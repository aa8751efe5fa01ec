"""The short run summary printed by ``mc-sim run`` and ``mc-sim summary``: per phase of the NC timeline.

Every column says which signal it shows: ``true`` (the model's own value: speeds, torques,
forces, tooth passes, the field current) or ``meas`` (a current after the scenario's
current-sensor model, ``sensors:``, as the bag carries it). Every engine reports the same
ones; a run read back from its bag (the node graph) has only the measured currents, so
the direct and lockstep engines report the measured currents too.

A bag that lacks messages (a recorder that lost some, a recovered bag that ends early)
still summarizes: the signals are put on the tick grid with NaN where a tick is missing,
statistics use the ticks that are there (``n/a`` where none is), rows whose statistics
window is incomplete are marked ``*``, and the summary lists what is missing per topic.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mc_sim_core.machines import machine_kind
from mc_sim_diag.signals import Window, phases, tail

from mc_sim_bringup.engines.recording import RunResult

STATIONARY_FRACTION = 1.0 / 3.0  # statistics over the last third of each phase

#: the legend printed under each table
LEGEND = ("true: model value (noise-free); meas: after the current-sensor model of the scenario "
          "(sensors:), as recorded in the bag")


def _num(v: float, width: int, prec: int) -> str:
    """``v`` formatted, or ``n/a`` (no sample in the window) right-aligned."""
    return f"{v:{width}.{prec}f}" if np.isfinite(v) else f"{'n/a':>{width}}"


def _stat(x: np.ndarray, fn) -> float:
    """``fn`` over the finite samples of ``x`` (NaN: none)."""
    x = x[np.isfinite(x)]
    return float(fn(x)) if x.size else float("nan")


def _complete(res: RunResult, m: np.ndarray, names: tuple[str, ...]) -> bool:
    """Every one of ``names`` has a finite sample at every tick of mask ``m``."""
    return all(np.isfinite(res.signals[n][m]).all() for n in names if n in res.signals)


def _signal(res: RunResult, name: str) -> np.ndarray:
    """``res.signals[name]``, or NaN samples if the run does not carry it."""
    x = res.signals.get(name)
    return np.full(res.t.shape, np.nan) if x is None else x


@dataclass(frozen=True)
class PhaseSummary:
    """Statistics of one phase (window between set-point changes), SI units.

    ``fz_sim``, ``M_*``, ``I_E_mean`` and ``passes`` are true (model) values; ``I_A_*`` and
    ``I_MF_*`` are measured (``spindle.I_A_meas``, ``feed_x.I_MF_meas``). ``complete`` is
    False when the stats window lacks ticks of a signal (a bag with missing messages).
    """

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
    complete: bool = True


def summarize(res: RunResult) -> list[PhaseSummary]:
    """Per-phase statistics over the stationary tail of each phase."""
    scn = res.scenario
    tl = scn.timeline
    z = len(scn.process.radii)
    out = []
    for w in phases(tl.change_times(), scn.duration):
        st = tail(w, STATIONARY_FRACTION)
        m = st.mask(res.t)
        rpm, v = tl.in_force(w.t0)[:2]
        if rpm <= 0:
            continue  # spindle not yet commanded: nothing to report
        fz_set = v / (rpm / 60.0 * z) if rpm > 0 else float("nan")
        sel = (res.passes[:, 0] >= st.t0) & (res.passes[:, 0] < st.t1) if res.passes.size else np.zeros(0, bool)
        # kinematic feed per tooth from the drives' motion (true): v_T / (n z)
        w_sh = _stat(_signal(res, "spindle.omega_SH")[m], np.mean)
        v_t = _stat(_signal(res, "feed_x.v_T")[m], np.mean)
        fz = float(v_t / (w_sh / (2 * np.pi) * z)) if w_sh > 0 else float("nan")

        def stat(name: str, fn) -> float:
            return _stat(_signal(res, name)[m], fn)

        used = ("spindle.omega_SH", "feed_x.v_T", "process.M", "spindle.I_A_meas", "spindle.I_E",
                "feed_x.I_MF_meas")
        out.append(PhaseSummary(w, st, rpm, v, fz_set, fz, stat("process.M", np.mean), stat("process.M", np.max),
                                stat("spindle.I_A_meas", np.mean), stat("spindle.I_A_meas", np.max),
                                stat("spindle.I_E", np.mean), stat("feed_x.I_MF_meas", np.mean),
                                stat("feed_x.I_MF_meas", np.max), int(sel.sum()) if res.passes.shape[0] else -1,
                                complete=bool(m.any()) and _complete(res, m, used)))
    return out


LATHE_HEADER = ("phase (stats over last third) | n_set rpm | d mm | f mm/rev | n_S rpm (true) | T_C N·m (true) | "
                "I_S A (meas) | I_S steady formula A (from true n_S, T_C)")


def lathe_rows(res: RunResult) -> list[str]:
    """Lathe: per phase the set points, speed and cutting torque (true), the measured motor
    current, and the steady-state current of spec B.9 check 3 for comparison."""
    from mc_sim_drives.pwm_dc_spindle_drive import steady_state_current

    scn = res.scenario
    rows = [LATHE_HEADER]
    meas = _signal(res, "spindle.I_S_meas")
    w_all, tc_all = _signal(res, "spindle.omega_S"), _signal(res, "process.T_C")
    for w in phases(scn.timeline.change_times(), scn.duration):
        st = tail(w, STATIONARY_FRACTION)
        m = st.mask(res.t)
        if not m.any():
            continue
        rpm, _, d, f = scn.timeline.in_force(w.t0)
        w_S = _stat(w_all[m], np.mean)
        T_C = _stat(tc_all[m], np.mean)
        steady = steady_state_current(scn.machine.spindle, w_S, T_C) if np.isfinite(w_S + T_C) else float("nan")
        mark = "" if _complete(res, m, ("spindle.omega_S", "process.T_C", "spindle.I_S_meas")) else " *"
        rows.append(f"{w.t0:5.2f}-{w.t1:5.2f} s ({st.t0:4.2f}-{st.t1:4.2f}) | {rpm:9.0f} | "
                    f"{d * 1e3:4.2f} | {f * 1e3:8.3f} | {_num(w_S * 60 / (2 * np.pi), 14, 1)} | {_num(T_C, 15, 2)} | "
                    f"{_num(_stat(meas[m], np.mean), 12, 2)} | {_num(steady, 40, 2)}{mark}")
    return rows


def _gap_lines(res: RunResult, rows: list[str]) -> list[str]:
    """The legend, the ``*`` footnote and one line per topic with missing ticks."""
    out = [LEGEND]
    if any(r.endswith(" *") for r in rows):
        out.append("*: statistics over the ticks that are there; the window lacks some (see missing data)")
    if res.gaps:
        out.append("missing data (the bag lacks these ticks):")
        out += [f"  {g}" for g in res.gaps]
    return out


def _timing(res: RunResult) -> str:
    if res.wall_s > 0:
        return f"simulated in {res.wall_s:.3f} s ({res.real_time_factor:.2f}x real time)"
    return "read from the bag"


def format_summary(res: RunResult, engine: str = "direct engine") -> str:
    """Human-readable summary: header, one row per phase, legend, what is missing, where the bag went."""
    scn = res.scenario
    head = (f"mc-sim: scenario '{scn.name}' ({scn.source}), {engine}, dt = {scn.dt * 1e6:g} us, "
            f"comm step = {scn.comm_step * 1e3:g} ms, {scn.duration:g} s {_timing(res)}")
    rows = machine_kind(scn.kind).hook("summary_rows")(res)
    lines = [head, "", *rows, *_gap_lines(res, rows), ""]
    if res.bag is not None:
        how = f"written in {res.bag_s:.2f} s" if res.bag_s > 0 else "recorded during the run"
        lines.append(f"bag: {res.bag} ({scn.output.storage}, {res.messages} messages, {how})")
    else:
        lines.append("bag: none (--no-bag)")
    return "\n".join(lines)


def alarm_lines(detector, end_s: float) -> list[str]:
    """What the tool_diagnosis node's detector found (``mc-sim run --diagnosis`` in one
    process): its first alarm (time, tooth, or the insert of a turning tool, when it names
    one; the axis and side of a feed-drive detector; deciding channel)
    and the number of alarms, or "no alarm" up to ``end_s``."""
    name = type(detector).__name__
    alarms = list(detector.alarms())
    if not alarms:
        return [f"diagnosis ({name}): no alarm in 0-{end_s:g} s"]
    a = alarms[0]
    what = "tooth" if getattr(detector, "tool_kind", "cutter") == "cutter" else getattr(detector, "tool_kind")
    tooth = f", {what} {a.tooth}" if a.tooth is not None else ""
    if getattr(a, "axis", None) is not None:  # a feed-drive detector: the axis (and a twin drive's side)
        tooth += f", axis {a.axis}" + (f" side {a.side}" if getattr(a, "side", None) is not None else "")
    channel = f", decided by {a.channel}" if a.channel else ""
    more = f" ({len(alarms)} alarms)" if len(alarms) > 1 else ""
    return [f"diagnosis ({name}): first alarm at t = {a.t:.4f} s{tooth}{channel}{more}"]


def diagnosis_lines(bag) -> list[str]:
    """What a bag's ``/diagnostics`` says (``mc-sim summary``, ``mc-sim run --diagnosis
    --engine processes``): per monitored tool the first ERROR status (its alarm time
    ``t_detect`` and tooth as published then, when the detector reports them, else the
    stamp; and its message), or that there was none and the last level. Empty if the bag
    has no ``/diagnostics``."""
    from pathlib import Path

    import yaml

    from mc_sim_diag.bagio import read_bag

    try:
        info = yaml.safe_load((Path(bag) / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        topics = {t["topic_metadata"]["name"] for t in info.get("topics_with_message_count") or ()}
    except (OSError, KeyError, TypeError, yaml.YAMLError):
        return []
    if "/diagnostics" not in topics:
        return []
    data = read_bag(bag, topics=["/diagnostics"])
    first: dict[str, tuple] = {}
    last: dict[str, int] = {}
    for t, msg in sorted(data.raw.get("/diagnostics", []), key=lambda item: item[0]):
        for st in msg.status:
            level = int(st.level[0] if isinstance(st.level, (bytes, bytearray)) else st.level)
            last[st.name] = level
            if level >= 2 and st.name not in first:
                first[st.name] = (t, st.message, {kv.key: kv.value for kv in st.values})
    out = []
    for name in sorted(last):
        if name not in first:
            level = {0: "OK", 1: "WARN"}.get(last[name], str(last[name]))
            out.append(f"diagnosis {name} (/diagnostics): no alarm (last status {level})")
            continue
        t, message, values = first[name]
        try:
            t = float(values.get("t_detect", t))
        except ValueError:
            pass
        tooth = f", tooth {values['tooth']}" if values.get("tooth") not in (None, "", "None") else ""
        out.append(f"diagnosis {name} (/diagnostics): first alarm at t = {t:.4f} s{tooth} as published then "
                   f"({message})")
    return out or ["diagnosis (/diagnostics): no status recorded"]


def mc5_rows(res: RunResult) -> list[str]:
    """MC5: per phase the set points, feed per tooth set and simulated, tooth passes,
    torque (true), armature, field and feed currents."""
    rows = [
        "phase (stats over last third) | n_set rpm | v_set mm/s | fz set mm | fz sim mm (true) | "
        "tooth passes (true) | M mean N·m (true) | M peak N·m (true) | I_A mean A (meas) | I_A peak A (meas) | "
        "I_E A (true) | I_x mean A (meas) | I_x peak A (meas)",
    ]
    for p in summarize(res):
        rows.append(
            f"{p.window.t0:5.2f}-{p.window.t1:5.2f} s ({p.stats.t0:4.2f}-{p.stats.t1:4.2f}) | {p.rpm_set:9.0f} | "
            f"{p.v_set * 1e3:10.2f} | {p.fz_set * 1e3:9.4f} | {_num(p.fz_sim * 1e3, 16, 4)} | "
            f"{p.passes if p.passes >= 0 else 'n/a':>19} | "
            f"{_num(p.M_mean, 17, 2)} | {_num(p.M_peak, 17, 2)} | {_num(p.I_A_mean, 17, 2)} | "
            f"{_num(p.I_A_peak, 17, 2)} | {_num(p.I_E_mean, 12, 3)} | {_num(p.I_MF_mean, 17, 3)} | "
            f"{_num(p.I_MF_peak, 17, 3)}" + ("" if p.complete else " *")
        )
    return rows


def result_from_bag(scn, bag, wall_s: float = 0.0) -> RunResult:
    """A RunResult rebuilt from a recorded bag (node-graph runs, or any bag of ``scn``).

    Every per-tick signal of the machine's topic table is put on the tick grid
    ``k * period`` (k = 0 .. duration / period) with NaN where the bag lacks the tick, so
    short, uneven or recovered bags summarize; :attr:`RunResult.gaps` says what is missing.
    The measured currents (what the bag carries) are stored as ``<channel>_meas``; the
    true currents are not in the bag and are not invented.
    """
    from pathlib import Path

    import yaml

    from mc_sim_core.topics import machine_topics
    from mc_sim_diag.bagio import BagError, read_bag


    bag = Path(bag)
    data = read_bag(bag)
    if not any(data.t(sg).size for sg in data.signals):
        raise BagError(bag, "no message on any per-tick topic of the topic table: nothing to summarize")
    period = data.tick_period()
    n = int(round(scn.duration / period)) + 1  # the run's ticks, whatever the bag says
    kind = machine_kind(scn.kind)
    measured = set(kind.hook("measured"))
    signals: dict[str, np.ndarray] = {}
    for tp in machine_topics(scn.kind):
        for f in tp.fields:
            if f.signal:
                name = f"{f.signal}_meas" if f.signal in measured else f.signal
                signals[name] = data.on_grid(f.signal, n)
    t = np.arange(n) * period
    h, passes = np.zeros((n, 0)), np.zeros((0, 5))
    if kind.truth_teeth and any(tp.endswith("/process/teeth") and items for tp, items in data.raw.items()):
        h, _ = data.truth_on_grid(n)
        passes = passes_from_truth(data.truth_t, data.truth_h, data.truth_F_c)
    try:
        info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        messages = int(info["message_count"])
    except (OSError, KeyError, TypeError, ValueError, yaml.YAMLError):
        messages = sum(len(data.raw.get(tp, ())) for tp in data.raw) + sum(
            data.t(s).size for s in data.signals)
    return RunResult(scenario=scn, t=t, signals=signals, h=h, passes=passes, bag=data.path, wall_s=wall_s,
                     messages=messages, gaps=tuple(data.gaps(n)))


def passes_from_truth(t, h, fc):
    """Tooth passes from the recorded ground truth (``process/teeth``, one sample per tick):
    one row per pass that ended (t of the first sample with h = 0 again, tooth 1-based,
    f_z max NaN (not recorded), h max m, F_c max N), as :data:`mc_sim_bringup.engines.mc5_direct.PASS_COLS`."""
    rows = []
    for i in range(h.shape[1]):
        cut = h[:, i] > 0
        starts = np.flatnonzero(cut[1:] & ~cut[:-1]) + 1
        ends = np.flatnonzero(~cut[1:] & cut[:-1]) + 1
        if cut[0]:
            starts = np.r_[0, starts]
        for a, b in zip(starts, ends[ends > starts[0]] if starts.size else []):
            rows.append((t[b], i + 1, np.nan, h[a:b, i].max(), fc[a:b, i].max()))
    rows.sort()
    return np.array(rows).reshape(-1, 5)
