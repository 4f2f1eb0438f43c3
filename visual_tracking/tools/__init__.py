"""Console tools: calibration, colour thresholds, detection benchmark."""
