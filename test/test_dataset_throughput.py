"""What makes ``mc-sim dataset`` fast gives the data the slower ways gave: the scenario files
through libyaml's emitter are PyYAML's Python emitter's text, the per-run engine call (one
kernel call, signals named on the kept 1 kHz rows only) gives the 10 kHz run's rows bit for
bit, the bag hashes taken while writing are the files' SHA-256; and the forked pool is used
only where it is safe and leaves the campaign's lock to the client."""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from mc_sim_bringup import dataset as ds
from mc_sim_bringup.dataset import running
from mc_sim_bringup.dataset.config import default_base, load_sensor_profile
from mc_sim_bringup.dataset.draws import draw_runs
from mc_sim_bringup.dataset.scenarios import SCENARIO_DUMPER, prepare_dir, scenario_mapping, write_scenario
from mc_sim_core.errors import ConfigError
from mc_sim_core.yamlio import load_yaml, load_yaml_shared

SMALL = {"stationary_min_s": 0.1, "stationary_min_rev": 3.0, "v_min_mm_s": 10.0, "exit_s": 0.1}
CFG = ds.config_from_mapping(SMALL)


def test_scenario_text_is_pyyaml_python_emitter():
    """Scenario mappings of 300 drawn runs, with bag paths that need quoting, escaping or
    folding, dump to the same text with the C and the Python emitter."""
    assert SCENARIO_DUMPER is getattr(yaml, "CSafeDumper", yaml.SafeDumper)
    base = default_base()
    raw = load_yaml(base)
    raw["machine"] = Path(raw["machine"]).stem
    odd = ["/tmp/a b/bags/run", "/tmp/ünï cödé/бег/run", "/tmp/" + "x" * 300 + "/run", "/tmp/a: b/#c/'q'\"/run",
           "/tmp/-/?/[x]/{y}/run", " lead", "tab\there", "C:\\win\\path", "yes", "1.0e-5", "~", None]
    for i, spec in enumerate(draw_runs(ds.DatasetConfig(), 300, 11, base)):
        m = scenario_mapping(spec, raw, ds.DatasetConfig(), odd[i % len(odd)], ("zstd", None)[i % 2])
        assert yaml.dump(m, Dumper=SCENARIO_DUMPER, sort_keys=False) == yaml.safe_dump(m, sort_keys=False)


def test_shared_yaml_follows_the_file_content(tmp_path):
    """The base scenario and machine file are parsed once per content: the same document
    while the file is unchanged, the new one once it changes, load_yaml's errors."""
    f = tmp_path / "m.yaml"
    f.write_text("a: 1\nb: [2, 3]\n")
    first = load_yaml_shared(f)
    assert first == load_yaml(f) and load_yaml_shared(f) is first
    f.write_text("a: 4\n")
    assert load_yaml_shared(f) == {"a": 4}
    f.write_text("a: [\n")
    with pytest.raises(ConfigError, match=r"m\.yaml.*not valid YAML"):
        load_yaml_shared(f)
    with pytest.raises(ConfigError, match="cannot read file"):
        load_yaml_shared(tmp_path / "missing.yaml")


def test_run_rows_equal_full_rate_run(tmp_path):
    """simulate() (the engine stepped in one call on reused record rows, signals named on
    every 10th row) gives the rows of the engine's chunked 10 kHz run (DirectEngine.run)
    bit for bit: sampled signals, measured currents and ground-truth times; healthy and
    broken runs; a record keeps its numbers when the next run reuses the rows."""
    from dataclasses import replace

    from mc_sim_bringup.engines.mc5_direct import DirectEngine
    from mc_sim_bringup.scenario import load_scenario
    from mc_sim_drives.measurement import CHANNELS, CurrentSensor, channel_seed

    base = default_base()
    sensors = load_sensor_profile()
    specs = draw_runs(CFG, 6, 3, base)
    assert {s.broken for s in specs} == {True, False}
    scen_dir = prepare_dir(tmp_path, base)
    kept = []
    for spec in specs:
        path = write_scenario(spec, base, CFG, scen_dir)
        rec = running.simulate(spec, path, CFG, sensors)
        kept.append((rec, {k: v.copy() for k, v in rec.signals.items()}))
        ref = DirectEngine(load_scenario(path)).run(bag=False)
        decim = int(round(CFG.record_rate / CFG.sample_rate))
        idx = np.arange((len(ref.t) - 1) // decim + 1) * decim
        np.testing.assert_array_equal(rec.t, ref.t[idx])
        for k, v in rec.signals.items():
            if k in CHANNELS:  # the data set's own sensor model on the 10 kHz currents
                c = CHANNELS.index(k)
                p = replace(sensors[k], noise_rms=sensors[k].noise_rms * spec.noise_scale,
                            sample_rate=CFG.sample_rate)
                s = CurrentSensor(p, CFG.record_rate, channel_seed(spec.sensor_seed, c))
                np.testing.assert_array_equal(v, s.decimate(s.measure_array(ref.signals[k])), err_msg=k)
            else:
                np.testing.assert_array_equal(v, ref.signals[k][idx], err_msg=k)
        cut = np.flatnonzero(ref.signals["process.M"] > 0)
        assert rec.spec.t_first_contact == float(ref.t[cut[0]]) and rec.spec.t_cut_end == float(ref.t[cut[-1]])
        assert (rec.spec.t_onset is None) == (not spec.broken)
    for rec, copy in kept:  # the engine's reused record rows are not what a record holds
        for k, v in rec.signals.items():
            np.testing.assert_array_equal(v, copy[k], err_msg=k)


@pytest.mark.parametrize("compression", ["none", "zstd"])
def test_bag_hashes_taken_while_writing(tmp_path, compression):
    """The completion markers' SHA-256 of every bag file (hashed as the MCAP file was
    written) are the SHA-256 of the files on disk."""
    out = tmp_path / "set"
    ds.generate(3, 2, out=out, bags=True, workers=1, cfg=CFG, compression=compression)
    for marker in sorted((out / "complete").glob("run_*.json")):
        doc = json.loads(marker.read_text())
        bag = Path(doc["labels"]["bag"])
        assert doc["files"] == {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in bag.iterdir()}
        assert any(name.endswith(".mcap") for name in doc["files"])


def _fresh(code: str) -> list[str]:
    """Run ``code`` in a new interpreter (no thread, no rclpy of other tests); its stdout words."""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return out.stdout.split()


def test_forked_workers_close_the_lock(tmp_path):
    """A forked pool's workers close the client's lock descriptor (their copy would hold
    the campaign's flock after the client released it); the client's stays open."""
    code = f"""
import os
from mc_sim_bringup.dataset import running

def fd_open(fd):
    try:
        os.fstat(fd)
    except OSError:
        return False
    return True

if __name__ == "__main__":
    fh = open({str(tmp_path / ".lock")!r}, "a+")
    print(running.fork_is_safe())
    pool = running._Pool(fd_open, [fh.fileno()] * 4, 2, (fh.fileno(),))
    print(pool.method, *list(pool))
    pool.close()
    print(fd_open(fh.fileno()))
"""
    assert _fresh(code) == ["True", "fork", "False", "False", "False", "False", "True"]


def test_fork_only_where_safe():
    """No fork while another thread runs, nor once rclpy is imported."""
    code = """
import threading
from mc_sim_bringup.dataset.running import fork_is_safe
print(fork_is_safe())
stop = threading.Event()
t = threading.Thread(target=stop.wait)
t.start()
print(fork_is_safe())
stop.set()
t.join()
import rclpy
print(fork_is_safe())
"""
    assert _fresh(code) == ["True", "False", "False"]
