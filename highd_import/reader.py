"""Read one highD recording (the three CSV files) and validate it before use.

Everything that is wrong with the input is reported as an :class:`InputError` that
names the file, the line (header = line 1) and the column, and says what was
expected. What real highD contains is accepted: negative TTC, the sentinels (neighbour
id 0, dhw/thw/ttc 0, meta -1), more markings on one carriageway than the other
(location 6's merging lane), slow or stopped vehicles.
"""
from __future__ import annotations

import csv
import io
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.csv as pacsv

from .columns import (NEIGHBOUR_ID_COLUMNS, RECORDING_META_COLUMNS, RECORDING_META_FILE,
                      TRACKS_COLUMNS, TRACKS_FILE, TRACKS_META_COLUMNS, TRACKS_META_FILE)
from sumo_dncimm.common.errors import InputError

from . import plausibility as P
from .roadframe import RoadGeometry

FRAME_RATE_SUPPORTED = P.FRAME_RATE  # [Hz] every highD recording; the filters are tuned to it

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

    ``tracks`` holds the 25 columns of ``XX_tracks.csv`` (or those asked for) sorted by (id, frame);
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


# --- the bytes of a file ---------------------------------------------------------------
def _read_bytes(path: Path) -> bytes:
    """The whole file, checked to be UTF-8 text (the line and byte of the first byte
    that is not)."""
    if not path.exists():
        raise InputError("file not found", file=path,
                         expected=f"the highD file {path.name} in {path.parent}")
    if not path.is_file():
        raise InputError("is not a file", file=path, expected=f"the highD CSV file {path.name}")
    data = path.read_bytes()
    if not data:
        raise InputError("file is empty", file=path, row=1, expected="a header line and data rows")
    if not data.isascii():  # highD's files are ASCII: the full decode only runs when they are not
        try:
            data.decode("utf-8")
        except UnicodeDecodeError as exc:
            _encoding_error(path, data, exc.start)
    return data


def _header_fields(data: bytes) -> list[str]:
    end = data.find(b"\n")
    first = data[: end if end >= 0 else len(data)].decode("utf-8").rstrip("\r").lstrip("\ufeff")
    return next(csv.reader([first]), [])


def _encoding_error(path: Path, data: bytes, offset: int) -> None:
    line = data.count(b"\n", 0, offset) + 1
    start = data.rfind(b"\n", 0, offset) + 1
    column = None
    if line > 1:
        header = _header_fields(data)
        k = data.count(b",", start, offset)
        column = header[k] if k < len(header) else None
    raise InputError(f"byte 0x{data[offset]:02x} at byte {offset - start + 1} of the line "
                     f"(offset {offset} in the file) is not UTF-8 text", file=path, row=line,
                     column=column, expected="UTF-8 text (highD's files are plain ASCII)")


def _line_text(path: Path, line: int) -> str:
    """Text of 1-based ``line`` of a file already checked by :func:`_read_bytes` (error path)."""
    data = path.read_bytes()
    pos = 0
    for _ in range(line - 1):
        pos = data.index(b"\n", pos) + 1
    end = data.find(b"\n", pos)
    return data[pos: end if end >= 0 else len(data)].decode("utf-8").rstrip("\r")


def _cell_text(path: Path, line: int, column: str) -> str:
    header = _header_fields(path.read_bytes())
    fields = next(csv.reader([_line_text(path, line)]), [])
    k = header.index(column)
    return fields[k] if k < len(fields) else ""


def _shown(text: str, limit: int = 40) -> str:
    """A cell as one short line: odd characters escaped, long text cut."""
    text = text.encode("unicode_escape").decode("ascii")
    return text if len(text) <= limit else text[: limit - 3] + "..."


# --- CSV -> arrays -------------------------------------------------------------------------
_NUMBER = re.compile(r"\s*[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?\s*")


_BLOCK = 1 << 20  # [bytes] of CSV text parsed at a time (~8k rows of a tracks file; larger blocks
# cost more than they save: the reader reads several ahead, and what it frees stays in the process)
_CHUNK = 1 << 24  # [bytes] read at a time by the checks that scan a whole file


