"""Realism figures of a generated recording, computed from the written files only
(laneId, yVelocity, xVelocity, ... as an outsider would read them).

A lane change's lateral motion is the unbroken run of frames, around the
crossing, in which the lateral speed towards the new lane exceeds
``LAT_MOTION_THRESHOLD``; its duration is that run's length, its crossing
position the share of the run before the crossing frame.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from highd_import.columns import TRACKS_FILE, TRACKS_META_FILE

FRAME_RATE = 25  # [Hz]
LAT_MOTION_THRESHOLD = 0.1  # [m/s] lateral speed that counts as lateral motion
HORIZONS = (1, 2, 3)  # [s] before the crossing
HISTORY_SHORT = 1.0  # [s] history the project's protocol needs before a sample
HISTORY_LONG = 2.0  # [s] longer history asked for by downstream feature windows
INSERTED_WARN = 0.97  # [-] warn when fewer of the drawn vehicles could enter
SLOW_SPEED = 5.0  # [m/s] rows slower than this count as stop-and-go


def lane_change_events(tracks: pd.DataFrame) -> pd.DataFrame:
    """One row per laneId change: crossing frame and the lateral-motion figures.

    ``tracks`` must be sorted by id, then frame (as written). Columns: id, frame,
    duration [s] / peak [m/s] / crossingFraction (NaN when the motion run is cut by
    the track's ends or the crossing itself is slower than the threshold),
    motion{h}s (bool, NaN when h s before lies outside the track) and
    inTrack{h}s, history1s, history2s (bool).
    """
    tid = tracks["id"].to_numpy()
    lane = tracks["laneId"].to_numpy()
    vy = tracks["yVelocity"].to_numpy()
    cy = tracks["y"].to_numpy() + 0.5 * tracks["height"].to_numpy()
    n = len(tid)
    same = np.r_[False, tid[1:] == tid[:-1]]
    track_start = np.maximum.accumulate(np.where(~same, np.arange(n), 0))
    track_end = np.empty(n, dtype=np.int64)  # last row of each row's track
    starts = np.flatnonzero(~same)
    ends = np.r_[starts[1:], n] - 1
    track_end[:] = np.repeat(ends, np.diff(np.r_[starts, n]))
    cross = np.flatnonzero(same & np.r_[False, lane[1:] != lane[:-1]])
    sign = np.sign(cy[cross] - cy[cross - 1])

    out = {"id": tid[cross], "frame": tracks["frame"].to_numpy()[cross]}
    # Runs of lateral motion, separately for each sign of the lateral speed.
    duration = np.full(len(cross), np.nan)
    peak = np.full(len(cross), np.nan)
    frac = np.full(len(cross), np.nan)
    for sg in (1.0, -1.0):
        moving = vy * sg > LAT_MOTION_THRESHOLD
        run_start = moving & ~(np.r_[False, moving[:-1]] & same)
        run_id = np.cumsum(run_start) - 1
        first = np.flatnonzero(run_start)
        # a run ends where motion stops or the track ends
        last = np.flatnonzero(moving & ~(np.r_[moving[1:], False] & np.r_[same[1:], False]))
        ev = np.flatnonzero((sign == sg) & moving[cross])
        if len(ev) == 0:
            continue
        r = run_id[cross[ev]]
        s0, e0 = first[r], last[r]
        whole = (s0 > track_start[cross[ev]]) & (e0 < track_end[cross[ev]])
        abs_vy = np.abs(vy)
        run_peak = np.maximum.reduceat(np.where(moving, abs_vy, 0.0), first) if len(first) else first
        ev, s0, e0, r = ev[whole], s0[whole], e0[whole], r[whole]
        duration[ev] = (e0 - s0 + 1) / FRAME_RATE
        peak[ev] = run_peak[r]
        frac[ev] = (cross[ev] - s0) / (e0 - s0 + 1)
    out.update(duration=duration, peak=peak, crossingFraction=frac)
    for h in HORIZONS:
        j = cross - h * FRAME_RATE
        inside = j >= track_start[cross]
        motion = np.where(inside, np.abs(vy[np.maximum(j, 0)]) > LAT_MOTION_THRESHOLD, False)
        out[f"inTrack{h}s"] = inside
        out[f"motion{h}s"] = motion
    for name, hist in (("history1s", HISTORY_SHORT), ("history2s", HISTORY_LONG)):
        out[name] = cross - (HORIZONS[-1] + hist) * FRAME_RATE >= track_start[cross]
    return pd.DataFrame(out)


@dataclass
class RecordingStats:
    """Per-recording figures (from the written files) and how long generation took."""

    recording: str
    layout: str
    tracks: int
    rows: int
    cars: int
    trucks: int
    car_speed: float  # [m/s] mean over cars of their mean speed
    truck_speed: float  # [m/s]
    lc_vehicle_share: float  # [-] tracks with at least one laneId change
    lane_changes: int
    seconds: float = 0.0  # [s] wall time to simulate and write
    nudged_rows: int = 0  # rows moved <= 1 mm off a marking into SUMO's lane
    overlap_rows: int = 0  # rows whose preceding vehicle overlaps them (dhw 0)
    drawn: int = 0  # vehicles in the demand (warm-up included)
    departed: int = 0  # vehicles SUMO could insert (fewer: demand above capacity)
    mean_depart_delay: float = 0.0  # [s]
    collisions: int = 0
    congested: bool = False  # made with a downstream bottleneck and a demand above it
    mean_speed: float = 0.0  # [m/s] mean over tracks of their mean speed (highD's "mean speed per recording")
    slowest: float = 0.0  # [m/s] lowest speed in any row
    slow_share: float = 0.0  # [-] rows below SLOW_SPEED
    duration: float = 0.0  # [s] recorded
    events: pd.DataFrame = field(default_factory=pd.DataFrame, repr=False)

    @property
    def lane_changes_per_track(self) -> float:
        return self.lane_changes / max(self.tracks, 1)

    def line(self) -> str:
        """One human-readable line."""
        e = lane_change_summary(self.events)
        return (f"{self.recording} {self.layout}: {self.tracks} tracks ({self.cars} cars, "
                f"{self.trucks} trucks), {self.rows} rows; mean speed cars {self.car_speed:.1f} "
                f"/ trucks {self.truck_speed:.1f} / all {self.mean_speed:.1f} m/s, slowest "
                f"{self.slowest:.1f} m/s, {100 * self.slow_share:.1f}% of rows below {SLOW_SPEED:g} m/s; "
                f"{100 * self.lc_vehicle_share:.1f}% change "
                f"lanes ({self.lane_changes} changes); " + format_lane_change_summary(e)
                + f"; {self.seconds:.1f} s" + self._warnings())

    def _warnings(self) -> str:
        notes = []
        if self.drawn and self.departed < INSERTED_WARN * self.drawn and not self.congested:
            notes.append(f"only {self.departed} of {self.drawn} vehicles could enter: demand above capacity")
        if self.collisions:
            notes.append(f"{self.collisions} collisions")
        return "".join(f"; WARNING {n}" for n in notes)


def lane_change_summary(events: pd.DataFrame) -> dict:
    """Medians / IQR / shares over a table from :func:`lane_change_events`."""
    if events is None or len(events) == 0:
        return {"events": 0}
    d = events["duration"].dropna()
    q = np.percentile(d, [25, 50, 75]) if len(d) else [np.nan] * 3
    out = {
        "events": len(events),
        "measured": len(d),
        "duration_median": q[1], "duration_q25": q[0], "duration_q75": q[2],
        "peak_median": float(events["peak"].median()),
        "crossing_fraction_median": float(events["crossingFraction"].median()),
        "history1s": float(events["history1s"].mean()),
        "history2s": float(events["history2s"].mean()),
    }
    for h in HORIZONS:
        inside = events[f"inTrack{h}s"].to_numpy(bool)
        out[f"motion{h}s"] = float(events[f"motion{h}s"].to_numpy(bool)[inside].mean()) if inside.any() else np.nan
    return out


def format_lane_change_summary(s: dict) -> str:
    """The lane-change part of a stats line."""
    if s.get("events", 0) == 0:
        return "no lane changes"
    return (f"LC duration median {s['duration_median']:.1f} s (IQR {s['duration_q25']:.1f}-"
            f"{s['duration_q75']:.1f}, n={s['measured']}), peak |vy| {s['peak_median']:.2f} m/s, "
            f"crossing at {s['crossing_fraction_median']:.2f} of the manoeuvre; "
            f"|vy|>{LAT_MOTION_THRESHOLD} at 1/2/3 s before: {100 * s['motion1s']:.0f}/"
            f"{100 * s['motion2s']:.0f}/{100 * s['motion3s']:.0f}%; 3 s sample with 1/2 s "
            f"history in track: {100 * s['history1s']:.0f}/{100 * s['history2s']:.0f}%")


def recording_stats(out_dir: Path, rid: str, layout: str, **diagnostics) -> RecordingStats:
    """Read recording ``rid`` back from ``out_dir`` and compute its figures;
    ``diagnostics`` (wall time, insertion counts, ...) are passed through."""
    tracks = pd.read_csv(Path(out_dir) / TRACKS_FILE.format(rid=rid))
    meta = pd.read_csv(Path(out_dir) / TRACKS_META_FILE.format(rid=rid))
    speed = tracks["xVelocity"].abs().groupby(tracks["id"]).mean()
    cls = meta.set_index("id")["class"].reindex(speed.index)
    tid = tracks["id"].to_numpy()
    lane = tracks["laneId"].to_numpy()
    changed = np.r_[False, (tid[1:] == tid[:-1]) & (lane[1:] != lane[:-1])]
    changes = pd.Series(changed.astype(int)).groupby(tid).sum()
    events = lane_change_events(tracks)
    frames = tracks["frame"].max() - tracks["frame"].min() + 1 if len(tracks) else 0
    return RecordingStats(
        recording=rid, layout=layout, tracks=len(meta), rows=len(tracks),
        cars=int((meta["class"] == "Car").sum()), trucks=int((meta["class"] == "Truck").sum()),
        car_speed=float(speed[cls == "Car"].mean()), truck_speed=float(speed[cls == "Truck"].mean()),
        lc_vehicle_share=float((changes > 0).mean()), lane_changes=int(changes.sum()),
        mean_speed=float(meta["meanXVelocity"].mean()), slowest=float(tracks["xVelocity"].abs().min()),
        slow_share=float((tracks["xVelocity"].abs() < SLOW_SPEED).mean()), duration=frames / FRAME_RATE,
        events=events, **diagnostics)


def format_stats(stats: list[RecordingStats]) -> str:
    """Per-recording lines and a pooled line over all recordings."""
    lines = [s.line() for s in stats]
    if len(stats) > 1:
        events = pd.concat([s.events for s in stats], ignore_index=True)
        tracks = sum(s.tracks for s in stats)
        cars = sum(s.cars for s in stats)
        lines.append(
            f"all: {tracks} tracks ({100 * cars / max(tracks, 1):.0f}% cars), "
            f"{sum(s.rows for s in stats)} rows, "
            f"{100 * sum(s.lc_vehicle_share * s.tracks for s in stats) / max(tracks, 1):.1f}% change "
            f"lanes; " + format_lane_change_summary(lane_change_summary(events)))
    return "\n".join(lines)
