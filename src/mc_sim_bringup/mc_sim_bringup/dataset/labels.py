"""Ground truth of a data set: the record of a run, its labels row, the breakage onset, the label files."""

from __future__ import annotations

import csv
import hashlib
import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from mc_sim_bringup.dataset.config import DatasetConfig
from mc_sim_bringup.dataset.draws import RunSpec


#: Format of the generator's draws, seeds and split rule, recorded in ``labels.json`` beside
#: the mc-sim version. Bump it whenever the same (seed, n, config, base, sensors) would give
#: other runs or splits than before (a change in draws.py, the seeds or :func:`split_of`).
GENERATOR_FORMAT = 2

SPLITS = ("train", "test")
#: step of the split sequence: the golden ratio's fractional part (a low-discrepancy Weyl sequence)
_SPLIT_STEP = (math.sqrt(5.0) - 1.0) / 2.0


# Signals handed to a detector / kept per run (sampled at sample_rate). Currents are the
# measured (sensor-model) values; the rest is what the control knows exactly (encoder,
# linear scale, NC set points), plus the ground-truth spindle load for bookkeeping.
RECORD_SIGNALS = ("spindle.I_A", "feed_x.I_MF", "spindle.phi_SH", "spindle.omega_SH", "feed_x.x_T",
                  "nc.omega_M_set", "nc.v_set", "nc.x_set")


TRUTH_SIGNALS = ("process.M", "process.Fx")


@dataclass
class RunRecord:
    """One simulated run: conditions + ground truth, and the 1 kHz signals a control sees
    (``t`` and ``signals`` None for a run taken over from its completion marker, not
    recomputed: :mod:`.campaign`)."""

    spec: RunSpec
    t: np.ndarray | None
    signals: dict[str, np.ndarray] | None = field(repr=False)
    bag: str | None = None

    def labels(self) -> dict:
        """Flat label row (csv / json)."""
        return labels_row(self.spec, self.bag)


def labels_row(spec: RunSpec, bag: str | None = None) -> dict:
    d = asdict(spec)
    d["runout_um"] = list(spec.runout_um)
    d["tooth_freq_hz"] = round(spec.tooth_freq, 4)
    d["bag"] = bag
    return d


def split_offset(seed: int) -> float:
    """Start ``u_s`` in [0, 1) of the split sequence of master seed ``seed``, from
    ``SeedSequence([seed, 0, 2])`` (the runs draw from ``[seed, i]``, their noise from
    ``[seed, i, 1]``)."""
    a, b = np.random.SeedSequence([int(seed), 0, 2]).generate_state(2, np.uint32)
    return ((int(a) << 21) ^ (int(b) >> 11)) / 2.0**53  # 53 random bits


def split_of(seed: int, index: int, test_fraction: float) -> str:
    """``"test"`` if ``frac(u_s + index * 0.618...) < test_fraction``, else ``"train"``: a
    function of the master seed, the run index and the fraction only (not of n or the
    draws). The golden-ratio steps spread the test runs evenly: among the first k runs, and
    among the first k even or odd (healthy or broken) runs alike, the test count stays
    within about 3 of ``k * test_fraction`` (at most 3.0, per parity 3.6, for k <= 2000,
    seeds 0-49, fractions 0.1-0.5)."""
    if not 0.0 <= test_fraction <= 1.0:
        raise ValueError(f"test_fraction = {test_fraction!r}: expected a value in [0, 1]")
    u = math.fmod(split_offset(seed) + int(index) * _SPLIT_STEP, 1.0)
    return "test" if u < test_fraction else "train"


