"""The installed layout of the six ament_python packages in this venv.

`make install` puts them into sys.prefix the way colcon puts them into
install/<pkg>: the ament index marker, share/<pkg>/package.xml, and for every
console script an executable forwarder lib/<pkg>/<name> for `ros2 run`.
"""

from __future__ import annotations

import os
import subprocess
import sys
import xml.etree.ElementTree as ET
from importlib import metadata
from pathlib import Path

import pytest

PACKAGES = ["mc_sim_core", "mc_sim_nc", "mc_sim_drives", "mc_sim_process", "mc_sim_diag", "mc_sim_bringup"]
PREFIX = Path(sys.prefix)
MARKER_DIR = Path("share", "ament_index", "resource_index", "packages")


def console_scripts(package: str) -> list[str]:
    dist = metadata.distribution(package)
    return sorted(ep.name for ep in dist.entry_points if ep.group == "console_scripts")


def ros2_run_lookup(package: str, executable: str, env: dict[str, str]) -> Path | None:
    """Resolve like ros2cli (jazzy) `ros2 run`: ament_index get_package_prefix,
    then an executable file named `executable` under <prefix>/lib/<package>."""
    for prefix in filter(None, env.get("AMENT_PREFIX_PATH", "").split(os.pathsep)):
        if (Path(prefix) / MARKER_DIR / package).is_file():
            lib_dir = Path(prefix) / "lib" / package
            if not lib_dir.is_dir():
                return None
            for dirpath, _dirs, files in os.walk(lib_dir):
                for name in files:
                    path = Path(dirpath, name)
                    if name == executable and os.access(path, os.X_OK):
                        return path
            return None
    return None


@pytest.mark.parametrize("package", PACKAGES)
def test_package_is_installed_from_site_packages(package):
    module = __import__(package)
    location = Path(module.__path__[0]).resolve()
    assert PREFIX.resolve() in location.parents, f"{package} imported from {location}, not the venv"


@pytest.mark.parametrize("package", PACKAGES)
def test_ament_marker_and_package_xml(package):
    assert (PREFIX / MARKER_DIR / package).is_file()
    package_xml = PREFIX / "share" / package / "package.xml"
    root = ET.parse(package_xml).getroot()
    assert root.get("format") == "3"
    assert root.findtext("name") == package
    assert root.findtext("export/build_type") == "ament_python"
    assert root.findtext("version") == metadata.version(package)


@pytest.mark.parametrize("package", PACKAGES)
def test_every_console_script_has_an_executable_forwarder(package):
    for name in console_scripts(package):
        forwarder = PREFIX / "lib" / package / name
        assert forwarder.is_file(), f"missing {forwarder}"
        assert os.access(forwarder, os.X_OK), f"{forwarder} is not executable"
        assert (PREFIX / "bin" / name).is_file(), f"missing console script bin/{name}"


def test_bringup_has_the_mc_sim_command():
    assert "mc-sim" in console_scripts("mc_sim_bringup")


def test_mc_sim_forwarder_runs():
    forwarder = PREFIX / "lib" / "mc_sim_bringup" / "mc-sim"
    result = subprocess.run([str(forwarder), "--help"], env=dict(os.environ),
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert "usage" in result.stdout.lower()


def test_ros2_run_resolves_mc_sim():
    env = dict(os.environ, AMENT_PREFIX_PATH=str(PREFIX))
    assert ros2_run_lookup("mc_sim_bringup", "mc-sim", env) == PREFIX / "lib" / "mc_sim_bringup" / "mc-sim"
    assert ros2_run_lookup("mc_sim_bringup", "no-such-exe", env) is None
    assert ros2_run_lookup("no_such_package", "mc-sim", env) is None


def test_builtin_scenarios_found_from_a_colcon_like_install(tmp_path):
    """An isolated install per package, as ``colcon build`` makes (``install/<pkg>``), run by
    another interpreter (colcon's system Python, not this venv) from outside a checkout:
    ``mc-sim``'s built-in scenario names resolve to that install's ``share/`` (found from the
    package's own location, not ``sys.prefix``)."""
    ROOT = Path(__file__).resolve().parents[1]
    # the interpreter this venv was made from plays colcon's system Python (its sys.prefix
    # is not the venv, so a lookup through sys.prefix finds no share/mc_sim_bringup)
    system = Path(sys.base_prefix) / "bin" / f"python{sys.version_info.major}.{sys.version_info.minor}"
    assert system.exists(), system
    paths = []  # --ignore-installed: never uninstall this venv's copy
    for pkg in ("mc_sim_core", "mc_sim_bringup"):
        prefix = tmp_path / "install" / pkg
        subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation",
                        "--ignore-installed", "--prefix", str(prefix), str(ROOT / "src" / pkg)],
                       check=True, capture_output=True)
        paths.append(str(prefix / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}" / "site-packages"))
    code = ("from mc_sim_bringup.cli import resolve_scenario; "
            "print(resolve_scenario('example2')); print(resolve_scenario('lathe_b8'))")
    out = subprocess.run([str(system), "-c", code], cwd=tmp_path, capture_output=True, text=True,
                         env={"PYTHONPATH": os.pathsep.join(paths), "PATH": os.environ["PATH"]})
    assert out.returncode == 0, out.stderr
    share = tmp_path / "install" / "mc_sim_bringup" / "share" / "mc_sim_bringup" / "config" / "scenarios"
    assert out.stdout.split() == [str(share / "example2.yaml"), str(share / "lathe_b8.yaml")]


@pytest.mark.parametrize("copied,message", [
    (["mc_sim_core"], "../setup_common.py not found"),
    (["setup_common.py", "mc_sim_bringup"], "../../config/scenarios not found"),
])
def test_a_package_outside_the_repository_fails_to_build_loudly(tmp_path, copied, message):
    """A workspace holding only some of the repository (a package without the shared setup
    helper, or mc_sim_bringup without config/) does not build a package silently missing
    its configuration: the build stops with a message saying what is missing."""
    import shutil

    ROOT = Path(__file__).resolve().parents[1]
    src = tmp_path / "ws" / "src"
    src.mkdir(parents=True)
    for name in copied:
        (shutil.copytree if (ROOT / "src" / name).is_dir() else shutil.copy)(ROOT / "src" / name, src / name)
    pkg = copied[-1]
    out = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "--no-build-isolation",
                          "--ignore-installed", "--prefix", str(tmp_path / "install"), str(src / pkg)],
                         capture_output=True, text=True)
    assert out.returncode != 0
    assert message in out.stdout + out.stderr
