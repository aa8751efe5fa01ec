"""mc-sim drive models (pure numpy + numba, no ROS).

* :mod:`mc_sim_drives.dc_spindle_drive`: MAHO MC5 DC main drive with flux weakening (spec A.4).
* :mod:`mc_sim_drives.pmsm_feed_drive`: MAHO MC5 x feed drive, PMSM + belt + ball screw (spec A.5).
* :mod:`mc_sim_drives.friction`: Karnopp friction and the one-body velocity update (spec §0).
* :mod:`mc_sim_drives.stability`: step-size rules shared by the drives.

Each drive module exposes a params dataclass, ``STATE_NAMES`` with int index constants,
``step`` / ``step_inline`` / ``advance`` kernels, ``initial_state``, ``check_step`` and a thin
stateful wrapper class.
"""
