"""Coupling of the node graph (lockstep engine, bit-identical to the graph by
test_node_graph.py) against the direct engine's coupling at every 20 us step, in the
transients where the kinematics the process predicts from differ most from the actual ones."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from mc_sim_bringup.engines.mc5_direct import DirectEngine
from mc_sim_bringup.engines.mc5_lockstep import LockstepEngine
from mc_sim_bringup.scenario import load_scenario

from conftest import CONFIG


@pytest.fixture(scope="module")
def example1_runs():
    scn = load_scenario(CONFIG / "scenarios" / "example1.yaml")
    scn = replace(scn, duration=1.2)  # the speed step at 1.1 s and 100 ms after it
    return DirectEngine(scn).run(bag=False), LockstepEngine(scn).run(bag=False)


def test_coupling_hard_deceleration_keeps_the_cut(example1_runs):
    """Issue 11: after the speed step at 1.1 s the armature current sits at its -56 A limit
    (the spindle decelerates hardest). The torque the node graph's process gives must stay
    within 20 % of the stationary mean torque of every tick, and no tooth may lose its chip
    (an extrapolation overshoot once removed material the tooth had not reached yet)."""
    direct, lock = example1_runs
    t = direct.t
    M_d, M_l = direct.signals["process.M"], lock.signals["process.M"]
    stationary = (t >= 0.92) & (t < 1.1)
    mean = float(np.mean(M_d[stationary]))
    assert mean > 3.0
    assert np.min(direct.signals["spindle.I_A"][(t >= 1.10) & (t < 1.12)]) < -50.0  # at the current limit
    for lo, hi in ((1.10, 1.12), (1.0, 1.2)):
        w = (t >= lo - 1e-9) & (t < hi - 1e-9)
        dev = np.abs(M_l[w] - M_d[w])
        k = int(np.argmax(dev))
        assert dev[k] <= 0.2 * mean, (f"t = {t[w][k]:.3f} s: M = {M_l[w][k]:.3f} N m (graph) vs "
                                      f"{M_d[w][k]:.3f} N m (direct), stationary mean {mean:.3f} N m")
    # a tooth in the cut in the direct engine has a chip in the graph's too
    w = (t >= 1.10 - 1e-9) & (t < 1.12 - 1e-9)
    h_d, h_l = direct.h[w], lock.h[w]
    cut = h_d > 0.1e-3
    assert np.all(h_l[cut] > 0.8 * h_d[cut])
