"""bearing_as_sim: simulator, experiments, bringup and tools for bearing-based active sensing."""
