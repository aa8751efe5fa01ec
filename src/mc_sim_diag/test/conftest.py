"""Shared fixture of the mc_sim_diag tests: one recorded Example 2 bag per session."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import yaml

CONFIG = Path(__file__).resolve().parents[3] / "config"


@pytest.fixture(scope="session")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Example 2 with duration 1.2 s, run once per session by ``mc-sim run --engine direct``
    (an MCAP bag); the config files are copied next to the scenario so name lookups work."""
    base = tmp_path_factory.getbasetemp() / "mc_sim_diag_example2"
    bag = base / "bag"
    if (bag / "metadata.yaml").exists():  # written last: the bag is complete
        return bag
    (base / "scenarios").mkdir(parents=True, exist_ok=True)
    (base / "machines").mkdir(exist_ok=True)
    for m in (CONFIG / "machines").glob("*.yaml"):
        (base / "machines" / m.name).write_text(m.read_text())
    for f in CONFIG.glob("*.yaml"):  # materials, sensors, turning models
        (base / f.name).write_text(f.read_text())
    scn = yaml.safe_load((CONFIG / "scenarios" / "example2.yaml").read_text())
    scn["duration"] = 1.2
    path = base / "scenarios" / "example2_short.yaml"
    path.write_text(yaml.safe_dump(scn, sort_keys=False))
    exe = Path(sys.prefix) / "bin" / "mc-sim"
    proc = subprocess.run([str(exe), "run", str(path), "--engine", "direct", "--out", str(bag)], capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return bag
