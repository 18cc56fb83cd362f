"""What a value of each highD column may be: every plausibility range in one table.

The ranges are wide enough for everything real highD contains (see
``shared/spec/highd-envelope.md``): congestion at 0 m/s, trucks of 18.75 m, location 6's
merging lane (4+3 lanes), negative TTC, the sentinels (neighbour id 0, dhw/thw/ttc 0,
tracksMeta's -1), a few cm of position noise; and narrow enough that a value no
drone recording of a highway can hold (a speed of 1e4 m/s, a position a kilometre
off the image, a size of 1 km, -1e308) stops the import with one line naming the
file, line and column. The reader (:mod:`highd_import.reader`) applies them,
vectorised; rules that depend on the recording (its markings, frames, track ids) are
checked there and listed here as text. ``ranges_markdown()`` renders the table for
the README (a test keeps the two equal).
"""
from __future__ import annotations

from dataclasses import dataclass

from .columns import RECORDING_META_COLUMNS, TRACKS_COLUMNS, TRACKS_META_COLUMNS

# --- the scene -------------------------------------------------------------------------
IMAGE_LENGTH = 420.0  # [m] recorded section along x (highD: ~414 m image; generated: 420 m)
X_MARGIN = 50.0  # [m] beyond either end of the image: more than a truck (18.75 m) partly out of view
MARKING_Y_MAX = 200.0  # [m] image y of a lane marking (highD's markings lie within 0-40 m)
ROAD_Y_MARGIN = 5.0  # [m] a vehicle centre beyond the outermost markings (a hard shoulder and more)
LANE_WIDTH = (2.0, 6.5)  # [m] between neighbouring markings (highD: 3.12-4.41 m)
LANES_PER_CARRIAGEWAY = (1, 6)  # highD: 2, 3, or 4 (location 6's merging lane)
MEDIAN_MAX = 50.0  # [m] between the carriageways' inner markings (highD: 1.91-6.10 m)

# --- vehicles ----------------------------------------------------------------------------
LENGTH = (1.0, 30.0)  # [m] bounding box along x (highD 'width'): motorcycles to 25 m road trains
WIDTH = (0.5, 4.5)  # [m] bounding box along y (highD 'height'): 2.55 m legal, wide loads ~3.5 m
SPEED_MAX = 90.0  # [m/s] |xVelocity| (324 km/h; highD's unlimited sections top out near 70 m/s)
REVERSE_SPEED_MAX = 5.0  # [m/s] speed against the driving direction (tracking noise at standstill)
LATERAL_SPEED_MAX = 30.0  # [m/s] |yVelocity|: a lane change peaks near 1-3 m/s, generated files reach 10
ACCELERATION_MAX = 1000.0  # [m/s^2] |x/yAcceleration|: highD ~10; generated files reach 270 (sublane steps)
SIGHT_DISTANCE = (-X_MARGIN, IMAGE_LENGTH + 2 * X_MARGIN)  # [m] centre to the section's ends
DHW = (-10.0, 600.0)  # [m] bumper gap: < 0 where two boxes overlap; at most the section and margins
TIME_GAP_MAX = 1e7  # [s] |thw|, |ttc|: a gap over a closing speed of 1e-4 m/s (generated: 4e5 s)
TRAVELED_DISTANCE_MAX = 1000.0  # [m] one track (the section plus its noise)

# --- the recording ---------------------------------------------------------------------------
FRAME_RATE = 25  # [Hz] every highD recording; the filters are tuned to it
DURATION_MAX = 10800.0  # [s] 3 h (highD: 389-1,251 s)
FRAME_MAX = int(DURATION_MAX * FRAME_RATE)  # last frame a recording may have
FRAME_SLACK = FRAME_RATE  # [frames] a track may end up to 1 s after duration x frameRate
SPEED_LIMIT = (1.0, 70.0)  # [m/s] recordingMeta's speedLimit, -1 = none (highD: 33.33, 36.11)
ID_MAX = 1_000_000  # track ids (highD: up to ~3,000 per recording)
COUNT_MAX = 1_000_000  # vehicles per recording
TOTAL_MAX = 1e8  # [m] / [s] totalDrivenDistance / totalDrivenTime
RECORDING_ID = (1, 999)  # recordingMeta id (highD 1-60), equal to the XX of the file names
LOCATION_ID = (1, 99)  # highD 1-6; other ids for roads recorded in highD's format
LANE_ID_MAX = 20  # highD laneId (1 above the road .. n+m+3 below it)
LANE_CHANGES_MAX = 100  # per track (highD: at most a few)
MEAN_SPEED_TOLERANCE = 0.05  # [m/s] min <= mean <= max up to rounding of the written values
WEEKDAYS = ("Mon", "Tue", "Wed", "Thu", "Fri", "Sat", "Sun")
NONE = -1.0  # tracksMeta's minDHW / minTHW / minTTC and recordingMeta's speedLimit: "none"


