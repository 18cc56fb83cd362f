"""The numpy (and plain Python) code that the compiled per-step kernels replaced, kept
verbatim as the reference the kernels are tested equal to (tests/*/test_compiled_equal*).
Not used by the package."""
from __future__ import annotations

from collections import deque

import numpy as np

from sumo_dncimm import settings
from sumo_dncimm.features.kinematics import KIN_FRAMES, Kinematics, lateral_gains
from sumo_dncimm.features.schema import GAP_MIN, INSTANT, LATERAL_SPEED_MIN, SPEED_MIN, THW_MAX, TLC_MAX
from sumo_dncimm.features.windows import slope_weights
from sumo_dncimm.cosim.vehicles import (_PROB_TEXT, _VALUE_TEXT, INTENTION_COLOURS, PROB_DECIMALS, UNKNOWN_COLOUR,
                                        UNKNOWN_INTENTION, UNKNOWN_PROBABILITY, parameter_choice, parameter_keys)
from sumo_dncimm.model.bank import BankOutput
from sumo_dncimm.model.decision import LK, DecisionState, _defaults
from sumo_dncimm.sensor import add_position_noise
from sumo_dncimm.snapshot import lane_geometry
from sumo_dncimm.sources.sumo import FORGET_EVERY
from sumo_dncimm.snapshot import (FAULT_NON_FINITE, FAULT_OFF_CARRIAGEWAY, FAULT_OK, FAULT_POSITION, FAULT_SPEED,
                                  LATERAL_MARGIN, NEIGHBOURS, POSITION_MAX, SPEED_MAX, Neighbours, Snapshot)
from sumo_dncimm.snapshot import SPEED_MIN as V_MIN


# --- features/instant.py -------------------------------------------------------------
def instant_features(snap: Snapshot, kin: Kinematics, nb: Neighbours) -> np.ndarray:
    """The 72 instant features [N, 72] (float64) of the snapshot's vehicles ``rows``
    (default all; neighbours may be any vehicle of the snapshot)."""
    n = len(snap)
    out = np.empty((n, len(INSTANT)), np.float64)
    v_s, v_d = snap.v_s, kin.v_d
    half_w = 0.5 * snap.width.astype(np.float64)
    dist_left = snap.lane_right + snap.lane_width - (snap.d + half_w)
    dist_right = (snap.d - half_w) - snap.lane_right
    toward_left = v_d > LATERAL_SPEED_MIN
    toward_right = v_d < -LATERAL_SPEED_MIN
    tlc_left = np.where(toward_left, np.maximum(dist_left, 0.0) / np.where(toward_left, v_d, 1.0), TLC_MAX)
    tlc_right = np.where(toward_right, np.maximum(dist_right, 0.0) / np.where(toward_right, -v_d, 1.0), TLC_MAX)
    rng = settings.NEIGHBOUR_RANGE
    lane_end_gap = np.clip(snap.lane_end, 0.0, rng)
    cols = [v_s, v_d, kin.a_s, kin.a_d, snap.d, snap.d - snap.lane_centre, dist_left, dist_right,
            snap.lane_width, snap.left_width, snap.right_width, lane_end_gap,
            np.minimum(tlc_left, TLC_MAX), np.minimum(tlc_right, TLC_MAX),
            snap.lane, lane_end_gap < rng, snap.n_lanes,
            snap.has_left, snap.has_right, snap.length, snap.width, snap.truck]
    for k, c in enumerate(cols):
        out[:, k] = c
    col = len(cols)
    # The six neighbour slots at once: [N, 6] arrays.
    j = nb.index
    has = j >= 0
    jj = np.where(has, j, 0)
    rng = settings.NEIGHBOUR_RANGE
    gap = np.where(has, np.minimum(np.maximum(nb.gap, GAP_MIN), rng), rng)
    v_nb = v_s[jj]
    lead = _LEAD_SLOT  # preceding slots: the ego closes in; following slots: they close in
    dv = v_nb - v_s[:, None]
    closing = np.where(lead, -dv, dv)
    denom_speed = np.maximum(np.where(lead, v_s[:, None], v_nb), SPEED_MIN)
    is_closing = has & (closing > 1e-2)
    gap_pos = np.maximum(gap, 0.0)
    ttc = np.where(is_closing, gap_pos / np.where(is_closing, closing, 1.0), settings.TTC_MAX)
    block = np.stack([has, gap, np.where(has, dv, 0.0), np.where(has, snap.d[jj] - snap.d[:, None], 0.0),
                      np.where(has, v_d[jj] - v_d[:, None], 0.0),
                      np.where(has, np.minimum(gap_pos / denom_speed, THW_MAX), THW_MAX),
                      np.minimum(ttc, settings.TTC_MAX)], axis=2)  # [N, 6, 7]
    out[:, col:col + 42] = block.reshape(n, 42)
    col += 42
    j = nb.alongside
    has = j >= 0
    jj = np.where(has, j, 0)
    block = np.stack([has, np.where(has, v_s[jj] - v_s[:, None], 0.0),
                      np.where(has, snap.d[jj] - snap.d[:, None], 0.0),
                      np.where(has, v_d[jj] - v_d[:, None], 0.0)], axis=2)  # [N, 2, 4]
    out[:, col:col + 8] = block.reshape(n, 8)
    return out


