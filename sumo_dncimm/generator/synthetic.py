"""The ``synthetic`` lateral model: our lateral trajectories on SUMO's LC2013 traffic.

SUMO decided car following and when each lane change happens (continuous LC2013
changes, lateral speed ``maxSpeedLat``); this module rewrites every recorded vehicle's
lateral offset from its SUMO lane centre (``RawRun.pos_lat``, left positive) and its
lateral speed, leaving lanes, positions along the road and SUMO's lane-change log as they
are, so laneId, labels and neighbours stay exact. The lateral position is a sum of smooth
pieces, d(t) = d_lane + w(t) + (one manoeuvre at a time):

* wander w: white noise through three first-order low-pass stages (time constant tau per
  driver; speed and acceleration continuous), scaled to the driver's sd and bounded,
  w = B tanh(w_raw / B), B = min(WANDER_BOUND, WANDER_ROOM_SHARE x (narrowest lane -
  vehicle width) / 2): by wander alone the body never leaves its lane.
* lane change (the driver's duration T, asymmetry k ~ U(-K, K), D the distance of the
  lane centres): s D m(warp((t - t0) / T, k)) with m(x) = 10 x^3 - 15 x^4 + 6 x^5 and
  warp(u, k) = u + k u (1 - u); t0 = t* - u_c T where m(warp(u_c, k)) D = w_from / 2 - s w(t*)
  puts the centre, wander included, on the marking at t*, half a frame before SUMO's first
  frame in the new lane: the centre is on the old side in SUMO's last old-lane frame and on
  the new side in its first new-lane frame. m' = m'' = 0 at both ends (no step in speed or
  acceleration). The window lies inside SUMO's own manoeuvre (T is clipped where it would
  not), so the changer occupies both lanes in SUMO while it does in the data.
* abandoned excursion (rate per vehicle-hour, duration U(5, 8) s, reach A = share x half a
  lane width, at most half a lane width - B - SYN_EXCURSION_MARGIN, towards a marking with
  a lane behind it, never while a vehicle is alongside on that side):
  s A m(warp(2u)) for u <= 1/2, s A m(warp(2 - 2u)) after: out and back, the centre never
  on the marking.

Lateral speed is written as SUMO writes it, the change of position over the last step.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .drivers import (ABANDON_LEFT_SHARE, ABANDON_REACH, SYN_ABANDON_DURATION, SYN_ALONGSIDE_MARGIN,
                      SYN_ASYMMETRY, SYN_EXCURSION_GAP, SYN_EXCURSION_MARGIN, WANDER_BOUND,
                      WANDER_ROOM_SHARE, crossing_share, min_jerk, warp)
from .simulate import STEP_LENGTH, RawRun
from .tracks import _neighbour_lane

_KEY = 1.0e6  # [frames] > any frame range: composite (vehicle, time) keys
_GROUP = 256  # vehicles whose wander is filtered together (memory stays small)
_BURN_TIMES = 10.0  # [-] wander filters start this many time constants before a vehicle's first row
_LANE_GROUPS = 16  # > lanes per carriageway


@dataclass
class SyntheticInfo:
    """Counts of what the synthetic model did to one recording."""

    lane_changes: int = 0  # windows synthesised (all of SUMO's changes of recorded vehicles)
    clipped: int = 0  # lane changes shortened to stay inside SUMO's window or next to another
    excursions: int = 0  # abandoned excursions written
    excursions_refused: int = 0  # drawn but refused (alongside vehicle, no lane on that side, overlap)


def _lane_widths(layout: dict, n_lanes: int) -> np.ndarray:
    """[direction - 1, SUMO lane index] -> lane width [m] (NaN where no lane)."""
    out = np.full((2, n_lanes), np.nan)
    for d, edge in enumerate(("d1", "d2")):
        w = np.asarray(layout["laneWidths"][edge], dtype=float)
        out[d, :len(w)] = w
    return out


def _wander_samples(first: np.ndarray, last: np.ndarray, tau: np.ndarray, rng: np.random.Generator):
    """Unit-sd smooth noise per vehicle on frames first-1 .. last.

    Returns (values, offsets): vehicle i's frame f is ``values[offsets[i] + f - first[i] + 1]``.
    """
    dt = STEP_LENGTH
    a = np.exp(-dt / tau)
    # stationary variance of three cascaded z <- a z + (1 - a) x stages (x unit white noise)
    var = (1 - a) ** 6 * (1 + 4 * a ** 2 + a ** 4) / (1 - a ** 2) ** 5
    burn = np.ceil(_BURN_TIMES * tau / dt).astype(np.int64)
    span = last - first + 2  # frames first-1 .. last
    offsets = np.r_[0, np.cumsum(span)[:-1]]
    values = np.empty(int(span.sum()))
    order = np.argsort(span + burn, kind="stable")
    for g in range(0, len(order), _GROUP):
        idx = order[g:g + _GROUP]
        total = burn[idx] + span[idx]
        width = int(total.max())
        x = rng.normal(0.0, 1.0, (len(idx), width))
        # vehicle j's series ends at column width - 1: its burn-in starts at width - total[j]
        z = np.zeros((3, len(idx)))
        out = np.empty((len(idx), width))
        aj = a[idx]
        for c in range(width):
            z[0] = aj * z[0] + (1 - aj) * x[:, c]
            z[1] = aj * z[1] + (1 - aj) * z[0]
            z[2] = aj * z[2] + (1 - aj) * z[1]
            out[:, c] = z[2]
        out /= np.sqrt(var[idx])[:, None]
        for j, i in enumerate(idx):  # copy the recorded part out (a slice per vehicle)
            values[offsets[i]:offsets[i] + span[i]] = out[j, width - span[i]:]
    return values, offsets


def _alongside(run: RawRun, order: np.ndarray, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """Per row (in ``order``): a vehicle in the lane to the driver's left / right overlaps
    it lengthwise, extents grown by ``margin``."""
    fleet = run.fleet
    veh, frame, lane = run.vehicle[order], run.frame[order], run.lane[order]
    dirn = fleet.direction[veh]
    sgn = np.where(dirn == 2, 1.0, -1.0)
    s = sgn * (run.x_front[order] - sgn * 0.5 * fleet.length[veh])
    half = 0.5 * fleet.length[veh] + 0.5 * margin
    code = (frame - frame.min()) * 2 + (dirn - 1)
    group = code * _LANE_GROUPS + lane
    ids = np.arange(1, len(veh) + 1)
    flags = []
    for step in (1, -1):  # SUMO lane index + 1 is the driver's left
        target = lane + step
        valid = target >= 0
        found = _neighbour_lane(group, code * _LANE_GROUPS + target, valid, s, half, ids)[1]
        flags.append(found != 0)
    return flags[0], flags[1]


def _lane_along(layout: dict, d: int, lane: int, x: np.ndarray) -> bool:
    """Carriageway ``d``'s lane exists at every x (``laneExtents`` of layouts whose lanes
    begin or end, such as a merging lane; lanes of other layouts run the whole road)."""
    extents = layout.get("laneExtents")
    if not extents:
        return True
    a, b = extents[("d1", "d2")[d]][lane]
    return bool(np.all((x >= min(a, b)) & (x <= max(a, b))))


def synthesise(run: RawRun, layout: dict, rng: np.random.Generator, abandon_rate: float) -> SyntheticInfo:
    """Rewrite ``run.pos_lat`` and ``run.speed_lat`` with the synthetic lateral model
    (in place); ``abandon_rate`` [1/h per vehicle]. Needs ``run.fleet.lateral`` from
    :func:`.drivers.draw_lateral` (duration, speed_lat, wander, wander_time)."""
    info = SyntheticInfo()
    fleet, params = run.fleet, run.fleet.lateral
    if len(run.vehicle) == 0:
        return info
    order = np.lexsort((run.frame, run.vehicle))
    veh, frame, lane = run.vehicle[order], run.frame[order], run.lane[order]
    n_lanes = int(max(len(w) for w in layout["laneWidths"].values()))
    widths = _lane_widths(layout, n_lanes)
    dirn = fleet.direction[veh]

    starts = np.flatnonzero(np.r_[True, veh[1:] != veh[:-1]])
    ends = np.r_[starts[1:], len(veh)] - 1
    vehicles, first, last = veh[starts], frame[starts], frame[ends]
    if np.any(last - first != ends - starts):
        raise RuntimeError("a vehicle's recorded frames have gaps")
    slot = np.full(len(fleet) + 1, -1, dtype=np.int64)
    slot[vehicles] = np.arange(len(vehicles))

    # --- SUMO's lane changes of recorded vehicles (crossing half a frame before `lf`) ---
    lc = run.lane_changes.reshape(-1, 4)
    lc = lc[slot[lc[:, 0]] >= 0]
    lc = lc[np.lexsort((lc[:, 1], lc[:, 0]))]
    lv, lf, lfrom, lto = lc[:, 0], lc[:, 1], lc[:, 2], lc[:, 3]
    ls = slot[lv]
    ld = fleet.direction[lv] - 1
    w_from, w_to = widths[ld, lfrom], widths[ld, lto]
    side = np.sign(lto - lfrom).astype(float)
    dist = 0.5 * (w_from + w_to)
    T = params["duration"][lv] / STEP_LENGTH  # [frames]
    v_sumo = params["speed_lat"][lv] * STEP_LENGTH  # [m/frame] SUMO's own lateral speed

    # --- wander: one smooth series per vehicle, over its rows and its crossings near them
    reach = np.ceil(np.max(T, initial=0.0)) + 2
    near_rows = (lf >= first[ls] - reach) & (lf <= last[ls] + reach)
    lo_f, hi_f = first - 1, last.copy()
    np.minimum.at(lo_f, ls[near_rows], lf[near_rows] - 1)
    np.maximum.at(hi_f, ls[near_rows], lf[near_rows])
    values, offsets = _wander_samples(lo_f + 1, hi_f, params["wander_time"][vehicles], rng)
    w_min = np.nanmin(widths, axis=1)  # narrowest lane per carriageway: one bound per driver
    room = 0.5 * (w_min[fleet.direction[vehicles] - 1] - fleet.width[vehicles])
    bound = np.maximum(np.minimum(WANDER_BOUND, WANDER_ROOM_SHARE * room), 1e-6)  # per slot
    sd = params["wander"][vehicles]

    def wander(sl: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Bounded wander [m] of slots ``sl`` at integer frames ``t`` (inside their series)."""
        z = values[offsets[sl] + (t - lo_f[sl]).astype(np.int64)]
        return bound[sl] * np.tanh(sd[sl] * z / bound[sl])

    # --- lane-change windows: the centre crosses the marking at t* with the wander on top
    k = rng.uniform(-SYN_ASYMMETRY, SYN_ASYMMETRY, len(lc))
    t_star = lf - 0.5
    w_star = np.zeros(len(lc))
    w_star[near_rows] = 0.5 * (wander(ls[near_rows], lf[near_rows] - 1) + wander(ls[near_rows], lf[near_rows]))
    q = (0.5 * w_from - side * w_star) / dist  # share of D at which the centre is on the marking
    u_c = crossing_share(k, q)
    # inside SUMO's window: it moves at v_sumo and crosses after w_from / 2
    T_max = np.minimum(0.5 * w_from / (v_sumo * u_c), 0.5 * w_to / (v_sumo * (1 - u_c)))
    clipped = T > T_max
    T = np.minimum(T, T_max)
    # consecutive changes of one vehicle must not overlap (SUMO's windows do not either)
    same_next = np.r_[lv[1:] == lv[:-1], False]
    gap = np.r_[t_star[1:] - t_star[:-1], np.inf]
    need = (1 - u_c) * T + np.r_[u_c[1:] * T[1:], 0.0]
    factor = np.where(same_next & (need > gap), gap / np.maximum(need, 1e-9), 1.0)
    shrink = np.minimum(factor, np.r_[1.0, factor[:-1]])
    clipped |= shrink < 1.0
    T = T * shrink
    t0 = t_star - u_c * T
    info.lane_changes, info.clipped = len(lc), int(clipped.sum())

    # --- abandoned excursions ------------------------------------------------------------
    span_s = (last - first + 1) * STEP_LENGTH
    t_len = np.asarray(SYN_ABANDON_DURATION) / STEP_LENGTH  # [frames]
    count = rng.poisson(abandon_rate / 3600.0 * (span_s + SYN_ABANDON_DURATION[1]))
    ev = np.repeat(np.arange(len(vehicles)), count)
    e_T = rng.uniform(t_len[0], t_len[1], len(ev))
    e_t0 = first[ev] - e_T + rng.random(len(ev)) * (last[ev] - first[ev] + e_T)
    e_reach = rng.uniform(*ABANDON_REACH, len(ev))
    e_side_draw = rng.random(len(ev))
    e_k = rng.uniform(-SYN_ASYMMETRY, SYN_ASYMMETRY, len(ev))
    gap_min = SYN_EXCURSION_GAP / STEP_LENGTH
    left_of, right_of = _alongside(run, order, SYN_ALONGSIDE_MARGIN)
    centre_x = run.x_front[order] - np.where(dirn == 2, 0.5, -0.5) * fleet.length[veh]
    cum_left, cum_right = np.r_[0, np.cumsum(left_of)], np.r_[0, np.cumsum(right_of)]
    e_side = np.zeros(len(ev))
    e_amp = np.zeros(len(ev))
    keep = np.zeros(len(ev), dtype=bool)
    last_end = np.full(len(vehicles), -np.inf)
    for j in np.lexsort((e_t0, ev)):  # a few dozen per recording: sequential for the no-overlap rule
        i = ev[j]
        a, b = e_t0[j], e_t0[j] + e_T[j]
        if a < last_end[i] + gap_min or np.any((ls == i) & (t0 - gap_min < b) & (t0 + T + gap_min > a)):
            continue  # next to another manoeuvre of this driver
        # its rows in the window, and its lane (constant: no lane change near it)
        r0 = starts[i] + int(np.clip(np.ceil(a) - first[i], 0, last[i] - first[i] + 1))
        r1 = starts[i] + int(np.clip(np.floor(b) - first[i] + 1, 0, last[i] - first[i] + 1))
        mid = starts[i] + int(np.clip(round(0.5 * (a + b)) - first[i], 0, last[i] - first[i]))
        ln, d = lane[mid], dirn[mid] - 1
        xs = centre_x[min(r0, mid):max(r1, mid + 1)]
        has_left = ln + 1 < n_lanes and not np.isnan(widths[d, ln + 1]) and _lane_along(layout, d, ln + 1, xs)
        has_right = ln > 0 and _lane_along(layout, d, ln - 1, xs)
        go_left = has_left and (not has_right or e_side_draw[j] < ABANDON_LEFT_SHARE)
        busy = (cum_left[r1] - cum_left[r0]) if go_left else (cum_right[r1] - cum_right[r0])
        if not (has_left or has_right) or busy > 0:
            info.excursions_refused += 1
            continue
        keep[j] = True
        e_side[j] = 1.0 if go_left else -1.0
        half = 0.5 * widths[d, ln]  # wander on top must not carry the centre to the marking
        e_amp[j] = min(e_reach[j] * half, half - bound[i] - SYN_EXCURSION_MARGIN)
        last_end[i] = b
    info.excursions = int(keep.sum())
    ev, e_t0, e_T, e_side, e_amp, e_k = ev[keep], e_t0[keep], e_T[keep], e_side[keep], e_amp[keep], e_k[keep]

    # --- all windows of each driver, sorted; a sentinel closes the list ---------------
    cols = [np.r_[ls, ev], np.r_[t0, e_t0], np.r_[T, e_T],
            np.r_[np.zeros(len(lc), dtype=np.int64), np.ones(len(ev), dtype=np.int64)],
            np.r_[side, e_side], np.r_[dist, e_amp], np.r_[k, e_k],
            np.r_[lf, np.full(len(ev), np.iinfo(np.int64).max)], np.r_[lfrom, np.full(len(ev), -1)],
            np.r_[lto, np.full(len(ev), -1)]]
    worder = np.lexsort((cols[1], cols[0]))
    pads = (-1, np.inf, 0.0, 0, 0.0, 0.0, 0.0, 0, -1, -1)
    win_slot, win_start, win_len, win_kind, win_side, win_amp, win_k, win_cross, win_from, win_to = (
        np.r_[c[worder], pad] for c, pad in zip(cols, pads))
    win_key = win_slot * _KEY + win_start
    row_slot = slot[veh]

    def offset_at(t: np.ndarray) -> np.ndarray:
        """Offset [m] from the centre of each row's SUMO lane at frame t (t = f or f - 1)."""
        out = wander(row_slot, t)
        j = np.searchsorted(win_key, row_slot * _KEY + t, side="right") - 1
        jc = np.maximum(j, 0)
        inside = (j >= 0) & (win_slot[jc] == row_slot) & (t <= win_start[jc] + win_len[jc])
        u = np.where(inside, (t - win_start[jc]) / np.maximum(win_len[jc], 1e-9), 0.0)
        lc_in = inside & (win_kind[jc] == 0)
        ex_in = inside & (win_kind[jc] == 1)
        # lane change: relative to the old lane before SUMO's crossing frame, to the new after
        crossed = frame >= win_cross[jc]
        if np.any(lc_in & (lane != np.where(crossed, win_to[jc], win_from[jc]))):
            raise RuntimeError("a recorded lane differs from SUMO's lane-change log inside a manoeuvre")
        m = min_jerk(warp(u, win_k[jc]))
        out = out + np.where(lc_in, win_side[jc] * win_amp[jc] * (m - crossed), 0.0)
        bump = min_jerk(warp(np.where(u <= 0.5, 2 * u, 2 - 2 * u), win_k[jc]))
        return out + np.where(ex_in, win_side[jc] * win_amp[jc] * bump, 0.0)

    now = offset_at(frame.astype(np.int64))
    before = offset_at(frame.astype(np.int64) - 1)
    pos_lat = np.empty(len(order))
    speed_lat = np.empty(len(order))
    pos_lat[order] = now
    speed_lat[order] = (now - before) / STEP_LENGTH
    run.pos_lat = pos_lat
    run.speed_lat = speed_lat
    return info
