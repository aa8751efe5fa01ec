"""Machine set-ups of the NC tests: dialect, interpreter set-up and interpolator limits of
an MC5-like mill, the two lathe dialects and the five-axis machine (test values, not the
machine files: the integration reads those)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pytest

from mc_sim_nc.dialect import Dialect, load_dialect
from mc_sim_nc.interpolator import InterpolatorConfig
from mc_sim_nc.interpreter import NcSetup
from mc_sim_nc.path import AxisLimits

PROGRAMS = Path(__file__).resolve().parents[3] / "config" / "programs"


@dataclass(frozen=True)
class Machine:
    dialect: Dialect
    setup: NcSetup
    config: InterpolatorConfig


def _machines() -> dict[str, Machine]:
    mill_limits = (AxisLimits(v_max=100.0, a_max=1500.0, rapid=250.0),
                   AxisLimits(v_max=80.0, a_max=1200.0, rapid=200.0),
                   AxisLimits(v_max=60.0, a_max=1000.0, rapid=150.0))
    mill = NcSetup(work_offsets={"G54": {"X": 0.0, "Y": 0.0, "Z": 0.0}, "G55": {"X": 100.0, "Y": 50.0, "Z": -10.0}},
                   tool_offsets={1: {"Z": 120.0}, 2: {"Z": 150.0}},
                   travel={"X": (-200.0, 600.0), "Y": (-100.0, 400.0), "Z": (-100.0, 500.0)},
                   max_spindle_rpm=3000.0, optional_stop="ignore", program_stop="ignore")
    lathe_limits = (AxisLimits(v_max=50.0, a_max=800.0, rapid=120.0),
                    AxisLimits(v_max=80.0, a_max=1000.0, rapid=150.0))
    lathe = NcSetup(tool_offsets={1: {"X": 0.0, "Z": 0.0}, 2: {"X": 1.5, "Z": -3.0}},
                    travel={"X": (-5.0, 200.0), "Z": (-300.0, 300.0)}, max_spindle_rpm=4000.0,
                    program_stop="ignore")
    five_limits = mill_limits + (AxisLimits(v_max=30.0, a_max=300.0, rapid=60.0),
                                 AxisLimits(v_max=60.0, a_max=600.0, rapid=120.0))
    five = NcSetup(tool_offsets={1: {"Z": 100.0}, 2: {"Z": 150.0}}, travel={"X": (-300, 300), "Y": (-300, 300), "Z": (-200, 400),
                                                            "B": (-100, 100), "C": (-720, 720)},
                   max_spindle_rpm=12000.0, program_stop="ignore")
    return {
        "fanuc_mill": Machine(load_dialect("fanuc_mill"), mill, InterpolatorConfig(mill_limits, max_spindle_rpm=3000.0)),
        "fanuc_lathe": Machine(load_dialect("fanuc_lathe"), lathe,
                               InterpolatorConfig(lathe_limits, max_spindle_rpm=4000.0)),
        "iso_lathe": Machine(load_dialect("iso_lathe"), lathe, InterpolatorConfig(lathe_limits, max_spindle_rpm=4000.0)),
        "fanuc_5axis": Machine(load_dialect("fanuc_5axis"), five,
                               InterpolatorConfig(five_limits, rotary=(False, False, False, True, True),
                                                  max_spindle_rpm=12000.0)),
    }


MACHINES = _machines()


@pytest.fixture(scope="session")
def machines() -> dict[str, Machine]:
    return MACHINES


@pytest.fixture(scope="session")
def programs() -> Path:
    return PROGRAMS
