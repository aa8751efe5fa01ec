"""mc_sim_bringup package."""
