"""mc-sim process models, the NC timeline and faults, and the cutting_process node.

Pure numpy + numba (no rclpy): the milling border-line model of paper A (Konrad & Isermann
1994, :mod:`.milling`, :mod:`.kienzle`), the regression turning-force model of paper B
(:mod:`.turning`), set points and faults (:mod:`.timeline`, :mod:`.faults`). The rclpy
adapter is :mod:`.cutting_process_node`.
"""

from mc_sim_process.kienzle import KienzleMaterial, kienzle_forces
from mc_sim_process.milling import MillingParams, MillingProcess, initial_state, kernel_params, run_prescribed, step

__all__ = [
    "KienzleMaterial", "kienzle_forces", "MillingParams", "MillingProcess", "initial_state",
    "kernel_params", "run_prescribed", "step",
]
