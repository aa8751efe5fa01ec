"""The built-in machine kinds, one module each: what the registry
(:mod:`mc_sim_core.machines`) names for a machine besides its models and engines.

* :mod:`.mc5`: the MAHO MC5 milling (paper A);
* :mod:`.lathe`: the CNC lathe turning (paper B).
"""