@dataclass(frozen=True)
class Range:
    """Closed interval [lo, hi] of a column, optionally with a sentinel value outside it."""

    lo: float
    hi: float
    unit: str
    note: str = ""
    sentinel: float | None = None  # e.g. -1 = "none"

    def describe(self) -> str:
        span = _num(self.lo) if self.lo == self.hi else f"{_num(self.lo)} to {_num(self.hi)}"
        text = span + (f" {self.unit}" if self.unit != "-" else "")
        if self.sentinel is not None:
            text += f", or {_num(self.sentinel)} for none"
        return text


def _num(v: float) -> str:
    if float(v).is_integer() and abs(v) < 1e6:
        return f"{int(v)}"
    if abs(v) >= 1e6:
        return f"{v:.0e}".replace("e+0", "e").replace("e+", "e")
    return f"{v:g}"


_speed = Range(-SPEED_MAX, SPEED_MAX, "m/s", "image frame: negative on the upper carriageway")
_accel = Range(-ACCELERATION_MAX, ACCELERATION_MAX, "m/s^2")
_time_gap = Range(-TIME_GAP_MAX, TIME_GAP_MAX, "s", "0 = no preceding vehicle; ttc < 0: gap opening")
_neighbour = Range(0, ID_MAX, "-", "0 = none, else a track of tracksMeta present in that frame on "
                   "the same carriageway, not the vehicle itself")
_length = Range(*LENGTH, "m", "vehicle length")
_sight = Range(*SIGHT_DISTANCE, "m")
_width = Range(*WIDTH, "m", "vehicle width")

# Column -> range, per file. Integer-ness, finiteness and the whole-file rules are the
# reader's; these are the values.
RECORDING_META = {
    "id": Range(*RECORDING_ID, "-", "equal to XX of the file names XX_*.csv"),
    "frameRate": Range(FRAME_RATE, FRAME_RATE, "Hz", "highD's rate; the filters are tuned to it"),
    "locationId": Range(*LOCATION_ID, "-", "highD: 1-6"),
    "speedLimit": Range(*SPEED_LIMIT, "m/s", "highD: 33.33, 36.11", sentinel=NONE),
    "duration": Range(1.0 / FRAME_RATE, DURATION_MAX, "s", "highD: 389-1,251 s"),
    "totalDrivenDistance": Range(0.0, TOTAL_MAX, "m"),
    "totalDrivenTime": Range(0.0, TOTAL_MAX, "s"),
    "numVehicles": Range(1, COUNT_MAX, "-", "= the tracks of tracksMeta"),
    "numCars": Range(0, COUNT_MAX, "-", "= the Cars of tracksMeta"),
    "numTrucks": Range(0, COUNT_MAX, "-", "= the Trucks of tracksMeta"),
}
TRACKS_META = {
    "id": Range(1, ID_MAX, "-", "each once"),
    "width": _length,
    "height": _width,
    "initialFrame": Range(1, FRAME_MAX, "-", "= the track's first row in tracks"),
    "finalFrame": Range(1, FRAME_MAX, "-", "= its last row; <= duration x frameRate + 1 s"),
    "numFrames": Range(1, FRAME_MAX, "-", "= finalFrame - initialFrame + 1"),
    "traveledDistance": Range(0.0, TRAVELED_DISTANCE_MAX, "m"),
    "minXVelocity": Range(-REVERSE_SPEED_MAX, SPEED_MAX, "m/s", "along the driving direction"),
    "maxXVelocity": Range(-REVERSE_SPEED_MAX, SPEED_MAX, "m/s", "min <= mean <= max"),
    "meanXVelocity": Range(-REVERSE_SPEED_MAX, SPEED_MAX, "m/s"),
    "minDHW": Range(*DHW, "m", sentinel=NONE),
    "minTHW": Range(-TIME_GAP_MAX, TIME_GAP_MAX, "s", sentinel=NONE),
    "minTTC": Range(-TIME_GAP_MAX, TIME_GAP_MAX, "s", "", sentinel=NONE),
    "numLaneChanges": Range(0, LANE_CHANGES_MAX, "-"),
}
TRACKS = {
    "frame": Range(1, FRAME_MAX, "-", "consecutive per track; <= duration x frameRate + 1 s"),
    "id": Range(1, ID_MAX, "-", "a track of tracksMeta"),
    "x": Range(-X_MARGIN, IMAGE_LENGTH + X_MARGIN, "m", "bounding box corner; image 0-~420 m"),
    "y": Range(-ROAD_Y_MARGIN, MARKING_Y_MAX + ROAD_Y_MARGIN, "m",
               f"centre within the outermost markings +- {_num(ROAD_Y_MARGIN)} m"),
    "width": _length,
    "height": _width,
    "xVelocity": Range(-SPEED_MAX, SPEED_MAX, "m/s",
                       f"at most {_num(REVERSE_SPEED_MAX)} m/s against the driving direction"),
    "yVelocity": Range(-LATERAL_SPEED_MAX, LATERAL_SPEED_MAX, "m/s"),
    "xAcceleration": _accel,
    "yAcceleration": _accel,
    "frontSightDistance": _sight,
    "backSightDistance": _sight,
    "dhw": Range(*DHW, "m", "0 = no preceding vehicle"),
    "thw": _time_gap,
    "ttc": _time_gap,
    "precedingXVelocity": Range(-SPEED_MAX, SPEED_MAX, "m/s", "0 = no preceding vehicle"),
    **{c: _neighbour for c in ("precedingId", "followingId", "leftPrecedingId", "leftAlongsideId",
                               "leftFollowingId", "rightPrecedingId", "rightAlongsideId",
                               "rightFollowingId")},
    "laneId": Range(1, LANE_ID_MAX, "-", "a lane of the vehicle's carriageway (from the markings)"),
}

