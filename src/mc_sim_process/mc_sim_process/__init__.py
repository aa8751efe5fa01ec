"""mc-sim process models: the milling border-line model of paper A (Konrad & Isermann 1994).

Pure numpy + numba; nothing here imports rclpy.
"""

from mc_sim_process.kienzle import KienzleMaterial, kienzle_forces
from mc_sim_process.milling import MillingParams, MillingProcess, initial_state, kernel_params, run_prescribed, step

__all__ = [
    "KienzleMaterial", "kienzle_forces", "MillingParams", "MillingProcess", "initial_state",
    "kernel_params", "run_prescribed", "step",
]
