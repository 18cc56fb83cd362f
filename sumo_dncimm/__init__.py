"""sumo-dncimm: early lane-change intention recognition (DNC-IMM) inside SUMO."""
__version__ = "0.1.0"
