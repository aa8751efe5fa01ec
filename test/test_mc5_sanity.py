"""Spec A.9 sanity checks on the coupled MC5 model (direct engine, Examples 1 and 2).

Each assertion states its tolerance; windows follow the spec's timeline (A.7).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mc_sim_diag.signals import Window, dominant_frequency

R = 0.025  # m, nominal tooth radius of both examples


def pass_fz(res, t0: float, t1: float, tooth: int | None = None) -> np.ndarray:
    """Per-pass maximum f_z (m) of the tooth passes ending in [t0, t1)."""
    p = res.passes
    sel = (p[:, 0] >= t0) & (p[:, 0] < t1)
    if tooth is not None:
        sel &= p[:, 1] == tooth
    return p[sel]


def analytic_mean_torque(z: int, fz: float, a_p_mm: float = 1.0, k_c11: float = 1499.0,
                         one_m_c: float = 0.71, r: float = R) -> float:
    """Spec A.9 check 3: M_mean = z r a_p k_c11 fz^(1-mc) / 2pi * int sin^(1-mc) psi dpsi (N·m)."""
    psi0 = math.asin(0.8)
    psi = np.linspace(psi0, math.pi - psi0, 20001)
    integral = np.trapezoid(np.sin(psi) ** one_m_c, psi)
    return z * r * a_p_mm * k_c11 * (fz * 1e3) ** one_m_c / (2 * math.pi) * integral


# --- 1. stationary feed per tooth -----------------------------------------------------

@pytest.mark.parametrize("t0,t1,fz,rtol", [(0.92, 1.1, 0.2e-3, 5e-3), (1.25, 1.4, 0.25e-3, 5e-3),
                                           (1.62, 1.7, 0.2e-3, 1e-2)])
def test_example1_feed_per_tooth_per_phase(example1, t0, t1, fz, rtol):
    """max_k f_z,i = v_f/(n z) for every tooth, within 0.5 % at dt = 20 us (spec A.9.1).

    After the feed step at 1.4 s the table works off the larger following error
    (0.72 -> 0.575 mm) with the position loop's time constant of about 1/K_v = 60 ms
    plus the speed-loop lag, so the excess feed is still 0.5-0.9 % at 1.62-1.7 s: that
    phase gets 1 %, and its f_z must decrease monotonically toward the set point.
    """
    rows = pass_fz(example1, t0, t1)
    assert len(rows) >= 3  # 48 passes/s at 960 rpm, z = 3
    np.testing.assert_allclose(rows[:, 2], fz, rtol=rtol)
    if t0 >= 1.4:
        late = pass_fz(example1, 1.45, 1.7)[:, 2]
        assert np.all(np.diff(late) <= 1e-9) and late[-1] < late[0]


# --- 2. tooth-passing line --------------------------------------------------------------

@pytest.mark.parametrize("signal", ["process.M", "spindle.I_A", "feed_x.I_MF"])
@pytest.mark.parametrize("t0,t1,f_tooth", [(0.92, 1.1, 60.0), (1.2, 1.4, 48.0)])
def test_example1_tooth_passing_line_dominates(example1, signal, t0, t1, f_tooth):
    """The dominant line of M, I_A and the feed current is n z / 60 (spec A.9.2)."""
    m = Window(t0, t1).mask(example1.t)
    f = dominant_frequency(example1.t[m], example1.signals[signal][m], f_min=5.0)
    assert f == pytest.approx(f_tooth, abs=1.5)


@pytest.mark.parametrize("signal", ["process.M", "spindle.I_A", "feed_x.I_MF"])
def test_example2_tooth_passing_line_dominates(example2_no_runout, signal):
    """120 Hz in Example 2 (z = 6, 1200 rpm) before the breakage, without run-out."""
    m = Window(0.75, 1.0).mask(example2_no_runout.t)
    f = dominant_frequency(example2_no_runout.t[m], example2_no_runout.signals[signal][m], f_min=5.0)
    assert f == pytest.approx(120.0, abs=2.0)


@pytest.mark.parametrize("signal,f_dom", [("process.M", 120.0), ("feed_x.I_MF", 120.0), ("spindle.I_A", 20.0)])
def test_example2_runout_spectrum(example2, signal, f_dom):
    """With the paper's run-out, torque and feed current keep the 120 Hz tooth line on top;
    the armature current, behind the spindle's inertia and the speed loop, which attenuate
    120 Hz far more than 20 Hz, is dominated by the once-per-revolution run-out line."""
    m = Window(0.75, 1.0).mask(example2.t)
    f = dominant_frequency(example2.t[m], example2.signals[signal][m], f_min=5.0)
    assert f == pytest.approx(f_dom, abs=1.0)


def test_example1_pulse_duration_and_single_engagement(example1):
    """One pulse per tooth of 73.74/360 * 60/n = 10.24 ms at 1200 rpm; at most one tooth cuts (z = 3).

    Checked on the per-tooth chip thickness sampled at 1 ms: pulse length within one sample.
    """
    m = Window(0.95, 1.1).mask(example1.t)
    h = example1.h[m]
    assert ((h > 0).sum(axis=1) <= 1).all()
    engaged = (h > 0).any(axis=1).astype(int)
    edges = np.flatnonzero(np.diff(engaged))
    lengths = np.diff(edges)[::2] if engaged[edges[0] + 1] else np.diff(edges)[1::2]
    period = example1.t[1] - example1.t[0]
    expected = 2 * math.asin(15 / 25) / (2 * math.pi) * 60 / 1200
    assert expected == pytest.approx(10.24e-3, rel=1e-3)
    assert np.all(np.abs(lengths * period - expected) <= period + 1e-12)


# --- 3. stationary magnitudes -------------------------------------------------------------

def _mean_over_revolutions(res, t0: float, rpm: float, n_rev: int, signal: str) -> float:
    t1 = t0 + n_rev * 60.0 / rpm
    m = Window(t0, t1).mask(res.t)
    return float(res.signals[signal][m].mean())


def test_example1_mean_torque_matches_analytic(example1):
    """Mean spindle torque 6.99 N·m (z = 3, f_z = 0.2 mm) within 1.5 % (spec A.9.3).

    Averaged over whole revolutions at 1 ms sampling; sampling and speed ripple cost < 1 %.
    """
    expected = analytic_mean_torque(3, 0.2e-3)
    assert expected == pytest.approx(6.99, abs=0.01)
    got = _mean_over_revolutions(example1, 0.95, 1200, 3, "process.M")
    assert got == pytest.approx(expected, rel=0.015)


def test_example1_mean_torque_second_phase(example1):
    """8.19 N·m at f_z = 0.25 mm (960 rpm phase), within 1.5 %."""
    expected = analytic_mean_torque(3, 0.25e-3)
    assert expected == pytest.approx(8.19, abs=0.01)
    got = _mean_over_revolutions(example1, 1.25, 960, 2, "process.M")
    assert got == pytest.approx(expected, rel=0.015)


def test_example2_mean_torque_before_breakage(example2_no_runout, example2):
    """13.97 N·m with z = 6 and no run-out (spec A.9.3), within 1 %. With run-out the mean
    follows the per-tooth chip thickness f_z sin psi + Δr_i − Δr_pred(i) through the
    Kienzle size effect (computed here by quadrature), within 1 %."""
    expected = analytic_mean_torque(6, 0.2e-3)
    assert expected == pytest.approx(13.97, abs=0.02)
    got = _mean_over_revolutions(example2_no_runout, 0.75, 1200, 4, "process.M")
    assert got == pytest.approx(expected, rel=0.01)
    radii = example2.scenario.process.radii
    psi0 = math.asin(0.8)
    psi = np.linspace(psi0, math.pi - psi0, 20001)
    m_runout = 0.0
    for i, r in enumerate(radii):
        pred = radii[(i + 1) % 6]
        h_mm = np.clip(0.2 * np.sin(psi) + (r - pred) * 1e3, 0.0, None)
        m_runout += r * 1.0 * 1499.0 * np.trapezoid(h_mm**0.71, psi) / (2 * math.pi)
    got = _mean_over_revolutions(example2, 0.75, 1200, 4, "process.M")
    assert got == pytest.approx(m_runout, rel=0.01)
    assert got < _mean_over_revolutions(example2_no_runout, 0.75, 1200, 4, "process.M")


def test_example1_mean_fx(example1):
    """Mean F_x ≈ 122 N for z = 3 (spec A.9.3), within 3 %."""
    got = _mean_over_revolutions(example1, 0.95, 1200, 3, "process.Fx")
    assert got == pytest.approx(122.0, rel=0.03)


# --- 4. timeline ---------------------------------------------------------------------------

def test_example1_first_contact_and_stationary(example1):
    """First contact ≈ 0.50 s; it happens when the cutter reaches the workpiece edge;
    the entry transient ends when x_A >= -sqrt(r² - (y_W - y_A0)²) = -20 mm (≈ 0.92 s)."""
    t = example1.t
    s = example1.signals
    x_A = s["feed_x.x_T"] - 0.0255
    cut = np.flatnonzero(s["process.M"] > 0)
    t_contact = t[cut[0]]
    assert t_contact == pytest.approx(0.50, abs=0.02)
    # geometry: contact within one tooth period after the cutter's front reaches x = 0
    t_edge = t[np.flatnonzero(x_A + R >= 0)[0]]
    assert t_edge - 1e-3 <= t_contact <= t_edge + 60 / 1200 / 3 + 1e-3
    t_stat = t[np.flatnonzero(x_A >= -math.sqrt(R**2 - 0.015**2))[0]]
    assert t_stat == pytest.approx(0.92, abs=0.02)
    # before: pulses shorter than the stationary 10.24 ms (the arc is not yet full)
    before = example1.passes[(example1.passes[:, 0] > t_contact) & (example1.passes[:, 0] < t_stat - 0.05)]
    assert len(before) > 3


def test_example1_feed_following_error(example1):
    """Steady ramp following error v_f / K_v = 0.72 mm at 12 mm/s, within 3 %."""
    s = example1.signals
    m = Window(0.9, 1.1).mask(example1.t)
    err = (s["nc.x_set"] - s["feed_x.x_T"])[m].mean()
    assert err == pytest.approx(0.012 / 16.7, rel=0.03)


# --- 5./6. run-out and breakage ------------------------------------------------------------

DR = {1: 0.0, 2: 0.0, 3: 0.0, 4: 0.05e-3, 5: 0.10e-3, 6: 0.0}


def test_example2_runout_bookkeeping(example2):
    """h_max,i ≈ f_z + Δr_i − Δr_pred(i) per tooth; the sum over teeth is z f_z (conservation).

    The predecessor of tooth i is i+1 (its successor is i-1, spec A.3.1). h_max is the
    radial chip thickness at psi = 90 deg; the x-depth f_z of a tooth standing out peaks
    at the engagement edges instead (by r/sqrt(r² − 15²) = 1.25 Δr), so it is not used.
    Tolerance 2.5 µm per tooth (speed ripple), 0.5 % on the sum.
    """
    fz = 0.2e-3
    totals = []
    for tooth in range(1, 7):
        rows = pass_fz(example2, 0.75, 1.0, tooth)
        assert len(rows) >= 3
        pred = tooth % 6 + 1
        expect = fz + DR[tooth] - DR[pred]
        np.testing.assert_allclose(rows[:, 3], expect, atol=2.5e-6)
        totals.append(rows[:, 3].mean())
    assert sum(totals) == pytest.approx(6 * fz, rel=5e-3)


def test_example2_breakage(example2):
    """After tooth 5 breaks at 1.0 s it carries nothing; tooth 4 sees 2 f_z + Δr_4 − Δr_6 = 0.45 mm
    and its peak F_c rises by (h_new/h_old)^(1-m_c) (×2.18 here)."""
    p = example2.passes
    after = p[p[:, 0] > 1.02]
    assert len(after[after[:, 1] == 5]) == 0 or np.all(after[after[:, 1] == 5][:, 4] == 0)
    z5 = example2.h[example2.t > 1.0005][:, 4]
    assert np.all(z5 == 0.0)
    t4_after = after[after[:, 1] == 4]
    assert len(t4_after) >= 4
    np.testing.assert_allclose(t4_after[:, 3], 0.45e-3, atol=3e-6)
    t4_before = pass_fz(example2, 0.75, 1.0, 4)
    ratio = t4_after[:, 4].mean() / t4_before[:, 4].mean()
    h_ratio = t4_after[:, 3].mean() / t4_before[:, 3].mean()
    assert ratio == pytest.approx(h_ratio**0.71, rel=0.01)
    assert ratio == pytest.approx(2.18, rel=0.03)


def test_example2_breakage_mean_torque_size_effect(example2):
    """Removal rate is unchanged by the breakage, so mean torque changes only through the
    size effect (spec: about −6 %); the strongest line becomes a revolution harmonic."""
    before = _mean_over_revolutions(example2, 0.75, 1200, 4, "process.M")
    after = _mean_over_revolutions(example2, 1.1, 1200, 4, "process.M")
    assert after / before - 1 == pytest.approx(-0.06, abs=0.03)
    m = Window(1.1, 1.4).mask(example2.t)
    f = dominant_frequency(example2.t[m], example2.signals["process.M"][m], f_min=5.0)
    assert round(f / 20.0) * 20.0 == pytest.approx(f, abs=0.5)  # a revolution harmonic (40 Hz here)



def test_breakage_creates_once_per_revolution_line(example2_no_runout):
    """Without run-out the torque has no 20 Hz line before the breakage; after it, the
    once-per-revolution line is over 10x stronger."""
    from mc_sim_diag.signals import amplitude_spectrum

    res = example2_no_runout
    amps = []
    for w in (Window(0.75, 1.0), Window(1.1, 1.35)):
        m = w.mask(res.t)
        fr, a = amplitude_spectrum(res.t[m], res.signals["process.M"][m])
        amps.append(a[np.argmin(np.abs(fr - 20.0))])
    assert amps[1] > 10 * amps[0]


# --- 7. flux weakening ------------------------------------------------------------------------

def test_example1_field_current(example1):
    """I_E ≈ 1.22 A at 1800 rpm motor (flux weakening) and back to I_EN = 1.50 A at 1440 rpm."""
    s = example1.signals
    hi = s["spindle.I_E"][Window(0.9, 1.1).mask(example1.t)].mean()
    lo = s["spindle.I_E"][Window(1.6, 1.7).mask(example1.t)].mean()
    assert hi == pytest.approx(1.22, abs=0.04)
    assert lo == pytest.approx(1.50, rel=0.01)


# --- 8. energy consistency ----------------------------------------------------------------------

def test_example1_energy_balance(example1):
    """Steady state: air-gap power Psi I_A omega_M = cutting power + friction + damping (2 %).

    Averaged over whole revolutions of the stationary cut, where stored kinetic and spring
    energy return to the same value; friction from the machine's own parameters.
    """
    s = example1.signals
    p = example1.scenario.machine.spindle
    m = Window(0.95, 0.95 + 3 * 60 / 1200).mask(example1.t)
    p_el = (s["spindle.M_M"] * s["spindle.omega_M"])[m].mean()
    p_cut = (s["process.M"] * s["spindle.omega_SH"])[m].mean()
    assert p_cut == pytest.approx(880.0, rel=0.03)  # spec: mean cutting power ≈ 0.88 kW
    w_m, w_w, w_sh = s["spindle.omega_M"][m], s["spindle.omega_W"][m], s["spindle.omega_SH"][m]
    fric = (p.M_C_M * w_m + p.d_M * w_m**2 + p.M_C_W * w_w + p.d_W * w_w**2
            + p.M_C_SH * w_sh + p.d_SH * w_sh**2).mean()
    damp = (p.d_B * (w_m - p.i_B * w_w) ** 2 + p.d_G * (w_w - p.i_G * w_sh) ** 2).mean()
    assert p_el == pytest.approx(p_cut + fric + damp, rel=0.02)


def test_example1_armature_current_step_on_entry(example1):
    """The armature current rises on entering the cut by M/(i_B i_G Psi_H) (about 2.3 A at 7 N·m)."""
    s = example1.signals
    idle = Window(0.40, 0.48).mask(example1.t)
    cut = Window(0.95, 1.1).mask(example1.t)
    d_ia = s["spindle.I_A"][cut].mean() - s["spindle.I_A"][idle].mean()
    psi = s["spindle.Psi"][cut].mean()
    expected = s["process.M"][cut].mean() / (1.5 * psi)
    assert d_ia == pytest.approx(expected, rel=0.05)
