"""Where the installed data (``config/``: scenarios, machines, materials) lives.

``pip install ./src/mc_sim_bringup`` (into a venv) and ``colcon build`` (into
``install/mc_sim_bringup``) both put it under ``<prefix>/share/mc_sim_bringup/config``, next
to the ament marker ``<prefix>/share/ament_index/resource_index/packages/mc_sim_bringup``.
The prefix is found the ROS way: first the install that holds this very module (its
``lib/pythonX.Y/site-packages`` lies under the prefix), then ``ament_index_python`` on
``AMENT_PREFIX_PATH`` (a sourced workspace, e.g. a colcon ``--symlink-install``), never the
running interpreter's ``sys.prefix`` (the system Python under colcon).
"""

from __future__ import annotations

from pathlib import Path

PACKAGE = "mc_sim_bringup"


def _has_marker(prefix: Path, package: str) -> bool:
    return (prefix / "share" / "ament_index" / "resource_index" / "packages" / package).is_file()


def package_share(package: str = PACKAGE) -> Path | None:
    """``share/<package>`` of the install holding ``package``, or None if none is found."""
    import importlib.util

    spec = importlib.util.find_spec(package)
    if spec is not None and spec.origin:
        # <prefix>/lib/pythonX.Y/site-packages/<package>/__init__.py
        parents = Path(spec.origin).resolve().parents
        if len(parents) > 4 and _has_marker(parents[4], package):
            return parents[4] / "share" / package
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    except ImportError:  # pragma: no cover - ament_index_python is a dependency
        return None
    try:
        return Path(get_package_share_directory(package))
    except (PackageNotFoundError, ValueError, LookupError):
        return None


def config_dir() -> Path:
    """``./config`` in a checkout, else the installed copy (``share/mc_sim_bringup/config``)."""
    here = Path.cwd() / "config"
    if (here / "scenarios").is_dir():
        return here
    share = package_share()
    return share / "config" if share is not None else here
