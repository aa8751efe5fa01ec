"""Shared fixtures: Table A-2 drive parameters loaded from config/machines/mc5.yaml."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import pytest
import yaml

from mc_sim_core.params import from_mapping
from mc_sim_drives.dc_spindle_drive import DcSpindleDriveParams
from mc_sim_drives.pmsm_feed_drive import PmsmFeedDriveParams

MC5_YAML = Path(__file__).resolve().parents[3] / "config" / "machines" / "mc5.yaml"


@pytest.fixture(scope="session")
def mc5_raw() -> dict[str, Any]:
    """The parsed mc5.yaml (do not mutate; use ``copy.deepcopy``)."""
    with open(MC5_YAML, encoding="utf-8") as fh:
        return yaml.safe_load(fh)


@pytest.fixture()
def mc5_copy(mc5_raw: dict[str, Any]) -> dict[str, Any]:
    """A mutable deep copy of mc5.yaml."""
    return copy.deepcopy(mc5_raw)


@pytest.fixture(scope="session")
def main_params(mc5_raw: dict[str, Any]) -> DcSpindleDriveParams:
    """Main-drive parameters (Table A-2)."""
    return from_mapping(DcSpindleDriveParams, mc5_raw["main_drive"], str(MC5_YAML), "main_drive")


@pytest.fixture(scope="session")
def feed_params(mc5_raw: dict[str, Any]) -> PmsmFeedDriveParams:
    """x feed-drive parameters (Table A-2)."""
    return from_mapping(PmsmFeedDriveParams, mc5_raw["feed_x"], str(MC5_YAML), "feed_x")
