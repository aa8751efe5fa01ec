"""Milling process model (spec A.3) with PRESCRIBED kinematics, no drives.

phi_SH = omega t, x_T = v_f max(0, t - t_feed). Every check states its tolerance.
Reference numbers: spec A.9 checks 1, 2, 3, 5, 6 and A.6 Table A-3.
"""

from __future__ import annotations

import math
import os
import time

import numpy as np
import pytest
import yaml

from mc_sim_core.errors import ConfigError, SimulationError
from mc_sim_core.params import from_mapping
from mc_sim_process import milling
from mc_sim_process.kienzle import KienzleMaterial, kienzle_forces

MATERIALS = os.path.join(os.path.dirname(__file__), "..", "..", "..", "config", "materials.yaml")

R = 0.025  # nominal radius, m
Y_W, X_A0, Y_A0 = 0.03, -0.0255, 0.015
EX2_RADII = [0.025, 0.025, 0.025, 0.02505, 0.02510, 0.025]  # r_4, r_5 with run-out (spec A.7)
T_FEED = 0.4  # feed start, s (spec A.7)


def rpm_to_omega(n):
    return n / 60.0 * 2.0 * math.pi


@pytest.fixture(scope="module")
def st50():
    with open(MATERIALS) as f:
        data = yaml.safe_load(f)
    return from_mapping(KienzleMaterial, data["st50"], MATERIALS, "st50")


def milling_cfg(radii, **kw):
    cfg = dict(a_p=1e-3, y_W=Y_W, x_A0=X_A0, y_A0=Y_A0, radii=list(radii), kappa_deg=90.0, dy=1e-6)
    cfg.update(kw)
    return cfg


REC_COLS = np.array([milling.COL_FZ, milling.COL_H, milling.COL_FC, milling.COL_Y], dtype=np.int64)
RC_FZ, RC_H, RC_FC, RC_Y = range(4)


def simulate(material, radii, v_f, dt, t_end, n_rpm=1200.0, t_feed=T_FEED, events=(), record_teeth=True,
             snapshots=()):
    """Run with prescribed kinematics; ``events``: [(t, callable(teeth))] applied between steps.

    Returns dict: t, out[k, 4], teeth_rec[k, z, 4] (f_z, h, F_c, y), passes[n, 7], xb, teeth,
    snaps {t: xb copy} (snapshot times must also be segment boundaries -> pass them here).
    """
    par = milling.MillingParams.from_config(milling_cfg(radii), material, "test")
    xb, teeth = milling.initial_state(par)
    p = milling.kernel_params(par)
    out = np.zeros(4)
    n = int(round(t_end / dt))
    rec = np.zeros((n, 4))
    rt = np.zeros((n, par.z, len(REC_COLS)) if record_teeth else (0, par.z, len(REC_COLS)))
    passes = np.zeros((20000, milling.N_PASS_COLS))
    omega = rpm_to_omega(n_rpm)
    cuts = sorted({int(round(te / dt)) for te, _ in events} | {int(round(ts / dt)) for ts in snapshots} | {n})
    actions = {int(round(te / dt)): fn for te, fn in events}
    snaps = {}
    k = 0
    npass = 0
    for kc in cuts:
        if kc > k:
            npass = milling.run_prescribed(xb, teeth, p, out, k, kc - k, dt, 0.0, omega, 0.0, v_f, t_feed,
                                      rec[k:kc], REC_COLS, rt[k:kc], passes, npass)
            k = kc
        if kc in actions:
            actions[kc](teeth)
        snaps[round(kc * dt, 9)] = xb.copy()
    t = (np.arange(n) + 1) * dt
    return dict(t=t, out=rec, rt=rt, passes=passes[:npass], xb=xb, teeth=teeth, par=par, dt=dt,
                snaps=snaps, omega=omega, v_f=v_f, t_feed=t_feed)


def x_A_of(res, t):
    return X_A0 + res["v_f"] * np.maximum(0.0, t - res["t_feed"])


def stationary_time(res):
    """Cutter axis reaches x_A >= -sqrt(r^2 - (y_W - y_A0)^2) (spec A.7)."""
    r = max(res["par"].radii)
    return res["t_feed"] + (-math.sqrt(r * r - (Y_W - Y_A0) ** 2) - X_A0) / res["v_f"]


def window(res, t0, t1):
    return (res["t"] > t0) & (res["t"] <= t1)


def analytic_integral(expo, psi0, n=200001):
    psi = np.linspace(psi0, math.pi - psi0, n)
    return np.trapezoid(np.sin(psi) ** expo, psi)


PSI0 = math.asin(0.8)  # engagement: sin(psi) = 0.8 at y = 0 and y = y_W (y_A0 = 15 mm, r = 25 mm)


# ---- cached runs (module scope keeps the file fast) ------------------------------------
@pytest.fixture(scope="module")
def ex1(st50):
    """Example 1 conditions: z = 3, 1200 rpm, 12 mm/s (f_z = 0.2 mm), dt = 20 us."""
    return simulate(st50, [R] * 3, 0.012, 2e-5, 1.45)


@pytest.fixture(scope="module")
def ex2_break(st50):
    """Example 2: z = 6 with run-out, 24 mm/s, tooth 5 breaks at t = 1.0 s, dt = 20 us."""
    def brk(teeth):
        teeth[5 - 1, milling.COL_BROKEN] = 1.0
    return simulate(st50, EX2_RADII, 0.024, 2e-5, 1.3, events=[(1.0, brk)])


@pytest.fixture(scope="module")
def z6_break(st50):
    """z = 6 without run-out, tooth 5 breaks at t = 1.0 s."""
    def brk(teeth):
        teeth[5 - 1, milling.COL_BROKEN] = 1.0
    return simulate(st50, [R] * 6, 0.024, 2e-5, 1.3, events=[(1.0, brk)])


