"""Studies built on the public engine: boundary search, quadruped cases and identification, scaling, sensitivity, sim-to-real, calibration."""
