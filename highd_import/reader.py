"""Read one highD recording (the three CSV files) and validate it before use.

Everything that is wrong with the input is reported as an :class:`InputError` that
names the file, the line (header = line 1) and the column, and says what was
expected. What real highD contains is accepted: negative TTC, the sentinels (neighbour
id 0, dhw/thw/ttc 0, meta -1), more markings on one carriageway than the other
(location 6's merging lane), slow or stopped vehicles.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from .columns import (NEIGHBOUR_ID_COLUMNS, RECORDING_META_COLUMNS, RECORDING_META_FILE,
                      TRACKS_COLUMNS, TRACKS_FILE, TRACKS_META_COLUMNS, TRACKS_META_FILE)
from sumo_dncimm.common.errors import InputError
from .roadframe import RoadGeometry

FRAME_RATE_SUPPORTED = 25  # [Hz] every highD recording; the filters are tuned to it

# Columns that must hold whole numbers (ids, frames, lanes, counts).
_TRACKS_INT = ("frame", "id", "laneId") + NEIGHBOUR_ID_COLUMNS
_TRACKS_META_INT = ("id", "initialFrame", "finalFrame", "numFrames", "drivingDirection",
                    "numLaneChanges")
_TRACKS_META_STR = ("class",)
_RECORDING_META_INT = ("id", "frameRate", "locationId", "numVehicles", "numCars", "numTrucks")
_RECORDING_META_STR = ("month", "weekDay", "startTime", "upperLaneMarkings", "lowerLaneMarkings")
VEHICLE_CLASSES = ("Car", "Truck")

# A vehicle whose mean speed is below this is not checked against its direction:
# in a standstill the sign of xVelocity is noise.
_DIRECTION_CHECK_MIN_SPEED = 0.5  # [m/s]


@dataclass
class Recording:
    """A validated highD recording.

    ``tracks`` holds the 25 columns of ``XX_tracks.csv`` sorted by (id, frame);
    ``tracks_meta`` is indexed by track id; ``road`` is the geometry of both
    carriageways taken from the lane markings.
    """

    rid: str
    folder: Path
    meta: dict
    tracks_meta: pd.DataFrame
    tracks: pd.DataFrame
    road: RoadGeometry

    @property
    def frame_rate(self) -> int:
        return int(self.meta["frameRate"])

    def path(self, kind: str) -> Path:
        template = {"recordingMeta": RECORDING_META_FILE, "tracksMeta": TRACKS_META_FILE,
                    "tracks": TRACKS_FILE}[kind]
        return self.folder / template.format(rid=self.rid)


def _line(index: int) -> int:
    """1-based line number in the file of 0-based data row ``index`` (header is line 1)."""
    return int(index) + 2


def _read_csv(path: Path, columns: tuple[str, ...], string_columns: tuple[str, ...]) -> pd.DataFrame:
    if not path.exists():
        raise InputError("file not found", file=path,
                         expected=f"the highD file {path.name} in {path.parent}")
    if path.stat().st_size == 0:
        raise InputError("file is empty", file=path, expected="a header line and data rows")
    try:
        # The pyarrow engine reads a highD-size file (1M rows) in about a second.
        df = pd.read_csv(path, engine="pyarrow", dtype={c: "string" for c in string_columns})
    except Exception as exc:  # malformed CSV: ragged rows, binary data, ...
        raise InputError(f"not a readable CSV file ({str(exc).splitlines()[0]})", file=path,
                         expected="comma-separated values with a header line") from None
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise InputError(f"missing column(s) {', '.join(missing)}", file=path, row=1,
                         column=missing[0], expected="the header " + ",".join(columns))
    if len(df) == 0:
        raise InputError("no data rows", file=path, expected="at least one row after the header")
    return df


def _check_numeric(df: pd.DataFrame, path: Path, columns, integer_columns) -> pd.DataFrame:
    """Make every listed column a finite float64/int64 array, or say where it is not."""
    out = {}
    for col in columns:
        raw = df[col]
        if raw.dtype.kind in "fiub":
            values = raw.to_numpy(dtype=np.float64, na_value=np.nan)
            bad = ~np.isfinite(values)
            if bad.any():
                i = int(np.flatnonzero(bad)[0])
                what = "empty" if np.isnan(values[i]) else f"'{values[i]}'"
                raise InputError(f"value is {what}", file=path, row=_line(i), column=col,
                                 expected="a finite number")
        else:
            text = raw.astype("string")
            values = pd.to_numeric(text, errors="coerce").to_numpy(dtype=np.float64,
                                                                    na_value=np.nan)
            bad = ~np.isfinite(values)
            if bad.any():
                i = int(np.flatnonzero(bad)[0])
                shown = text.iloc[i]
                what = "empty" if pd.isna(shown) or str(shown).strip() == "" else f"'{shown}'"
                raise InputError(f"value is {what}", file=path, row=_line(i), column=col,
                                 expected="a finite number")
        if col in integer_columns:
            frac = values != np.round(values)
            if frac.any():
                i = int(np.flatnonzero(frac)[0])
                raise InputError(f"value '{values[i]}' is not a whole number", file=path,
                                 row=_line(i), column=col, expected="an integer")
            out[col] = values.astype(np.int64)
        else:
            out[col] = values
    return pd.DataFrame(out)


def _check_strings(df: pd.DataFrame, path: Path, columns) -> dict:
    out = {}
    for col in columns:
        text = df[col].astype("string")
        empty = text.isna() | (text.str.strip() == "")
        if empty.any():
            i = int(np.flatnonzero(empty.to_numpy())[0])
            raise InputError("value is empty", file=path, row=_line(i), column=col,
                             expected="a non-empty text")
        out[col] = text.str.strip().to_numpy(dtype=object)
    return out


def parse_markings(text: str, path: Path, column: str) -> np.ndarray:
    """Parse ``'13.55;17.45;21.03'`` into increasing y values, or raise."""
    parts = [p.strip() for p in str(text).split(";")]
    try:
        values = np.array([float(p) for p in parts], dtype=np.float64)
    except ValueError:
        raise InputError(f"lane markings '{text}' are not numbers", file=path, row=2,
                         column=column, expected="y values in metres separated by ';'") from None
    if len(values) < 2:
        raise InputError(f"lane markings '{text}' give no lane", file=path, row=2, column=column,
                         expected="at least two y values (the carriageway's edges)")
    if not np.all(np.isfinite(values)):
        raise InputError(f"lane markings '{text}' are not finite", file=path, row=2,
                         column=column, expected="finite y values")
    if not np.all(np.diff(values) > 0):
        raise InputError(f"lane markings '{text}' do not increase", file=path, row=2,
                         column=column, expected="strictly increasing y values")
    return values


def read_recording_meta(path: Path) -> dict:
    df = _read_csv(path, RECORDING_META_COLUMNS, _RECORDING_META_STR)
    if len(df) != 1:
        raise InputError(f"{len(df)} data rows", file=path, expected="exactly one row")
    numeric_cols = [c for c in RECORDING_META_COLUMNS if c not in _RECORDING_META_STR]
    nums = _check_numeric(df, path, numeric_cols, _RECORDING_META_INT)
    strs = _check_strings(df, path, _RECORDING_META_STR)
    meta = {c: nums[c].iloc[0].item() for c in numeric_cols}
    meta.update({c: strs[c][0] for c in _RECORDING_META_STR})
    if meta["frameRate"] != FRAME_RATE_SUPPORTED:
        raise InputError(f"frameRate is {meta['frameRate']}", file=path, row=2,
                         column="frameRate", expected=f"{FRAME_RATE_SUPPORTED} (highD's rate)")
    if not (meta["speedLimit"] > 0 or meta["speedLimit"] == -1):
        raise InputError(f"speedLimit is {meta['speedLimit']}", file=path, row=2,
                         column="speedLimit", expected="a speed in m/s, or -1 for none")
    upper = parse_markings(meta["upperLaneMarkings"], path, "upperLaneMarkings")
    lower = parse_markings(meta["lowerLaneMarkings"], path, "lowerLaneMarkings")
    if upper[-1] >= lower[0]:
        raise InputError(f"upper markings end at y={upper[-1]} but lower ones start at "
                         f"y={lower[0]}", file=path, row=2, column="lowerLaneMarkings",
                         expected="the lower carriageway below the upper one (larger y)")
    meta["upperLaneMarkings"], meta["lowerLaneMarkings"] = upper, lower
    return meta


def read_tracks_meta(path: Path) -> pd.DataFrame:
    df = _read_csv(path, TRACKS_META_COLUMNS, _TRACKS_META_STR)
    numeric_cols = [c for c in TRACKS_META_COLUMNS if c not in _TRACKS_META_STR]
    out = _check_numeric(df, path, numeric_cols, _TRACKS_META_INT)
    out["class"] = _check_strings(df, path, _TRACKS_META_STR)["class"]
    out = out[list(TRACKS_META_COLUMNS)]

    def fail(mask, column, message, expected):
        i = int(np.flatnonzero(mask)[0])
        raise InputError(message.format(v=out[column].iloc[i]), file=path, row=_line(i),
                         column=column, expected=expected)

    dup = out["id"].duplicated().to_numpy()
    if dup.any():
        fail(dup, "id", "track id {v} appears twice", "each track id once")
    for col in ("width", "height"):
        bad = (out[col] <= 0).to_numpy()
        if bad.any():
            fail(bad, col, "value {v} is not positive", "the vehicle's extent in metres (> 0)")
    bad = ~out["class"].isin(VEHICLE_CLASSES).to_numpy()
    if bad.any():
        fail(bad, "class", "class '{v}'", "Car or Truck")
    bad = ~out["drivingDirection"].isin((1, 2)).to_numpy()
    if bad.any():
        fail(bad, "drivingDirection", "drivingDirection {v}", "1 (upper, towards -x) or 2 (lower, towards +x)")
    bad = (out["initialFrame"] < 1).to_numpy()
    if bad.any():
        fail(bad, "initialFrame", "initialFrame {v}", "frames counted from 1")
    bad = (out["numFrames"] != out["finalFrame"] - out["initialFrame"] + 1).to_numpy()
    if bad.any():
        fail(bad, "numFrames", "numFrames {v} disagrees with initialFrame/finalFrame",
             "numFrames = finalFrame - initialFrame + 1")
    return out.set_index("id", drop=False)


def read_tracks(path: Path) -> pd.DataFrame:
    df = _read_csv(path, TRACKS_COLUMNS, ())
    out = _check_numeric(df, path, TRACKS_COLUMNS, _TRACKS_INT)
    for col in ("width", "height"):
        bad = (out[col] <= 0).to_numpy()
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise InputError(f"value {out[col].iloc[i]} is not positive", file=path,
                             row=_line(i), column=col, expected="the bounding box extent (> 0)")
    for col in NEIGHBOUR_ID_COLUMNS:
        bad = (out[col] < 0).to_numpy()
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise InputError(f"neighbour id {out[col].iloc[i]}", file=path, row=_line(i),
                             column=col, expected="a track id, or 0 for none")
    return out


def _check_tracks(tracks: pd.DataFrame, tracks_meta: pd.DataFrame, road: RoadGeometry,
                  path: Path, meta_path: Path) -> pd.DataFrame:
    """Cross-checks of the tracks against themselves, the markings and tracksMeta."""
    ids = tracks["id"].to_numpy()
    frames = tracks["frame"].to_numpy()
    # Keep the file's line numbers through the sort: they are what an error must name.
    order = np.lexsort((frames, ids))
    if not np.all(order[1:] > order[:-1]):
        tracks = tracks.iloc[order]
        ids, frames = ids[order], frames[order]
    line_of = lambda k: _line(order[k])  # noqa: E731  (row k of the sorted table)

    same = ids[1:] == ids[:-1]
    step = frames[1:] - frames[:-1]
    dup = same & (step == 0)
    if dup.any():
        k = int(np.flatnonzero(dup)[0]) + 1
        raise InputError(f"track {ids[k]} has frame {frames[k]} twice", file=path,
                         row=line_of(k), column="frame", expected="one row per (id, frame)")
    gap = same & (step != 1)
    if gap.any():
        k = int(np.flatnonzero(gap)[0]) + 1
        raise InputError(f"track {ids[k]} jumps from frame {frames[k - 1]} to {frames[k]}",
                         file=path, row=line_of(k), column="frame",
                         expected="consecutive frames within a track")
    bad = frames < 1
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise InputError(f"frame {frames[k]}", file=path, row=line_of(k), column="frame",
                         expected="frames counted from 1")

    starts = np.flatnonzero(np.r_[True, ~same])
    ends = np.r_[starts[1:], len(ids)] - 1
    track_ids = ids[starts]
    unknown = ~np.isin(track_ids, tracks_meta.index.to_numpy())
    if unknown.any():
        k = starts[int(np.flatnonzero(unknown)[0])]
        raise InputError(f"track {ids[k]} is not listed in {meta_path.name}", file=path,
                         row=line_of(k), column="id", expected="every track id in tracksMeta")
    absent = ~np.isin(tracks_meta.index.to_numpy(), track_ids)
    if absent.any():
        i = int(np.flatnonzero(absent)[0])
        raise InputError(f"track {tracks_meta.index[i]} has no rows in {path.name}",
                         file=meta_path, row=_line(i), column="id",
                         expected="rows in the tracks file for every listed track")

    meta = tracks_meta.loc[track_ids]
    meta_line = lambda tid: _line(tracks_meta.index.get_loc(tid))  # noqa: E731
    for col, got in (("initialFrame", frames[starts]), ("finalFrame", frames[ends]),
                     ("numFrames", ends - starts + 1)):
        bad = meta[col].to_numpy() != got
        if bad.any():
            j = int(np.flatnonzero(bad)[0])
            tid = track_ids[j]
            raise InputError(f"track {tid} has {col} {meta[col].iloc[j]} but its rows give {got[j]}",
                             file=meta_path, row=meta_line(tid), column=col,
                             expected=f"the value the rows of {path.name} give")

    direction = meta["drivingDirection"].to_numpy()
    n_rows = ends - starts + 1
    mean_vx = np.add.reduceat(tracks["xVelocity"].to_numpy(), starts) / n_rows
    wrong = ((direction == 1) & (mean_vx > _DIRECTION_CHECK_MIN_SPEED)) | \
            ((direction == 2) & (mean_vx < -_DIRECTION_CHECK_MIN_SPEED))
    if wrong.any():
        j = int(np.flatnonzero(wrong)[0])
        tid = track_ids[j]
        raise InputError(f"track {tid} has drivingDirection {direction[j]} but its mean "
                         f"xVelocity is {mean_vx[j]:+.2f} m/s", file=meta_path,
                         row=meta_line(tid), column="drivingDirection",
                         expected="1 for vehicles moving towards -x, 2 towards +x")

    row_dir = np.repeat(direction, n_rows)
    lane_id = tracks["laneId"].to_numpy()
    valid = road.lane_id_valid(row_dir, lane_id)
    if not valid.all():
        k = int(np.flatnonzero(~valid)[0])
        cw = road.carriageway(int(row_dir[k]))
        raise InputError(f"laneId {lane_id[k]} of track {ids[k]} (drivingDirection {row_dir[k]}) "
                         "lies outside its carriageway's markings", file=path, row=line_of(k),
                         column="laneId",
                         expected=f"one of {', '.join(map(str, cw.lane_ids))} for drivingDirection {row_dir[k]}")
    return tracks.reset_index(drop=True)


def _check_counts(meta: dict, tracks_meta: pd.DataFrame, path: Path) -> None:
    cls = tracks_meta["class"]
    for col, got in (("numVehicles", len(tracks_meta)), ("numCars", int((cls == "Car").sum())),
                     ("numTrucks", int((cls == "Truck").sum()))):
        if meta[col] != got:
            raise InputError(f"{col} is {meta[col]} but tracksMeta lists {got}", file=path, row=2,
                             column=col, expected="the count of tracks in tracksMeta")


def read_recording(folder: str | Path, rid: str) -> Recording:
    """Read and validate recording ``rid`` ('01'..'60') from ``folder``."""
    folder = Path(folder)
    paths = {k: folder / t.format(rid=rid) for k, t in (
        ("recordingMeta", RECORDING_META_FILE), ("tracksMeta", TRACKS_META_FILE),
        ("tracks", TRACKS_FILE))}
    meta = read_recording_meta(paths["recordingMeta"])
    road = RoadGeometry.from_markings(meta["upperLaneMarkings"], meta["lowerLaneMarkings"])
    tracks_meta = read_tracks_meta(paths["tracksMeta"])
    tracks = read_tracks(paths["tracks"])
    tracks = _check_tracks(tracks, tracks_meta, road, paths["tracks"], paths["tracksMeta"])
    _check_counts(meta, tracks_meta, paths["recordingMeta"])
    return Recording(rid=rid, folder=folder, meta=meta, tracks_meta=tracks_meta,
                     tracks=tracks, road=road)