# ---- Kienzle / materials ---------------------------------------------------------------
def test_materials_yaml_table_a3():
    with open(MATERIALS) as f:
        data = yaml.safe_load(f)
    st = from_mapping(KienzleMaterial, data["st50"], MATERIALS, "st50")
    c45 = from_mapping(KienzleMaterial, data["c45"], MATERIALS, "c45")
    assert (st.k_c11, st.one_minus_m_c, st.k_f11, st.one_minus_m_f, st.k_p11, st.one_minus_m_p) == \
        (1499.0, 0.71, 351.0, 0.30, 274.0, 0.51)
    assert (c45.k_c11, c45.one_minus_m_c, c45.k_f11, c45.one_minus_m_f, c45.k_p11, c45.one_minus_m_p) == \
        (1659.0, 0.79, 266.0, 0.29, 237.0, 0.41)
    # spec A.6: h = 0.2 mm, a_p = 1 mm -> 478 / 217 / 120 N (printed to 1 N: tolerance 1 N)
    fc, ff, fp = kienzle_forces(st, 1.0, 0.2)
    assert abs(fc - 478) < 1.0 and abs(ff - 217) < 1.0 and abs(fp - 120) < 1.0


def test_kernel_forces_match_kienzle(st50):
    """One engaged tooth: kernel F_c, F_f, F_p equal the reference law (rtol 1e-12)."""
    par = milling.MillingParams.from_config(milling_cfg([R]), st50, "t")
    xb, teeth = milling.initial_state(par, phi0=1.5 * math.pi - 0.01, x_T0=0.0)
    out = np.zeros(4)
    milling.step(xb, teeth, milling.kernel_params(par), 1.5 * math.pi, 0.0255 - R + 2e-4, out)  # edge 0.2 mm into the face
    h = teeth[0, milling.COL_H]
    assert h == pytest.approx(2e-4, rel=1e-9)
    fc, ff, fp = kienzle_forces(st50, 1.0, h * 1e3)
    assert teeth[0, milling.COL_FC] == pytest.approx(fc, rel=1e-12)
    assert teeth[0, milling.COL_FF] == pytest.approx(ff, rel=1e-12)
    assert teeth[0, milling.COL_FP] == pytest.approx(fp, rel=1e-12)
    # A.3.4 at the front-most tooth (phi = 3 pi / 2): F_x = +F_f, F_y = -F_c, M = r F_c
    assert out[milling.OUT_FX] == pytest.approx(ff, rel=1e-9)
    assert out[milling.OUT_FY] == pytest.approx(-fc, rel=1e-9)
    assert out[milling.OUT_FZ] == pytest.approx(fp, rel=1e-12)
    assert out[milling.OUT_M] == pytest.approx(R * fc, rel=1e-12)


@pytest.mark.parametrize("kappa_deg", [90.0, 60.0, 45.0])
def test_kernel_kappa(st50, kappa_deg):
    """h = f_z sin(psi) sin(kappa) and F = a_p/sin(kappa) k h^(1-m) (spec A.3.2 step 3, A.3.3), rtol 1e-12."""
    par = milling.MillingParams.from_config(milling_cfg([R], kappa_deg=kappa_deg), st50, "t")
    xb, teeth = milling.initial_state(par, phi0=1.5 * math.pi - 0.01)
    out = np.zeros(4)
    milling.step(xb, teeth, milling.kernel_params(par), 1.5 * math.pi, 0.0255 - R + 2e-4, out)
    sk = math.sin(math.radians(kappa_deg))
    assert teeth[0, milling.COL_H] == pytest.approx(2e-4 * sk, rel=1e-9)
    fc, ff, fp = kienzle_forces(st50, 1.0, teeth[0, milling.COL_H] * 1e3, sk)
    assert teeth[0, milling.COL_FC] == pytest.approx(fc, rel=1e-12)
    assert fc == pytest.approx(1.0 / sk * st50.k_c11 * (0.2 * sk) ** st50.one_minus_m_c, rel=1e-12)
    assert teeth[0, milling.COL_FP] == pytest.approx(fp, rel=1e-12)


# ---- (a) feed per tooth and step convergence (A.9 check 1, A.3.5) ---------------------
@pytest.mark.parametrize("n_rpm,f_z", [(1200.0, 0.2e-3), (960.0, 0.25e-3)])
def test_a_feed_per_tooth_convergence(st50, n_rpm, f_z):
    """max_k f_z,i = v_f/(n z). dt <= 0.1 ms: within 0.5 %; 0.4 ms at 1200 rpm: +4.5 % (chord error,
    band +3.5..+5.5 %; at 960 rpm +0.5..+4.5 %).
    The error must shrink with dt; at 20 us the residual is the dy = 1 um grid rounding (< 0.25 %)."""
    errs = {}
    for dt in (4e-4, 1e-4, 5e-5, 2e-5):
        res = simulate(st50, [R] * 3, 0.012, dt, 1.1, n_rpm=n_rpm, record_teeth=True)
        sel = window(res, stationary_time(res) + 0.06, 1.1)
        per_tooth = res["rt"][sel, :, RC_FZ].max(axis=0)
        errs[dt] = per_tooth / f_z - 1.0
    if n_rpm == 1200.0:  # spec A.3.5 quotes the 0.4 ms figure for 1200 rpm
        assert np.all((errs[4e-4] > 0.035) & (errs[4e-4] < 0.055)), errs[4e-4]
    else:  # chord error ~ omega^2 / f_z: smaller, and sampled at other phases
        assert np.all((errs[4e-4] > 0.005) & (errs[4e-4] < 0.045)), errs[4e-4]
    for dt in (1e-4, 5e-5, 2e-5):
        assert np.all(np.abs(errs[dt]) < 0.005), (dt, errs[dt])
    assert np.all(np.abs(errs[2e-5]) < 0.0025)
    e = [errs[dt].max() for dt in (4e-4, 1e-4, 5e-5, 2e-5)]
    assert e[0] > e[1] > e[2] > e[3]


