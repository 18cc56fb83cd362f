"""Generator of highD-format recordings from SUMO free simulation.

``generate(out_dir, recordings, minutes, lanes, demand, seed)`` writes the three
highD CSV files per recording plus SUMO's own lane changes (``sumo_truth/``);
``python -m sumo_dncimm.generator --help`` is its command line and
``python -m sumo_dncimm.generator.networks`` rebuilds the shipped networks.
"""
from .core import TRUTH_COLUMNS, TRUTH_DIR, TRUTH_FILE, generate, generate_recording, layouts_for
from .stats import RecordingStats, format_stats, lane_change_events, lane_change_summary

__all__ = ["generate", "generate_recording", "layouts_for", "RecordingStats", "format_stats",
           "lane_change_events", "lane_change_summary", "TRUTH_COLUMNS", "TRUTH_DIR", "TRUTH_FILE"]
