"""From recorded vehicle-steps to highD's tables, all columns vectorised with numpy.

Geometry. SUMO's sublane model keeps a vehicle's footprint aligned with its lane:
its lateral position (``pos_lat``, offset of the whole vehicle from the lane centre)
decides its lane, and it is in lane *i* while ``|pos_lat| <= width_i / 2``; its
angle (which tilts with the lateral speed) is for drawing only. So the recorded
centre is the footprint's centre: along the road ``front - length/2`` in the
direction of travel (the road's heading), across it the lane centre plus
``pos_lat``. highD's axis-aligned box (x, y = upper-left corner, width = length,
height = width) is then exactly SUMO's footprint, and highD's laneId (the lane of
the centre between the markings) is SUMO's lane index. (Measured: a centre taken
with SUMO's tilted angle, front - length/2 * heading, lies up to 0.37 m off the
footprint's and would cross the marking a median 2 frames (cars) and 8 frames
(trucks), at most 11, after SUMO changed the lane.)

SUMO keeps a vehicle *on* a border (``|pos_lat| == width/2``) when it stops its
lateral motion there; such rows, and rows that rounding would put within
``LANE_EPS`` of a marking, are moved that far into SUMO's lane so that the
written centre is unambiguous (the count is reported as ``nudged_rows``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .networks import SECTION_X_MAX, SECTION_X_MIN
from .simulate import STEP_LENGTH, RawRun

POS_DECIMALS = 3  # x, y, distances [m]: mm, so that centres round-trip against markings
VEL_DECIMALS = 3  # velocities [m/s] and accelerations [m/s^2]
TIME_DECIMALS = 3  # thw, ttc [s]
LANE_EPS = 1e-3  # [m] least distance of a written centre from a marking
_KEY_SCALE = 4096.0  # [m] > range of along-road positions (composite sort keys)
_KEY_OFFSET = 1024.0  # [m] makes along-road positions positive in the keys
_GROUP_LANES = 16  # > largest laneId


@dataclass
class Tables:
    """The three highD tables of one recording (column name -> numpy array) and
    SUMO's lane changes as seen in the recorded rows."""

    tracks: dict[str, np.ndarray]
    tracks_meta: dict[str, np.ndarray]
    truth: dict[str, np.ndarray]
    nudged_rows: int
    frames: int
    overlap_rows: int  # rows whose preceding vehicle overlaps them (dhw written as 0)


def lane_geometry(layout: dict):
    """Per carriageway and SUMO lane index: (lower y, upper y, laneId) in the image.

    Returns arrays indexed [direction - 1, lane index]; unused entries are NaN / 0.
    """
    up = np.asarray(layout["upperLaneMarkings"], dtype=float)
    lo = np.asarray(layout["lowerLaneMarkings"], dtype=float)
    n, m = len(up) - 1, len(lo) - 1
    width = max(n, m)
    y0 = np.full((2, width), np.nan)
    y1 = np.full((2, width), np.nan)
    lane_id = np.zeros((2, width), dtype=np.int64)
    for i in range(n):  # upper: lane 0 is the top (outer) lane
        y0[0, i], y1[0, i], lane_id[0, i] = up[i], up[i + 1], 2 + i
    for i in range(m):  # lower: lane 0 is the bottom (outer) lane
        k = m - 1 - i
        y0[1, i], y1[1, i], lane_id[1, i] = lo[k], lo[k + 1], n + 3 + k
    return y0, y1, lane_id, n, m


def _round(a: np.ndarray, decimals: int) -> np.ndarray:
    return np.round(a, decimals) + 0.0  # + 0.0 turns -0.0 into 0.0


def _group_starts(sorted_ids: np.ndarray) -> np.ndarray:
    return np.flatnonzero(np.r_[True, sorted_ids[1:] != sorted_ids[:-1]])


