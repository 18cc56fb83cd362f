"""Generator of highD-format recordings from SUMO free simulation.

``generate(out_dir, recordings, minutes, lanes, demand, seed)`` writes, for
XX = 01..N, ``XX_recordingMeta.csv``, ``XX_tracksMeta.csv`` and ``XX_tracks.csv``
exactly as highD releases them, plus SUMO's own log of the lane changes inside
the recorded rows, ``sumo_truth/XX_laneChanges.csv`` (id, frame of the first row
in the new lane, SUMO fromLane/toLane index, direction left/right).
``python -m sumo_dncimm.generator --help`` is its command line and
``python -m sumo_dncimm.generator.networks`` rebuilds the shipped networks.

How a recording is made: a per-vehicle demand (size, desired speed, car-following
and lane-change style drawn with numpy from the seed) enters a 1.6 km lead-in of
``networks/highway2x2`` or ``highway3x3``; libsumo runs SUMO's sublane model at
0.04 s steps; after a warm-up, every vehicle whose centre is in the 420 m section
is read each frame through subscriptions, and all highD columns are computed
from those arrays with numpy (:mod:`.tracks`).

``demand`` is vehicles per hour per carriageway: each direction receives that
Poisson flow. A 2+2 road gets congested near 3000; about 2000 keeps it free.

Lane index vs centre: SUMO's sublane model keeps each vehicle's footprint
aligned with the lane; its lateral position decides the lane (lane *i* while
``|posLat| <= width/2``), and the angle it reports is tilted by the lateral speed
for drawing only. The recorded centre is that footprint's centre, so highD's
laneId (lane of the centre between the markings) equals SUMO's lane index in
every row; see :mod:`.tracks` for the rare rows on a marking.
"""
from .core import TRUTH_COLUMNS, TRUTH_DIR, TRUTH_FILE, generate, generate_recording, layouts_for
from .stats import RecordingStats, format_stats, lane_change_events, lane_change_summary

__all__ = ["generate", "generate_recording", "layouts_for", "RecordingStats", "format_stats",
           "lane_change_events", "lane_change_summary", "TRUTH_COLUMNS", "TRUTH_DIR", "TRUTH_FILE"]