class _Head(io.RawIOBase):
    """The first ``size`` bytes of a file, read as pyarrow asks for them."""

    def __init__(self, path: Path, size: int):
        self.file, self.left = open(path, "rb"), size

    def readable(self) -> bool:
        return True

    def readinto(self, buffer) -> int:
        n = self.file.readinto(memoryview(buffer)[: self.left])
        self.left -= n
        return n

    def close(self) -> None:
        self.file.close()
        super().close()


def _check_text(path: Path) -> tuple[bytes, int, int, int]:
    """What :func:`_read_bytes` checks, read in chunks: (the first line, where the text ends
    without the blank lines at its very end, that end with the last line's line break,
    the line breaks before the text's end = its data rows if it parses)."""
    if not path.exists():
        raise InputError("file not found", file=path,
                         expected=f"the highD file {path.name} in {path.parent}")
    if not path.is_file():
        raise InputError("is not a file", file=path, expected=f"the highD CSV file {path.name}")
    first, size, text_end, after, checked = b"", 0, 0, b"", False
    breaks = trailing = 0  # line breaks in all, and in the blank lines at the end
    with open(path, "rb") as f:
        while chunk := f.read(_CHUNK):
            if not checked and not chunk.isascii():  # highD's files are ASCII: the full check only where not
                _read_bytes(path)
                checked = True
            if b"\n" not in first:
                first += chunk[: chunk.find(b"\n") + 1 or len(chunk)]
            kept = len(chunk.rstrip(b"\r\n"))
            n = chunk.count(b"\n")
            if kept:  # the last chunk with text: where it ends, and what follows it
                text_end, after = size + kept, chunk[kept:kept + 2]
                trailing = n - chunk.count(b"\n", 0, kept)
            else:
                after += chunk[:2 - len(after)] if len(after) < 2 else b""
                trailing += n
            breaks += n
            size += len(chunk)
    if not size:
        raise InputError("file is empty", file=path, row=1, expected="a header line and data rows")
    return first, text_end, text_end + (2 if after == b"\r\n" else 1 if after else 0), breaks - trailing


def _read_csv(path: Path, columns: tuple[str, ...], string_columns: tuple[str, ...]) -> dict:
    """Columns of a highD CSV file: float64 arrays (NaN where a cell is empty) and, for
    ``string_columns``, object arrays. Every failure names the line (and column).

    The text is parsed in blocks (:data:`_BLOCK`), each block's columns converted as they
    come: neither the whole text nor pyarrow's table of the whole file is held at once
    (a 4.7M-row tracks file: 570 MB of text and a 950 MB table), only the arrays."""
    first, text_end, end, rows = _check_text(path)
    header = _header_fields(first)
    twice = [c for c in columns if header.count(c) > 1]
    if twice:
        raise InputError(f"column '{twice[0]}' appears twice in the header", file=path, row=1,
                         column=twice[0], expected="the header " + ",".join(columns))
    missing = [c for c in columns if c not in header]
    if missing:
        raise InputError(f"missing column(s) {', '.join(missing)}", file=path, row=1,
                         column=missing[0], expected="the header " + ",".join(columns))
    numeric = [c for c in columns if c not in string_columns]
    types = {c: pa.float64() for c in numeric} | {c: pa.string() for c in string_columns}
    if not 0 <= first.find(b"\n") < text_end:
        raise InputError("no data rows", file=path, row=2, expected="at least one row after the header")
    # Filled block by block: arrays joined from blocks would hold every column twice (the
    # blocks' memory is not given back to the system), the whole file's table a third time.
    out = {c: np.empty(rows, np.float64 if c in numeric else object) for c in list(numeric) + list(string_columns)}
    n = 0
    source = _Head(path, end)  # blank lines at the very end are harmless: left out
    try:
        # pyarrow's reader takes a highD-size file (1M rows) in well under a second. A blank
        # line is an error, not skipped, and a value may not hold a line break: so data row
        # i is line i + 2 of the file, as every error names it.
        reader = pacsv.open_csv(
            pa.PythonFile(source, mode="r"), read_options=pacsv.ReadOptions(block_size=_BLOCK, use_threads=False),
            parse_options=pacsv.ParseOptions(ignore_empty_lines=False, newlines_in_values=False),
            convert_options=pacsv.ConvertOptions(column_types=types, include_columns=list(columns)))
        for batch in reader:
            k = batch.num_rows
            if n + k > len(out[columns[0]]):  # more rows than line feeds (a bare CR ends a line too)
                out = {c: np.concatenate([v[:n], np.empty(n + k, v.dtype)]) for c, v in out.items()}
            for c in out:
                col = batch.column(c)
                out[c][n:n + k] = col.to_pylist() if c in string_columns else col.to_numpy(zero_copy_only=False)
            n += k
            del batch, col
    except (pa.ArrowInvalid, pa.ArrowTypeError) as exc:
        source.close()
        _diagnose(path, _read_bytes(path), header, str(exc))  # the error path: the whole text
        raise InputError(f"not a readable CSV file ({_shown(str(exc).splitlines()[0], 120)})",
                         file=path, expected="comma-separated values with a header line") from None
    source.close()
    if n < len(out[columns[0]]):
        out = {c: v[:n].copy() for c, v in out.items()}
    if len(out[columns[0]]) == 0:
        raise InputError("no data rows", file=path, row=2, expected="at least one row after the header")
    # pyarrow's allocator keeps freed memory for reuse: give it back, or it stays in the
    # process through every later step of the import.
    pa.default_memory_pool().release_unused()
    return out