def _neighbour_lane(group, target_group, valid, s, half, ids):
    """Preceding / alongside / following vehicle in another lane, per row.

    ``group`` codes (frame, laneId) of every row, ``target_group`` the code of the
    lane looked into. Alongside: longitudinal extents overlap (the nearer by centre
    of the first and the last overlapping one); preceding / following: the
    nearest non-overlapping vehicle ahead / behind. Ids are 0 when absent.
    """
    n = len(s)
    rear, front = s - half, s + half
    out = [np.zeros(n, dtype=np.int64) for _ in range(3)]
    if n == 0:
        return out
    key_base = group.astype(float) * _KEY_SCALE + _KEY_OFFSET
    by_rear = np.lexsort((rear, group))
    by_front = np.lexsort((front, group))
    rear_key = key_base[by_rear] + rear[by_rear]
    front_key = key_base[by_front] + front[by_front]
    g_rear, g_front = group[by_rear], group[by_front]

    tbase = target_group.astype(float) * _KEY_SCALE + _KEY_OFFSET
    k = np.searchsorted(rear_key, tbase + front, side="right")  # first rear > ego front
    j = np.searchsorted(front_key, tbase + rear, side="left")  # first front >= ego rear

    # preceding: the first with rear beyond the ego's front
    kc = np.minimum(k, n - 1)
    has = valid & (k < n) & (g_rear[kc] == target_group)
    out[0][has] = ids[by_rear[kc[has]]]
    # following: the last with front before the ego's rear
    jc = np.maximum(j - 1, 0)
    has = valid & (j > 0) & (g_front[jc] == target_group)
    out[2][has] = ids[by_front[jc[has]]]
    # alongside: overlap candidates at both ends of the overlapping range
    a = by_rear[np.maximum(k - 1, 0)]
    ok_a = valid & (k > 0) & (group[a] == target_group) & (front[a] >= rear)
    b = by_front[np.minimum(j, n - 1)]
    ok_b = valid & (j < n) & (group[b] == target_group) & (rear[b] <= front)
    pick_a = ok_a & (~ok_b | (np.abs(s[a] - s) <= np.abs(s[b] - s)))
    pick_b = ok_b & ~pick_a
    out[1][pick_a] = ids[a[pick_a]]
    out[1][pick_b] = ids[b[pick_b]]
    return out


