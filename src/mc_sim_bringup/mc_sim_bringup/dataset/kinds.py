"""Data-set generators per machine kind: what ``mc-sim dataset --machine KIND`` draws,
writes and simulates.

A machine kind of the registry (:mod:`mc_sim_core.machines`) that has a data set names a
:class:`DatasetKind` in its hook ``dataset``; the shared machinery (campaign bookkeeping
and resume, the process pool and Dask, labels and splits, :mod:`.running`) asks that
object for everything kind-specific, never compares the kind with a name. ``mc5`` (the
milling runs of this package) and ``lathe`` (:mod:`.lathe`, insert fractures) have one.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping


@dataclass(frozen=True)
class DatasetKind:
    """The data-set generator of one machine kind.

    Attributes:
        machine: the machine kind (registry name), recorded in ``labels.json``.
        description: one phrase for ``mc-sim dataset --help``.
        spec_class: the frozen dataclass of one run's conditions and ground truth (a label row).
        config_class: the generator's settings (``param()`` fields; ``test_fraction``,
            ``check(source, prefix)``).
        config_section: its section of a ``--config`` YAML file.
        simulated: spec fields filled in by the simulation (the rest is drawn).
        label_columns: the columns of ``labels.csv``, in order.
        default_profile: the sensor profile of ``config/sensors.yaml`` used by default.
        default_detector: the detector ``mc-sim score`` uses on its sets without ``--detector``.
        campaign_extra: added to ``campaign.json`` (a kind's sets never resume another's).
        default_base: ``() -> Path``, the base scenario.
        base_files: ``(base) -> {key: Path}``: the files the runs are made from (hashed).
        draw_runs: ``(cfg, n, seed, base) -> [spec]``: run ``i`` from ``SeedSequence([seed, i])``.
        prepare_dir: ``(root, base) -> Path``: the scenarios folder, with copies of the
            machine files beside it.
        write_scenario: ``(spec, base, cfg, scen_dir, bag, compression) -> Path``.
        simulate: ``(spec, scenario, cfg, sensors, *, bag, bag_dir, hashes) -> RunRecord``.
        labels_row: ``(spec, bag) -> dict``: the label row (JSON-able).
        warm_up: ``(job) -> None``: load what a run needs before pool workers are forked.
    """

    machine: str
    description: str
    spec_class: type
    config_class: type
    config_section: str
    simulated: tuple[str, ...]
    label_columns: tuple[str, ...]
    default_profile: str
    default_detector: str
    default_base: Callable[[], Path]
    base_files: Callable[[Path], dict]
    draw_runs: Callable[..., list]
    prepare_dir: Callable[[Path, Path], Path]
    write_scenario: Callable[..., Path]
    simulate: Callable[..., Any]
    labels_row: Callable[..., dict]
    warm_up: Callable[[Any], None]
    campaign_extra: Mapping[str, Any] = field(default_factory=dict)

    def load_config(self, path: str | Path | None = None) -> Any:
        """The generator settings: defaults, or section :attr:`config_section` of a YAML
        file (ConfigError naming file, key and range)."""
        from mc_sim_core.errors import ConfigError
        from mc_sim_core.params import from_mapping

        if path is None:
            return self.config_class()
        from mc_sim_core.yamlio import load_yaml, require_mapping

        data = require_mapping(load_yaml(path), str(path), "")
        if self.config_section not in data:
            raise ConfigError(str(path), self.config_section, f"missing section with the settings of the "
                              f"{self.machine} data-set generator (sections here: {', '.join(map(str, data)) or 'none'})")
        return from_mapping(self.config_class, data[self.config_section], str(path), self.config_section)


def kinds_with_datasets() -> list[str]:
    """The registered machine kinds that have a data-set generator."""
    from mc_sim_core.machines import MACHINES

    return [name for name, kind in MACHINES.items() if "dataset" in kind.hooks]


def dataset_kind(machine: str, source: str = "--machine", key: str = "") -> DatasetKind:
    """The data-set generator of machine kind ``machine`` (ConfigError naming ``source``
    when the kind is unknown or has none)."""
    from mc_sim_core.errors import ConfigError
    from mc_sim_core.machines import machine_kind

    kind = machine_kind(machine, source, key)
    if "dataset" not in kind.hooks:
        raise ConfigError(source, key, f"machine kind {machine!r} has no data-set generator; kinds with one: "
                          f"{', '.join(kinds_with_datasets())}")
    return kind.hook("dataset")


def _mc5_warm_up(job: Any) -> None:
    from mc_sim_bringup.dataset.running import warm_up

    warm_up(job)


def _mc5() -> DatasetKind:
    from mc_sim_bringup.dataset import labels, scenarios
    from mc_sim_bringup.dataset.config import DatasetConfig, default_base
    from mc_sim_bringup.dataset.draws import SIMULATED, RunSpec, draw_runs
    from mc_sim_bringup.dataset.running import simulate

    return DatasetKind(
        machine="mc5", description="randomized MAHO MC5 milling runs, half with a tool breakage",
        spec_class=RunSpec, config_class=DatasetConfig, config_section="dataset", simulated=SIMULATED,
        label_columns=labels.LABEL_COLUMNS, default_profile="default", default_detector="tooth_breakage",
        default_base=default_base, base_files=scenarios.base_files, draw_runs=draw_runs,
        prepare_dir=scenarios.prepare_dir, write_scenario=scenarios.write_scenario, simulate=simulate,
        labels_row=labels.labels_row, warm_up=_mc5_warm_up)


#: the MC5 milling generator (the registry's ``mc5`` hook ``dataset``)
MC5 = _mc5()
