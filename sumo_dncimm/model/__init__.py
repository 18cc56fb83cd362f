"""The DNC-IMM model: calibration network + calibrated IMM, its file, and the per-vehicle bank."""