# Rules on text columns and on the whole recording (checked by the reader, listed for the README).
TEXT_RULES = {
    ("recordingMeta", "month"): "MM.YYYY, month 01-12",
    ("recordingMeta", "weekDay"): ", ".join(WEEKDAYS),
    ("recordingMeta", "startTime"): "hh:mm, 00:00-23:59",
    ("recordingMeta", "upperLaneMarkings"): (
        f"y values 0 to {_num(MARKING_Y_MAX)} m separated by ';', increasing; "
        f"{LANES_PER_CARRIAGEWAY[0]}-{LANES_PER_CARRIAGEWAY[1]} lanes of "
        f"{_num(LANE_WIDTH[0])}-{_num(LANE_WIDTH[1])} m"),
    ("recordingMeta", "lowerLaneMarkings"): (
        f"as upper, below it: median 0-{_num(MEDIAN_MAX)} m"),
    ("tracksMeta", "class"): "Car or Truck",
    ("tracksMeta", "drivingDirection"): "1 (upper, -x) or 2 (lower, +x), agreeing with the mean xVelocity",
}


def ranges_markdown() -> str:
    """The README's table of every check on a column (file, column, allowed values, note);
    neighbouring columns with the same rule share a row."""
    files = (("recordingMeta", RECORDING_META, RECORDING_META_COLUMNS),
             ("tracksMeta", TRACKS_META, TRACKS_META_COLUMNS), ("tracks", TRACKS, TRACKS_COLUMNS))
    lines = ["| file | column | allowed | note |", "|---|---|---|---|"]
    for name, table, order in files:
        rows: list[list] = []  # [columns, allowed, note]
        for col in order:
            if col in table:
                allowed, note = table[col].describe(), table[col].note
            else:
                allowed, note = TEXT_RULES[(name, col)], ""
            if rows and rows[-1][1:] == [allowed, note] and col in table and \
                    table.get(rows[-1][0][-1]) is table[col]:
                rows[-1][0].append(col)
            else:
                rows.append([[col], allowed, note])
        for cols, allowed, note in rows:
            lines.append(f"| {name} | {', '.join(f'`{c}`' for c in cols)} | {allowed} | {note} |")
    return "\n".join(lines) + "\n"
