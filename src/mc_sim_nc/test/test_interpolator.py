"""Interpolator: analytic checks of the set points per machine dialect."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mc_sim_nc.canonical import Motion
from mc_sim_nc.interpolator import Interpolator, InterpolatorConfig, interpolate
from mc_sim_nc.interpreter import NcSetup, interpret, interpret_file

DT = 1e-3


def blocks_of(machines, name, text, **setup):
    m = machines[name]
    s = m.setup if not setup else NcSetup(**{**m.setup.__dict__, **setup})
    return interpret(text, m.dialect, s)


def run_online(blocks, config, **inputs):
    ip = Interpolator(blocks, config)
    out = []
    while True:
        sp = ip.step(**inputs)
        out.append(sp)
        if sp.done:
            return out


def a_bound(config) -> float:
    return max(lim.a_max for lim in config.limits)


PROGRAMS_PER_DIALECT = {
    "fanuc_mill": "G0 X10 Y5 Z5\nG1 Z-2 F300\nX60 Y25 F900\nG2 X80 Y45 R20\nG3 X60 Y65 I-20 J0\nG0 Z50\nM30\n",
    "fanuc_lathe": "G98 G0 X60 Z2\nG1 Z-30 F300\nX70\nG2 X80 Z-35 R5\nG0 X100 Z50\nM30\n",
    "iso_lathe": "G94 G0 X60 Z2\nG1 Z-30 F300\nX70\nG3 X80 Z-35 I0 K-5\nG0 X100 Z50\nM30\n",
    "fanuc_5axis": "G0 X10 Y10 Z10\nG1 X40 B20 C45 F600\nG93 G1 Y40 C90 F20\nG94 G2 X60 Y60 R20 F500\nM30\n",
}


@pytest.mark.parametrize("name", sorted(PROGRAMS_PER_DIALECT))
def test_commanded_path_passes_through_every_programmed_end_point(machines, name):
    cfg = machines[name].config
    blocks = blocks_of(machines, name, PROGRAMS_PER_DIALECT[name])
    tr = interpolate(blocks, cfg)
    # exact stop: speed 0 at the end point, so the nearest tick is within a_max dt^2 / 2
    bound = 0.5 * a_bound(cfg) * DT ** 2 * math.sqrt(len(cfg.limits)) + 1e-12
    for b in blocks:
        for m in b.motions:
            dist = np.linalg.norm(tr.position - np.array(m.end), axis=1).min()
            assert dist <= bound, (b.text, dist)
    assert np.array_equal(tr.position[-1], np.array(blocks[-2].motions[-1].end))


@pytest.mark.parametrize("name", sorted(PROGRAMS_PER_DIALECT))
def test_online_equals_offline(machines, name):
    cfg = machines[name].config
    blocks = blocks_of(machines, name, PROGRAMS_PER_DIALECT[name])
    tr = interpolate(blocks, cfg)
    online = run_online(blocks, cfg)
    assert len(online) == len(tr.t)
    # the same operations on the same numbers: bit for bit
    np.testing.assert_array_equal(np.array([s.position for s in online]), tr.position)
    np.testing.assert_array_equal(np.array([s.velocity for s in online]), tr.velocity)
    np.testing.assert_array_equal(np.array([s.path_speed for s in online]), tr.path_speed)
    assert [s.block for s in online] == tr.block.tolist()
    assert [s.tcp for s in online] == tr.tcp.tolist()


def test_tcp_moves_are_flagged_per_tick(machines):
    m = machines["fanuc_5axis"]
    blocks = blocks_of(machines, "fanuc_5axis", "T1 M6\nG1 X10 F600\nG43.4 H1\nG1 X20 B10\nG49\nG1 X30\n")
    tr = interpolate(blocks, m.config)
    assert sorted(set(tr.block[tr.tcp].tolist())) == [3] and tr.tcp.any() and not tr.tcp[-1]


def test_online_equals_offline_for_the_example_programs(machines, programs):
    for file, name in (("mc5_slot_drill.nc", "fanuc_mill"), ("lathe_face_turn.nc", "fanuc_lathe")):
        m = machines[name]
        blocks = interpret_file(programs / file, m.dialect, m.setup)
        tr = interpolate(blocks, m.config, spindle_rpm=900.0)
        online = run_online(blocks, m.config, spindle_rpm=900.0)
        np.testing.assert_array_equal(np.array([s.position for s in online]), tr.position)
        np.testing.assert_array_equal(np.array([s.spindle_rpm for s in online]), tr.spindle_rpm)
        assert [s.block for s in online] == tr.block.tolist()


def test_online_equals_offline_bit_for_bit_when_blending(machines):
    m = machines["fanuc_mill"]
    blocks = blocks_of(machines, "fanuc_mill", "G64 P0.2\nG1 X50 F3000\nY50\nG3 X0 Y50 R25\nG1 Y0 F1200\nX30 Y-5\n")
    tr = interpolate(blocks, m.config)
    online = run_online(blocks, m.config)
    np.testing.assert_array_equal(np.array([s.position for s in online]), tr.position)
    np.testing.assert_array_equal(np.array([s.velocity for s in online]), tr.velocity)


def test_program_time_is_the_sum_of_the_trapezoid_block_times(machines):
    m = machines["fanuc_mill"]
    text = "G0 X100 Y50 Z20\nG1 Z-1 F600\nX130 Y90 F2400\nX131\nG4 P0.75\nG0 X0 Y0 Z0\n"
    blocks = blocks_of(machines, "fanuc_mill", text)
    expected = 0.75
    for b in blocks:
        for mo in b.motions:
            d = np.subtract(mo.end, mo.start)
            length = float(np.linalg.norm(d))
            u = np.abs(d) / length
            rates = [lim.rapid_rate if mo.kind == "rapid" else lim.v_max for lim in m.config.limits]
            v = min(r / c for r, c in zip(rates, u) if c > 0)
            if mo.kind != "rapid":
                v = min(v, mo.feed / 60.0)
            a = min(lim.a_max / c for lim, c in zip(m.config.limits, u) if c > 0)
            expected += length / v + v / a if length >= v * v / a else 2.0 * math.sqrt(length / a)
    tr = interpolate(blocks, m.config)
    assert tr.duration == pytest.approx(expected, rel=1e-12)
    assert tr.t[-1] >= tr.duration > tr.t[-2]


def cruise(speed: np.ndarray, value: float) -> int:
    return int(np.sum(np.abs(speed - value) < 1e-9))


def test_cruise_feed_equals_f_per_minute(machines):
    m = machines["fanuc_mill"]
    tr = interpolate(blocks_of(machines, "fanuc_mill", "G1 X60 Y80 F1500\n"), m.config)
    assert tr.path_speed.max() == pytest.approx(25.0, abs=1e-12)
    assert cruise(tr.path_speed, 25.0) > 3500                       # 100 mm at 25 mm/s: about 4 s
    assert np.linalg.norm(tr.velocity, axis=1).max() == pytest.approx(25.0, abs=1e-9)


@pytest.mark.parametrize("name, code", [("iso_lathe", "G95"), ("fanuc_lathe", "G99")])
def test_cruise_feed_equals_f_per_revolution_of_the_actual_spindle(machines, name, code):
    m = machines[name]
    blocks = blocks_of(machines, name, f"{code} G1 Z-40 F0.25\n")
    online = run_online(blocks, m.config, spindle_rpm=720.0)
    speed = np.array([s.path_speed for s in online])
    assert cruise(speed, 0.25 * 720.0 / 60.0) > 10000                # 3 mm/s over 40 mm
    # the spindle slowed by the cut slows the feed: half the actual speed, half the feed
    ip = Interpolator(blocks, m.config)
    speeds = [ip.step(spindle_rpm=720.0 if k < 3000 else 360.0).path_speed for k in range(9000)]
    assert speeds[2999] == pytest.approx(3.0, abs=1e-12) and speeds[8999] == pytest.approx(1.5, abs=1e-12)


def test_a_spindle_that_stops_stops_the_feed_per_revolution_on_the_path(machines):
    m = machines["iso_lathe"]
    # G64: the collinear blocks run through at speed (no stop at their ends)
    blocks = blocks_of(machines, "iso_lathe", "G64 G95 G1 Z-1 F0.5\nZ-1.1\nZ-10\n")     # 0.5 mm/rev
    ip = Interpolator(blocks, m.config)
    sps = [ip.step(spindle_rpm=6000.0 if k < 38 else 0.0) for k in range(3000)]   # 50 mm/s, then 0
    z = np.array([s.position[1] for s in sps])
    block = np.array([s.block for s in sps])
    assert z.min() >= -10.0 and np.all(np.diff(z) <= 1e-15)      # never past the end, never back
    assert z[block == 0].min() >= -1.0 - 1e-12 and z[block == 1].min() >= -1.1 - 1e-12   # nor past a block's end
    # from 38 mm/s the stop takes 0.72 mm: through the two short blocks, to rest in the third
    assert sps[-1].path_speed == 0.0 and not sps[-1].done and -10.0 < z[-1] < -1.1 and sps[-1].block == 2
    more = [ip.step(spindle_rpm=600.0) for _ in range(3000)]     # the spindle turns again
    assert more[-1].position[1] == -10.0


def test_cruise_feed_in_inverse_time(machines):
    m = machines["fanuc_5axis"]
    blocks = blocks_of(machines, "fanuc_5axis", "G93 G1 X30 Y40 F6\n")      # 50 mm in 1/6 min = 10 s
    tr = interpolate(blocks, m.config)
    assert tr.path_speed.max() == pytest.approx(5.0, abs=1e-12)
    assert tr.duration == pytest.approx(10.0 + 5.0 / min(1500 / 0.6, 1200 / 0.8), rel=1e-12)


def test_feed_override_at_run_time(machines):
    m = machines["fanuc_mill"]
    blocks = blocks_of(machines, "fanuc_mill", "G1 X200 F3000\n")           # 50 mm/s
    ip = Interpolator(blocks, m.config)
    sps = [ip.step(feed_override=1.0 if k < 1500 else 0.4) for k in range(3000)]
    assert sps[1499].path_speed == pytest.approx(50.0) and sps[2999].path_speed == pytest.approx(20.0)
    accel = np.diff([s.path_speed for s in sps]) / DT
    assert np.abs(accel).max() <= 1500.0 + 1e-6                              # never beyond a_max of X


def test_dwell_lasts_p(machines):
    m = machines["fanuc_mill"]
    blocks = blocks_of(machines, "fanuc_mill", "G1 X10 F600\nG4 P2.5\nG1 X20\n")
    tr = interpolate(blocks, m.config)
    ticks = np.sum(tr.block == 1)
    assert abs(ticks * DT - 2.5) <= DT
    assert np.all(tr.position[tr.block == 1] == tr.position[tr.block == 1][0])


def test_arc_radius_and_chord_within_the_tolerance(machines):
    m = machines["fanuc_mill"]
    cfg = InterpolatorConfig(m.config.limits, chord_tolerance=1e-5)
    blocks = blocks_of(machines, "fanuc_mill", "G0 X22 Y10\nG3 X22 Y10 I-2 J0 F6000\n")   # full circle, r = 2 mm
    tr = interpolate(blocks, cfg)
    on = tr.position[tr.block == 1]
    r = np.hypot(on[:, 0] - 20.0, on[:, 1] - 10.0)
    assert np.abs(r - 2.0).max() < 1e-12
    chord = np.linalg.norm(np.diff(on, axis=0), axis=1)
    sagitta = 2.0 - np.sqrt(4.0 - (chord / 2) ** 2)
    assert sagitta.max() <= 1e-5 * (1 + 1e-9)
    assert sagitta.max() >= 0.9e-5                                           # the limit is what binds
    # the radius of a programmed arc with R, in the plane of the lathe
    lathe = machines["fanuc_lathe"]
    tr = interpolate(blocks_of(machines, "fanuc_lathe", "G98 G0 X40 Z0\nG2 X60 Z-10 R10 F600\n"), lathe.config)
    on = tr.position[tr.block == 1]
    # G2 is clockwise in (Z, X): the centre is at z = 0, x = 30 (radius)
    assert np.abs(np.hypot(on[:, 0] - 30.0, on[:, 1]) - 10.0).max() < 1e-12


def test_per_axis_limits_hold(machines):
    m = machines["fanuc_mill"]
    blocks = blocks_of(machines, "fanuc_mill", PROGRAMS_PER_DIALECT["fanuc_mill"])
    tr = interpolate(blocks, m.config)
    v_max = np.array([lim.rapid_rate for lim in m.config.limits])
    a_max = np.array([lim.a_max for lim in m.config.limits])
    assert np.all(np.abs(tr.velocity) <= v_max * (1 + 1e-12))
    acc = np.abs(np.diff(tr.velocity, axis=0)) / DT
    assert np.all(acc <= a_max * (1 + 1e-6))


def test_g96_spindle_speed_from_the_actual_x_clamped_by_g50(machines):
    m = machines["fanuc_lathe"]
    blocks = blocks_of(machines, "fanuc_lathe", "G50 S2000\nG96 S150 M3\nG98 G0 X80 Z0\nG1 X0 F120\n")
    online = run_online(blocks, m.config)
    x = np.array([s.position[0] for s in online])
    rpm = np.array([s.spindle_rpm for s in online])
    with np.errstate(divide="ignore"):
        expected = np.minimum(1000 * 150 / (math.pi * 2 * np.abs(x)), 2000.0)
    np.testing.assert_allclose(rpm, expected, rtol=1e-12)
    assert rpm.max() == 2000.0 and rpm.min() == pytest.approx(1000 * 150 / (math.pi * 80), rel=1e-5)
    # the actual X (e.g. a lagging cross slide) is what counts when it is passed in
    ip = Interpolator(blocks, m.config)
    for _ in range(2000):
        sp = ip.step(position=np.array([30.0, 0.0]), spindle_override=1.1)
    assert sp.spindle_rpm == pytest.approx(1.1 * 1000 * 150 / (math.pi * 60), rel=1e-12)


def test_g83_pecks_and_retracts_are_where_they_belong(machines):
    """Each stop of the set points (speed ~0) is where G83 puts it: R, a peck depth, R, the
    depth reached + 0.254 mm, the next depth, ..., the bottom, then G98 out to Z = 20."""
    m = machines["fanuc_mill"]
    blocks = blocks_of(machines, "fanuc_mill", "G0 X0 Y0 Z20\nG98 G83 X5 Y6 Z-10 R2 Q4 F120\nG80\n")
    tr = interpolate(blocks, m.config)
    in_cycle = np.nonzero(tr.block == 1)[0]
    z, speed = tr.position[in_cycle, 2], tr.path_speed[in_cycle]
    expected = [2.0, -2.0, 2.0, -1.746, -6.0, 2.0, -5.746, -10.0, 20.0]
    bound = 0.5 * 1000.0 * DT ** 2 + 1e-12
    k = 0
    for target in expected:                 # the stops, in this order
        while not (abs(z[k] - target) <= bound and speed[k] <= 1000.0 * DT):
            k += 1
    assert z.min() >= -10.0 - 1e-12 and z.max() <= 20.0 + 1e-12
    feeding = tr.velocity[in_cycle, 2] < 0
    downward_fast = np.abs(tr.velocity[in_cycle, 2][feeding]) > 2.0 + 1e-9
    # below the depth reached + clearance the drill moves at F = 2 mm/s, never faster
    for top, bottom in ((-5.746, -6.0), (-6.0, -10.0)):   # below every rapid approach: feed only
        inside = feeding & (z < top - 1e-6) & (z > bottom)
        assert np.abs(tr.velocity[in_cycle, 2][inside]).max() <= 2.0 + 1e-12
    assert downward_fast.any()               # the rapid approaches are fast


def test_g64_blends_within_the_tolerance_and_is_faster(machines):
    m = machines["fanuc_mill"]
    square = "G1 X50 F3000\nY50\nX0\nY0\n"
    exact = interpolate(blocks_of(machines, "fanuc_mill", "G61\n" + square), m.config)
    blend = interpolate(blocks_of(machines, "fanuc_mill", "G64 P0.5\n" + square), m.config)
    assert blend.duration < exact.duration
    p = blend.position[:, :2]
    # distance to the programmed square's edges
    d_edges = np.minimum.reduce([np.abs(p[:, 1]), np.abs(p[:, 0] - 50), np.abs(p[:, 1] - 50), np.abs(p[:, 0])])
    assert d_edges.max() <= 0.5 + 1e-9
    corner_gap = np.linalg.norm(p - [50.0, 0.0], axis=1).min()
    assert 0.5 * (1 - 1e-9) <= corner_gap <= 0.5 + 0.01                       # the arc midpoint lies P inside
    speed = blend.path_speed[(blend.t > 0.5) & (blend.t < blend.duration - 0.5)]
    assert speed.min() > 5.0                                                   # no stop at the corners
    acc = np.abs(np.diff(blend.velocity, axis=0)) / DT
    assert np.all(acc <= np.array([lim.a_max for lim in m.config.limits]) * (1 + 1e-6))


def test_pausing_stop_waits_for_resume(machines):
    m = machines["fanuc_mill"]
    blocks = blocks_of(machines, "fanuc_mill", "G1 X10 F600\nM0\nG1 X20\n", program_stop="pause")
    ip = Interpolator(blocks, m.config)
    sps = [ip.step() for _ in range(3000)]
    assert sps[-1].paused and sps[-1].position[0] == 10.0 and not sps[-1].done
    ip.resume()
    rest = [ip.step() for _ in range(3000)]
    assert not rest[-1].paused and rest[-1].position[0] == 20.0
    with pytest.raises(ValueError, match="cannot run offline"):
        interpolate(blocks, m.config)


def test_events_and_block_trace(machines):
    m = machines["fanuc_mill"]
    blocks = blocks_of(machines, "fanuc_mill", "S700 M3\nG1 X10 F600\nM8\nG1 X20\nM5\n")
    online = run_online(blocks, m.config)
    events = [(k, e) for k, s in enumerate(online) for e in s.events]
    assert [type(e).__name__ for _, e in events] == ["Spindle", "Event", "Spindle"]
    assert online[0].spindle_rpm == 700.0 and online[-1].spindle_rpm == 0.0
    trace = [s.block for s in online]
    assert trace[0] == 1 and sorted(set(trace)) == [1, 3, 4]
    assert isinstance(blocks[1].actions[0], Motion)


def test_g64_online_with_a_changing_override_stays_within_tolerance_and_limits(machines):
    m = machines["fanuc_mill"]
    blocks = blocks_of(machines, "fanuc_mill", "G64 P0.5\nG1 X50 F3000\nY50\nX0\nY0\nX50\nY50\n")
    ip = Interpolator(blocks, m.config)
    points = []
    for k in range(20000):
        sp = ip.step(feed_override=(0.3, 1.5, 0.8)[(k // 170) % 3])
        points.append(sp.velocity)
        p = sp.position
        d = min(abs(p[1]), abs(p[0] - 50), abs(p[1] - 50), abs(p[0]))
        assert d <= 0.5 + 1e-9, (k, p)
        if sp.done:
            break
    assert sp.done and np.allclose(sp.position, [50.0, 50.0, 0.0])
    acc = np.abs(np.diff(np.array(points), axis=0)) / DT
    a_max = np.array([lim.a_max for lim in m.config.limits])
    assert np.all(acc <= a_max * (1 + 1e-6)), acc.max(axis=0)


def test_a_program_too_long_for_the_offline_path_is_refused(machines):
    m = machines["fanuc_mill"]
    blocks = interpret("G1 X90000 F0.001\n", m.dialect, NcSetup())       # 90 m at 1 um/min
    with pytest.raises(ValueError, match="use the online Interpolator"):
        interpolate(blocks, m.config)
    assert Interpolator(blocks, m.config).step().position[0] == 0.0


def test_block_figures(machines):
    from mc_sim_nc.summary import block_figures

    m = machines["fanuc_mill"]
    blocks = blocks_of(machines, "fanuc_mill", "S600 M3\nN5 G1 X30 F900\nN6 G4 P1\nN7 G1 X60 F1800\n")
    tr = interpolate(blocks, m.config)
    rows = block_figures(blocks, tr, DT)
    assert [r.n for r in rows] == [5, 6, 7]
    assert sum(r.duration for r in rows) == pytest.approx(len(tr.t) * DT)
    assert rows[0].max_feed == pytest.approx(900.0) and rows[2].max_feed == pytest.approx(1800.0)
    assert rows[1].duration == pytest.approx(1.0, abs=DT) and rows[1].max_spindle_rpm == 600.0
