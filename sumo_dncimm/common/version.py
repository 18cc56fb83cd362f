"""The version of sumo-dncimm (as in pyproject.toml), for run records and model files."""
__version__ = "0.1.0"