_LEAD_SLOT = np.array([slot.endswith("receding") for slot in NEIGHBOURS])


# --- features/kinematics.py ------------------------------------------------------------
def lateral_step(x: np.ndarray, d: np.ndarray, age: np.ndarray, dt: float = settings.DT) -> np.ndarray:
    """One update of the lateral filter for N vehicles.

    x [N, 3] each vehicle's previous estimate [d, v_d, a_d] (anything where age == 0),
    d [N] the measured lateral position now, age [N] frames since the vehicle's first
    (0 = this is its first frame). Returns the new estimates [N, 3].
    """
    K = lateral_gains(dt)
    k = K[np.minimum(age, len(K) - 1)]
    # F x written out: elementwise, so any batch gives the same numbers (no BLAS blocking)
    p_d = x[:, 0] + dt * x[:, 1] + (0.5 * dt * dt) * x[:, 2]
    p_v = x[:, 1] + dt * x[:, 2]
    p_a = x[:, 2]
    innov = d - p_d
    out = np.empty((len(d), 3))
    out[:, 0] = p_d + k[:, 0] * innov
    out[:, 1] = p_v + k[:, 1] * innov
    out[:, 2] = p_a + k[:, 2] * innov
    first = age == 0
    if first.any():
        out[first] = 0.0
        out[first, 0] = d[first]
    return out


def kinematics_step(x: np.ndarray, d: np.ndarray, v_s_window: np.ndarray, age: np.ndarray,
                    dt: float = settings.DT) -> tuple[np.ndarray, Kinematics]:
    """The kinematics of N vehicles at one frame (the one code path of both sources).

    x [N, 3] the lateral filter's previous estimates, d [N] lateral positions now,
    v_s_window [N, KIN_FRAMES] the speeds of the last frames (oldest first, now last;
    the last ``min(age + 1, KIN_FRAMES)`` are the vehicle's own), age [N] frames since
    the vehicle's first. Returns (the new filter estimates [N, 3], the kinematics).
    """
    x_new = lateral_step(x, d, age, dt)
    n_valid = np.minimum(age + 1, KIN_FRAMES)
    a_s = np.einsum("nt,nt->n", slope_weights(KIN_FRAMES, dt)[n_valid], v_s_window)
    return x_new, Kinematics(x_new[:, 1].copy(), a_s, x_new[:, 2].copy())


def push_speed(window: np.ndarray, v_s: np.ndarray) -> np.ndarray:
    """Online: speed windows [N, KIN_FRAMES] one frame on (the oldest dropped, now's appended)."""
    out = np.empty_like(window)
    out[:, :-1] = window[:, 1:]
    out[:, -1] = v_s
    return out


