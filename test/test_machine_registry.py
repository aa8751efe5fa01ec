"""The machine registry (``mc_sim_core.machines``): one entry per machine kind, asked by
every module instead of comparing the kind with a string."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

import mc_sim_bringup
import mc_sim_core
import mc_sim_diag
import mc_sim_drives
import mc_sim_process
from mc_sim_core.errors import ConfigError
from mc_sim_core.machines import HOOKS, MACHINES, MachineKind, machine_kind, register, unregister

#: a comparison of something with a machine kind or process model written as a string
KIND_LITERAL = re.compile(r"""(==|!=)\s*["'](mc5|lathe|turning|milling)["']|["'](mc5|lathe|turning|milling)["']\s*(==|!=)"""
                          r"""|\bin\s*[(\[{]\s*["'](mc5|lathe|turning|milling)["']""")


def test_no_module_compares_the_machine_kind_with_a_string():
    """Outside the registry, no installed module branches on ``kind == "lathe"`` and the
    like: adding a machine is a registry entry, not an edit of every module."""
    hits = []
    for pkg in (mc_sim_core, mc_sim_drives, mc_sim_process, mc_sim_diag, mc_sim_bringup):
        for path in sorted(Path(pkg.__file__).parent.rglob("*.py")):
            if path.name == "machines.py" and path.parent.name == "mc_sim_core":
                continue
            for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
                if KIND_LITERAL.search(line.split("#", 1)[0]):
                    hits.append(f"{path.parent.name}/{path.name}:{n}: {line.strip()}")
    assert hits == []


def test_the_literal_check_finds_a_comparison():
    assert KIND_LITERAL.search('if scn.kind == "lathe":')
    assert KIND_LITERAL.search("elif 'milling' != model")
    assert KIND_LITERAL.search('if kind in ("mc5", "lathe"):')
    assert not KIND_LITERAL.search('kind = "mc5"')


@pytest.mark.parametrize("name", sorted(MACHINES))
def test_every_hook_of_every_registered_machine_resolves(name):
    kind = MACHINES[name]
    for hook in HOOKS:
        assert kind.hook(hook) is not None, (name, hook)
    assert kind.hook("topics") and all(tp.name for tp in kind.hook("topics"))


def test_register_refuses_an_incomplete_entry_and_lookups_name_the_source():
    with pytest.raises(ValueError, match="hooks missing: topics"):
        register(MachineKind(name="half", description="", file_key="x", process_model="p", spindle_model="s",
                             namespace="half", truth_teeth=False, figure_signals=(),
                             hooks={h: "mc_sim_core.topics:TOPICS" for h in HOOKS if h != "topics"}))
    assert "half" not in MACHINES
    with pytest.raises(ConfigError) as exc:
        machine_kind("gantry", "scenario.yaml", "machine")
    assert "scenario.yaml" in str(exc.value) and "unknown machine kind 'gantry'" in str(exc.value)
    assert "mc5, lathe, five_axis" in str(exc.value)


def test_a_registered_kind_is_known_to_the_topic_registry():
    """A plugin's topics are accepted wherever the nodes check topic names (sim_clock's
    participants, the recorder's topics)."""
    from mc_sim_core.ros import known_topics
    from mc_sim_core.topics import Field, Topic

    axis = Topic("feed/q/joint_states", "sensor_msgs/msg/JointState", "", ("q",),
                 (Field("position[0]", "feed_q.phi", "rad", "rotary axis angle"),))
    import sys
    import types

    mod = types.ModuleType("_plugin_topics")
    mod.TOPICS = (axis,)
    sys.modules["_plugin_topics"] = mod
    base = MACHINES["mc5"]
    try:
        register(MachineKind(name="plugin", description="test", file_key="plugin_axis", process_model="none",
                             spindle_model="none", namespace="plugin", truth_teeth=False, figure_signals=(),
                             hooks={**base.hooks, "topics": "_plugin_topics:TOPICS"}))
        assert known_topics()["feed/q/joint_states"] == "sensor_msgs/msg/JointState"
        assert "nc/cut" in known_topics() and "feed/x/current" in known_topics()
    finally:
        unregister("plugin")
        del sys.modules["_plugin_topics"]
    assert "feed/q/joint_states" not in known_topics()