# ---- (b) stationary magnitudes (A.9 check 3) --------------------------------------------
def analytic_mean_torque(z, f_z_mm, m):
    return z * R * 1.0 * m.k_c11 * f_z_mm ** m.one_minus_m_c / (2 * math.pi) * analytic_integral(m.one_minus_m_c, PSI0)


def test_b_mean_torque_analytic_numbers(st50):
    """The analytic integral reproduces the spec's printed numbers (to their printed 0.01 N·m)."""
    assert analytic_mean_torque(3, 0.2, st50) == pytest.approx(6.99, abs=0.006)
    assert analytic_mean_torque(3, 0.25, st50) == pytest.approx(8.19, abs=0.006)
    assert analytic_mean_torque(6, 0.2, st50) == pytest.approx(13.97, abs=0.006)
    assert R * st50.k_c11 * 0.2 ** st50.one_minus_m_c == pytest.approx(11.95, abs=0.006)


def test_b_stationary_magnitudes_z3(ex1, st50):
    """Mean M within 0.5 % of the analytic 6.99 N·m, single-tooth peak within 0.3 % of 11.95 N·m,
    mean F_x within 0.5 % of its analytic value (~122 N), mean F_y (= -mean F_c sin psi) within 0.5 %,
    mean cutting power M omega ~ 0.88 kW (within 1 %). Window: 10 whole revolutions."""
    m = st50
    t0 = stationary_time(ex1) + 0.06
    sel = window(ex1, t0, t0 + 0.5)  # 0.5 s = 10 revolutions at 1200 rpm
    M = ex1["out"][sel, milling.OUT_M]
    m_an = analytic_mean_torque(3, 0.2, m)
    assert M.mean() == pytest.approx(m_an, rel=0.005)
    assert M.max() == pytest.approx(R * m.k_c11 * 0.2 ** m.one_minus_m_c, rel=0.003)
    # F_x = F_c cos psi + F_f sin psi with psi = phi - pi; the cos term averages out
    fx_an = 3 / (2 * math.pi) * m.k_f11 * 0.2 ** m.one_minus_m_f * analytic_integral(m.one_minus_m_f + 1, PSI0)
    assert ex1["out"][sel, milling.OUT_FX].mean() == pytest.approx(fx_an, rel=0.005)
    assert fx_an == pytest.approx(122.0, abs=1.0)
    fy_an = -3 / (2 * math.pi) * m.k_c11 * 0.2 ** m.one_minus_m_c * analytic_integral(m.one_minus_m_c + 1, PSI0)
    assert ex1["out"][sel, milling.OUT_FY].mean() == pytest.approx(fy_an, rel=0.005)
    assert M.mean() * ex1["omega"] == pytest.approx(880.0, rel=0.01)


def test_b_mean_torque_z6(st50):
    """z = 6, equal radii, 24 mm/s: mean M within 0.5 % of the analytic 13.97 N·m."""
    res = simulate(st50, [R] * 6, 0.024, 2e-5, 1.0, record_teeth=False)
    t0 = stationary_time(res) + 0.06
    sel = window(res, t0, t0 + 0.25)
    assert res["out"][sel, milling.OUT_M].mean() == pytest.approx(analytic_mean_torque(6, 0.2, st50), rel=0.005)


# ---- (c) engagement (A.9 check 2) -------------------------------------------------------
def dominant_frequency(x, dt):
    spec = np.abs(np.fft.rfft(x - x.mean()))
    f = np.fft.rfftfreq(len(x), dt)
    return f[np.argmax(spec)], f, spec


def test_c_engagement_pulses_and_spectrum_z3(ex1):
    """One pulse per tooth of 2 asin(15/25)/omega = 10.24 ms (within 2 dt); at most one tooth
    engaged for z = 3; dominant spectral line of M at n z / 60 = 60 Hz (within the 2 Hz bin)."""
    dt = ex1["dt"]
    t0 = stationary_time(ex1) + 0.06
    sel = window(ex1, t0, t0 + 0.2)
    engaged = (ex1["rt"][sel, :, RC_H] > 0).sum(axis=1)
    assert engaged.max() == 1
    t_pulse = 2 * math.asin(15 / 25) / ex1["omega"]
    assert t_pulse == pytest.approx(10.24e-3, abs=0.005e-3)
    assert t_pulse == pytest.approx(73.74 / 360 * 60 / 1200, rel=1e-4)
    passes = ex1["passes"][ex1["passes"][:, milling.PASS_T] > t0]
    assert len(passes) >= 30
    assert np.all(np.abs(passes[:, milling.PASS_NCUT] * dt - t_pulse) <= 2 * dt)
    # one pulse per tooth per revolution: in 10 revolutions each tooth completes 10 passes
    p10 = passes[passes[:, milling.PASS_T] <= t0 + 0.5]
    assert sorted(np.bincount(p10[:, milling.PASS_TOOTH].astype(int))[1:]) == [10, 10, 10]
    # the teeth pass in the order z, z-1, ..., 1 (successor of tooth i is i-1)
    seq = passes[:6, milling.PASS_TOOTH].astype(int)
    assert all((a - b) % 3 == 1 for a, b in zip(seq[:-1], seq[1:]))
    sel = window(ex1, t0, t0 + 0.5)
    f_dom, _, _ = dominant_frequency(ex1["out"][sel, milling.OUT_M], dt)
    assert f_dom == pytest.approx(60.0, abs=1.0)


