"""Column names of the three highD CSV files, in the order the dataset releases them.

This is the only module the recording generator shares with the importer: the
generator writes files by these names and the importer reads them, each with code
of its own.
"""

RECORDING_META_COLUMNS = (
    "id", "frameRate", "locationId", "speedLimit", "month", "weekDay", "startTime",
    "duration", "totalDrivenDistance", "totalDrivenTime", "numVehicles", "numCars",
    "numTrucks", "upperLaneMarkings", "lowerLaneMarkings",
)

TRACKS_META_COLUMNS = (
    "id", "width", "height", "initialFrame", "finalFrame", "numFrames", "class",
    "drivingDirection", "traveledDistance", "minXVelocity", "maxXVelocity",
    "meanXVelocity", "minDHW", "minTHW", "minTTC", "numLaneChanges",
)

TRACKS_COLUMNS = (
    "frame", "id", "x", "y", "width", "height", "xVelocity", "yVelocity",
    "xAcceleration", "yAcceleration", "frontSightDistance", "backSightDistance",
    "dhw", "thw", "ttc", "precedingXVelocity", "precedingId", "followingId",
    "leftPrecedingId", "leftAlongsideId", "leftFollowingId", "rightPrecedingId",
    "rightAlongsideId", "rightFollowingId", "laneId",
)

NEIGHBOUR_ID_COLUMNS = (
    "precedingId", "followingId", "leftPrecedingId", "leftAlongsideId",
    "leftFollowingId", "rightPrecedingId", "rightAlongsideId", "rightFollowingId",
)

# File names of recording XX (two digits, 01..60 in the released dataset).
RECORDING_META_FILE = "{rid}_recordingMeta.csv"
TRACKS_META_FILE = "{rid}_tracksMeta.csv"
TRACKS_FILE = "{rid}_tracks.csv"
