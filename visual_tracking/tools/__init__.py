"""Console tools: calibration, colour thresholds."""
