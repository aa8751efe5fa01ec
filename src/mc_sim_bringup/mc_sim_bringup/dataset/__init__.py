"""Labelled fault data sets: randomized MAHO MC5 milling runs with tool breakages (the
default), or with --machine lathe CNC lathe turning runs with insert fractures.

One generator per machine kind, named by the machine registry (:mod:`.kinds`; the lathe's:
:mod:`.lathe`). The rest of this docstring describes the milling runs.

Every run is derived from a base scenario (default ``config/scenarios/example2.yaml``):
machine, workpiece (width ``y_W``, cutter axis ``y_A0``) are kept; the generator draws

* the number of teeth ``z`` in ``[z_min, z_max]`` (equally spaced), the nominal cutter
  radius in ``[radius_min_mm, radius_max_mm]`` (16-40 mm; it must exceed the distance
  from the cutter axis to either workpiece edge, so the cutter covers the width) and a
  radial run-out per tooth, uniform in ``[0, runout_max_um]``; the cutter starts
  ``entry_gap_mm`` before the workpiece edge (``x_A0 = -(r + gap)``);
* the material: ``c45`` for a share ``c45_share`` of the runs, else ``st50``
  (``materials.yaml``);
* the spindle speed ``n`` in ``[rpm_min, rpm_max]`` rpm (up to 2400), with the
  tooth-passing frequency ``n z / 60 <= tooth_freq_max`` (200 Hz; currents are recorded
  at ``sample_rate`` = 1 kHz: a tooth period still spans 5 samples, below the 500 Hz
  Nyquist limit);
* the feed per tooth ``f_z`` and the depth of cut ``a_p`` (0.3-3 mm); combinations whose
  feed velocity ``v = f_z z n / 60`` is below ``v_min_mm_s`` (entry would take too long)
  or whose mean cutting power (spec A.9 check 3 formula, with the run's material and
  radius) exceeds ``power_max_kw`` are drawn again;
* with probability ``change_probability`` one set-point change in the stationary cut: a
  spindle speed step (feed velocity kept, so ``f_z`` changes too) or a feed velocity step,
  by a factor ``1 ± [change_min, change_max]`` (the tooth-frequency and ``f_z`` limits
  hold after the change as well);
* with probability ``exit_probability`` an exit at the end: the feed reverses
  (retract at the cutting velocity) and the cut dies out;
* with probability ``runup_start_probability`` the feed starts while the spindle still
  runs up (``t_spindle`` + ``[runup_feed_min_s, runup_feed_max_s]`` instead of
  ``t_feed``): the cutter enters at a fraction of the speed, with no air phase at speed
  in which a detector could learn the idle currents; the labels ``t_at_speed`` (first
  time within 2 % of the set speed) and ``feed_in_runup`` (first contact before that)
  come from the simulation;
* the noise level: a factor in ``[noise_scale_min, noise_scale_max]`` on the rms noise of
  the sensor profile (``config/sensors.yaml``; bandwidth and ADC stay as in the profile);
* for a fraction ``broken_fraction`` of the runs (every second run for 0.5), a breakage
  of a random tooth at a random time in the **stationary cut**: from ``arm_rev``
  revolutions after the latest of the end of the entry transient, ``t_feed + settle_s``
  and ``t_spindle + runup_settle_s``, or from ``settle_s`` + ``arm_rev`` revolutions
  after a set-point change, to ``margin_rev`` revolutions before the next set-point
  change or the end of the cut. ``settle_s`` (0.35 s) covers the drives' settling after a
  set-point change (spindle speed steps take ~0.3 s, feed steps ~0.25 s); a detector that
  suspends itself after set-point changes is blind there, which the "stationary"
  definition makes explicit;
* a share ``long_fraction`` of the healthy runs are **long passes**: a stationary cut of
  ``long_cut_s`` (120 s; split in two by the set-point change if there is one), shorter
  when the x travel would exceed ``travel_max_mm``: hours of healthy cutting for
  false-alarm rates at a few hundred runs.

Timeline of every run: spindle start at ``t_spindle``; feed start at ``t_feed`` (the spindle
runs in the air in between, at speed once it has run up: 0.14 s to 400 rpm, 0.6 s to 2400
rpm with the MC5 drive) or during the run-up; entry transient until the cutter axis reaches
``x_A = -sqrt(r^2 - (y_W - y_A0)^2)``; stationary phase(s) of at least
``max(stationary_min_s, stationary_min_rev revolutions)``; optional change; optional exit.
Ground truth per run: breakage time and tooth, ``t_onset`` (start of the first pass the
broken tooth misses completely), first contact and end of the cut (from the simulated
spindle load), ``t_at_speed`` and ``feed_in_runup``.

Reproducibility: run ``i`` of a set with seed ``s`` draws from
``Generator(PCG64(SeedSequence([s, i])))``, so the first ``k`` runs of a set do not depend
on ``n``; the sensor noise of channel ``c`` of that run uses ``run_seed + c`` with
``run_seed = SeedSequence([s, i, 1]).generate_state(1)[0]``
(:func:`mc_sim_drives.measurement.channel_seed`).

Splits and provenance: run ``i`` is in split ``test`` if ``frac(u_s + i (sqrt(5) - 1) / 2) <
test_fraction`` (``u_s`` from ``SeedSequence([s, 0, 2])``), else ``train``
(:func:`~mc_sim_bringup.dataset.labels.split_of`: master seed, index and fraction only).
``labels.json`` records the generator version and format (``GENERATOR_FORMAT``, bumped when
the draws change), the seed, the resolved config, the base scenario with its SHA-256 (and
the copied machine and material files'), and the sensor profile.

Execution: each run's scenario is written as YAML (``<out>/scenarios/run_NNNN.yaml``, next
to copies of the machine and material files, so ``mc-sim run`` replays it) and loaded
with the full scenario validation; the direct engine records at ``record_rate``
(10 kHz, the quasi-continuous input of the sensor model's anti-alias filter); the
sensor model turns the true currents into 1 kHz ADC samples; every other signal is
sampled at 1 kHz. Runs go to ``workers`` processes (spawned), or with ``--scheduler`` to
Dask distributed, one task per run (:mod:`.cluster`). A data set directory is resumable:
each run's bag is written under a temporary name and renamed when complete, then a
completion marker is written; the same command again skips the complete runs and redoes
the rest, and a command with other options refuses (:mod:`.campaign`).

Output (``<out>``): ``labels.csv`` and ``labels.json`` (ground truth and conditions per
run, plus the generator config and seed), and unless ``--no-bags`` one rosbag2 bag per
run, ``bags/run_NNNN``, written with the engine's bag writer
(:class:`mc_sim_bringup.bag.BagSink`, same topics and metadata as ``mc-sim run``) at
1 kHz, with the **measured** currents on ``spindle/current`` and ``feed/x/current``
(the topic table calls them "measured") and the labels and sensor settings in the bag's
custom metadata (``mc_sim.labels``, ``mc_sim.sensors``). ``--compression zstd`` or ``lz4``
compresses the bags' MCAP chunks (about 1.3 MB per simulated second uncompressed; sizes
and throughput in docs/benchmarks.md).

Modules: :mod:`.config` (ranges, sensor profile), :mod:`.draws` (the conditions of run i),
:mod:`.scenarios` (each run's scenario file), :mod:`.running` (simulate, pool),
:mod:`.labels` (ground truth and label files), :mod:`.campaign` (completion markers, resume),
:mod:`.cluster` (Dask), :mod:`.command` (``mc-sim dataset``).
"""

