"""mc-sim core: errors, parameter schemas and JIT settings shared by all models.

Nothing here imports rclpy: models and the direct engine run without ROS.
"""

from mc_sim_core.errors import ConfigError, McSimError, SimulationError
from mc_sim_core.params import param, from_mapping, schema_rows

__all__ = ["ConfigError", "McSimError", "SimulationError", "param", "from_mapping", "schema_rows"]
__version__ = "0.1.0"