def _diagnose(path: Path, data: bytes, header: list[str], message: str) -> None:
    """Find the line pyarrow stumbled on (error path only: a Python scan of the file)."""
    conversion = re.search(r"CSV column #(\d+): .*invalid value '(.*)'", message)
    if conversion:  # a cell that is no number: its column is named, find its line
        column = header[int(conversion.group(1))] if int(conversion.group(1)) < len(header) else None
        if column is not None:
            k = header.index(column)
            for line, fields in _csv_lines(data):
                if len(fields) > k and (fields[k] == conversion.group(2) or (
                        not _NUMBER.fullmatch(fields[k]) and fields[k].strip() not in _NULL_TEXT)):
                    raise InputError(f"value '{_shown(fields[k])}' is not a number", file=path,
                                     row=line, column=column, expected="a finite number")
    for line, fields in _csv_lines(data):
        if fields in ([], [""]) and len(header) > 1:
            raise InputError("blank line", file=path, row=line,
                             expected="a header line, then one data row per line")
        if len(fields) < len(header):
            raise InputError(f"the line has {len(fields)} fields, the header {len(header)}",
                             file=path, row=line, column=header[len(fields)],
                             expected="one value per column (a truncated or ragged line?)")
        if len(fields) > len(header):
            raise InputError(f"the line has {len(fields)} fields, the header {len(header)}",
                             file=path, row=line, expected="one value per column of the header")


_NULL_TEXT = frozenset(pacsv.ConvertOptions().null_values) | {"inf", "-inf", "+inf", "Inf", "-Inf",
                                                               "infinity", "-infinity", "Infinity",
                                                               "-Infinity"}


def _csv_lines(data: bytes):
    """(line number, fields) of every data line; comma splitting unless the file quotes."""
    text = data.decode("utf-8")
    if '"' in text:
        reader = csv.reader(io.StringIO(text, newline=""))
        next(reader, None)
        for fields in reader:
            yield reader.line_num, fields
        return
    lines = text.rstrip("\r\n").split("\n")
    for k, line in enumerate(lines[1:], start=2):
        yield k, line.rstrip("\r").split(",")


def _check_numeric(cols: dict, path: Path, columns, integer_columns) -> dict:
    """Every listed column finite and, where asked, whole; integer columns become int64."""
    for col in columns:
        values = cols[col]
        bad = ~np.isfinite(values)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            if _line_text(path, _line(i)).strip() == "":
                raise InputError("blank line", file=path, row=_line(i),
                                 expected="a header line, then one data row per line")
            raw = _cell_text(path, _line(i), col)
            what = "empty" if raw.strip() == "" else f"'{_shown(raw)}'"
            raise InputError(f"value is {what}", file=path, row=_line(i), column=col,
                             expected="a finite number")
        if col in integer_columns:
            frac = values != np.round(values)
            if frac.any():
                i = int(np.flatnonzero(frac)[0])
                raise InputError(f"value '{values[i]}' is not a whole number", file=path,
                                 row=_line(i), column=col, expected="an integer")
    return cols


def _check_ranges(cols: dict, path: Path, ranges: dict) -> None:
    """Each column within its plausibility range (:mod:`highd_import.plausibility`)."""
    for col, r in ranges.items():
        v = cols[col]
        bad = (v < r.lo) | (v > r.hi)
        if r.sentinel is not None:
            bad &= v != r.sentinel
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise InputError(f"value {_number(v[i])} is implausible", file=path, row=_line(i),
                             column=col, expected=r.describe() + (f"; {r.note}" if r.note else ""))


