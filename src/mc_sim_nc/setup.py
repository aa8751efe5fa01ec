"""setup.py of mc_sim_nc; the shared logic is in ../setup_common.py."""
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
    fail("mc_sim_nc: ../setup_common.py not found; the mc-sim packages build from the "
         "repository's src/ folder: put the whole repository into the workspace")
sys.path.insert(0, SRC)
from setup_common import ament_python_setup  # noqa: E402

ament_python_setup(
    "mc_sim_nc",
    # The dialect files are package data: load_dialect("fanuc_mill") finds them in the
    # installed package (importlib.resources), with pip and colcon alike.
    package_data={"mc_sim_nc": ["dialects/*.yaml"]},
)
