"""Drawing the runs of a data set: conditions and ground-truth times of run i of seed s."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mc_sim_core.errors import ConfigError
from mc_sim_bringup.dataset.config import DatasetConfig, default_base


CHANGE_KINDS = ("none", "speed", "feed")


@dataclass(frozen=True)
class RunSpec:
    """Conditions and ground truth of one run (times in s; units in the field names).

    ``tooth`` uses the spec A.3.1 numbering (1-based; successor of tooth i is i-1);
    ``t_break`` / ``tooth`` are None for a healthy run. ``t_onset`` (start of the first pass
    the broken tooth misses completely, :func:`onset_time`), the cut times (first contact,
    end of the cut, from the simulated spindle load), ``t_at_speed`` (first time the
    spindle is within 2 % of its first set point) and ``feed_in_runup`` (first contact
    before that) are filled in from the simulation. ``long`` marks a long healthy pass.
    """

    index: int
    seed: int
    sensor_seed: int
    z: int
    radius_mm: float
    runout_um: tuple
    material: str
    x_A0_mm: float
    y_A0_mm: float
    rpm: float
    fz_mm: float
    a_p_mm: float
    v_mm_s: float
    change: str
    t_change: float | None
    change_factor: float | None
    rpm_after: float
    fz_after_mm: float
    exit: bool
    t_exit: float | None
    noise_scale: float
    broken: bool
    tooth: int | None
    t_break: float | None
    t_spindle: float
    t_feed: float
    t_stationary: float
    duration: float
    long: bool = False
    t_onset: float | None = None
    t_first_contact: float | None = None
    t_cut_end: float | None = None
    t_at_speed: float | None = None
    feed_in_runup: bool | None = None

    @property
    def radii_m(self) -> tuple:
        """Per-tooth radii in m (nominal + run-out)."""
        return tuple(round(self.radius_mm * 1e-3 + r * 1e-6, 9) for r in self.runout_um)

    @property
    def tooth_freq(self) -> float:
        """Highest tooth-passing frequency of the run, Hz."""
        return max(self.rpm, self.rpm_after) * self.z / 60.0


#: RunSpec fields filled in by the simulation (the rest is drawn from seed and index)
SIMULATED = ("t_onset", "t_first_contact", "t_cut_end", "t_at_speed", "feed_in_runup")

#: the materials a data set cuts (names in materials.yaml): ``c45`` with ``c45_share``, else ``st50``
MATERIALS = ("st50", "c45")


def base_info(base: Path) -> dict:
    """What the draws need of the base scenario: feed gain, workpiece and cutter-axis
    geometry (m), gear ratio and the Kienzle constants of :data:`MATERIALS`."""
    from mc_sim_bringup.machines.mc5 import load_material
    from mc_sim_bringup.scenario import load_scenario

    scn = load_scenario(base)
    m = scn.machine
    p = scn.process
    mats = {name: load_material(name, Path(base).parent, str(base), "process.material")[1] for name in MATERIALS}
    return {"K_v": m.feed_x.K_v, "x_A0": p.x_A0, "y_A0": p.y_A0, "y_W": p.y_W, "materials": mats,
            "ratio": m.spindle.i_B * m.spindle.i_G, "source": str(base)}


def _mean_power_kw(z: int, r: float, a_p_mm: float, fz_mm: float, rpm: float, info: dict, mat) -> float:
    """Mean cutting power (spec A.9 check 3 formula, generalised to the engagement arc)."""
    e = mat.one_minus_m_c
    y0, yw = info["y_A0"], info["y_W"]
    # engagement: psi = phi - pi in (0, pi) with y = y_A0 + r cos(psi) ... in [0, y_W]
    c_lo = max(-1.0, min(1.0, (y0 - yw) / r))
    c_hi = max(-1.0, min(1.0, y0 / r))
    psi = np.linspace(math.acos(c_hi), math.acos(c_lo), 400)
    integral = float(np.trapezoid(np.sin(psi) ** e, psi))
    M = z * r * a_p_mm * mat.k_c11 * fz_mm**e / (2 * math.pi) * integral
    return M * rpm * 2 * math.pi / 60 / 1e3


def run_rng(seed: int, index: int) -> np.random.Generator:
    """The random generator of run ``index`` of a set with seed ``seed``."""
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence([int(seed), int(index)])))


def sensor_seed(seed: int, index: int) -> int:
    """Base noise seed of run ``index`` (channel c uses this + c)."""
    return int(np.random.SeedSequence([int(seed), int(index), 1]).generate_state(1)[0])


def check_geometry(cfg: DatasetConfig, info: dict) -> None:
    """Refuse radii for which the cutter does not cover the workpiece width (the entry and
    engagement rules of the draws assume it does)."""
    need = max(info["y_A0"], info["y_W"] - info["y_A0"])
    if not cfg.radius_min_mm * 1e-3 > need:
        raise ConfigError("dataset config", "dataset.radius_min_mm",
                          f"{cfg.radius_min_mm:g} mm must exceed {need * 1e3:g} mm, the distance from the cutter "
                          f"axis (y_A0) to the far workpiece edge of the base scenario {info.get('source', '')}")


def draw_run(cfg: DatasetConfig, seed: int, index: int, info: dict) -> RunSpec:
    """Draw the conditions of run ``index`` (deterministic in ``seed`` and ``index``)."""
    check_geometry(cfg, info)
    rng = run_rng(seed, index)
    f = cfg.broken_fraction
    broken = math.floor((index + 1) * f + 1e-9) > math.floor(index * f + 1e-9)
    for _attempt in range(10000):
        z = int(rng.integers(cfg.z_min, cfg.z_max + 1))
        rpm_hi = min(cfg.rpm_max, cfg.tooth_freq_max * 60 / z)
        if rpm_hi < cfg.rpm_min:
            continue
        rpm = float(rng.uniform(cfg.rpm_min, rpm_hi))
        fz = float(rng.uniform(cfg.fz_min_mm, cfg.fz_max_mm))
        a_p = float(rng.uniform(cfg.a_p_min_mm, cfg.a_p_max_mm))
        radius_mm = round(float(rng.uniform(cfg.radius_min_mm, cfg.radius_max_mm)), 3)
        material = "c45" if rng.uniform() < cfg.c45_share else "st50"
        mat = info["materials"][material]
        r0 = radius_mm * 1e-3
        v = fz * z * rpm / 60.0  # mm/s
        if v < cfg.v_min_mm_s or _mean_power_kw(z, r0, a_p, fz, rpm, info, mat) > cfg.power_max_kw:
            continue
        change = "none"
        factor = None
        rpm2, fz2, v2 = rpm, fz, v
        if rng.uniform() < cfg.change_probability:
            change = "speed" if rng.uniform() < cfg.speed_change_share else "feed"
            mag = float(rng.uniform(cfg.change_min, cfg.change_max))
            factor = 1.0 + mag if rng.uniform() < 0.5 else 1.0 - mag
            if change == "speed":
                rpm2 = rpm * factor
                fz2 = fz / factor
            else:
                v2 = v * factor
                fz2 = fz * factor
            ok = (cfg.rpm_min <= rpm2 <= cfg.rpm_max and rpm2 * z / 60 <= cfg.tooth_freq_max
                  and cfg.fz_min_mm <= fz2 <= cfg.fz_max_mm and v2 >= cfg.v_min_mm_s
                  and _mean_power_kw(z, r0, a_p, fz2, rpm2, info, mat) <= cfg.power_max_kw)
            if not ok:
                continue
        break
    else:  # pragma: no cover - the checks in DatasetConfig.check make this unreachable in practice
        raise ConfigError("dataset config", "dataset", "no admissible cutting condition found in 10000 draws")
    runout = tuple(round(float(x), 3) for x in rng.uniform(0.0, cfg.runout_max_um, z))
    noise = float(rng.uniform(cfg.noise_scale_min, cfg.noise_scale_max))
    do_exit = bool(rng.uniform() < cfg.exit_probability)
    runup = bool(rng.uniform() < cfg.runup_start_probability)
    t_feed_runup = cfg.t_spindle + float(rng.uniform(cfg.runup_feed_min_s, cfg.runup_feed_max_s))
    long_pass = bool(rng.uniform() < cfg.long_fraction) and not broken
    t_feed = _round(t_feed_runup) if runup else cfg.t_feed
    # geometry: the cutter starts entry_gap_mm before the workpiece edge
    x_A0 = -(r0 + cfg.entry_gap_mm * 1e-3)
    # times
    rev1, rev2 = 60.0 / rpm, 60.0 / rpm2
    v_m = v * 1e-3
    x_full = -math.sqrt(max(r0**2 - (info["y_W"] - info["y_A0"]) ** 2, 0.0))
    t_stat = round(max(t_feed + (x_full - x_A0) / v_m + 1.0 / info["K_v"], t_feed + cfg.settle_s,
                       cfg.t_spindle + cfg.runup_settle_s) + cfg.arm_rev * rev1, 5)
    seg_min1 = max(cfg.stationary_min_s, cfg.stationary_min_rev * rev1)
    seg_min2 = max(cfg.stationary_min_s, cfg.stationary_min_rev * rev2)
    seg_len1, seg_len2 = seg_min1, seg_min2
    if long_pass:
        # the whole pass within travel_max_mm of x travel (at the faster of the two feeds)
        gap2 = cfg.settle_s + cfg.arm_rev * rev2 if change != "none" else 0.0
        avail = t_feed + cfg.travel_max_mm / max(v, v2) - t_stat - gap2
        total = min(cfg.long_cut_s, avail)
        if change != "none":
            seg_len1, seg_len2 = max(seg_min1, 0.5 * total), max(seg_min2, 0.5 * total)
        else:
            seg_len1 = max(seg_min1, total)
    segments = [(t_stat, t_stat + seg_len1, rev1)]
    t_change = None
    t_end_cut = t_stat + seg_len1
    if change != "none":
        t_change = _round(t_end_cut)
        start2 = t_change + cfg.settle_s + cfg.arm_rev * rev2
        segments.append((start2, start2 + seg_len2, rev2))
        t_end_cut = start2 + seg_len2
    t_exit = _round(t_end_cut) if do_exit else None
    duration = _round((t_exit + cfg.exit_s) if do_exit else t_end_cut, 1e-3)
    tooth = t_break = None
    if broken:
        a, b, rev = segments[int(rng.integers(0, len(segments)))]
        lo, hi = a, b - cfg.margin_rev * rev
        t_break = max(_round(float(rng.uniform(lo, max(hi, lo)))), _round(math.ceil(lo / 1e-4 - 1e-6) * 1e-4))
        tooth = int(rng.integers(1, z + 1))
    return RunSpec(index=index, seed=int(seed), sensor_seed=sensor_seed(seed, index), z=z, radius_mm=radius_mm,
                   runout_um=runout, material=material, x_A0_mm=round(x_A0 * 1e3, 6),
                   y_A0_mm=round(info["y_A0"] * 1e3, 6),
                   rpm=round(rpm, 3), fz_mm=round(fz, 5), a_p_mm=round(a_p, 4), v_mm_s=round(v, 5), change=change,
                   t_change=t_change, change_factor=None if factor is None else round(factor, 5),
                   rpm_after=round(rpm2, 3), fz_after_mm=round(fz2, 5), exit=do_exit, t_exit=t_exit,
                   noise_scale=round(noise, 4), broken=broken, tooth=tooth, t_break=t_break,
                   t_spindle=cfg.t_spindle, t_feed=t_feed, t_stationary=t_stat, duration=duration,
                   long=long_pass)


def _round(t: float, q: float = 1e-4) -> float:
    return round(round(t / q) * q, 9)


def draw_runs(cfg: DatasetConfig, n: int, seed: int, base: str | Path | None = None) -> list[RunSpec]:
    """The conditions of runs ``0 .. n-1`` of a set."""
    info = base_info(Path(base) if base is not None else default_base())
    return [draw_run(cfg, seed, i, info) for i in range(n)]
