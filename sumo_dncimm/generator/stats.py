"""Realism figures of a generated recording, computed from the written files only
(laneId, x, y, yVelocity, xVelocity, ... as an outsider would read them).

A lane change's lateral motion is the unbroken run of frames, around the
crossing, in which the lateral speed (the yVelocity column) towards the new lane
exceeds ``LAT_MOTION_THRESHOLD``; its duration is that run's length, its crossing
position the share of the run before the crossing frame.

Lane keeping (LK) rows are those at least ``LK_MARGIN`` from every crossing of their
track and from its ends (a manoeuvre may cross outside the section), outside
abandoned excursions. On them: the spread of the written centre's
offset from its lane centre (sd), and the lateral-speed noise, the sd of the 5-frame
least-squares slope of the written y (what a tracker differentiating positions sees).
An abandoned manoeuvre is a run of frames whose offset, smoothed over
``SMOOTH_FRAMES``, leaves ``ABANDON_RETURN`` of the lane centre, reaches
``ABANDON_DETECT`` and comes back, inside the track, with no laneId change in the run
or within ``LK_MARGIN`` of it (a driver holding an offset is not one). Overlapping boxes: pairs
of vehicles whose written boxes intersect in a frame.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from highd_import.columns import RECORDING_META_FILE, TRACKS_FILE, TRACKS_META_FILE

FRAME_RATE = 25  # [Hz]
LAT_MOTION_THRESHOLD = 0.1  # [m/s] lateral speed that counts as lateral motion
HORIZONS = (1, 2, 3)  # [s] before the crossing
HISTORY_SHORT = 1.0  # [s] history the project's protocol needs before a sample
HISTORY_LONG = 2.0  # [s] longer history asked for by downstream feature windows
INSERTED_WARN = 0.97  # [-] warn when fewer of the drawn vehicles could enter
SLOW_SPEED = 5.0  # [m/s] rows slower than this count as stop-and-go
LK_MARGIN = 3.0  # [s] lane-keeping rows lie at least this far from any crossing of their track
ABANDON_DETECT = 0.9  # [m] smoothed offset from the lane centre that counts as a manoeuvre begun ...
ABANDON_RETURN = 0.3  # [m] ... by a driver who left from and returned to within this of the centre
SMOOTH_FRAMES = 9  # [frames] centred moving average before the abandonment test (noise)
SLOPE_FRAMES = 5  # [frames] least-squares slope of y for the lateral-speed noise
HOLD_OFFSET = 1.0  # [m] lane-keeping rows farther off the centre: SUMO holding a partial change
SPEED_STEP = 0.1  # [m/s] a change of yVelocity from one frame to the next counted as a step (2.5 m/s^2)


def _lane_centres(markings_up: list[float], markings_lo: list[float]) -> np.ndarray:
    """Image y of the centre of every laneId (NaN for the strips off the lanes)."""
    up, lo = np.asarray(markings_up, float), np.asarray(markings_lo, float)
    n, m = len(up) - 1, len(lo) - 1
    centre = np.full(n + m + 4, np.nan)
    centre[2:n + 2] = 0.5 * (up[:-1] + up[1:])
    centre[n + 3:n + m + 3] = 0.5 * (lo[:-1] + lo[1:])
    return centre


def _runs(mask: np.ndarray, same: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """First and last row of each unbroken run of ``mask`` within a track."""
    start = mask & ~(np.r_[False, mask[:-1]] & same)
    end = mask & ~(np.r_[mask[1:], False] & np.r_[same[1:], False])
    return np.flatnonzero(start), np.flatnonzero(end)


def lateral_figures(tracks: pd.DataFrame, markings_up: list[float], markings_lo: list[float]) -> dict:
    """Lane-keeping spread and noise, abandoned manoeuvres, lane disagreements, overlaps.

    ``tracks`` sorted by id, then frame (as written). Returns sums and counts that pool
    over recordings (see :func:`pool_lateral`).
    """
    tid = tracks["id"].to_numpy()
    frame = tracks["frame"].to_numpy()
    lane = tracks["laneId"].to_numpy()
    y = tracks["y"].to_numpy()
    h = tracks["height"].to_numpy()
    cy = y + 0.5 * h
    n = len(tid)
    if n == 0:
        return {"lk_rows": 0, "abandoned": 0, "overlap_pairs": 0, "lane_disagreements": 0}
    offset = cy - _lane_centres(markings_up, markings_lo)[lane]
    same = np.r_[False, tid[1:] == tid[:-1]]
    starts = np.flatnonzero(~same)
    track_start = np.repeat(starts, np.diff(np.r_[starts, n]))
    track_end = np.repeat(np.r_[starts[1:], n] - 1, np.diff(np.r_[starts, n]))
    # distance [frames] to the nearest crossing of the track (inf without one)
    cross = np.flatnonzero(same & np.r_[False, lane[1:] != lane[:-1]])
    near = np.full(n, np.inf)
    if len(cross):
        key = tid.astype(float) * 1e7 + frame
        ck = key[cross]
        j = np.searchsorted(ck, key)
        for c in (np.maximum(j - 1, 0), np.minimum(j, len(ck) - 1)):
            ok = tid[cross[c]] == tid
            near = np.where(ok, np.minimum(near, np.abs(frame - frame[cross[c]])), near)
    margin = LK_MARGIN * FRAME_RATE
    # smoothed offset (centred moving average inside the track; shorter at the ends)
    csum = np.r_[0.0, np.cumsum(offset)]
    half = SMOOTH_FRAMES // 2
    lo = np.maximum(np.arange(n) - half, track_start)
    hi = np.minimum(np.arange(n) + half, track_end)
    smooth = (csum[hi + 1] - csum[lo]) / (hi - lo + 1)
    # excursions: away from the centre (beyond ABANDON_RETURN) from and back to near it
    first, last = _runs(np.abs(smooth) > ABANDON_RETURN, same)
    peak = np.maximum.reduceat(np.abs(smooth), first) if len(first) else np.zeros(0)
    run_near = np.full(len(first), np.inf)
    if len(first):  # the nearest crossing to any row of the run
        marks = np.zeros(n + 1, dtype=np.int64)
        np.add.at(marks, first, 1)
        np.add.at(marks, last + 1, -1)
        inside = np.cumsum(marks)[:n] > 0
        seg = np.cumsum(np.isin(np.arange(n), first)) - 1
        np.minimum.at(run_near, seg[inside], near[inside])
    abandoned = ((peak > ABANDON_DETECT) & (run_near > margin)
                 & (first > track_start[first]) & (last < track_end[last]))
    in_abandoned = np.zeros(n, dtype=bool)
    if abandoned.any():
        marks = np.zeros(n + 1, dtype=np.int64)
        np.add.at(marks, first[abandoned], 1)
        np.add.at(marks, last[abandoned] + 1, -1)
        in_abandoned = np.cumsum(marks)[:n] > 0
    # a manoeuvre may cross after the track ends or have crossed before it began
    inner = (np.arange(n) - track_start >= margin) & (track_end - np.arange(n) >= margin)
    lk = (near > margin) & inner & ~in_abandoned
    core = lk & (np.abs(offset) <= HOLD_OFFSET)  # without drivers held far off the centre
    # 5-frame least-squares slope of the written y, centred: sum(k y_k) / (sum(k^2) dt)
    k = np.arange(SLOPE_FRAMES) - SLOPE_FRAMES // 2
    ok = np.ones(n, dtype=bool)
    slope = np.zeros(n)
    for kk in k:
        idx = np.clip(np.arange(n) + kk, 0, n - 1)
        ok &= (tid[idx] == tid) & (frame[idx] == frame + kk) & lk[idx]
        slope += kk * y[idx]
    slope *= FRAME_RATE / float(np.sum(k * k))
    vy = tracks["yVelocity"].to_numpy()
    steps = same & (np.abs(np.r_[0.0, np.diff(vy)]) > SPEED_STEP)
    edges = np.sort(np.r_[markings_up, markings_lo])
    lane_of_centre = np.searchsorted(edges, cy) + 1
    return {
        "lk_rows": int(lk.sum()),
        "lk_offset_sum": float(offset[lk].sum()), "lk_offset_sq": float((offset[lk] ** 2).sum()),
        "core_rows": int(core.sum()), "core_offset_sum": float(offset[core].sum()),
        "core_offset_sq": float((offset[core] ** 2).sum()),
        "slope_rows": int(ok.sum()),
        "slope_sum": float(slope[ok].sum()), "slope_sq": float((slope[ok] ** 2).sum()),
        "lk_vy_sq": float((vy[lk] ** 2).sum()),
        "abandoned": int(abandoned.sum()),
        "speed_steps": int(steps.sum()),
        "lane_disagreements": int(np.count_nonzero(lane_of_centre != lane)),
        "overlap_pairs": box_overlaps(tracks),
    }


def box_overlaps(tracks: pd.DataFrame) -> int:
    """Pairs of written boxes that intersect in the same frame (vehicle-pair-frames)."""
    frame = tracks["frame"].to_numpy()
    x0 = tracks["x"].to_numpy()
    x1 = x0 + tracks["width"].to_numpy()
    y0 = tracks["y"].to_numpy()
    y1 = y0 + tracks["height"].to_numpy()
    order = np.lexsort((x0, frame))
    frame, x0, x1, y0, y1 = frame[order], x0[order], x1[order], y0[order], y1[order]
    n, count, shift = len(frame), 0, 1
    while shift < n:
        a, b = slice(0, n - shift), slice(shift, n)
        candidate = (frame[b] == frame[a]) & (x0[b] < x1[a])
        if not candidate.any():  # sorted by x0: no later box can start inside any box
            break
        count += int(np.count_nonzero(candidate & (y0[b] < y1[a]) & (y0[a] < y1[b])))
        shift += 1
    return count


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
    n = len(tid)
    same = np.r_[False, tid[1:] == tid[:-1]]
    track_start = np.maximum.accumulate(np.where(~same, np.arange(n), 0))
    track_end = np.empty(n, dtype=np.int64)  # last row of each row's track
    starts = np.flatnonzero(~same)
    ends = np.r_[starts[1:], n] - 1
    track_end[:] = np.repeat(ends, np.diff(np.r_[starts, n]))
    cross = np.flatnonzero(same & np.r_[False, lane[1:] != lane[:-1]])
    # laneIds count down the image: the lateral speed of the change has the sign of the
    # laneId step (not of the noisy position step)
    sign = np.sign(lane[cross] - lane[cross - 1]).astype(float)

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
    abandons_sent: int = 0  # abandoned manoeuvres commanded (sublane) or written (synthetic)
    clipped_lane_changes: int = 0  # synthetic lane changes shortened to fit SUMO's window
    mobil_asked: int = 0  # lane changes the MOBIL drivers asked SUMO for (``mobil``)
    time_in_view: float = float("nan")  # [s] mean over tracks
    speed_max: float = float("nan")  # [m/s] fastest
    lateral: dict = field(default_factory=dict, repr=False)  # from lateral_figures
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
                + "; " + format_lateral(pool_lateral([self.lateral]), self.lane_changes)
                + f"; fastest {self.speed_max:.1f} m/s; {self.time_in_view:.1f} s in view"
                + (f"; {self.abandons_sent} abandoned manoeuvres sent" if self.abandons_sent else "")
                + (f"; {self.clipped_lane_changes} lane changes shortened" if self.clipped_lane_changes else "")
                + (f"; {self.mobil_asked} lane changes asked by MOBIL" if self.mobil_asked else "")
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


def pool_lateral(parts: list[dict]) -> dict:
    """Pooled lateral figures over recordings: sds, counts."""
    tot = {}
    for p in parts:
        for k, v in p.items():
            tot[k] = tot.get(k, 0) + v
    out = {k: tot.get(k, 0) for k in ("abandoned", "overlap_pairs", "lane_disagreements", "lk_rows",
                                      "speed_steps")}
    out["held_share"] = 1.0 - tot.get("core_rows", 0) / max(tot.get("lk_rows", 0), 1)
    for name, rows, s1, s2 in (("lk_offset_sd", "lk_rows", "lk_offset_sum", "lk_offset_sq"),
                               ("core_offset_sd", "core_rows", "core_offset_sum", "core_offset_sq"),
                               ("slope_sd", "slope_rows", "slope_sum", "slope_sq")):
        m = tot.get(rows, 0)
        out[name] = float(np.sqrt(max(tot[s2] / m - (tot[s1] / m) ** 2, 0.0))) if m else float("nan")
    m = tot.get("lk_rows", 0)
    out["lk_vy_rms"] = float(np.sqrt(tot["lk_vy_sq"] / m)) if m else float("nan")
    return out


def format_lateral(p: dict, lane_changes: int) -> str:
    """The lateral part of a stats line."""
    share = p["abandoned"] / max(p["abandoned"] + lane_changes, 1)
    return (f"lane keeping: offset sd {p['lk_offset_sd']:.3f} m ({p['core_offset_sd']:.3f} m without the "
            f"{100 * p['held_share']:.1f}% of rows held > {HOLD_OFFSET:g} m off), 5-frame slope of y sd "
            f"{p['slope_sd']:.3f} m/s (yVelocity rms {p['lk_vy_rms']:.3f}); abandoned manoeuvres "
            f"{p['abandoned']} ({100 * share:.0f}% of manoeuvres); lateral-speed steps > {SPEED_STEP:g} m/s "
            f"in a frame {p['speed_steps']}; overlapping boxes {p['overlap_pairs']}; centre off its laneId "
            f"in {p['lane_disagreements']} rows")


def recording_stats(out_dir: Path, rid: str, layout: str, **diagnostics) -> RecordingStats:
    """Read recording ``rid`` back from ``out_dir`` and compute its figures;
    ``diagnostics`` (wall time, insertion counts, ...) are passed through."""
    tracks = pd.read_csv(Path(out_dir) / TRACKS_FILE.format(rid=rid))
    meta = pd.read_csv(Path(out_dir) / TRACKS_META_FILE.format(rid=rid))
    rec = pd.read_csv(Path(out_dir) / RECORDING_META_FILE.format(rid=rid))
    markings = [[float(v) for v in str(rec.loc[0, c]).split(";")]
                for c in ("upperLaneMarkings", "lowerLaneMarkings")]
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
        time_in_view=float(meta["numFrames"].mean() / FRAME_RATE),
        speed_max=float(tracks["xVelocity"].abs().max()),
        lateral=lateral_figures(tracks, *markings), events=events, **diagnostics)


def format_stats(stats: list[RecordingStats]) -> str:
    """Per-recording lines and a pooled line over all recordings."""
    lines = [s.line() for s in stats]
    if len(stats) > 1:
        events = pd.concat([s.events for s in stats], ignore_index=True)
        tracks = sum(s.tracks for s in stats)
        cars = sum(s.cars for s in stats)
        car_speed = sum(s.car_speed * s.cars for s in stats) / max(cars, 1)
        truck_speed = sum(s.truck_speed * s.trucks for s in stats) / max(sum(s.trucks for s in stats), 1)
        lines.append(
            f"all: {tracks} tracks ({100 * cars / max(tracks, 1):.0f}% cars), "
            f"{sum(s.rows for s in stats)} rows; mean speed cars {car_speed:.1f} / trucks {truck_speed:.1f} m/s; "
            f"{sum(s.time_in_view * s.tracks for s in stats) / max(tracks, 1):.1f} s in view; "
            f"{100 * sum(s.lc_vehicle_share * s.tracks for s in stats) / max(tracks, 1):.1f}% change "
            f"lanes; " + format_lane_change_summary(lane_change_summary(events)) + "; "
            + format_lateral(pool_lateral([s.lateral for s in stats]), sum(s.lane_changes for s in stats))
            + f"; speeds {min(s.slowest for s in stats):.1f}-{max(s.speed_max for s in stats):.1f} m/s")
    return "\n".join(lines)
