"""Generator of highD-format recordings from SUMO free simulation.

``generate(out_dir, recordings, minutes, lanes, demand, seed)`` writes, for
XX = 01..N, ``XX_recordingMeta.csv``, ``XX_tracksMeta.csv`` and ``XX_tracks.csv``
exactly as highD releases them, plus SUMO's own log of the lane changes inside
the recorded rows, ``sumo_truth/XX_laneChanges.csv`` (id, frame of the first row
in the new lane, SUMO fromLane/toLane index, direction left/right), and what wrote
them, ``sumo_truth/XX_generator.json`` (the job, the digest of the generator's code, the
git commit and each file's sha256).
``python -m sumo_dncimm.generator --help`` is its command line and
``python -m sumo_dncimm.generator.shipped`` rebuilds the shipped networks.

How a recording is made: a per-vehicle demand (size, desired speed, car-following
and lane-change style drawn with numpy from the seed) enters a 1.6 km lead-in of
``networks/highway2x2`` or ``highway3x3``; libsumo runs SUMO's sublane model at
0.04 s steps; after a warm-up, every vehicle whose centre is in the 420 m section
is read each frame through subscriptions, and all highD columns are computed
from those arrays with numpy (:mod:`.tracks`).

``demand`` is vehicles per hour per carriageway: each direction receives that
Poisson flow. A 2+2 road gets congested near 3000; about 2000 keeps it free.

The drivers' lateral behaviour (``--lateral sublane|synthetic|sumo``, lane wander,
abandoned manoeuvres) is defined in :mod:`.drivers`, shared with free co-simulation; the
synthetic model's trajectories are written by :mod:`.synthetic`, the sensor's position
noise by :mod:`sumo_dncimm.sensor`.

Lane index vs centre: SUMO's sublane model keeps each vehicle's footprint
aligned with the lane; its lateral position decides the lane (lane *i* while
``|posLat| <= width/2``), and the angle it reports is tilted by the lateral speed
for drawing only. The recorded centre is that footprint's centre, so highD's
laneId (lane of the centre between the markings) equals SUMO's lane index in
every row; see :mod:`.tracks` for the rare rows on a marking.
"""
from importlib import import_module

_FROM = {"generate": "core", "generate_recording": "core", "layouts_for": "core", "TRUTH_COLUMNS": "core",
         "TRUTH_DIR": "core", "TRUTH_FILE": "core", "GENERATOR_FILE": "core", "RecordingStats": "stats",
         "format_stats": "stats", "lane_change_events": "stats", "lane_change_summary": "stats"}
__all__ = list(_FROM)


def __getattr__(name: str):
    """The public names, imported on first use: ``generator.drivers`` (the command line's
    defaults) loads without pandas and the simulation code."""
    if name in _FROM:
        return getattr(import_module(f".{_FROM[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