def build_tables(run: RawRun, layout: dict, speed_from_positions: bool = False) -> Tables:
    """Turn a :class:`RawRun` into highD's tracks and tracksMeta columns and SUMO's
    lane changes (``truth``), checking that the laneId column changes exactly where
    SUMO changed lanes.

    ``speed_from_positions``: the lateral speed is the change of the true lateral
    position over the last step (as highD's comes from its trajectories) rather than
    SUMO's reported lateral speed, which with ``lcSigma`` now and then stays at its last
    value while a blocked vehicle does not move (rows without a previous step keep
    SUMO's; they are never written).
    """
    fleet = run.fleet
    veh, frame = run.vehicle, run.frame
    length, width = fleet.length[veh], fleet.width[veh]
    dirn = fleet.direction[veh]
    d = dirn - 1
    sgn = np.where(dirn == 2, 1.0, -1.0)  # image x of travel
    lat_sign = np.where(dirn == 1, 1.0, -1.0)  # image y of the driver's left
    y0, y1, lane_id_of, n_up, n_lo = lane_geometry(layout)

    # Footprint centre in the image (see the module docstring).
    xc = run.x_front - sgn * 0.5 * length
    lo_y, hi_y = y0[d, run.lane], y1[d, run.lane]
    yc = 0.5 * (lo_y + hi_y) + lat_sign * run.pos_lat
    vx = sgn * run.speed
    vy = lat_sign * run.speed_lat
    ax = sgn * run.accel

    # Lateral acceleration: backward difference of the lateral speed per vehicle.
    order = np.lexsort((frame, veh))
    veh, frame = veh[order], frame[order]
    prev_ok = np.r_[False, (veh[1:] == veh[:-1]) & (frame[1:] == frame[:-1] + 1)]
    if speed_from_positions:
        yc_o = yc[order]
        vy_pos = np.r_[0.0, np.diff(yc_o)] / STEP_LENGTH
        vy[order] = np.where(prev_ok, vy_pos, vy[order])
    vy_o = vy[order]
    ay = np.zeros(len(order))
    ay[1:] = (vy_o[1:] - vy_o[:-1]) / STEP_LENGTH
    ay[~prev_ok] = 0.0

    # A row exists while the centre is in the section, judged on the written
    # values exactly as a reader recomputes them (x + width/2).
    x_all = _round(xc - 0.5 * length, POS_DECIMALS)
    cx_all = x_all + 0.5 * length
    keep = (frame >= 1) & (cx_all[order] >= SECTION_X_MIN) & (cx_all[order] <= SECTION_X_MAX)
    sel = order[keep]
    veh, frame, ay = veh[keep], frame[keep], ay[keep]
    length, width, dirn, sgn = length[sel], width[sel], dirn[sel], sgn[sel]
    lane = run.lane[sel]
    lo_y, hi_y = lo_y[sel], hi_y[sel]
    lane_id = lane_id_of[dirn - 1, lane]

    # Track ids in order of appearance (then SUMO's departure order).
    starts = _group_starts(veh)
    first_frame = frame[starts]
    vehicles = veh[starts]
    rank = np.lexsort((vehicles, first_frame))
    track_of_vehicle = np.zeros(len(fleet) + 1, dtype=np.int64)
    track_of_vehicle[vehicles[rank]] = np.arange(1, len(vehicles) + 1)
    tid = track_of_vehicle[veh]
    counts = np.diff(np.r_[starts, len(veh)])
    if np.any(frame[np.r_[starts[1:], len(veh)] - 1] - first_frame + 1 != counts):
        raise RuntimeError("a vehicle left and re-entered the section: tracks would have gaps")

    # Written positions: rounded, with the centre kept strictly inside SUMO's lane.
    yc_in = np.clip(yc[sel], lo_y + LANE_EPS, hi_y - LANE_EPS)
    nudged = int(np.count_nonzero(yc_in != yc[sel]))
    x_w = x_all[sel]
    y_w = _round(yc_in - 0.5 * width, POS_DECIMALS)
    cy_w = y_w + 0.5 * width
    if np.any((cy_w <= lo_y) | (cy_w >= hi_y)):
        raise RuntimeError("a rounded centre left its SUMO lane")
    vx_w = _round(vx[sel], VEL_DECIMALS)
    vy_w = _round(vy[sel], VEL_DECIMALS)
    ax_w = _round(ax[sel], VEL_DECIMALS)
    ay_w = _round(ay, VEL_DECIMALS)
    cx_w = x_w + 0.5 * length

    # Neighbours, from the written positions of the vehicles recorded at each frame.
    s = sgn * cx_w  # along the direction of travel
    half = 0.5 * length
    group = frame * _GROUP_LANES + lane_id
    by_s = np.lexsort((s, group))
    same_next = np.r_[group[by_s][1:] == group[by_s][:-1], False]
    same_prev = np.r_[False, group[by_s][1:] == group[by_s][:-1]]
    preceding_row = np.full(len(s), -1, dtype=np.int64)
    following_row = np.full(len(s), -1, dtype=np.int64)
    preceding_row[by_s[same_next]] = by_s[np.flatnonzero(same_next) + 1]
    following_row[by_s[same_prev]] = by_s[np.flatnonzero(same_prev) - 1]
    has_prec = preceding_row >= 0
    preceding_id = np.where(has_prec, tid[preceding_row], 0)
    following_id = np.where(following_row >= 0, tid[following_row], 0)

    left_step = np.where(dirn == 1, 1, -1)  # laneId step to the driver's left
    first_lane = np.where(dirn == 1, 2, n_up + 3)
    last_lane = np.where(dirn == 1, n_up + 1, n_up + n_lo + 2)
    neighbours = {}
    for side, step in (("left", left_step), ("right", -left_step)):
        target = lane_id + step
        valid = (target >= first_lane) & (target <= last_lane)
        neighbours[side] = _neighbour_lane(group, frame * _GROUP_LANES + target, valid, s, half, tid)

    # Gaps and headways from the written values (they round-trip).
    p = np.where(has_prec, preceding_row, 0)
    speed_w = np.abs(vx_w)
    gap = np.where(has_prec, (s[p] - half[p]) - (s + half), 0.0)
    # Only when two vehicles share a lane side by side (one straddling a marking)
    # can the gap be negative; highD has no negative dhw, so it is written as 0.
    overlap_rows = int(np.count_nonzero(has_prec & (gap < 0)))
    dhw = _round(np.where(has_prec, np.maximum(gap, 0.0), 0.0), POS_DECIMALS)
    prec_vx = np.where(has_prec, vx_w[p], 0.0)
    closing = speed_w - np.abs(prec_vx)
    with np.errstate(divide="ignore", invalid="ignore"):
        thw = np.where(has_prec & (speed_w > 0), dhw / speed_w, 0.0)
        ttc = np.where(has_prec & (closing != 0), dhw / closing, 0.0)
    thw, ttc = _round(thw, TIME_DECIMALS), _round(ttc, TIME_DECIMALS)
    front_sight = np.where(dirn == 2, SECTION_X_MAX - cx_w, cx_w - SECTION_X_MIN)
    back_sight = (SECTION_X_MAX - SECTION_X_MIN) - front_sight

    # Rows ordered as highD: by track id, then frame.
    out_order = np.lexsort((frame, tid))
    cols = {
        "frame": frame, "id": tid, "x": x_w, "y": y_w,
        "width": length, "height": width,
        "xVelocity": vx_w, "yVelocity": vy_w, "xAcceleration": ax_w, "yAcceleration": ay_w,
        "frontSightDistance": _round(front_sight, POS_DECIMALS),
        "backSightDistance": _round(back_sight, POS_DECIMALS),
        "dhw": dhw, "thw": thw, "ttc": ttc, "precedingXVelocity": prec_vx,
        "precedingId": preceding_id, "followingId": following_id,
        "leftPrecedingId": neighbours["left"][0], "leftAlongsideId": neighbours["left"][1],
        "leftFollowingId": neighbours["left"][2],
        "rightPrecedingId": neighbours["right"][0], "rightAlongsideId": neighbours["right"][1],
        "rightFollowingId": neighbours["right"][2],
        "laneId": lane_id,
    }
    tracks = {k: v[out_order] for k, v in cols.items()}
    truck_of_track = fleet.truck[vehicles[rank]]
    direction_of_track = fleet.direction[vehicles[rank]]
    meta = _tracks_meta(tracks, truck_of_track, direction_of_track)
    truth = _truth(run, tracks, track_of_vehicle)
    return Tables(tracks, meta, truth, nudged, run.frames, overlap_rows)


