"""The machine registry: one :class:`MachineKind` entry per kind of machine tool.

An entry says what a machine kind brings: the key that marks its machine file, its
process and spindle models, its default namespace, its per-tick topics and measured
channels, and hooks (``"module:attribute"``, imported on first use, so this module imports
nothing heavy and the modules it names may import it) for loading its machine file and
scenario, building its node graph's parameters, its engines, summary rows, figures and
metadata. Code outside the entries asks the registry instead of comparing the kind with
a string. ``mc5`` (paper A), ``lathe`` (paper B) and ``five_axis`` (paper C) are registered
here; a plugin calls
:func:`register` with its own entry.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from typing import Any, Mapping

from mc_sim_core.errors import ConfigError

#: hooks every entry names (see :class:`MachineKind`)
HOOKS = ("topics", "load_machine", "load_scenario", "graph_parameters", "engine", "process_metadata",
         "summary_rows", "measured", "max_motor_speed", "motor_per_spindle", "describe", "figures")


@dataclass(frozen=True)
class MachineKind:
    """A machine kind and what it brings.

    Hooks (``"module:attribute"``):

    - ``topics``: tuple of :class:`mc_sim_core.topics.Topic`, the per-tick topics;
    - ``load_machine(data, source, path) -> Machine``: the validated machine file;
    - ``load_scenario(path, data, machine, process, name, namespace, duration, dt, bag,
      storage) -> Scenario``: the kind-specific part of a scenario file;
    - ``graph_parameters(scn, common, *, bag, timeout, real_time_factor, autostart,
      diagnosis) -> {node: {parameter: value}}``: the node graph;
    - ``engine(scn, name) -> (engine, label)``: the engine ``direct`` or ``lockstep``;
    - ``process_metadata(scn) -> str``: the process description stored in a bag;
    - ``summary_rows(res) -> list[str]``: the run summary's table;
    - ``measured``: the signal names that carry the current-sensor model;
    - ``max_motor_speed(spindle params) -> (rad/s, reason)``: the no-load top motor speed;
    - ``motor_per_spindle(spindle params) -> float``: motor speed / spindle speed;
    - ``describe(scn) -> str``: one phrase for ``mc-sim check``;
    - ``figures(data, window, zoom) -> {key: Figure}``, with ``figure_signals`` required;
    - optional, ``dataset``: a :class:`mc_sim_bringup.dataset.kinds.DatasetKind`, the
      kind's generator of ``mc-sim dataset --machine`` (a kind without one has no data set);
    - optional, ``score(root, doc, rows, cls, params, detector, dest, *, figs, split, quiet)
      -> report``: the kind's own scoring of ``mc-sim score`` (without it: the milling /
      turning scoring of :mod:`mc_sim_diag.scoring`).
    """

    name: str  #: the kind: ``Machine.kind``, the bag's ``mc_sim.kind``
    description: str
    file_key: str  #: the machine-file key that marks this kind
    process_model: str  #: the cutting_process node's ``model`` and the scenario's ``process.model``
    spindle_model: str  #: the spindle_drive node's ``model``
    namespace: str  #: default ROS namespace of its topics
    truth_teeth: bool  #: records per-tooth ground truth (``process/teeth``)
    figure_signals: tuple[str, ...]  #: signals ``mc-sim plot`` needs
    hooks: Mapping[str, str] = field(default_factory=dict)
    #: nodes of its graph beyond the shared ones (``mc_sim_bringup.graph.NODES``):
    #: node name -> ``"module:Class"``
    nodes: Mapping[str, str] = field(default_factory=dict)
    #: top-level scenario keys its ``load_scenario`` reads besides the common ones
    scenario_keys: tuple[str, ...] = ()

    def hook(self, name: str) -> Any:
        """The object a hook names (imported on first use)."""
        if name not in self.hooks:
            raise KeyError(f"machine kind {self.name!r} has no hook {name!r}")
        return named(self.hooks[name])


def named(spec: str) -> Any:
    """The object ``"module:attr"`` names, importing the module (ImportError or
    AttributeError if there is none): hooks, plugin kinds, node classes."""
    module, _, attr = spec.partition(":")
    return getattr(importlib.import_module(module), attr)


MACHINES: dict[str, MachineKind] = {}
#: the kind of a bag or machine file that does not say (everything before the lathe was an MC5)
DEFAULT_KIND = "mc5"


def register(kind: MachineKind) -> MachineKind:
    """Add (or replace) a machine kind; every hook of :data:`HOOKS` must be named."""
    missing = [h for h in HOOKS if h not in kind.hooks]
    if missing:
        raise ValueError(f"machine kind {kind.name!r}: hooks missing: {', '.join(missing)}")
    MACHINES[kind.name] = kind
    return kind


def unregister(name: str) -> None:
    """Remove a machine kind (tests that register their own)."""
    MACHINES.pop(name, None)


def machine_kind(name: str, source: str = "(machine registry)", key: str = "kind") -> MachineKind:
    """The registered kind ``name``; ConfigError naming ``source`` and ``key`` if unknown."""
    try:
        return MACHINES[name]
    except KeyError:
        raise ConfigError(source, key, f"unknown machine kind {name!r}; registered: "
                          f"{', '.join(MACHINES)}") from None


def kind_of_machine_file(data: Mapping[str, Any], source: str) -> MachineKind:
    """The kind whose ``file_key`` the machine file has (the first registered one)."""
    for kind in MACHINES.values():
        if kind.file_key in data:
            return kind
    raise ConfigError(source, "(top level)", "not a machine file: expected one of the keys "
                      + ", ".join(f"{k.file_key} ({k.name})" for k in MACHINES.values()))


def machine_of_process_model(model: str) -> MachineKind | None:
    """The kind whose process model is ``model`` (None if none)."""
    return next((k for k in MACHINES.values() if k.process_model == model), None)


register(MachineKind(
    name="mc5", description="MAHO MC5 machining center milling (paper A)", file_key="main_drive",
    process_model="milling", spindle_model="dc_flux_weakening", namespace="mc5", truth_teeth=True,
    figure_signals=("spindle.omega_SH", "feed_x.v_T", "process.M", "process.Fx", "spindle.I_A", "feed_x.I_MF"),
    hooks={
        "topics": "mc_sim_core.topics:TOPICS",
        "load_machine": "mc_sim_bringup.machines.mc5:load_mc5_machine",
        "load_scenario": "mc_sim_bringup.machines.mc5:load_milling_scenario",
        "graph_parameters": "mc_sim_bringup.machines.mc5:mc5_parameters",
        "engine": "mc_sim_bringup.machines.mc5:mc5_engine",
        "process_metadata": "mc_sim_bringup.engines.mc5_direct:milling_metadata",
        "summary_rows": "mc_sim_bringup.summary:mc5_rows",
        "measured": "mc_sim_drives.measurement:CHANNELS",
        "max_motor_speed": "mc_sim_drives.dc_spindle_drive:max_speed_no_load",
        "motor_per_spindle": "mc_sim_drives.dc_spindle_drive:motor_per_spindle",
        "describe": "mc_sim_bringup.machines.mc5:describe_milling",
        "figures": "mc_sim_diag.plots:build_figures",
        "dataset": "mc_sim_bringup.dataset.kinds:MC5",
    }))

register(MachineKind(
    name="lathe", description="CNC lathe spindle drive turning (paper B)", file_key="spindle_drive",
    process_model="turning", spindle_model="pwm_dc", namespace="lathe", truth_teeth=False,
    figure_signals=("spindle.omega_S", "spindle.I_S", "process.T_C", "process.F_t", "nc.d", "nc.f"),
    hooks={
        "topics": "mc_sim_core.topics:LATHE_TOPICS",
        "load_machine": "mc_sim_bringup.machines.lathe:load_lathe_machine",
        "load_scenario": "mc_sim_bringup.machines.lathe:load_turning_scenario",
        "graph_parameters": "mc_sim_bringup.machines.lathe:lathe_parameters",
        "engine": "mc_sim_bringup.engines.lathe:lathe_engine",
        "process_metadata": "mc_sim_bringup.engines.lathe:turning_metadata",
        "summary_rows": "mc_sim_bringup.summary:lathe_rows",
        "measured": "mc_sim_bringup.engines.lathe:MEASURED",
        "max_motor_speed": "mc_sim_drives.pwm_dc_spindle_drive:max_speed_no_load",
        "motor_per_spindle": "mc_sim_drives.pwm_dc_spindle_drive:motor_per_spindle",
        "describe": "mc_sim_bringup.machines.lathe:describe_turning",
        "figures": "mc_sim_diag.plots:build_lathe_figures",
        "dataset": "mc_sim_bringup.dataset.lathe:LATHE",
    }))

register(MachineKind(
    name="five_axis", description="table-tilting B/C five-axis machining center, cone-frustum test (paper C)",
    file_key="axes", process_model="cone_frustum", spindle_model="none", namespace="five_axis", truth_teeth=False,
    figure_signals=tuple(f"feed_{a}.{s}" for a in ("x", "y", "z", "b", "c") for s in ("position", "following_error")),
    hooks={
        "topics": "mc_sim_core.topics:FIVE_AXIS_TOPICS",
        "load_machine": "mc_sim_bringup.machines.five_axis:load_five_axis_machine",
        "load_scenario": "mc_sim_bringup.machines.five_axis:load_five_axis_scenario",
        "graph_parameters": "mc_sim_bringup.machines.five_axis:five_axis_parameters",
        "engine": "mc_sim_bringup.engines.five_axis:five_axis_engine",
        "process_metadata": "mc_sim_bringup.machines.five_axis:path_metadata",
        "summary_rows": "mc_sim_bringup.machines.five_axis:five_axis_rows",
        "measured": "mc_sim_bringup.machines.five_axis:MEASURED",
        "max_motor_speed": "mc_sim_bringup.machines.five_axis:no_spindle_speed",
        "motor_per_spindle": "mc_sim_bringup.machines.five_axis:no_spindle_ratio",
        "describe": "mc_sim_bringup.machines.five_axis:describe_five_axis",
        "figures": "mc_sim_diag.five_axis_plots:build_five_axis_figures",
        "dataset": "mc_sim_bringup.dataset.fiveaxis:FIVE_AXIS",
        "score": "mc_sim_diag.axis_scoring:score_dataset",
    },
    scenario_keys=("axes",)))


#: environment variable naming plugin machine kinds to register in every process:
#: comma-separated ``module:ATTR`` (a MachineKind to register) or ``module`` (registers
#: itself on import); every node process (:func:`mc_sim_core.ros.spin_node`) and the
#: ``mc-sim`` command load them at start-up, and the supervisor's node processes inherit it
PLUGINS_ENV = "MC_SIM_PLUGINS"
#: entry-point group of installed plugin machine kinds (each names a MachineKind)
ENTRY_POINTS = "mc_sim.machines"


def load_plugins(spec: str | None = None) -> list[str]:
    """Register the plugin kinds of the ``mc_sim.machines`` entry points and of ``spec``
    (default: ``$MC_SIM_PLUGINS``); returns their names. A plugin that cannot be loaded
    raises a ConfigError naming it."""
    import os
    from importlib.metadata import entry_points

    names: list[str] = []
    for ep in entry_points(group=ENTRY_POINTS):
        names.append(_register_plugin(ep.value, f"entry point {ep.name!r} ({ENTRY_POINTS})"))
    for item in (spec if spec is not None else os.environ.get(PLUGINS_ENV, "")).split(","):
        if item.strip():
            names.append(_register_plugin(item.strip(), f"${PLUGINS_ENV}"))
    return names


def _register_plugin(item: str, source: str) -> str:
    try:
        if ":" not in item:
            importlib.import_module(item)
            return item
        kind = named(item)
    except (ImportError, AttributeError) as exc:
        raise ConfigError(source, item, f"cannot load the plugin machine kind: {exc}") from None
    if not isinstance(kind, MachineKind):
        raise ConfigError(source, item, f"expected a MachineKind, got {type(kind).__name__}")
    register(kind)
    return kind.name

