"""Samples, splits and training of the DNC-IMM calibration network."""
