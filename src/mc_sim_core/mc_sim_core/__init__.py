"""mc-sim core: what every package shares.

Pure (no rclpy): errors, parameter schemas (:mod:`.params`), JIT settings (:mod:`.jit`),
step indices (:mod:`.steps`), YAML helpers, CDR encoding (:mod:`.cdr`), the topic tables
(:mod:`.topics`) and the machine registry (:mod:`.machines`). ROS-side, imported only by
nodes and the harness: :mod:`mc_sim_core.ros` (node helpers, lockstep participant, QoS).
"""

from mc_sim_core.errors import ConfigError, McSimError, SimulationError
from mc_sim_core.params import param, from_mapping, schema_rows

__all__ = ["ConfigError", "McSimError", "SimulationError", "param", "from_mapping", "schema_rows"]
__version__ = "0.1.0"
