"""Robot arms: drivers for real arms (the simulated UR5e lives in tactilekit.sim)."""
