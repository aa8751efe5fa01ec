"""setup.py of mc_sim_bringup; the shared logic is in ../setup_common.py."""
import glob
import os
import sys


def fail(message: str) -> None:
    """Stop the build with ``message`` on stderr: colcon runs setup.py inside distutils'
    ``run_setup``, which swallows a SystemExit's text and reports only "setup() was never
    called", so the message is printed before exiting."""
    print(f"error: {message}", file=sys.stderr, flush=True)
    raise SystemExit(1)


SRC = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if not os.path.isfile(os.path.join(SRC, "setup_common.py")):
    fail("mc_sim_bringup: ../setup_common.py not found; the mc-sim packages build from the "
         "repository's src/ folder: put the whole repository into the workspace")
sys.path.insert(0, SRC)
from setup_common import ament_python_setup  # noqa: E402

# The repository's config/ (scenarios, machines, materials) is installed to
# share/mc_sim_bringup/config, so `mc-sim run example1` works outside a checkout.
CONFIG = os.path.join("..", "..", "config")
if not os.path.isdir(os.path.join(CONFIG, "scenarios")):
    fail("mc_sim_bringup: ../../config/scenarios not found; this package installs the "
         "repository's config/ (scenarios, machines, materials): build from a whole checkout")
config_files = [
    (os.path.join("share", "mc_sim_bringup", "config", os.path.relpath(d, CONFIG)).rstrip("/."),
     sorted(glob.glob(os.path.join(d, "*.yaml"))))
    for d in [CONFIG, *sorted(glob.glob(os.path.join(CONFIG, "*", "")))]
]

ament_python_setup(
    "mc_sim_bringup",
    # Executable name -> "module:function": installs bin/<name> and the
    # `ros2 run mc_sim_bringup <name>` forwarder lib/mc_sim_bringup/<name>.
    executables={
        "mc-sim": "mc_sim_bringup.cli:main",
        "sim_clock": "mc_sim_bringup.sim_clock_node:main",
        "nc_program": "mc_sim_bringup.nc_program_node:main",
        "bag_recorder": "mc_sim_bringup.bag_recorder_node:main",
    },
    data_files=[entry for entry in config_files if entry[1]],
)
