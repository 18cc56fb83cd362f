"""Scoring predictions against lane-crossing labels: F1, robust prediction time, false alarms."""
