"""mc-sim drive models and their nodes.

Models (pure numpy + numba, no ROS):

* :mod:`mc_sim_drives.dc_spindle_drive`: MAHO MC5 DC main drive with flux weakening (spec A.4).
* :mod:`mc_sim_drives.pwm_dc_spindle_drive`: the lathe's PWM DC spindle drive (spec B).
* :mod:`mc_sim_drives.pmsm_feed_drive`: MAHO MC5 x feed drive, PMSM + belt + ball screw (spec A.5).
* :mod:`mc_sim_drives.measurement`: current sensors (noise, bandwidth, ADC).
* :mod:`mc_sim_drives.friction`: Karnopp friction and the one-body velocity update (spec §0).
* :mod:`mc_sim_drives.stability`: step-size rules shared by the drives.

Nodes (rclpy adapters, ``*_node.py``): ``spindle_drive`` and ``feed_axes``.

Each drive module exposes a params dataclass, ``STATE_NAMES`` with int index constants,
``step`` / ``step_inline`` / ``advance`` kernels, ``initial_state``, ``check_step`` and a thin
stateful wrapper class.
"""
