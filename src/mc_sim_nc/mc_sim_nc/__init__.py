"""mc-sim NC core: G-code to set points (pure Python and numpy, no rclpy).

* :mod:`mc_sim_nc.tokenizer` - text to blocks of words with line and column;
* :mod:`mc_sim_nc.dialect` - the modal-group tables, one YAML file per machine dialect;
* :mod:`mc_sim_nc.interpreter` - blocks to :mod:`canonical <mc_sim_nc.canonical>` blocks
  (RS-274/NGC order of execution, canned cycles in :mod:`mc_sim_nc.cycles`);
* :mod:`mc_sim_nc.interpolator` - canonical blocks to set points at the NC period, online
  (:class:`~mc_sim_nc.interpolator.Interpolator`) and offline
  (:func:`~mc_sim_nc.interpolator.interpolate`);
* :mod:`mc_sim_nc.kinematics` - tool-centre-point control (G43.4) of the five-axis
  machine: program positions to joints;
* :mod:`mc_sim_nc.cone_frustum` - the cone-frustum test of paper C as a G-code program;
* :mod:`mc_sim_nc.docs` - the supported-subset table of docs/programs.md.

Every refused program raises :class:`~mc_sim_nc.errors.ProgramError` (a
``mc_sim_core.errors.ConfigError``) naming file, line and column.
"""
