"""setup.py of mc_sim_process; the shared logic is in ../setup_common.py."""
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
    fail("mc_sim_process: ../setup_common.py not found; the mc-sim packages build from the "
         "repository's src/ folder: put the whole repository into the workspace")
sys.path.insert(0, SRC)
from setup_common import ament_python_setup  # noqa: E402

ament_python_setup(
    "mc_sim_process",
    # Executable name -> "module:function": installs bin/<name> and the
    # `ros2 run mc_sim_process <name>` forwarder lib/mc_sim_process/<name>.
    executables={
        "cutting_process": "mc_sim_process.cutting_process_node:main",
    },
)