def test_c_engagement_z6(ex2_break):
    """z = 6: one or two teeth engaged (73.74 deg arc > 60 deg pitch); dominant line 120 Hz."""
    res = ex2_break
    t0 = stationary_time(res) + 0.06
    sel = window(res, t0, 1.0)
    engaged = (res["rt"][sel, :, RC_H] > 0).sum(axis=1)
    assert engaged.min() == 1 and engaged.max() == 2
    sel = window(res, 1.0 - 0.25, 1.0)
    f_dom, _, _ = dominant_frequency(res["out"][sel, milling.OUT_M], res["dt"])
    assert f_dom == pytest.approx(120.0, abs=2.0)


# ---- (d) first contact and stationary point ---------------------------------------------
def test_d_first_contact_and_stationary(ex1):
    """First contact in [t_geom, t_geom + one tooth period + dt], t_geom: x_A0 + r + v_f (t - t_feed) = 0,
    at the front-most position (|y - y_A0| < sqrt(2 r f_z)). Passes that end after the stationary
    point x_A >= -sqrt(r^2 - (y_W - y_A0)^2) (+ one pass) last the full 10.24 ms (within 2 dt) and
    have h_max = f_z (0.5 %); passes that end before it are shorter."""
    dt = ex1["dt"]
    t_geom = T_FEED + (-X_A0 - R) / 0.012
    assert t_geom == pytest.approx(0.441667, abs=1e-6)
    k_first = int(np.argmax(ex1["out"][:, milling.OUT_M] > 0))
    t_first = ex1["t"][k_first]
    t_tooth = 60 / (1200 * 3)
    assert t_geom <= t_first <= t_geom + t_tooth + dt
    tooth = int(np.argmax(ex1["rt"][k_first, :, RC_H]))
    assert abs(ex1["rt"][k_first, tooth, RC_Y] - Y_A0) < math.sqrt(2 * R * 0.2e-3)
    assert np.all(ex1["out"][:k_first] == 0.0)
    t_stat = stationary_time(ex1)
    assert t_stat == pytest.approx(0.858333, abs=1e-6)
    passes = ex1["passes"]
    t_pulse = 2 * math.asin(15 / 25) / ex1["omega"]
    full = np.abs(passes[:, milling.PASS_NCUT] * dt - t_pulse) <= 2 * dt
    before = passes[:, milling.PASS_T] < t_stat
    after = passes[:, milling.PASS_T] > t_stat + t_pulse + t_tooth
    assert not np.any(full & before)
    assert np.all(full[after])
    assert np.all(np.abs(passes[after, milling.PASS_H] / 0.2e-3 - 1) < 0.005)
    # the transient: engagement grows pass by pass
    d = passes[before, milling.PASS_NCUT]
    assert d[-1] > d[0]


# ---- (e) run-out bookkeeping (A.9 check 5) ------------------------------------------------
def per_tooth_pass_max(res, t0, t1, col):
    p = res["passes"]
    p = p[(p[:, milling.PASS_T] > t0) & (p[:, milling.PASS_T] <= t1)]
    z = res["par"].z
    vals = [p[p[:, milling.PASS_TOOTH] == i, col] for i in range(1, z + 1)]
    return np.array([v.mean() if len(v) else np.nan for v in vals]), p


def fz_at_front(res, t0, t1):
    """Per tooth: mean f_z at the sample nearest y = y_A0 in each pass (psi = pi/2)."""
    sel = window(res, t0, t1)
    rt = res["rt"][sel]
    z = res["par"].z
    vals = []
    for i in range(z):
        y = rt[:, i, RC_Y]
        cut = rt[:, i, RC_FZ] > 0
        d = np.where(cut, np.abs(y - Y_A0), np.inf)
        # local minima of |y - y_A0| inside cut runs, one per pass
        idx = [k for k in range(1, len(d) - 1) if d[k] < 3e-5 and d[k] <= d[k - 1] and d[k] <= d[k + 1]]
        vals.append(np.mean(rt[idx, i, RC_FZ]) if idx else np.nan)
    return np.array(vals)


def test_e_runout_bookkeeping(ex2_break):
    """Example 2 radii (r4 = 25.05, r5 = 25.10 mm): h_max,i = f_z + dr_i - dr_pred(i), pred(i) = i + 1
    (tooth z follows tooth 1), within 0.5 um; sum_i h_max,i = z f_z within 0.05 % (material
    conservation); the same holds for f_z at the front-most point (y = y_A0). The per-pass maximum
    of f_z (in x) does NOT sum to z f_z: with run-out it peaks at the arc ends as
    f_z + (dr_i - dr_pred)/sin(psi), so tooth 5 reads 0.325 mm and the sum is 1.225 mm (within 0.5 %)."""
    res = ex2_break
    f_z = 0.2e-3
    dr = np.array(EX2_RADII) - R
    pred = np.roll(dr, -1)  # predecessor of tooth i is i+1; of tooth 6 is tooth 1
    t0, t1 = stationary_time(res) + 0.06, 1.0
    h_max, p = per_tooth_pass_max(res, t0, t1, milling.PASS_H)
    expected = f_z + dr - pred
    assert np.allclose(expected * 1e3, [0.2, 0.2, 0.15, 0.15, 0.3, 0.2], atol=1e-12)
    assert np.all(np.abs(h_max - expected) < 0.5e-6), (h_max, expected)
    assert h_max.sum() == pytest.approx(6 * f_z, rel=5e-4)
    # passes are consistent: the scatter over passes is tiny in the stationary phase
    for i in range(1, 7):
        v = p[p[:, milling.PASS_TOOTH] == i, milling.PASS_H]
        assert v.max() - v.min() < 0.2e-6
    fz_front = fz_at_front(res, t0, t1)
    assert np.all(np.abs(fz_front - expected) < 0.5e-6)
    assert fz_front.sum() == pytest.approx(6 * f_z, rel=5e-4)
    fz_max, _ = per_tooth_pass_max(res, t0, t1, milling.PASS_FZ)
    assert fz_max[4] == pytest.approx(f_z + 0.1e-3 / 0.8, rel=0.005)
    assert fz_max.sum() == pytest.approx(1.225e-3, rel=0.005)


