"""The packages under colcon, as a ROS user builds them (issue 27): a workspace that holds
``src/`` without the repository's ``config/`` stops with the package's own message naming
``config/`` (colcon runs setup.py inside distutils' ``run_setup``, which swallows the text
of a SystemExit and says only "setup() was never called"), and the whole repository builds.

colcon comes from its own venv (``make colcon``, ``requirements-colcon.txt``), whose path
``make test`` passes in ``MC_SIM_COLCON``."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def colcon() -> str:
    exe = os.environ.get("MC_SIM_COLCON") or str(ROOT / ".venv-colcon" / "bin" / "colcon")
    if not Path(exe).is_file():
        pytest.fail(f"no colcon at {exe}: run the tests with `make test` (it builds .venv-colcon), or `make colcon`")
    return exe


def _workspace(tmp: Path, with_config: bool) -> Path:
    ws = tmp / ("repo" if with_config else "ws")
    (ws / "src").mkdir(parents=True)
    shutil.copy(ROOT / "src" / "setup_common.py", ws / "src")
    for pkg in ("mc_sim_core", "mc_sim_bringup"):
        shutil.copytree(ROOT / "src" / pkg, ws / "src" / pkg, ignore=shutil.ignore_patterns("build", "*.egg-info",
                                                                                         "__pycache__", "test"))
    if with_config:
        shutil.copytree(ROOT / "config", ws / "config")
    return ws


def _build(colcon: str, ws: Path) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("AMENT_", "COLCON_"))}
    return subprocess.run([colcon, "--log-base", str(ws / "log"), "build", "--base-paths", "src",
                           "--event-handlers", "console_direct+"], cwd=ws, env=env, capture_output=True, text=True,
                          timeout=600)


def test_a_workspace_without_config_names_config(colcon, tmp_path):
    out = _build(colcon, _workspace(tmp_path, with_config=False))
    assert out.returncode != 0
    text = out.stdout + out.stderr
    assert "error: mc_sim_bringup: ../../config/scenarios not found" in text, text[-3000:]
    assert "build from a whole checkout" in text


def test_the_repository_layout_builds_under_colcon(colcon, tmp_path):
    ws = _workspace(tmp_path, with_config=True)
    out = _build(colcon, ws)
    assert out.returncode == 0, (out.stdout + out.stderr)[-3000:]
    share = ws / "install" / "mc_sim_bringup" / "share" / "mc_sim_bringup"
    assert (share / "config" / "scenarios" / "example1.yaml").is_file()
    assert (share / "package.xml").is_file()