def _number(v: float) -> str:
    return f"{int(v)}" if float(v).is_integer() and abs(v) < 1e15 else f"{v:.6g}"


def _as_frame(cols: dict, columns, integer_columns) -> pd.DataFrame:
    """The columns as a frame, moved out of ``cols`` one at a time (emptied): a frame
    built from the whole dict at once holds every column twice while it is made."""
    out = pd.DataFrame(index=pd.RangeIndex(len(cols[columns[0]])))
    for c in columns:
        v = cols.pop(c)
        out[c] = v.astype(np.int64) if c in integer_columns else v
        del v
    return out


def _check_strings(cols: dict, path: Path, columns) -> dict:
    out = {}
    for col in columns:
        text = cols[col]
        empty = np.array([v is None or str(v).strip() == "" for v in text], dtype=bool)
        if empty.any():
            i = int(np.flatnonzero(empty)[0])
            raise InputError("value is empty", file=path, row=_line(i), column=col,
                             expected="a non-empty text")
        out[col] = np.array([str(v).strip() for v in text], dtype=object)
    return out


def parse_markings(text: str, path: Path, column: str) -> np.ndarray:
    """Parse ``'13.55;17.45;21.03'`` into increasing y values of a plausible road, or raise."""
    parts = [p.strip() for p in str(text).split(";")]
    try:
        values = np.array([float(p) for p in parts], dtype=np.float64)
    except ValueError:
        raise InputError(f"lane markings '{_shown(text)}' are not numbers", file=path, row=2,
                         column=column, expected="y values in metres separated by ';'") from None
    if len(values) < 2:
        raise InputError(f"lane markings '{_shown(text)}' give no lane", file=path, row=2, column=column,
                         expected="at least two y values (the carriageway's edges)")
    if not np.all(np.isfinite(values)):
        raise InputError(f"lane markings '{_shown(text)}' are not finite", file=path, row=2,
                         column=column, expected="finite y values")
    if not np.all(np.diff(values) > 0):
        raise InputError(f"lane markings '{_shown(text)}' do not increase", file=path, row=2,
                         column=column, expected="strictly increasing y values")
    lo, hi = 0.0, P.MARKING_Y_MAX
    if values[0] < lo or values[-1] > hi:
        raise InputError(f"lane markings '{_shown(text)}' lie outside the image", file=path, row=2,
                         column=column, expected=f"y values from {lo:g} to {hi:g} m")
    n = len(values) - 1
    if not P.LANES_PER_CARRIAGEWAY[0] <= n <= P.LANES_PER_CARRIAGEWAY[1]:
        raise InputError(f"lane markings '{_shown(text)}' give {n} lanes", file=path, row=2,
                         column=column, expected="{}-{} lanes per carriageway".format(*P.LANES_PER_CARRIAGEWAY))
    widths = np.diff(values)
    bad = (widths < P.LANE_WIDTH[0]) | (widths > P.LANE_WIDTH[1])
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise InputError(f"lane markings '{_shown(text)}' give a lane {widths[k]:.2f} m wide "
                         f"(between y={values[k]:g} and y={values[k + 1]:g})", file=path, row=2,
                         column=column, expected="lanes {:g}-{:g} m wide".format(*P.LANE_WIDTH))
    return values


_MONTH = re.compile(r"(\d{1,2})\.(\d{4})")
_TIME = re.compile(r"(\d{1,2}):(\d{2})")


def _check_meta_text(meta: dict, path: Path) -> None:
    m = _MONTH.fullmatch(meta["month"])
    if not m or not 1 <= int(m.group(1)) <= 12:
        raise InputError(f"month '{_shown(meta['month'])}'", file=path, row=2, column="month",
                         expected="MM.YYYY, e.g. 09.2017")
    if meta["weekDay"] not in P.WEEKDAYS:
        raise InputError(f"weekDay '{_shown(meta['weekDay'])}'", file=path, row=2, column="weekDay",
                         expected=", ".join(P.WEEKDAYS))
    m = _TIME.fullmatch(meta["startTime"])
    if not m or int(m.group(1)) > 23 or int(m.group(2)) > 59:
        raise InputError(f"startTime '{_shown(meta['startTime'])}'", file=path, row=2,
                         column="startTime", expected="hh:mm, e.g. 08:38")