def derive_kinematics_rows(d: np.ndarray, v_s: np.ndarray, track_start: np.ndarray) -> Kinematics:
    """Offline: the kinematics of every row of a recording (sorted by track, then frame;
    ``track_start`` [N] the first row of each row's track), through :func:`kinematics_step`
    for the rows of one age at a time (every track's k-th frame together)."""
    n = len(track_start)
    out = Kinematics(np.empty(n), np.empty(n), np.empty(n))
    if n == 0:
        return out
    age = np.arange(n) - track_start
    order = np.argsort(age, kind="stable")
    bounds = np.searchsorted(age[order], np.arange(int(age.max()) + 2))
    x = np.zeros((n, 3))
    lags = np.arange(KIN_FRAMES - 1, -1, -1)
    for k in range(int(age.max()) + 1):
        rows = order[bounds[k]:bounds[k + 1]]
        prev = x[rows - 1] if k > 0 else x[rows]
        idx = np.maximum(rows[:, None] - lags[None, :], track_start[rows][:, None])
        x[rows], kin = kinematics_step(prev, d[rows], v_s[idx], age[rows])
        out.v_d[rows], out.a_s[rows], out.a_d[rows] = kin.v_d, kin.a_s, kin.a_d
    return out


# --- model/decision.py ------------------------------------------------------------------
def decision_step(state: DecisionState, probs: np.ndarray, first: np.ndarray,
                  confirm: int | None = None, p_on: float | None = None,
                  p_off: float | None = None, warmup: int | None = None) -> DecisionState:
    """One frame of the rule for N vehicles.

    probs [N, 3] the posterior now; first [N] bool: the vehicle's first frame (its state
    starts from LK, nothing pending, age 0). ``confirm`` [frames], ``p_on``, ``p_off`` and
    ``warmup`` [frames] default to the settings' DECISION_*. Returns the new state
    (``declared`` is the decision now).
    """
    confirm, p_on, p_off, warmup = _defaults(confirm, p_on, p_off, warmup)
    declared = np.where(first, LK, state.declared).astype(np.int8)
    pending = np.where(first, LK, state.pending).astype(np.int8)
    count = np.where(first, 0, state.count).astype(np.int32)
    age = np.where(first, 0, state.age + 1).astype(np.int32)
    cand = probs.argmax(axis=1).astype(np.int8)
    p_cand = np.take_along_axis(probs, cand[:, None].astype(np.int64), axis=1)[:, 0]
    waiting = (cand != LK) & (cand != declared) & (p_cand >= p_on) & (age >= warmup)
    count = np.where(waiting, np.where(pending == cand, count + 1, 1), 0).astype(np.int32)
    pending = np.where(waiting, cand, LK).astype(np.int8)
    confirmed = waiting & (count >= confirm)
    p_declared = np.take_along_axis(probs, declared[:, None].astype(np.int64), axis=1)[:, 0]
    holds = (declared != LK) & (p_declared >= p_off)
    declared = np.where(confirmed, cand, np.where(holds, declared, LK)).astype(np.int8)
    count = np.where(confirmed, 0, count).astype(np.int32)
    pending = np.where(confirmed, LK, pending).astype(np.int8)
    return DecisionState(declared, pending, count, age)


def decide_rows(probs: np.ndarray, track_start: np.ndarray, confirm: int | None = None,
                p_on: float | None = None, p_off: float | None = None,
                warmup: int | None = None) -> np.ndarray:
    """Offline: the declared class [N, H] of every row of a recording (rows sorted by track
    then frame, ``track_start`` [N] each row's first row) from its posteriors
    probs [N, H, 3], through :func:`decision_step` for all rows of one age together."""
    n, H = probs.shape[:2]
    out = np.zeros((n, H), np.int8)
    if n == 0:
        return out
    age = np.arange(n) - track_start
    order = np.argsort(age, kind="stable")
    bounds = np.searchsorted(age[order], np.arange(int(age.max()) + 2))
    state = DecisionState.empty(n * H)
    flat = probs.reshape(n * H, 3)
    for k in range(int(age.max()) + 1):
        rows = order[bounds[k]:bounds[k + 1]]
        idx = (rows[:, None] * H + np.arange(H)[None, :]).ravel()  # vehicle-major, as online
        prev = idx - H if k > 0 else idx
        s = decision_step(state.take(prev), flat[idx], np.full(len(idx), k == 0), confirm, p_on, p_off, warmup)
        state.put(idx, s)
        out[rows] = s.declared.reshape(len(rows), H)
    return out


