"""Shared helpers of the cross-package MC5 tests: scenario loading with overrides."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import pytest
import yaml

from graph_helpers import read, run_graph, short

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "config"


def scenario_file(tmp: Path, base: str, edit: dict[str, Any] | None = None, name: str | None = None) -> Path:
    """Copy ``config/scenarios/<base>.yaml`` into ``tmp/scenarios`` with nested ``edit`` applied.

    ``edit`` maps dotted keys to values (``"process.radii": [...]``); a value of
    ``...`` (Ellipsis) deletes the key. Machines and materials are copied alongside so
    that name lookups work.
    """
    data = yaml.safe_load((CONFIG / "scenarios" / f"{base}.yaml").read_text())
    data = copy.deepcopy(data)
    for key, value in (edit or {}).items():
        node = data
        parts = key.split(".")
        for p in parts[:-1]:
            node = node.setdefault(p, {})
        if value is Ellipsis:
            node.pop(parts[-1], None)
        else:
            node[parts[-1]] = value
    (tmp / "scenarios").mkdir(parents=True, exist_ok=True)
    (tmp / "machines").mkdir(exist_ok=True)
    for m in (CONFIG / "machines").glob("*.yaml"):
        (tmp / "machines" / m.name).write_text(m.read_text())
    for f in CONFIG.glob("*.yaml"):  # materials, sensors, turning models
        (tmp / f.name).write_text(f.read_text())
    out = tmp / "scenarios" / f"{name or base}.yaml"
    out.write_text(yaml.safe_dump(data, sort_keys=False))
    return out


def machine_file(tmp: Path, edit: dict[str, Any]) -> None:
    """Apply dotted-key ``edit`` to ``tmp/machines/mc5.yaml`` (after :func:`scenario_file`)."""
    path = tmp / "machines" / "mc5.yaml"
    data = yaml.safe_load(path.read_text())
    for key, value in edit.items():
        node = data
        parts = key.split(".")
        for p in parts[:-1]:
            node = node[p]
        if value is Ellipsis:
            node.pop(parts[-1], None)
        else:
            node[parts[-1]] = value
    path.write_text(yaml.safe_dump(data, sort_keys=False))


@pytest.fixture
def make_scenario(tmp_path: Path):
    """Factory: ``make_scenario("example1", {"duration": 0.5})`` -> path of an edited copy."""

    def factory(base: str, edit: dict[str, Any] | None = None, machine: dict[str, Any] | None = None,
                name: str | None = None) -> Path:
        path = scenario_file(tmp_path, base, edit, name)
        if machine:
            machine_file(tmp_path, machine)
        return path

    return factory


_RUNS: dict[str, Any] = {}


def run_builtin(name: str, period: float | None = 2.0e-5, radii: tuple | None = None):
    """Run a built-in scenario once per test session (no bag) and cache the result.

    ``period`` overrides the recording period (default: every 20 us step, so that means
    and pulse shapes are not distorted by the 1 ms default sampling); ``radii`` the tool.
    """
    from dataclasses import replace

    from mc_sim_bringup.engines.mc5_direct import DirectEngine
    from mc_sim_bringup.scenario import load_scenario

    key = f"{name}-{period}-{radii}"
    if key not in _RUNS:
        scn = load_scenario(CONFIG / "scenarios" / f"{name}.yaml")
        if period is not None:
            scn = replace(scn, output=replace(scn.output, period=period))
        if radii is not None:
            scn = replace(scn, process=replace(scn.process, radii=radii))
        _RUNS[key] = DirectEngine(scn).run(bag=False)
    return _RUNS[key]


@pytest.fixture(scope="session")
def example1():
    """Result of the built-in Example 1 run (direct engine, default step)."""
    return run_builtin("example1")


@pytest.fixture(scope="session")
def example2():
    """Result of the built-in Example 2 run (direct engine, default step)."""
    return run_builtin("example2")


@pytest.fixture(scope="session")
def example2_no_runout():
    """Example 2 with all six radii at 25 mm (no run-out), breakage still at 1.0 s."""
    return run_builtin("example2", radii=(0.025,) * 6)


@pytest.fixture(scope="session")
def example2_graph(tmp_path_factory):
    """Example 2 cut down to 1.1 s (breakage at 1.0 s included), run as a node graph."""
    scn = short("example2", 1.1)
    bag = tmp_path_factory.mktemp("graph") / "bag"
    res = run_graph(scn, bag)
    return scn, res, read(bag)
