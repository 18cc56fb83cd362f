"""highD CSVs -> validated recording, road frame, lane-change labels, SUMO network and routes.

This package knows nothing of the model: it reads, checks and converts.
"""
from sumo_dncimm.common.errors import InputError

from .events import find_lane_changes
from .importer import import_recordings
from .reader import Recording, read_recording
from .roadframe import Carriageway, RoadGeometry

__all__ = ["InputError", "Recording", "read_recording", "RoadGeometry", "Carriageway",
           "find_lane_changes", "import_recordings"]