# --- snapshot.py --------------------------------------------------------------------------
def vehicle_faults(snap: Snapshot, source: np.ndarray | None = None) -> np.ndarray:
    """[N] int8 fault code of every vehicle (0 = sane; names in FAULT_NAMES).

    In the order checked, the first that applies is reported: the source's own code
    (``source`` [N], 0 where it has none); a non-finite s, d, v_s, length or width;
    |s| > POSITION_MAX; the centre more than LATERAL_MARGIN beyond the carriageway (the
    snapshot's lane fields: a vehicle beyond the edge is in the outer lane, so
    ``lane_right - d`` or ``d - (lane_right + lane_width)`` is its distance beyond the
    carriageway); v_s outside [SPEED_MIN, SPEED_MAX]. Comparisons with NaN are False,
    so every rule is written so that NaN fails it.
    """
    s, d, v = snap.s, snap.d, snap.v_s
    right = snap.lane_right
    # The range rules alone refuse a NaN or infinite s, d or v_s (every comparison with
    # NaN is False): one pass for the common case, the reasons only when one fails.
    position = np.abs(s) <= POSITION_MAX
    lateral = np.maximum(right - d, d - (right + snap.lane_width)) <= LATERAL_MARGIN
    speed = (v >= V_MIN) & (v <= SPEED_MAX)
    sane = position & lateral & speed & np.isfinite(snap.length + snap.width)
    if source is not None:
        sane &= source == FAULT_OK
    codes = np.zeros(len(snap), np.int8)
    if sane.all():
        return codes
    finite = np.isfinite(s) & np.isfinite(d) & np.isfinite(v) & np.isfinite(snap.length) & np.isfinite(snap.width)
    codes[~speed] = FAULT_SPEED  # the lowest first: the first rule that applies wins
    codes[~lateral] = FAULT_OFF_CARRIAGEWAY
    codes[~position] = FAULT_POSITION
    codes[~finite] = FAULT_NON_FINITE
    if source is not None:
        codes = np.where(source != FAULT_OK, source, codes).astype(np.int8)
    return codes


# --- predictor.py -------------------------------------------------------------------------
class Slots:
    """Small integers for vehicle keys (rows of the feature history), reused after leaving."""

    def __init__(self):
        self._slot: dict[int, int] = {}
        self._free: list[int] = []
        self._next = 0

    def assign(self, keys: np.ndarray) -> tuple[np.ndarray, np.ndarray, list[int]]:
        """(slots [N], entering [N] bool, released slots) for this step's keys."""
        present = set(keys.tolist())
        released = [k for k in self._slot if k not in present]
        freed = [self._slot.pop(k) for k in released]
        self._free.extend(freed)
        slots = np.empty(len(keys), np.int64)
        entering = np.zeros(len(keys), bool)
        for i, k in enumerate(keys.tolist()):
            s = self._slot.get(k)
            if s is None:
                s = self._free.pop() if self._free else self._next
                if s == self._next:
                    self._next += 1
                self._slot[k] = s
                entering[i] = True
            slots[i] = s
        return slots, entering, freed