def read_recording_meta(path: Path) -> dict:
    cols = _read_csv(path, RECORDING_META_COLUMNS, _RECORDING_META_STR)
    rows = len(cols["id"])
    if rows != 1:
        raise InputError(f"{rows} data rows", file=path, row=3,
                         expected="exactly one row after the header")
    numeric_cols = [c for c in RECORDING_META_COLUMNS if c not in _RECORDING_META_STR]
    _check_numeric(cols, path, numeric_cols, _RECORDING_META_INT)
    _check_ranges(cols, path, P.RECORDING_META)
    strs = _check_strings(cols, path, _RECORDING_META_STR)
    meta = {c: (int(cols[c][0]) if c in _RECORDING_META_INT else float(cols[c][0]))
            for c in numeric_cols}
    meta.update({c: strs[c][0] for c in _RECORDING_META_STR})
    _check_meta_text(meta, path)
    upper = parse_markings(meta["upperLaneMarkings"], path, "upperLaneMarkings")
    lower = parse_markings(meta["lowerLaneMarkings"], path, "lowerLaneMarkings")
    if upper[-1] >= lower[0]:
        raise InputError(f"upper markings end at y={upper[-1]} but lower ones start at "
                         f"y={lower[0]}", file=path, row=2, column="lowerLaneMarkings",
                         expected="the lower carriageway below the upper one (larger y)")
    if lower[0] - upper[-1] > P.MEDIAN_MAX:
        raise InputError(f"the median between y={upper[-1]} and y={lower[0]} is "
                         f"{lower[0] - upper[-1]:.2f} m wide", file=path, row=2,
                         column="lowerLaneMarkings", expected=f"at most {P.MEDIAN_MAX:g} m")
    meta["upperLaneMarkings"], meta["lowerLaneMarkings"] = upper, lower
    return meta


def last_frame(meta: dict) -> int:
    """The last frame a track of the recording may have (duration x frameRate + slack)."""
    return int(round(meta["duration"] * meta["frameRate"])) + P.FRAME_SLACK


def read_tracks_meta(path: Path) -> pd.DataFrame:
    cols = _read_csv(path, TRACKS_META_COLUMNS, _TRACKS_META_STR)
    numeric_cols = [c for c in TRACKS_META_COLUMNS if c not in _TRACKS_META_STR]
    _check_numeric(cols, path, numeric_cols, _TRACKS_META_INT)
    _check_ranges(cols, path, P.TRACKS_META)
    out = _as_frame(cols, numeric_cols, _TRACKS_META_INT)
    out["class"] = _check_strings(cols, path, _TRACKS_META_STR)["class"]
    out = out[list(TRACKS_META_COLUMNS)]

    def fail(mask, column, message, expected):
        i = int(np.flatnonzero(mask)[0])
        raise InputError(message.format(v=_shown(str(out[column].iloc[i]))), file=path,
                         row=_line(i), column=column, expected=expected)

    dup = out["id"].duplicated().to_numpy()
    if dup.any():
        fail(dup, "id", "track id {v} appears twice", "each track id once")
    bad = ~out["class"].isin(VEHICLE_CLASSES).to_numpy()
    if bad.any():
        fail(bad, "class", "class '{v}'", "Car or Truck")
    bad = ~out["drivingDirection"].isin((1, 2)).to_numpy()
    if bad.any():
        fail(bad, "drivingDirection", "drivingDirection {v}", "1 (upper, towards -x) or 2 (lower, towards +x)")
    bad = (out["numFrames"] != out["finalFrame"] - out["initialFrame"] + 1).to_numpy()
    if bad.any():
        fail(bad, "numFrames", "numFrames {v} disagrees with initialFrame/finalFrame",
             "numFrames = finalFrame - initialFrame + 1")
    lo, mean, hi = (out[c].to_numpy() for c in ("minXVelocity", "meanXVelocity", "maxXVelocity"))
    tol = P.MEAN_SPEED_TOLERANCE
    bad = mean < lo - tol
    if bad.any():
        fail(bad, "meanXVelocity", "meanXVelocity {v} is below minXVelocity", "min <= mean <= max")
    bad = hi < mean - tol
    if bad.any():
        fail(bad, "maxXVelocity", "maxXVelocity {v} is below meanXVelocity", "min <= mean <= max")
    return out.set_index("id", drop=False)


