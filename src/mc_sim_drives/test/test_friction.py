"""Karnopp friction (spec §0) and the one-body symplectic-Euler velocity update."""

from __future__ import annotations

import numpy as np
import pytest

from mc_sim_core.jit import kernel
from mc_sim_drives.friction import body_velocity_update, karnopp

F_C = 200.0
F_S = 260.0  # 1.3 * F_C
D = 2000.0
EPS = 1e-6


@pytest.mark.parametrize(
    ("v", "u", "expected", "stick"),
    [
        (0.01, 0.0, F_C + D * 0.01, False),  # slipping forward: Coulomb + viscous
        (-0.01, 0.0, -F_C - D * 0.01, False),  # slipping backward
        (0.01, -1e4, F_C + D * 0.01, False),  # slipping: u does not matter
        (0.0, 100.0, 100.0, True),  # at rest, |u| <= F_S: sticks, friction balances u
        (5e-7, -259.0, -259.0, True),  # inside the window: sticks
        (0.0, F_S, F_S, True),  # exactly at the breakaway value: still sticks
        (0.0, 261.0, F_C, False),  # breakaway: Coulomb in the direction of u
        (-5e-7, -300.0, -F_C, False),
    ],
)
def test_karnopp_cases(v: float, u: float, expected: float, stick: bool) -> None:
    F_f, s = karnopp(v, u, F_C, F_S, D, EPS)
    assert s is stick
    assert F_f == pytest.approx(expected, rel=1e-15)


def test_update_stick_holds_body_exactly() -> None:
    v, F_f = body_velocity_update(4e-7, 150.0, 400.0, F_C, F_S, D, EPS, 1e-5)
    assert v == 0.0
    assert F_f == 150.0


def test_update_breakaway_accelerates_with_net_of_coulomb() -> None:
    dt, m = 1e-5, 400.0
    v, F_f = body_velocity_update(0.0, 300.0, m, F_C, F_S, D, EPS, dt)
    assert F_f == F_C
    assert v == pytest.approx((300.0 - F_C) / m * dt, rel=1e-14)


def test_update_zero_crossing_sets_velocity_to_zero() -> None:
    # decelerating body that would cross zero within the step
    dt, m = 1e-3, 1.0
    v, _ = body_velocity_update(0.05, 0.0, m, F_C, F_S, D, EPS, dt)
    assert v == 0.0
    # without a crossing it just decelerates
    v2, _ = body_velocity_update(1.0, 0.0, 1000.0, F_C, F_S, D, EPS, dt)
    assert v2 == pytest.approx(1.0 - (F_C + D) / 1000.0 * dt, rel=1e-14)


@kernel
def _push_block(force: np.ndarray, m: float, dt: float, out_v: np.ndarray, out_x: np.ndarray) -> None:
    v = 0.0
    x = 0.0
    for k in range(force.shape[0]):
        v, _ = body_velocity_update(v, force[k], m, 200.0, 260.0, 2000.0, 1e-6, dt)
        x += v * dt
        out_v[k] = v
        out_x[k] = x


def test_block_breaks_away_at_peak_stick_and_sticks_again() -> None:
    """A 400 kg block pushed by a force ramp 0 -> 400 N (2 s), then 0 N (1 s)."""
    dt, m = 1e-4, 400.0
    n1, n2 = 20000, 10000
    force = np.concatenate([np.linspace(0.0, 400.0, n1), np.zeros(n2)])
    v = np.empty(n1 + n2)
    x = np.empty(n1 + n2)
    _push_block(force, m, dt, v, x)
    moving = np.flatnonzero(v > 0.0)
    first = int(moving[0])
    # no motion below the breakaway force; motion starts just above it
    assert force[first] > F_S
    assert force[first] == pytest.approx(F_S, abs=400.0 / n1 * 2)
    assert np.all(v[:first] == 0.0)
    # once moving, the block stays in motion while the force exceeds F_C
    assert np.all(v[first + 1 : n1] > 0.0)
    # after the force is removed the block stops (zero crossing -> stick) and stays stopped
    stopped = n1 + int(np.flatnonzero(v[n1:] == 0.0)[0])
    assert np.all(v[stopped:] == 0.0)
    assert np.all(x[stopped:] == x[stopped])
    # deceleration time with F_C + d v: v0 * m / ... bounded by the pure Coulomb value
    assert (stopped - n1) * dt <= v[n1 - 1] * m / F_C + dt
    assert np.all(np.isfinite(x))