def _tracks_meta(t: dict, truck: np.ndarray, direction: np.ndarray) -> dict:
    tid = t["id"]
    starts = _group_starts(tid)
    ends = np.r_[starts[1:], len(tid)]
    same = np.r_[False, tid[1:] == tid[:-1]]
    cx = t["x"] + 0.5 * t["width"]
    cy = t["y"] + 0.5 * t["height"]
    step = np.zeros(len(tid))
    step[1:] = np.hypot(np.diff(cx), np.diff(cy))
    step[~same] = 0.0
    speed = np.abs(t["xVelocity"])

    def positive_min(v):
        m = np.minimum.reduceat(np.where(v > 0, v, np.inf), starts)
        return np.where(np.isfinite(m), m, -1.0)

    lane_change = np.zeros(len(tid), dtype=np.int64)
    lane_change[1:] = t["laneId"][1:] != t["laneId"][:-1]
    lane_change[~same] = 0
    return {
        "id": tid[starts],
        "width": t["width"][starts],
        "height": t["height"][starts],
        "initialFrame": t["frame"][starts],
        "finalFrame": t["frame"][ends - 1],
        "numFrames": t["frame"][ends - 1] - t["frame"][starts] + 1,
        "class": np.where(truck, "Truck", "Car"),
        "drivingDirection": direction,
        "traveledDistance": _round(np.add.reduceat(step, starts), POS_DECIMALS),
        "minXVelocity": np.minimum.reduceat(speed, starts),
        "maxXVelocity": np.maximum.reduceat(speed, starts),
        "meanXVelocity": _round(np.add.reduceat(speed, starts) / (ends - starts), VEL_DECIMALS),
        "minDHW": positive_min(t["dhw"]),
        "minTHW": positive_min(t["thw"]),
        "minTTC": positive_min(t["ttc"]),
        "numLaneChanges": np.add.reduceat(lane_change, starts),
    }


def _truth(run: RawRun, t: dict, track_of_vehicle: np.ndarray) -> dict:
    """SUMO's logged lane changes whose first step in the new lane is a recorded row
    that follows a recorded row of the same track; checked against the laneId column."""
    tid, frame = t["id"], t["frame"]
    row_key = tid * (run.frames + 2) + frame
    lc = run.lane_changes
    lc_tid = track_of_vehicle[lc[:, 0]]
    keys = lc_tid * (run.frames + 2) + lc[:, 1]
    in_recording = (lc[:, 1] >= 2) & (lc[:, 1] <= run.frames)  # keys are unique only there
    recorded = in_recording & (lc_tid > 0) & np.isin(keys, row_key) & np.isin(keys - 1, row_key)
    lc, lc_tid = lc[recorded], lc_tid[recorded]
    order = np.lexsort((lc[:, 1], lc_tid))
    lc, lc_tid = lc[order], lc_tid[order]
    truth = {
        "id": lc_tid, "frame": lc[:, 1], "fromLane": lc[:, 2], "toLane": lc[:, 3],
        "direction": np.where(lc[:, 3] > lc[:, 2], "left", "right"),
    }
    # The laneId column must change exactly at SUMO's logged changes.
    same = np.r_[False, tid[1:] == tid[:-1]]
    changed = same & np.r_[False, t["laneId"][1:] != t["laneId"][:-1]]
    col_keys = row_key[changed]
    if not np.array_equal(np.sort(col_keys), np.sort(keys[recorded][order])):
        raise RuntimeError(
            f"laneId changes ({len(col_keys)}) differ from SUMO's lane-change log "
            f"({int(recorded.sum())}): {np.setxor1d(col_keys, keys[recorded][order])[:10]}")
    return truth