# --- cosim/vehicles.py ---------------------------------------------------------------------
class VehicleWriter:
    """Writes the bank's output onto the vehicles through ``conn.vehicle`` (libsumo or traci)."""

    def __init__(self, conn, horizons, headline: int, parameters: bool | str = "all", colour: bool = False):
        self.conn = conn
        self.headline = headline  # index into horizons
        self.which = parameter_choice(parameters)
        self.parameters, self.colour = self.which != "none", colour
        self.keys = parameter_keys(horizons, self.which)  # the names written
        n_all = 4 * len(horizons) + 4
        # Columns of codes() kept per slot: those written, and the headline intention for colours.
        cols = list(range(n_all - len(self.keys), n_all))
        if colour and n_all - 1 not in cols:
            cols.append(n_all - 1)
        self._cols = np.array(cols, np.int64)
        self._colour_col = len(cols) - 1  # the headline intention (the last kept column)
        self._keys_obj = np.array(self.keys + [""] * (len(cols) - len(self.keys)), object)
        self._intention_col = self._cols % 4 == 3
        self._last_codes = np.zeros((0, len(cols)), np.int32)  # per slot: what SUMO has
        self._unknown_text = [UNKNOWN_INTENTION if k.endswith(".intention") else UNKNOWN_PROBABILITY
                              for k in self.keys]
        self._shown_unknown: set[str] = set()  # vehicles that carry the unknown values now

    def codes(self, out: BankOutput) -> np.ndarray:
        """[N, 4H + 4] the value of every parameter as a code: probability x 1000, or the
        intention's class index."""
        n, H = out.log_mu.shape[:2]
        codes = np.empty((n, 4 * H + 4), np.int32)
        probs, intent = out.probs, out.intention
        scale = 10 ** PROB_DECIMALS
        for h in range(H):
            codes[:, 4 * h:4 * h + 3] = np.rint(probs[:, h] * scale)
            codes[:, 4 * h + 3] = intent[:, h]
        codes[:, 4 * H:] = codes[:, 4 * self.headline:4 * self.headline + 4]
        return codes

    def write(self, ids: list[str], slots: np.ndarray, entering: np.ndarray, out: BankOutput,
              fault: np.ndarray | None = None) -> None:
        """Send what changed since each vehicle's (slot's) last step; everything for
        entering ones; the unknown values to vehicles left out (``fault`` != 0)."""
        if len(ids) == 0 or not (self.parameters or self.colour):
            return
        if fault is not None and fault.any():
            keep = np.flatnonzero(fault == 0)
            self._write_unknown([ids[i] for i in np.flatnonzero(fault).tolist()])
            if len(keep) == 0:
                return
            ids, slots, entering = [ids[i] for i in keep.tolist()], slots[keep], entering[keep]
            out = BankOutput(out.keys[keep], out.log_mu[keep], out.delta[keep], out.r_centred[keep])
        elif self._shown_unknown:
            self._shown_unknown = set()  # all back (they enter afresh: everything is sent) or gone
        codes = self.codes(out)
        if len(self._cols) != codes.shape[1]:
            codes = codes[:, self._cols]
        cap = int(slots.max()) + 1
        if cap > len(self._last_codes):
            grown = np.full((max(cap, 2 * len(self._last_codes)), codes.shape[1]), -1, np.int32)
            grown[:len(self._last_codes)] = self._last_codes
            self._last_codes = grown
        last = self._last_codes[slots]
        last[entering] = -1
        changed = codes != last
        self._last_codes[slots] = codes
        v = self.conn.vehicle
        if self.parameters:
            rows, cols = np.nonzero(changed[:, :len(self.keys)])
            # Texts by table lookup: probability codes index _VALUE_TEXT directly, intention
            # codes after them; then one C-level map over the calls, no Python loop body.
            value = codes[rows, cols] + np.where(self._intention_col[cols], len(_PROB_TEXT), 0)
            deque(map(v.setParameter, np.asarray(ids, object)[rows], self._keys_obj[cols],
                      _VALUE_TEXT[value]), maxlen=0)
        if self.colour:
            col = self._colour_col
            for i in np.flatnonzero(changed[:, col]).tolist():
                v.setColor(ids[i], INTENTION_COLOURS[int(codes[i, col])])

    def _write_unknown(self, ids: list[str]) -> None:
        """The unknown values onto the vehicles left out this step that do not carry them yet."""
        v = self.conn.vehicle
        for vid in ids:
            if vid in self._shown_unknown:
                continue
            if self.parameters:
                for key, text in zip(self.keys, self._unknown_text):
                    v.setParameter(vid, key, text)
            if self.colour:
                v.setColor(vid, UNKNOWN_COLOUR)
        self._shown_unknown = set(ids)