def test_e_no_runout_all_teeth_equal(st50):
    """Without run-out all teeth are equal: h_max,i = f_z within 0.2 % for z = 6."""
    res = simulate(st50, [R] * 6, 0.024, 2e-5, 0.9, record_teeth=False)
    h_max, _ = per_tooth_pass_max(res, stationary_time(res) + 0.06, 0.9, milling.PASS_H)
    assert np.all(np.abs(h_max / 0.2e-3 - 1) < 0.002)


# ---- (f) breakage (A.9 check 6) -----------------------------------------------------------
def test_f_breakage_with_runout(ex2_break, st50):
    """Tooth 5 breaks at 1.0 s: afterwards it carries zero force; its successor tooth 4 sees
    h = 2 f_z + dr_4 - dr_6 = 0.45 mm (within 0.5 um); tooth 4's peak F_c rises by
    (h_new/h_old)^(1-m_c) = 3^0.71 = 2.18 (within 0.5 %); the removal rate is unchanged
    (sum of front-most f_z = z f_z within 0.05 %) and the mean torque changes only through the
    size effect: ratio within 0.5 % of the Kienzle prediction (about -6 %)."""
    res = ex2_break
    m = st50
    k_b = int(round(1.0 / res["dt"]))
    assert np.all(res["rt"][k_b:, 4, RC_FC] == 0.0)
    assert np.all(res["rt"][k_b:, 4, RC_H] == 0.0)
    assert np.any(res["rt"][k_b - 2500:k_b, 4, RC_FC] > 0.0)
    t_rev = 0.05
    h_old, _ = per_tooth_pass_max(res, 1.0 - 0.25, 1.0, milling.PASS_H)
    h_new, _ = per_tooth_pass_max(res, 1.0 + t_rev, 1.3, milling.PASS_H)
    assert h_new[3] == pytest.approx(2 * 0.2e-3 + 0.05e-3 - 0.0, abs=0.5e-6)
    assert np.isnan(h_new[4])  # no completed passes of the broken tooth
    fc_old, _ = per_tooth_pass_max(res, 1.0 - 0.25, 1.0, milling.PASS_FC)
    fc_new, _ = per_tooth_pass_max(res, 1.0 + t_rev, 1.3, milling.PASS_FC)
    assert fc_new[3] / fc_old[3] == pytest.approx((0.45 / 0.15) ** m.one_minus_m_c, rel=0.005)
    assert (0.45 / 0.15) ** m.one_minus_m_c == pytest.approx(2.18, abs=0.005)
    # other teeth unchanged except through their own predecessors (3 still follows 4, 6 follows 1)
    for i in (0, 1, 2, 5):
        assert h_new[i] == pytest.approx(h_old[i], abs=0.2e-6)
    fzf = fz_at_front(res, 1.0 + t_rev, 1.3)
    assert np.nansum(fzf) == pytest.approx(6 * 0.2e-3, rel=5e-4)
    # mean torque ratio vs. the per-tooth Kienzle prediction h_i(psi) = f_i sin(psi) + c_i
    def mean_kienzle(teeth_fc):
        psi = np.linspace(PSI0, math.pi - PSI0, 20001)
        tot = 0.0
        for f, c in teeth_fc:
            h = np.maximum(f * np.sin(psi) + c, 0.0)
            tot += np.trapezoid(h ** m.one_minus_m_c, psi)
        return tot
    before = mean_kienzle([(0.2, 0), (0.2, 0), (0.2, -0.05), (0.2, -0.05), (0.2, 0.1), (0.2, 0)])
    after = mean_kienzle([(0.2, 0), (0.2, 0), (0.2, -0.05), (0.4, 0.05), (0.2, 0)])
    M = res["out"][:, milling.OUT_M]
    m_old = M[window(res, 1.0 - 0.25, 1.0)].mean()
    m_new = M[window(res, 1.0 + t_rev, 1.3)].mean()
    assert m_new / m_old == pytest.approx(after / before, rel=0.005)
    assert m_new / m_old - 1 == pytest.approx(-0.06, abs=0.01)


