"""Per-axis model table and YAML loader of the five-axis machine's drives (spec C.5, C.6, C.9).

The machine file (``config/machines/five_axis.yaml``) holds, under ``axes``, one mapping
per axis ``x, y, z, b, c`` (all required). Each has a ``model`` key naming an entry of :data:`MODELS`; its other keys
are that model's parameter fields, all required, validated with unit and range by
:func:`mc_sim_core.params.from_mapping`. :func:`load_five_axis_axes` returns the validated
parameters per axis; :func:`axis_model` gives the wrapper class for one axis's parameters,
so a node can host any axis by this table (every wrapper has the interface of
:class:`mc_sim_drives.servo.AxisModel`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, NamedTuple

from mc_sim_core.errors import ConfigError
from mc_sim_core.params import from_mapping
from mc_sim_core.yamlio import load_yaml, require_mapping
from mc_sim_drives import ballscrew_axis, direct_drive_axis, twin_drive_axis


class AxisModelEntry(NamedTuple):
    """One entry of the model table: parameter class, wrapper class and model module."""

    params: type
    model: type
    module: Any


#: Axis models by the name used as ``model:`` in the YAML.
MODELS: dict[str, AxisModelEntry] = {
    ballscrew_axis.MODEL_NAME: AxisModelEntry(ballscrew_axis.BallscrewAxisParams, ballscrew_axis.BallscrewAxis,
                                              ballscrew_axis),
    twin_drive_axis.MODEL_NAME: AxisModelEntry(twin_drive_axis.TwinDriveAxisParams, twin_drive_axis.TwinDriveAxis,
                                               twin_drive_axis),
    direct_drive_axis.MODEL_NAME: AxisModelEntry(direct_drive_axis.DirectDriveAxisParams,
                                                 direct_drive_axis.DirectDriveAxis, direct_drive_axis),
}

#: The axes of the table-tilting B/C machine (spec C.1), in kinematic order.
AXIS_NAMES: tuple[str, ...] = ("x", "y", "z", "b", "c")


def entry_of(params: Any) -> AxisModelEntry:
    """The model-table entry of a parameter object."""
    for entry in MODELS.values():
        if type(params) is entry.params:
            return entry
    raise TypeError(f"not a five-axis axis parameter object: {type(params).__name__}")


def axis_model(params: Any) -> type:
    """The wrapper class (``BallscrewAxis``, ``TwinDriveAxis`` or ``DirectDriveAxis``) for ``params``."""
    return entry_of(params).model


def static_deflections(axes: dict[str, Any]) -> dict[str, float]:
    """Each axis's static deflection at the start equilibrium (m or rad; Z's gravity sag,
    0 elsewhere with the C.9 values), which a machine referenced at rest has in its zero:
    the evaluation subtracts it from the actual positions (spec C.7, revised)."""
    return {a: float(entry_of(p).module.static_deflection(p)) for a, p in axes.items()}


def parse_five_axis_axes(data: Any, source: str, prefix: str = "axes") -> dict[str, Any]:
    """Validated parameters per axis from an already parsed ``axes`` mapping (see
    :func:`load_five_axis_axes`); messages name ``<prefix>.<axis>.<key>``."""
    data = require_mapping(data, source, prefix)
    pre = f"{prefix}." if prefix else ""
    for name in data:
        if name not in AXIS_NAMES:
            raise ConfigError(source, f"{pre}{name}", f"unknown axis; allowed axes: {', '.join(AXIS_NAMES)}")
    out: dict[str, Any] = {}
    for name in AXIS_NAMES:
        if name not in data:
            raise ConfigError(source, f"{pre}{name}", f"missing axis (every axis of {', '.join(AXIS_NAMES)} is required)")
        section = dict(require_mapping(data[name], source, f"{pre}{name}"))
        model = section.pop("model", None)
        if model is None:
            raise ConfigError(source, f"{pre}{name}.model", f"missing required key (one of: {', '.join(MODELS)})")
        if not isinstance(model, str) or model not in MODELS:
            raise ConfigError(source, f"{pre}{name}.model", f"unknown axis model {model!r}; allowed: "
                              f"{', '.join(MODELS)}")
        out[name] = from_mapping(MODELS[model].params, section, source, f"{pre}{name}")
    return out


def load_five_axis_axes(path: str | Path) -> dict[str, Any]:
    """Read the machine file's ``axes``: ``{axis_name: params}`` for x, y, z, b, c.

    Raises:
        ConfigError: naming the file, the key and the allowed range or values, for a
            missing or malformed file, an unknown or missing axis, an unknown model, an
            unknown or missing key, or a value out of range.
    """
    data = require_mapping(load_yaml(path), str(path), "")
    if "axes" not in data:
        raise ConfigError(str(path), "axes", "missing required key (one mapping per axis x, y, z, b, c)")
    return parse_five_axis_axes(data["axes"], str(path))
