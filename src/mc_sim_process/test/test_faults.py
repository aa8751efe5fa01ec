"""Live-fault parsing and the run-out status of the cutting process (``mc_sim_process.faults``)."""

from __future__ import annotations

import math

import pytest

from mc_sim_core.errors import ConfigError
from mc_sim_process.faults import parse_live_fault, runout_status


def test_live_fault_messages_name_the_single_mapping():
    """A single mapping is named ``inject_fault.tooth``, not ``inject_fault[0].tooth``."""
    with pytest.raises(ConfigError) as exc:
        parse_live_fault("{type: tooth_breakage, tooth: 4}", "node", 3, 0.0)
    assert "inject_fault.tooth" in str(exc.value) and "[0]" not in str(exc.value)


def test_runout_of_equal_radii_is_zero():
    """Equal radii have no run-out: 0.0, not the float noise of r - mean(r) (-3.47e-18)."""
    r = 0.025
    assert r - sum([r] * 3) / 3 != 0.0  # the float noise this guards against
    st = runout_status([r] * 3)
    kv = dict(st.values)
    assert [kv[f"runout_{i}"] for i in (1, 2, 3)] == ["0.0"] * 3
    st = runout_status([0.025, 0.025, 0.025, 0.02505, 0.02510, 0.025])
    vals = [float(v) for k, v in st.values if k.startswith("runout_")]
    assert vals[4] == pytest.approx(0.02510 - (0.025 * 4 + 0.02505 + 0.02510) / 6, abs=1e-12)
    assert all(math.copysign(1.0, v) == 1.0 for v in vals if v == 0.0)  # 0.0, never -0.0