def test_f_breakage_without_runout(z6_break, st50):
    """Equal radii: tooth 4 (successor of 5) sees exactly 2 f_z (within 0.2 %), its peak F_c rises
    by 2^0.71 = 1.64 (0.5 %), tooth 6 (the predecessor) is unchanged; a once-per-revolution
    line (n/60 = 20 Hz) appears in M: > 5 % of the mean after vs. < 0.5 % before."""
    res = z6_break
    m = st50
    h_old, _ = per_tooth_pass_max(res, 0.75, 1.0, milling.PASS_H)
    h_new, _ = per_tooth_pass_max(res, 1.05, 1.3, milling.PASS_H)
    assert h_new[3] == pytest.approx(0.4e-3, rel=0.002)
    assert h_new[5] == pytest.approx(0.2e-3, rel=0.002)
    assert h_new[2] == pytest.approx(0.2e-3, rel=0.002)
    fc_old, _ = per_tooth_pass_max(res, 0.75, 1.0, milling.PASS_FC)
    fc_new, _ = per_tooth_pass_max(res, 1.05, 1.3, milling.PASS_FC)
    assert fc_new[3] / fc_old[3] == pytest.approx(2 ** m.one_minus_m_c, rel=0.005)
    assert 2 ** m.one_minus_m_c == pytest.approx(1.64, abs=0.005)
    M = res["out"][:, milling.OUT_M]

    def line_20hz(sel):
        x = M[sel]
        spec = np.abs(np.fft.rfft(x - x.mean())) * 2 / len(x)
        f = np.fft.rfftfreq(len(x), res["dt"])
        return spec[np.argmin(np.abs(f - 20.0))] / x.mean()
    a_before = line_20hz(window(res, 0.75, 1.0))  # 0.25 s = 5 revolutions
    a_after = line_20hz(window(res, 1.05, 1.3))
    assert a_before < 0.005 and a_after > 0.05


# ---- (g) border line: monotone, consistent with the swept area ---------------------------
def test_g_border_line_monotone_and_area(st50):
    """x_B never decreases (checked every step over 300 steps and at 0.05 s snapshots); it never
    lies beyond the cutter envelope; in the stationary phase the removed area over whole
    revolutions equals v_f y_W dt_total (within 1e-4 relative)."""
    snaps = [round(0.6 + 0.05 * k, 2) for k in range(10)]
    res = simulate(st50, [R] * 3, 0.012, 2e-5, 1.1, record_teeth=False, snapshots=snaps)
    keys = sorted(res["snaps"])
    for a, b in zip(keys[:-1], keys[1:]):
        assert np.all(res["snaps"][b] >= res["snaps"][a])
    y = np.arange(res["par"].n_cells + 1) * res["par"].dy
    for tk in keys:
        x_a = x_A_of(res, tk)
        env = x_a + np.sqrt(np.maximum(R * R - (y - Y_A0) ** 2, 0))
        assert np.all(res["snaps"][tk] <= np.maximum(env, 0.0) + 1e-12)
    area = {tk: np.trapezoid(res["snaps"][tk], dx=res["par"].dy) for tk in keys}
    t1, t2 = 0.9, 1.05  # both stationary, 3 whole revolutions apart
    assert area[t2] - area[t1] == pytest.approx(0.012 * (t2 - t1) * Y_W, rel=1e-4)
    # per-step monotonicity through the Python wrapper (compiled loop up to 0.9 s first)
    proc = milling.MillingProcess(res["par"])
    omega = rpm_to_omega(1200)
    k9 = int(round(0.9 / 2e-5))
    none = (np.zeros((0, 4)), np.zeros(0, dtype=np.int64), np.zeros((0, 3, 0)), np.zeros((0, 7)))
    milling.run_prescribed(proc.xb, proc.teeth, proc.p, proc.out, 0, k9, 2e-5, 0.0, omega, 0.0, 0.012, T_FEED, *none, 0)
    assert np.array_equal(proc.xb, res["snaps"][0.9])
    prev = proc.xb.copy()
    for k in range(k9 + 1, k9 + 301):
        t = k * 2e-5
        proc.step(omega * t, 0.012 * (t - T_FEED))
        assert np.all(proc.xb >= prev)
        prev[:] = proc.xb
    proc.finite_check(t)


# ---- exactness of the fast paths vs. a literal implementation of spec A.3.2 -----------------
def reference_run(par, material, n_steps, dt, omega, v_f, t_feed):
    """Literal A.3.2 (no skipping, every tooth updates with the one-line max form)."""
    z = par.z
    inv_dy = 1.0 / par.dy
    xb = np.zeros(par.n_cells + 1)
    off = [i * 2 * math.pi / z for i in range(z)]
    x_prev = [par.x_A0 - r * math.sin(o) for r, o in zip(par.radii, off)]
    y_prev = [par.y_A0 - r * math.cos(o) for r, o in zip(par.radii, off)]
    outs = np.zeros((n_steps, 4))
    for k in range(n_steps):
        t = (k + 1) * dt
        phi = omega * t
        x_a = par.x_A0 + v_f * max(0.0, t - t_feed)
        xs = [x_a - r * math.sin(phi + o) for r, o in zip(par.radii, off)]
        ys = [par.y_A0 - r * math.cos(phi + o) for r, o in zip(par.radii, off)]
        fx = fy = fzz = mm = 0.0
        for i in range(z):
            fz = 0.0
            if 0 <= ys[i] <= par.y_W:
                fz = max(0.0, xs[i] - xb[int(round(ys[i] / par.dy))])
            h = max(fz * math.sin(phi + off[i] - math.pi), 0.0) * 1e3
            if h > 0:
                fc, ff, fp = kienzle_forces(material, par.a_p * 1e3, h)
                s, c = math.sin(phi + off[i]), math.cos(phi + off[i])
                fx += -fc * c - ff * s
                fy += fc * s - ff * c
                fzz += fp
                mm += par.radii[i] * fc
        outs[k] = fx, fy, fzz, mm
        for i in range(z):
            y0, y1 = y_prev[i], ys[i]
            if y0 == y1:
                continue
            a = (xs[i] - x_prev[i]) / (y1 - y0)
            b = xs[i] - a * y1
            jlo = max(0, math.ceil(min(y0, y1) * inv_dy))
            jhi = min(par.n_cells, math.floor(max(y0, y1) * inv_dy))
            if jhi >= jlo:
                j = np.arange(jlo, jhi + 1)
                xb[jlo:jhi + 1] = np.maximum(xb[jlo:jhi + 1], a * (j * par.dy) + b)
        x_prev, y_prev = xs, ys
    return xb, outs