# What the cross-checks of the tracks (_check_tracks) read, besides the columns kept.
_TRACKS_CHECKED = ("frame", "id", "y", "height", "xVelocity", "laneId") + NEIGHBOUR_ID_COLUMNS


def read_tracks(path: Path, keep: tuple[str, ...] = TRACKS_COLUMNS) -> pd.DataFrame:
    """The tracks file, every column validated; the frame holds ``keep`` and the columns
    the cross-checks still read (the others are dropped as soon as they are checked)."""
    cols = _read_csv(path, TRACKS_COLUMNS, ())
    _check_numeric(cols, path, TRACKS_COLUMNS, _TRACKS_INT)
    _check_ranges(cols, path, P.TRACKS)
    wanted = [c for c in TRACKS_COLUMNS if c in keep or c in _TRACKS_CHECKED]
    for c in set(TRACKS_COLUMNS) - set(wanted):
        del cols[c]
    return _as_frame(cols, wanted, _TRACKS_INT)


def _check_tracks(tracks: pd.DataFrame, tracks_meta: pd.DataFrame, road: RoadGeometry,
                  path: Path, meta_path: Path, final_frame: int | None = None) -> pd.DataFrame:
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
    if final_frame is not None and frames.max() > final_frame:
        k = int(np.argmax(frames))
        raise InputError(f"frame {frames[k]} lies after the end of the recording", file=path,
                         row=line_of(k), column="frame",
                         expected=f"at most {final_frame} (recordingMeta's duration x frameRate, "
                                  f"+ {P.FRAME_SLACK} frames)")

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
    vx = tracks["xVelocity"].to_numpy()
    mean_vx = np.add.reduceat(vx, starts) / n_rows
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
    upper = row_dir == 1
    backwards = np.where(upper, vx, -vx) > P.REVERSE_SPEED_MAX
    if backwards.any():
        k = int(np.flatnonzero(backwards)[0])
        raise InputError(f"xVelocity {vx[k]:+.2f} m/s runs against drivingDirection {row_dir[k]} "
                         f"of track {ids[k]}", file=path, row=line_of(k), column="xVelocity",
                         expected=f"at most {P.REVERSE_SPEED_MAX:g} m/s against the driving direction")

    cy = tracks["y"].to_numpy() + 0.5 * tracks["height"].to_numpy()
    up, lo = road.upper.markings, road.lower.markings
    y_lo = np.where(upper, up[0], lo[0]) - P.ROAD_Y_MARGIN
    y_hi = np.where(upper, up[-1], lo[-1]) + P.ROAD_Y_MARGIN
    off = (cy < y_lo) | (cy > y_hi)
    if off.any():
        k = int(np.flatnonzero(off)[0])
        raise InputError(f"the centre of track {ids[k]} (y + height/2 = {cy[k]:.2f} m) lies off its "
                         "carriageway", file=path, row=line_of(k), column="y",
                         expected=f"a centre between y={y_lo[k]:g} and y={y_hi[k]:g} m (its "
                                  f"carriageway's markings +- {P.ROAD_Y_MARGIN:g} m)")

    lane_id = tracks["laneId"].to_numpy()
    valid = road.lane_id_valid(row_dir, lane_id)
    if not valid.all():
        k = int(np.flatnonzero(~valid)[0])
        cw = road.carriageway(int(row_dir[k]))
        raise InputError(f"laneId {lane_id[k]} of track {ids[k]} (drivingDirection {row_dir[k]}) "
                         "lies outside its carriageway's markings", file=path, row=line_of(k),
                         column="laneId",
                         expected=f"one of {', '.join(map(str, cw.lane_ids))} for drivingDirection {row_dir[k]}")
    _check_neighbours(tracks, ids, frames, row_dir, track_ids, frames[starts], frames[ends],
                      direction, path, line_of)
    return tracks.reset_index(drop=True)


