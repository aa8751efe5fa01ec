"""Step-size convergence of the coupled MC5 model (direct engine, Example 1 to 1.0 s)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from mc_sim_bringup.engines.mc5_direct import DirectEngine
from mc_sim_bringup.scenario import load_scenario

SCENARIO = Path(__file__).resolve().parents[1] / "config" / "scenarios" / "example1.yaml"
STEPS = (4e-5, 2e-5, 1e-5, 5e-6)


@pytest.fixture(scope="module")
def metrics():
    """Per step: spindle angle and table travel at 1.0 s, and stationary means of M, I_A, I_E."""
    base = load_scenario(SCENARIO)
    out = {}
    for dt in STEPS:
        res = DirectEngine(replace(base, dt=dt, duration=1.0)).run(bag=False)
        s = res.signals
        m = (res.t >= 0.92) & (res.t < 0.97)
        out[dt] = np.array([s["spindle.phi_SH"][-1], s["feed_x.x_T"][-1], s["process.M"][m].mean(),
                            s["spindle.I_A"][m].mean(), s["spindle.I_E"][-1]])
    return out


def test_spindle_angle_converges_with_step(metrics):
    """The spindle angle after 1 s (the accumulated integration error) shrinks with every halving."""
    d = [abs(metrics[a][0] - metrics[b][0]) for a, b in zip(STEPS[:-1], STEPS[1:])]
    assert d[0] > d[1] > d[2]
    assert d[2] < 1e-3  # rad, after about 114 rad of rotation


def test_all_signals_agree_across_steps(metrics):
    """From 40 us to 5 us every metric stays within 0.05 % of the 5 us result (the remaining
    spread is the 1 um border-line grid and the dead-time rounding, not the integrator)."""
    ref = metrics[STEPS[-1]]
    for dt in STEPS[:-1]:
        np.testing.assert_allclose(metrics[dt], ref, rtol=5e-4)
