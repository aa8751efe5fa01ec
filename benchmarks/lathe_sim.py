"""Closed-loop simulation of the CNC lathe of paper B for the insert-fracture detector.

Shared by ``benchmarks/bench_lathe_detection.py`` and ``src/mc_sim_diag/test/test_fracture.py``
(which imports it by path: ``mc_sim_diag`` itself stays free of drive / process imports).

Loop (spec B.8 numerics): the PWM DC spindle drive (:mod:`mc_sim_drives.pwm_dc_spindle_drive`)
runs at ``dt`` = 20 us; the turning process (:mod:`mc_sim_process.turning`, preset eq. (28))
is coupled once per 1 ms tick: ``T_C`` is evaluated at the start of the tick from the NC set
points ``d``, ``f`` of that tick and the spindle speed at the end of the previous tick, and
held over the tick. The true motor current is taken every ``sub_dt`` = 100 us (10 kHz) and
measured by a :class:`mc_sim_drives.measurement.CurrentSensor` (first-order 300 Hz anti-alias
filter, ADC sampling at 1 kHz with hold, white noise, 12 bit over +-50 A, fixed seed); the
1 kHz conversions are the detector's ``spindle.I_S``. The encoder speed ``spindle.omega_S``
is the exact spindle speed at the sample instant.

Signals (1 kHz, sample ``k`` at ``t_k = k ms``, the state at the end of tick ``k - 1``,
set points valid from ``t_k``): ``spindle.I_S``, ``spindle.omega_S``, ``nc.omega_M_set``,
``nc.d``, ``nc.f``; ground truth in ``truth`` (``I_S`` exact, ``F_t``).

The NC program is a list of blocks ``(t_start, rpm, d_mm, f_mm)`` (spindle speed in rpm,
depth of cut in mm, 0 = out of the workpiece, feed in mm/rev), each valid until the next.
``entry_ramp_s`` > 0 lets the *actual* cutting force grow linearly over that time after
every engagement (a chamfer / the corner radius entering: the engaged share of the chip
section grows), while the NC already says ``d``.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
LATHE_YAML = ROOT / "config" / "machines" / "lathe_b.yaml"
TURNING_YAML = ROOT / "config" / "turning_models.yaml"
RPM = 2.0 * math.pi / 60.0
DT = 20e-6
TICK = 1e-3
SUB = 5  # drive steps per sensor input sample (100 us, 10 kHz)
R_WP = 0.025  # m, spec B.7


@dataclass(frozen=True)
class LatheRun:
    """One simulated run.

    Attributes:
        program: NC blocks ``(t_start s, spindle rpm, d mm, f mm/rev)``, sorted by time.
        duration: end time, s.
        fracture: ``(t, force_factor)`` of an insert fracture, or None.
        noise_rms: sensor noise, A rms (0.05: the default-like sensor).
        seed: sensor noise seed.
        entry_ramp_s: actual depth ramps in over this time after an engagement, s.
        label: free text.
    """

    program: tuple[tuple[float, float, float, float], ...]
    duration: float = 4.0
    fracture: tuple[float, float] | None = None
    noise_rms: float = 0.05
    seed: int = 7
    entry_ramp_s: float = 0.0
    label: str = ""
    meta: dict = field(default_factory=dict, compare=False, hash=False)


def program(changes: Sequence[tuple[float, dict]]) -> tuple:
    """NC blocks from set-point changes ``[(t, {"rpm": .., "d": .., "f": ..}), ...]`` (mm, mm/rev,
    rpm); each change keeps the values it does not name. Starts from rpm = 0, d = 0, f = 0."""
    cur = {"rpm": 0.0, "d": 0.0, "f": 0.0}
    blocks: dict[float, tuple] = {}
    for t, ch in sorted(changes, key=lambda c: c[0]):
        cur.update(ch)
        blocks[float(t)] = (float(t), cur["rpm"], cur["d"], cur["f"])
    return tuple(blocks[t] for t in sorted(blocks))


def b8_program(d2_mm: float = 2.0, extra: Sequence[tuple[float, dict]] = ()) -> tuple:
    """Spec B.8 timeline: 1000 rpm from 0 s, d = 1 mm / f = 0.2 mm/rev from 1.0 s, d = d2 at
    2.0 s, out at 3.0 s; ``extra`` changes are added (e.g. ``[(1.5, {"f": 0.3})]``)."""
    base = [(0.0, {"rpm": 1000.0, "f": 0.2}), (1.0, {"d": 1.0}), (2.0, {"d": d2_mm}), (3.0, {"d": 0.0})]
    return program(base + list(extra))


_CACHE: dict = {}


def _models():
    if "models" not in _CACHE:
        from mc_sim_core.params import from_mapping
        from mc_sim_core.yamlio import load_yaml
        from mc_sim_drives.pwm_dc_spindle_drive import PwmDcSpindleDriveParams
        from mc_sim_process.turning import load_preset

        raw = load_yaml(LATHE_YAML)
        cfg = {k: v for k, v in copy.deepcopy(raw["spindle_drive"]).items() if k != "model"}
        dp = from_mapping(PwmDcSpindleDriveParams, cfg, str(LATHE_YAML), "spindle_drive")
        _CACHE["models"] = (dp, load_preset(TURNING_YAML, "eq28"))
    return _CACHE["models"]


def _block_at(program: Sequence, t: float):
    cur = program[0]
    for b in program:
        if b[0] <= t + 1e-12:
            cur = b
        else:
            break
    return cur


def simulate(run: LatheRun) -> dict:
    """Run the closed loop; returns ``{"t", "signals", "truth", "run"}`` (1 kHz arrays)."""
    from mc_sim_drives.measurement import CurrentSensor, CurrentSensorParams
    from mc_sim_drives.pwm_dc_spindle_drive import I_S, OMEGA_S, PwmDcSpindleDrive
    from mc_sim_process.turning import InsertFracture, TurningProcess

    dp, tp = _models()
    drive = PwmDcSpindleDrive(dp, DT)
    frac = InsertFracture(t=float(run.fracture[0]), force_factor=float(run.fracture[1])) if run.fracture else None
    proc = TurningProcess(tp, R_WP, fracture=frac)
    n = int(round(run.duration / TICK))
    per_tick = int(round(TICK / DT))
    n_sub = per_tick // SUB
    x_in = np.empty(n * n_sub + 1)
    w_S = np.empty(n + 1)
    F_t = np.zeros(n + 1)
    sp = np.empty((n + 1, 3))  # omega_M_set, d, f
    s = drive.state
    x_in[0] = s[I_S]
    w_S[0] = s[OMEGA_S]
    t_engage = -math.inf
    d_prev = 0.0
    Gam = dp.Gamma
    j = 1
    for k in range(n + 1):
        t = k * TICK
        _, rpm, d_mm, f_mm = _block_at(run.program, t)
        w1 = rpm * RPM / Gam
        sp[k] = (w1, d_mm * 1e-3, f_mm * 1e-3)
        if d_mm > 0 and d_prev <= 0:
            t_engage = t
        d_prev = d_mm
        if k == n:
            break
        F, T_C = proc.evaluate(d_mm * 1e-3, f_mm * 1e-3, w_S[k], t)
        if run.entry_ramp_s > 0 and t - t_engage < run.entry_ramp_s:
            # engaged share of the chip section grows linearly (no regression outside its box)
            ramp = max(0.0, (t - t_engage) / run.entry_ramp_s)
            F, T_C = F * ramp, T_C * ramp
        F_t[k] = F
        for _ in range(n_sub):
            drive.advance(SUB, w1, T_C)
            x_in[j] = s[I_S]
            j += 1
        w_S[k + 1] = s[OMEGA_S]
    sens = CurrentSensor(CurrentSensorParams(cutoff_hz=300.0, noise_rms=float(run.noise_rms), lsb=100.0 / 4096,
                                             full_scale=50.0, sample_rate=1000.0),
                         1.0 / (SUB * DT), int(run.seed))
    y = sens.measure_array(x_in)
    meas = y[::n_sub]
    t_arr = np.arange(n + 1) * TICK
    signals = {"spindle.I_S": meas, "spindle.omega_S": w_S, "nc.omega_M_set": sp[:, 0], "nc.d": sp[:, 1],
               "nc.f": sp[:, 2]}
    truth = {"I_S": x_in[::n_sub].copy(), "F_t": F_t}
    return {"t": t_arr, "signals": signals, "truth": truth, "run": run}