def _check_neighbours(tracks, ids, frames, row_dir, track_ids, first, last, direction, path,
                      line_of) -> None:
    """Each neighbour id is 0 or a track on the same carriageway, in view at that frame."""
    n = int(track_ids.max()) + 1
    first_of = np.full(n, np.iinfo(np.int64).max)
    last_of = np.full(n, -1)
    dir_of = np.zeros(n, dtype=np.int64)
    first_of[track_ids], last_of[track_ids], dir_of[track_ids] = first, last, direction
    for col in NEIGHBOUR_ID_COLUMNS:
        v = tracks[col].to_numpy()
        rows = np.flatnonzero(v)
        if len(rows) == 0:
            continue
        nb = v[rows]
        ok_id = nb < n
        nbc = np.where(ok_id, nb, 0)
        f = frames[rows]
        bad = ~ok_id | (f < first_of[nbc]) | (f > last_of[nbc]) | (dir_of[nbc] != row_dir[rows]) | \
            (nb == ids[rows])
        if not bad.any():
            continue
        j = int(np.flatnonzero(bad)[0])
        k, other = int(rows[j]), int(nb[j])
        if other == ids[k]:
            why = f"is track {other} itself"
        elif other >= n or last_of[other] < 0:
            why = f"{other} is not a track of tracksMeta"
        elif dir_of[other] != row_dir[k]:
            why = f"track {other} drives on the other carriageway"
        else:
            why = f"track {other} is not in view at frame {frames[k]} (frames {first_of[other]}-{last_of[other]})"
        raise InputError(f"neighbour of track {ids[k]}: {why}", file=path, row=line_of(k),
                         column=col, expected="0, or a track on the same carriageway in view at that frame")


def _check_counts(meta: dict, tracks_meta: pd.DataFrame, path: Path) -> None:
    cls = tracks_meta["class"]
    for col, got in (("numVehicles", len(tracks_meta)), ("numCars", int((cls == "Car").sum())),
                     ("numTrucks", int((cls == "Truck").sum()))):
        if meta[col] != got:
            raise InputError(f"{col} is {meta[col]} but tracksMeta lists {got}", file=path, row=2,
                             column=col, expected="the count of tracks in tracksMeta")


def _check_recording_id(meta: dict, rid: str, path: Path) -> None:
    if not rid.isdigit() or meta["id"] != int(rid):
        raise InputError(f"recording id {meta['id']} but the file is named {path.name}", file=path,
                         row=2, column="id", expected=f"the number XX of the file names XX_*.csv ({rid})")


def _check_final_frames(tracks_meta: pd.DataFrame, final_frame: int, path: Path) -> None:
    late = (tracks_meta["finalFrame"] > final_frame).to_numpy()
    if late.any():
        i = int(np.flatnonzero(late)[0])
        raise InputError(f"finalFrame {tracks_meta['finalFrame'].iloc[i]} lies after the end of the "
                         "recording", file=path, row=_line(i), column="finalFrame",
                         expected=f"at most {final_frame} (recordingMeta's duration x frameRate, "
                                  f"+ {P.FRAME_SLACK} frames)")


def read_recording(folder: str | Path, rid: str, columns: tuple[str, ...] = TRACKS_COLUMNS) -> Recording:
    """Read and validate recording ``rid`` ('01'..'60') from ``folder``; ``columns``: those
    of the tracks to keep in ``Recording.tracks`` (all are validated; e.g.
    :data:`highd_import.prepare.PREPARE_COLUMNS`: what an import needs)."""
    folder = Path(folder)
    paths = {k: folder / t.format(rid=rid) for k, t in (
        ("recordingMeta", RECORDING_META_FILE), ("tracksMeta", TRACKS_META_FILE),
        ("tracks", TRACKS_FILE))}
    meta = read_recording_meta(paths["recordingMeta"])
    _check_recording_id(meta, rid, paths["recordingMeta"])
    road = RoadGeometry.from_markings(meta["upperLaneMarkings"], meta["lowerLaneMarkings"])
    final = last_frame(meta)
    tracks_meta = read_tracks_meta(paths["tracksMeta"])
    _check_final_frames(tracks_meta, final, paths["tracksMeta"])
    tracks = read_tracks(paths["tracks"], columns)
    tracks = _check_tracks(tracks, tracks_meta, road, paths["tracks"], paths["tracksMeta"], final)
    unwanted = [c for c in tracks.columns if c not in columns]
    if unwanted:
        tracks = tracks.drop(columns=unwanted)
    _check_counts(meta, tracks_meta, paths["recordingMeta"])
    return Recording(rid=rid, folder=folder, meta=meta, tracks_meta=tracks_meta,
                     tracks=tracks, road=road)