from __future__ import annotations

from mc_sim_bringup.dataset.config import DatasetConfig, load_config, config_from_mapping, default_base, default_sensor_file, load_sensor_profile
from mc_sim_bringup.dataset.draws import CHANGE_KINDS, MATERIALS, RunSpec, base_info, run_rng, sensor_seed, draw_run, draw_runs
from mc_sim_bringup.dataset.scenarios import scenario_mapping, check_spec, prepare_dir, write_scenario
from mc_sim_bringup.dataset.labels import RECORD_SIGNALS, TRUTH_SIGNALS, RunRecord, labels_row, onset_time, LABEL_COLUMNS, write_labels
from mc_sim_bringup.dataset.labels import GENERATOR_FORMAT, SPLITS, split_of
from mc_sim_bringup.dataset.running import simulate, generate
from mc_sim_bringup.dataset.campaign import WorkerLostError
from mc_sim_bringup.dataset.command import add_arguments, cmd_dataset, add_parser

__all__ = [
    "DatasetConfig",
    "load_config",
    "config_from_mapping",
    "default_base",
    "default_sensor_file",
    "load_sensor_profile",
    "CHANGE_KINDS",
    "RunSpec",
    "MATERIALS",
    "base_info",
    "run_rng",
    "sensor_seed",
    "draw_run",
    "draw_runs",
    "scenario_mapping",
    "check_spec",
    "prepare_dir",
    "write_scenario",
    "RECORD_SIGNALS",
    "TRUTH_SIGNALS",
    "RunRecord",
    "labels_row",
    "onset_time",
    "LABEL_COLUMNS",
    "write_labels",
    "GENERATOR_FORMAT",
    "SPLITS",
    "split_of",
    "simulate",
    "generate",
    "WorkerLostError",
    "add_arguments",
    "cmd_dataset",
    "add_parser",
]