# --- snapshot.py: LaneTable.geometry ---------------------------------------------------------
def lane_table_geometry(self, group, d, s=None):
    """Fields of :class:`Snapshot` for vehicles at ``d`` [N] (and ``s`` [N], where lanes
    begin or end along the road) on carriageways ``group`` [N]."""
    if len(d) == 0 or not self.fields:
        return lane_geometry(np.empty(0), np.array([0.0, 1.0]))
    # lane = number of inner boundaries at or left of d: lane_geometry's
    # searchsorted(..., side="right") - 1, clipped to the carriageway
    lane = (d[:, None] >= self.inner[group]).sum(axis=1)
    row = self.first[group] + lane
    out = {k: v[row] for k, v in self.fields.items()}
    if self.partial and s is not None:
        r = row + 1  # into begin/end, padded by one row on each side
        for side, nb in (("left_width", r + 1), ("right_width", r - 1)):
            there = (s >= self.begin[nb]) & (s <= self.end[nb])
            out[side] = np.where(there, out[side], 0.0)
        out["lane_end"] = self.end[r] - s
    return out


# --- sources/sumo.py: SumoWorld.read -----------------------------------------------------------
def sumo_read(self, now=None):
    """(vehicle ids, snapshot, neighbours or None for geometry, fault codes [N]) of
    the current step (simulation time ``now`` [s]); fills :attr:`departures`."""
    v = self.conn.vehicle
    ids = list(v.getIDList())
    n = len(ids)
    # libsumo has no batched getters: one call per value, one comprehension per
    # quantity (cheaper than a Python loop building tuples).
    # Keys and lane rows by dict look-ups, everything else by one index into a table.
    static, lanes = self._static, self._lanes
    vrows = np.fromiter((static.get(x) or self._vehicle(x) for x in ids), np.int64, n)
    keys = self._row_key[vrows]
    self.lane_ids = lane_ids = [v.getLaneID(x) for x in ids]
    rows = np.fromiter((lanes.get(x) or self._lane(x) for x in lane_ids), np.int64, n)
    st, ln = self._per_row[vrows], self._per_lane[rows]  # (the tables grow in the look-ups)
    length, width, truck = st[:, 0], st[:, 1], st[:, 2] > 0.5
    group = ln[:, 0].astype(np.int64)
    source_faults = ln[:, 5].astype(np.int8)
    d = ln[:, 1] + np.array([v.getLateralLanePosition(x) for x in ids], np.float64)
    front = np.array([v.getLanePosition(x) for x in ids], np.float64)  # on its lane
    s = front + ln[:, 2] - 0.5 * length
    speed = np.array([v.getSpeed(x) for x in ids], np.float64)
    if self.position_noise > 0:  # the sensor model, on the straight road's two axes
        s, d = add_position_noise(s, d, self.position_noise, self._noise_rng)
    self._steps += 1
    self._note_departures(now, ids, vrows, lane_ids, (ln[:, 4], ln[:, 3], front, speed, st[:, 4]))
    if self._steps % FORGET_EVERY == 0 and len(static) > n:
        self._forget_departed(ids)
    known = group >= 0
    table = self._lanes_table()
    if table.groups and known.any():
        geo_fields = table.geometry(np.where(known, group, 0), np.where(known, d, 0.0),
                                    np.where(known, s, 0.0))
    else:  # no lane of anyone can be read: placeholders (every vehicle is left out)
        geo_fields = lane_geometry(np.zeros(n), np.array([0.0, 1.0]))
    snap = Snapshot(key=keys, group=group, s=s, d=d, v_s=speed, length=length, width=width,
                    truck=truck, **geo_fields)
    nb = self._sumo_neighbours(ids, snap, source_faults) if self.neighbour_mode == "sumo" else None
    return ids, snap, nb, source_faults