@pytest.mark.parametrize("radii", [[R] * 3, EX2_RADII])
def test_kernel_matches_literal_spec_algorithm(st50, radii):
    """Entry transient into the stationary cut at dt = 0.1 ms: border line within 1e-12 m and
    outputs within 1e-9 relative of a literal, unoptimised implementation of A.3.2-A.3.4."""
    dt, n, v = 1e-4, 4500, 0.024
    par = milling.MillingParams.from_config(milling_cfg(radii), st50, "t")
    xb_ref, out_ref = reference_run(par, st50, n, dt, rpm_to_omega(1200), v, 0.0)
    xb, teeth = milling.initial_state(par)
    out = np.zeros(4)
    rec = np.zeros((n, 4))
    none = np.zeros((0, par.z, 0))
    milling.run_prescribed(xb, teeth, milling.kernel_params(par), out, 0, n, dt, 0.0, rpm_to_omega(1200), 0.0, v, 0.0,
                      rec, np.zeros(0, dtype=np.int64), none, np.zeros((0, 7)), 0)
    # A grid point lying (to the last bit) on the latest chord end may be updated in step n
    # or n+1, depending on the rounding of y_i: exclude those points (at most one per tooth).
    mask = np.ones_like(xb, dtype=bool)
    for i in range(par.z):
        j = int(round(teeth[i, milling.COL_Y] / par.dy))
        if 0 <= j <= par.n_cells:
            mask[j] = False
    assert np.max(np.abs(xb - xb_ref)[mask]) < 1e-12
    assert np.max(xb) > 0.01  # it really cut into the stationary phase
    scale = np.abs(out_ref).max(axis=0)
    assert np.all(np.abs(rec - out_ref).max(axis=0) <= 1e-9 * scale)


# ---- wrapper API ------------------------------------------------------------------------
def test_wrapper_api(st50):
    par = milling.MillingParams.from_config(milling_cfg(EX2_RADII), st50, "t")
    proc = milling.MillingProcess(par)
    assert proc.z == 6 and par.n_cells == 30000 and proc.xb.shape == (30001,)
    assert proc.teeth.shape == (6, milling.NCOL)
    omega = rpm_to_omega(1200)
    for k in range(1, 20001):  # 0.4 s at 20 us, 24 mm/s from t = 0: in the cut
        t = k * 2e-5
        proc.step(omega * t, 0.024 * t)
    assert proc.M > 0 and proc.Fz > 0
    assert proc.h.shape == (6,) and np.all(proc.h >= 0)
    assert np.all(proc.f_z >= 0) and proc.F_c.shape == (6,)
    proc.break_tooth(5)
    assert proc.teeth[4, milling.COL_BROKEN] == 1.0
    with pytest.raises(ValueError):
        proc.break_tooth(0)
    with pytest.raises(ValueError):
        proc.break_tooth(7)
    proc.set_runout([R] * 6)
    assert np.all(proc.radii == R)
    with pytest.raises(ValueError):
        proc.set_radius(2, -1.0)
    with pytest.raises(ValueError):
        proc.set_runout([R] * 5)
    proc.finite_check(0.4)
    proc.teeth[2, milling.COL_FC] = np.nan
    with pytest.raises(SimulationError, match="teeth\\[3\\].F_c"):
        proc.finite_check(0.4)
    proc.teeth[2, milling.COL_FC] = 0.0
    proc.xb[17] = np.inf
    with pytest.raises(SimulationError, match="x_B\\[17\\]"):
        proc.finite_check(0.4)
    with pytest.raises(ValueError):
        milling.initial_state(par, x_T0=0.01)


def test_kernel_speed_sanity(st50):
    """Loose guard against a de-optimised kernel (shared machine: only < 2 us/step is asserted;
    see mc_sim_process.bench_milling for the real figure)."""
    par = milling.MillingParams.from_config(milling_cfg(EX2_RADII), st50, "t")
    xb, teeth = milling.initial_state(par)
    p = milling.kernel_params(par)
    out = np.zeros(4)
    e = (np.zeros((0, 4)), np.zeros(0, dtype=np.int64), np.zeros((0, 6, 0)), np.zeros((0, 7)))
    milling.run_prescribed(xb, teeth, p, out, 0, 20000, 2e-5, 0.0, rpm_to_omega(1200), 0.0, 0.024, 0.0, *e, 0)
    best = 1e9
    for rep in range(5):
        t0 = time.perf_counter()
        milling.run_prescribed(xb, teeth, p, out, 20000 + rep * 5000, 5000, 2e-5, 0.0, rpm_to_omega(1200), 0.0,
                          0.024, 0.0, *e, 0)
        best = min(best, (time.perf_counter() - t0) / 5000)
    assert out[milling.OUT_M] > 0
    assert best < 2e-6


