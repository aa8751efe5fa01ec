"""Fuzzing the scenario path: hundreds of mutated scenarios and machine files of every
machine kind load or are refused with a ConfigError (file, key, range), never a traceback.

Each case takes a built-in scenario (MC5, lathe, five-axis), picks one key anywhere in it
or in its machine file (nested mappings and lists included) and deletes it, adds an
unknown key beside it, or replaces its value with one of a list of hostile values (wrong
types, nothing, nan, inf, 1e300, lists where mappings belong and the reverse). The
mutations are drawn from a fixed seed, so a failure names a reproducible case."""

from __future__ import annotations

import copy
import random
import shutil
from pathlib import Path
from typing import Any, Iterator

import pytest
import yaml

from mc_sim_bringup.scenario import load_scenario
from mc_sim_core.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]
BASES = ("example1", "example2", "lathe_b8", "lathe_fracture", "five_axis_s1", "five_axis_s1_matched",
         "five_axis_faults")
HOSTILE = (None, True, -1, 0, 3, 1e300, -1e300, float("nan"), float("inf"), 1e-300, "x", "1e3", [], {}, [1, 2],
           {"a": 1}, [{"t": 0.0}])
CASES = 600


def _paths(node: Any, prefix: tuple = ()) -> Iterator[tuple]:
    if isinstance(node, dict):
        for k, v in node.items():
            yield prefix + (k,)
            yield from _paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield prefix + (i,)
            yield from _paths(v, prefix + (i,))


def _mutate(data: Any, rng: random.Random) -> tuple[Any, tuple]:
    data = copy.deepcopy(data)
    where = rng.choice(list(_paths(data)))
    node = data
    for k in where[:-1]:
        node = node[k]
    op = rng.random()
    if op < 0.2 and isinstance(node, dict):
        node.pop(where[-1])
    elif op < 0.3 and isinstance(node, dict):
        node[f"{where[-1]}_unknown"] = 1
    else:
        node[where[-1]] = rng.choice(HOSTILE)
    return data, where


@pytest.fixture(scope="module")
def workdir(tmp_path_factory) -> Path:
    """A config tree like the repository's (scenarios/, machines/, five_axis/, the libraries)."""
    tmp = tmp_path_factory.mktemp("fuzz")
    for sub in ("scenarios", "machines", "five_axis"):
        (tmp / sub).mkdir()
    for sub in ("machines", "five_axis"):
        for f in (ROOT / "config" / sub).glob("*.yaml"):
            shutil.copy(f, tmp / sub)
    for f in (ROOT / "config").glob("*.yaml"):
        shutil.copy(f, tmp)
    return tmp


def test_mutated_scenarios_and_machine_files_never_raise_anything_but_a_config_error(workdir):
    rng = random.Random(20261225)
    refused = loaded = 0
    for i in range(CASES):
        base = rng.choice(BASES)
        data = yaml.safe_load((ROOT / "config" / "scenarios" / f"{base}.yaml").read_text())
        if rng.random() < 0.3:  # the machine file instead
            machine = yaml.safe_load((ROOT / "config" / "machines" / f"{data['machine']}.yaml").read_text())
            machine, where = _mutate(machine, rng)
            (workdir / "machines" / f"m{i}.yaml").write_text(yaml.safe_dump(machine))
            data["machine"] = f"m{i}"
            where = ("<machine>",) + where
        else:
            data, where = _mutate(data, rng)
        path = workdir / "scenarios" / f"s{i}.yaml"
        path.write_text(yaml.safe_dump(data))
        try:
            load_scenario(path)
            loaded += 1
        except ConfigError as exc:
            assert exc.source and str(exc), (base, where)
            refused += 1
        except Exception as exc:  # noqa: BLE001 - the point of the test
            pytest.fail(f"case {i} ({base}, {'.'.join(map(str, where))}): {type(exc).__name__}: {exc}")
    assert refused > CASES // 3 and loaded > 0, (refused, loaded)


@pytest.mark.parametrize("edit, key, words", [
    ({"setpoints": [1, 2]}, "setpoints", "expected a mapping, got a list"),
    ({"setpoints": {"spindle_speed": 3.0}}, "setpoints.spindle_speed", "expected a list"),
    ({"machine": "no_such_machine"}, "machine", "names no file: looked for"),
    ({"sensors": {"profile": ["a"]}}, "sensors.profile", "expected a sensor profile name"),
])
def test_the_fuzzer_s_findings_name_scenario_and_key(workdir, edit, key, words):
    data = yaml.safe_load((ROOT / "config" / "scenarios" / "example1.yaml").read_text())
    data.update(edit)
    path = workdir / "scenarios" / f"finding_{key.replace('.', '_')}.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    assert info.value.key == key and words in str(info.value) and str(path) in str(info.value)


def test_a_missing_path_preset_names_the_scenario_and_key(workdir):
    data = yaml.safe_load((ROOT / "config" / "scenarios" / "five_axis_s1.yaml").read_text())
    data["process"]["path"] = "no_such_path"
    path = workdir / "scenarios" / "missing_path.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    assert info.value.key == "process.path" and str(path) in str(info.value)
    assert "no_such_path.yaml" in str(info.value)