def onset_time(spec: RunSpec, t: np.ndarray, phi: np.ndarray, y_A0: float, y_W: float) -> float | None:
    """Start of the first pass the broken tooth misses completely: the first time at or
    after ``t_break`` at which the tooth enters its engagement arc (``y = y_W``). A tooth
    that breaks inside the arc loses the rest of that pass too (a partial pass, which a
    detector may already catch); ``t`` and ``phi`` are the sampled spindle angle."""
    if not spec.broken:
        return None
    r = spec.radii_m[spec.tooth - 1]
    c_lo = max(-1.0, min(1.0, (y_A0 - y_W) / r))  # cos(phi_i) at y = y_W (entry)
    a_in = 2 * math.pi - math.acos(c_lo)
    ph = np.asarray(phi) + (spec.tooth - 1) * 2 * math.pi / spec.z - a_in
    turns = np.floor(ph / (2 * math.pi))  # increments by 1 when the tooth crosses the entry angle
    k0 = int(np.searchsorted(t, spec.t_break - 1e-12))
    if k0 >= len(t):
        return None
    idx = np.flatnonzero(turns[k0:] > turns[k0])
    if not idx.size:
        return None
    k = k0 + idx[0]
    # interpolate the crossing inside the sample interval
    p0, p1 = ph[k - 1] - turns[k] * 2 * math.pi, ph[k] - turns[k] * 2 * math.pi
    frac = 0.0 if p1 == p0 else min(1.0, max(0.0, -p0 / (p1 - p0)))
    return float(t[k - 1] + frac * (t[k] - t[k - 1]))


LABEL_COLUMNS = ("index", "split", "broken", "tooth", "t_break", "t_onset", "z", "radius_mm", "material", "rpm",
                 "rpm_after", "fz_mm", "fz_after_mm", "a_p_mm", "v_mm_s", "tooth_freq_hz", "runout_um", "x_A0_mm",
                 "y_A0_mm", "change", "t_change", "change_factor", "exit", "t_exit", "noise_scale", "long",
                 "t_spindle", "t_feed", "t_at_speed", "feed_in_runup", "t_first_contact", "t_stationary",
                 "t_cut_end", "duration", "seed", "sensor_seed", "bag")


def file_sha256(path: str | Path) -> str:
    """Hex SHA-256 of a file's bytes."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def sensor_record(sensors: Mapping | None) -> dict | None:
    """The sensor profile as recorded: file, profile name and the parameters per channel."""
    if sensors is None:
        return None
    return {"file": getattr(sensors, "file", None), "profile": getattr(sensors, "profile", None),
            "channels": {ch: asdict(p) for ch, p in sorted(sensors.items())}}


def write_labels(records: Sequence[RunRecord], root: Path, cfg: DatasetConfig, seed: int, base: Path,
                 sensors: Mapping | None = None, gen=None) -> None:
    """``labels.csv`` (one row per run, with its split) and ``labels.json`` (rows and the
    provenance: generator version and format, master seed, the resolved config, the base
    scenario with the SHA-256 of it and of the machine and material copies, the sensor
    profile, the split rule's test fraction and counts). ``gen``: the machine kind's
    data-set generator (:mod:`.kinds`, default the MC5's): its label rows and columns, and
    ``machine`` in ``labels.json``."""
    from mc_sim_core import __version__

    if gen is None:
        from mc_sim_bringup.dataset.kinds import MC5 as gen
    rows = [{**gen.labels_row(r.spec, r.bag), "split": split_of(seed, r.spec.index, cfg.test_fraction)}
            for r in records]
    root.mkdir(parents=True, exist_ok=True)
    with open(root / "labels.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=gen.label_columns)
        w.writeheader()
        for row in rows:
            w.writerow({k: (";".join(f"{x:g}" for x in row[k]) if isinstance(row[k], (list, tuple)) else
                            "" if row[k] is None else row[k]) for k in gen.label_columns})
    files = sorted(p for p in [*(root / "machines").glob("*.yaml"), root / "materials.yaml"] if p.is_file())
    doc = {"generator": "mc_sim_bringup.dataset", "machine": gen.machine, "detector": gen.default_detector,
           "generator_version": __version__,
           "generator_format": GENERATOR_FORMAT, "seed": int(seed), "n": len(rows), "base": str(base),
           "base_sha256": file_sha256(base),
           "files_sha256": {p.relative_to(root).as_posix(): file_sha256(p) for p in files},
           "sensors": sensor_record(sensors), "config": asdict(cfg),
           "split": {"test_fraction": cfg.test_fraction,
                     **{k: sum(r["split"] == k for r in rows) for k in SPLITS}},
           "runs": rows}
    (root / "labels.json").write_text(json.dumps(doc, indent=1))