# ---- (h) configuration errors -----------------------------------------------------------
@pytest.mark.parametrize("change,key,fragment", [
    ({"radii": []}, "milling.radii", "at least one"),
    ({"radii": [0.025, 0.0, 0.025]}, "milling.radii", "tooth 2"),
    ({"radii": [0.025, -0.025]}, "milling.radii", "tooth 2"),
    ({"radii": "0.025"}, "milling.radii", "list"),
    ({"radii": [0.025, "a"]}, "milling.radii", "tooth 2"),
    ({"x_A0": -0.0249}, "milling.x_A0", "inside the workpiece"),
    ({"x_A0": -0.025}, "milling.x_A0", "inside the workpiece"),
    ({"radii": [0.025, 0.0256], "x_A0": -0.0255}, "milling.x_A0", "inside the workpiece"),
    ({"radii": [0.025] * 65}, "milling.radii", "at most 64"),
    ({"colour": 3}, "milling.colour", "unknown key"),
    ({"dy": 7e-6}, "milling.dy", "whole number"),
    ({"dy": 0.0}, "milling.dy", "allowed range"),
    ({"dy": 0.1}, "milling.dy", "whole number"),
    ({"a_p": -1e-3}, "milling.a_p", "allowed range"),
    ({"kappa_deg": 95.0}, "milling.kappa_deg", "allowed range"),
    ({"y_W": 0.0}, "milling.y_W", "allowed range"),
])
def test_h_config_errors(st50, change, key, fragment):
    cfg = milling_cfg([R] * 3)
    cfg.update(change)
    with pytest.raises(ConfigError) as ei:
        milling.MillingParams.from_config(cfg, st50, "machine.yaml")
    assert ei.value.key == key
    assert key in str(ei.value) and "machine.yaml" in str(ei.value)
    assert fragment in str(ei.value)


@pytest.mark.parametrize("missing", ["a_p", "y_W", "x_A0", "y_A0", "radii"])
def test_h_missing_key(st50, missing):
    cfg = milling_cfg([R] * 3)
    del cfg[missing]
    with pytest.raises(ConfigError) as ei:
        milling.MillingParams.from_config(cfg, st50, "machine.yaml")
    assert ei.value.key == f"milling.{missing}"
    assert "missing" in str(ei.value)


def test_h_defaults_and_material_errors(st50):
    cfg = milling_cfg([R] * 3)
    del cfg["dy"], cfg["kappa_deg"]
    par = milling.MillingParams.from_config(cfg, st50, "m.yaml")
    assert par.dy == 1e-6 and par.kappa_deg == 90.0 and par.z == 3
    bad = {"k_c11": 1499.0, "one_minus_m_c": 1.7, "k_f11": 351.0, "one_minus_m_f": 0.3, "k_p11": 274.0,
           "one_minus_m_p": 0.51}
    with pytest.raises(ConfigError) as ei:
        from_mapping(KienzleMaterial, bad, "materials.yaml", "st50")
    assert ei.value.key == "st50.one_minus_m_c"
    del bad["k_p11"]
    bad["one_minus_m_c"] = 0.71
    with pytest.raises(ConfigError) as ei:
        from_mapping(KienzleMaterial, bad, "materials.yaml", "st50")
    assert ei.value.key == "st50.k_p11"
    with pytest.raises(ConfigError) as ei:
        milling.MillingParams.from_config(milling_cfg([R]), {"k_c11": 1}, "m.yaml")
    assert ei.value.key == "milling.material"


def test_cosim_commits_only_the_actual_motion(st50):
    """Co-simulation (advance_tick, the node graph's coupling): the border line and the tooth
    state are advanced only along the actual motion (cubic Hermite between the states of
    the last two ticks), never along the predicted one, also while the spindle brakes hard
    (issue 11: a committed linear extrapolation once removed material a tooth had not
    reached yet, and the tooth found no chip). Reference: plain steps on that motion."""
    par = milling.MillingParams.from_config(milling_cfg([R, R, R]), st50, "t")
    n, dt = 50, 2e-5
    tc = n * dt
    w0, t_brake, alpha = rpm_to_omega(1200), 0.06, -2500.0  # rad/s, s, rad/s^2 (about the -56 A limit)

    def state(t):  # actual (phi, omega, x_T, v_T) at t: constant speed, then braking; feed 30 mm/s
        tb = max(t - t_brake, 0.0)
        return (w0 * t + 0.5 * alpha * tb * tb, w0 + alpha * tb, 0.03 * t, 0.03)

    rest = (0.0, 0.0, 0.0, 0.0)
    K = 100
    states = [rest, rest] + [state(k * tc) for k in range(K)]  # states[m + 2] = S_m, S_-2 = S_-1 = rest
    cosim = milling.MillingProcess(par)
    ref = milling.MillingProcess(par)
    firsts = []
    for k in range(K + 1):
        first, mean = cosim.advance_tick(k, n, states[k + 1], tc, dt)  # S_{k-1}
        firsts.append(first[milling.OUT_M])
        a, b = states[k], states[k + 1]  # commit interval k-2 on the Hermite motion S_{k-2} -> S_{k-1}
        for j in range(n):
            s = j / n
            h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, (s**3 - 2 * s**2 + s) * tc, 3 * s**2 - 2 * s**3, (s**3 - s**2) * tc
            ref.step(h00 * a[0] + h10 * a[1] + h01 * b[0] + h11 * b[1], h00 * a[2] + h10 * a[3] + h01 * b[2] + h11 * b[3])
        np.testing.assert_allclose(cosim.xb, ref.xb, rtol=0.0, atol=1e-12, err_msg=f"tick {k}")
        np.testing.assert_allclose(cosim.teeth, ref.teeth, rtol=1e-12, atol=1e-12, err_msg=f"tick {k}")
    assert ref.xb.max() > 1e-3  # cutting, ...
    assert max(firsts[int(t_brake / tc) + 2:]) > 5.0  # also while braking
    # a tooth in the cut keeps its chip while braking: the predicted torque follows the actual motion
    direct = milling.MillingProcess(par)
    M = []
    for g in range(1, (K + 1) * n):
        direct.step(*state(g * dt)[0::2])
        if g % n == 0:
            M.append(direct.M)
    M_pred = np.array(firsts[1:K + 1])  # first of tick k is the force at t_k
    stat = float(np.mean(M[20:60]))
    assert np.max(np.abs(M_pred[: len(M)] - np.array(M))) < 0.2 * stat
