"""The world as SUMO has it: every vehicle's road-frame state, read through libsumo.

This is the co-simulation source of :class:`~sumo_dncimm.snapshot.Snapshot`. Per
vehicle and step it reads the lane, the front bumper's position along and across the
lane, the speed and SUMO's lateral speed; length, width and class once. From these:

* ``d`` = centre of the vehicle's lane (measured from the edge's right edge) + SUMO's
  lateral offset of the vehicle;
* ``s`` = the front bumper's position along its edge minus half the length.

SUMO keeps a vehicle's footprint aligned with its lane (the angle it reports tilts with
lateral speed only for drawing), so this is the centre, as the generator writes it and
as replay places it.

Neighbours come by geometry (the same function the offline path uses: exact on the
straight highways of ``networks/`` and of imported recordings, where one edge carries
a carriageway) or, for arbitrary networks, from SUMO's getLeader / getFollower /
getNeighbors (``neighbours="sumo"``).

A carriageway built as a chain of edges (its outer lane begins or ends on the road:
location 6's merging lane) names each edge's place in it with the edge parameters
``dncimm.carriageway``, ``dncimm.s0`` (s of the edge's start) and ``dncimm.laneOffset``
(carriageway lane of the edge's lane 0); all its edges then form one group with the
carriageway's lane boundaries, and s and d are the carriageway's.

What only SUMO can tell is reported as a fault code per vehicle (``read`` returns them;
the predictor adds its own checks, :func:`~sumo_dncimm.snapshot.vehicle_faults`): no lane
(a vehicle placed off the road by ``moveToXY``, keepRoute 2, has lane ``""`` and SUMO's
invalid value as its positions), or a lane whose edge cannot be read (an unknown edge).
Such a vehicle is never asked about its neighbours. ``departures`` lists the vehicles that
were present at the previous read and are gone now, with where they were last seen.

With ``position_noise`` (off by default) the positions read pass through the project's
sensor model (:mod:`sumo_dncimm.sensor`: independent Gaussian error of that sd on the two
position axes, per vehicle and step) before anything is derived from them, so a
researcher can probe inside SUMO what a tracker's noise does.
"""
from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np
from numba import njit

from highd_import.lanes import LaneExtents

from ..common.native import native
from ..sensor import add_position_noise, check_noise_sd
from ..snapshot import FAULT_NO_LANE, FAULT_OK, FAULT_UNKNOWN_EDGE, LaneTable, Neighbours, Snapshot, lane_geometry

TRUCK_CLASSES = ("truck", "trailer", "bus", "coach", "delivery")
SEARCH_RANGE = 150.0  # [m] how far SUMO looks for leaders/followers (sumo neighbour mode)
FORGET_EVERY = 250  # [steps] how often the cache drops vehicles that left
_NO_LANE = (-1, np.nan, 0.0, np.nan, -1, FAULT_NO_LANE)  # lane-cache entry of lane "" (off the road)


class Departure(NamedTuple):
    """A vehicle present at the previous read and gone at this one, as last seen: its
    ``lane`` ("" off the road), front bumper ``position`` [m] on it, ``remaining`` [m] from
    there to the end of its route (inf when not on the route's last edge, NaN without a
    lane), ``speed`` [m/s]; ``dt`` [s] simulated between the two reads."""

    vehicle: str
    lane: str
    position: float
    remaining: float
    speed: float
    dt: float


class SumoWorld:
    """Reads all vehicles of a running SUMO (``conn`` = the libsumo or traci module)."""

    def __init__(self, conn, neighbours: str = "geometry", position_noise: float = 0.0,
                 noise_seed: int = 0):
        if neighbours not in ("geometry", "sumo"):
            raise ValueError("neighbours must be 'geometry' or 'sumo'")
        self.conn = conn
        self.position_noise = check_noise_sd(position_noise)
        self._noise_rng = np.random.default_rng(noise_seed)
        self.neighbour_mode = neighbours
        self._next_key = 1
        self._static: dict[str, int] = {}  # vid -> its row of _per_row (rows of vehicles that left are reused)
        self._per_row = np.zeros((64, 5))  # per row: length, width, truck, minGap, its route's last edge
        self._row_key = np.zeros(64, np.int64)  # per row: the key of the vehicle in it (0: free)
        self._free_rows: list[int] = list(range(63, 0, -1))  # row 0 is never used
        self._steps = 0
        self._table: LaneTable | None = None
        self._edges: dict[str, tuple[int, np.ndarray, float, int]] = {}  # edge -> (group, boundaries, s0, lane offset)
        self._groups: dict[object, tuple[int, np.ndarray]] = {}  # carriageway or edge -> (group, boundaries)
        self._edge_no: dict[str, int] = {}  # edge -> a number (to tell a route's last edge by)
        self._bad_edges: set[str] = set()  # edges whose lanes could not be read
        self._lanes: dict[str, int] = {"": 0}  # lane -> its row of _per_lane
        self._per_lane = np.array([_NO_LANE], np.float64)  # per lane: group, d of its centre, s0 of
        # its edge, its length, its edge's number, fault code
        self._seen = np.zeros(64, np.int64)  # per row: the read that last saw its vehicle
        self._last = None  # the previous read: (time, ids, rows, lane ids, per-vehicle arrays)
        self.departures: list[Departure] = []  # gone since the previous read
        self.lane_ids: list[str] = []  # of the last read, in its order
        self._extents: dict[object, tuple[np.ndarray, np.ndarray]] = {}  # carriageway -> lane s ranges
        self.call_seconds = 0.0  # [s] spent in the per-vehicle getters of every step, summed
        # the per-vehicle getters of every step, as libsumo's C functions where they are its own
        v = conn.vehicle
        self._get = tuple(native(v, name) for name in ("getIDList", "getLaneID", "getLateralLanePosition",
                                                       "getLanePosition", "getSpeed"))

    # --- caches ---------------------------------------------------------------------
    def _vehicle(self, vid: str) -> int:
        """The row of a vehicle in ``_per_row``, taken when it is first seen: a new key
        and its length, width, truck, minGap and the number of its route's last edge, read
        once. Rows of vehicles that left are reused (:meth:`_forget_departed`), so the
        tables are as long as the most vehicles present at once, whatever the run's length."""
        row = self._static.get(vid)
        if row is None:
            v = self.conn.vehicle
            route = v.getRoute(vid)
            final = self._number(route[-1]) if route else -1
            if not self._free_rows:
                self._grow()
            row = self._static[vid] = self._free_rows.pop()
            self._row_key[row] = self._next_key
            self._next_key += 1
            self._per_row[row] = (v.getLength(vid), v.getWidth(vid), v.getVehicleClass(vid) in TRUCK_CLASSES,
                                  v.getMinGap(vid), final)
        return row

    def _grow(self) -> None:
        n = len(self._per_row)
        self._per_row = np.concatenate([self._per_row, np.zeros_like(self._per_row)])
        self._row_key = np.concatenate([self._row_key, np.zeros_like(self._row_key)])
        self._seen = np.concatenate([self._seen, np.zeros_like(self._seen)])
        self._free_rows.extend(range(2 * n - 1, n - 1, -1))

    def _static_of(self, vid: str) -> np.ndarray:
        """length, width, truck, minGap of a vehicle."""
        return self._per_row[self._vehicle(vid), :4]

    def _number(self, edge: str) -> int:
        return self._edge_no.setdefault(edge, len(self._edge_no))

    def _forget_departed(self, ids) -> None:
        """Drop cached data of vehicles that left and free their rows (their keys are
        never reused: one that comes back is a new vehicle)."""
        present = set(ids)
        for vid in [v for v in self._static if v not in present]:
            row = self._static.pop(vid)
            self._row_key[row] = 0
            self._free_rows.append(row)

    @property
    def cached_vehicles(self) -> int:
        """How many vehicles the per-vehicle caches hold now (present ones, and those gone
        since the last forgetting, at most FORGET_EVERY steps ago)."""
        return len(self._static)

    def _edge(self, edge: str) -> tuple[int, np.ndarray, float, int]:
        """(group, lane boundaries of its carriageway, s of its start, lane offset) of an
        edge, cached; raises where SUMO cannot read it."""
        geo = self._edges.get(edge)
        if geo is None:
            c = self.conn
            n = c.edge.getLaneNumber(edge)
            widths = np.array([c.lane.getWidth(f"{edge}_{k}") for k in range(n)], np.float64)
            if n < 1 or not np.isfinite(widths).all() or (widths <= 0).any():
                raise ValueError(f"edge {edge!r}: lane widths {widths.tolist()}")
            carriageway = c.edge.getParameter(edge, "dncimm.carriageway")
            if carriageway:  # one edge of a chain: the carriageway's frame
                offset = int(c.edge.getParameter(edge, "dncimm.laneOffset") or 0)
                s0 = float(c.edge.getParameter(edge, "dncimm.s0") or 0.0)
                key = ("carriageway", carriageway)
                if key not in self._groups:
                    bounds, self._extents[key] = self._carriageway_bounds(carriageway)
            else:
                offset, s0, key, bounds = 0, 0.0, edge, np.r_[0.0, np.cumsum(widths)]
            if key not in self._groups:
                self._groups[key] = (len(self._groups), bounds)
            g, b = self._groups[key]
            geo = self._edges[edge] = (g, b, s0, offset)
        return geo

    def _carriageway_bounds(self, carriageway: str) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]:
        """Lane boundaries of a carriageway from all its edges (the widest lane set), and
        the s range where each of its lanes exists (begin, end: :meth:`lane_extents`'s row)."""
        c = self.conn
        widths: dict[int, float] = {}
        for e in c.edge.getIDList():
            if e.startswith(":") or c.edge.getParameter(e, "dncimm.carriageway") != carriageway \
                    or c.edge.getParameter(e, "dncimm.ramp"):
                continue
            off = int(c.edge.getParameter(e, "dncimm.laneOffset") or 0)
            for k in range(c.edge.getLaneNumber(e)):
                widths.setdefault(k + off, c.lane.getWidth(f"{e}_{k}"))
        lanes = sorted(widths)
        w = np.array([widths[k] for k in lanes])
        ext = self.lane_extents()
        row = int(carriageway) - 1
        return np.r_[0.0, np.cumsum(w)], (ext.begin[row, lanes], ext.end[row, lanes])

    def lane_extents(self):
        """Where each lane of the network's chained carriageways exists
        (:class:`highd_import.lanes.LaneExtents`, road-frame s), read from the edge
        parameters; None on a network without them (every lane everywhere)."""
        c, edges = self.conn, []
        for e in c.edge.getIDList():
            if e.startswith(":") or not c.edge.getParameter(e, "dncimm.carriageway") \
                    or c.edge.getParameter(e, "dncimm.ramp"):
                continue
            s0 = float(c.edge.getParameter(e, "dncimm.s0") or 0.0)
            n = c.edge.getLaneNumber(e)
            edges.append((int(c.edge.getParameter(e, "dncimm.carriageway")), s0, s0 + c.lane.getLength(f"{e}_0"),
                          int(c.edge.getParameter(e, "dncimm.laneOffset") or 0), n))
        return LaneExtents.from_edges(edges) if edges else None

    def _lane(self, lane_id: str) -> int:
        """The row of a lane in ``_per_lane``: (group, d of the lane centre, s of its edge's
        start, lane length, edge number, fault code), read once. A lane whose edge or
        length cannot be read: group -1 and FAULT_UNKNOWN_EDGE."""
        row = self._lanes.get(lane_id)
        if row is None:
            edge, _, idx = lane_id.rpartition("_")
            try:
                g, bounds, s0, offset = self._edge(edge)
                length = float(self.conn.lane.getLength(lane_id))
            except Exception:  # the connection's TraCIException, or a geometry that is no lane
                self._bad_edges.add(edge)
                hit = (-1, np.nan, 0.0, np.nan, -1, FAULT_UNKNOWN_EDGE)
            else:
                k = min((int(idx) if idx.isdigit() else 0) + offset, len(bounds) - 2)
                hit = (g, 0.5 * (bounds[k] + bounds[k + 1]), s0, length, self._number(edge), FAULT_OK)
            row = self._lanes[lane_id] = len(self._per_lane)
            self._per_lane = np.vstack([self._per_lane, hit])
        return row

    # --- one step ---------------------------------------------------------------------
    def read(self, now: float | None = None) -> tuple[list[str], Snapshot, Neighbours | None, np.ndarray]:
        """(vehicle ids, snapshot, neighbours or None for geometry, fault codes [N]) of
        the current step (simulation time ``now`` [s]); fills :attr:`departures`."""
        get_ids, get_lane, get_lateral, get_front, get_speed = self._get
        t0 = time.perf_counter()
        ids = list(get_ids())
        n = len(ids)
        # libsumo has no batched getters: one call per value, each quantity by one C-level
        # map over the ids (no Python frame per vehicle).
        self.lane_ids = lane_ids = list(map(get_lane, ids))
        lateral = np.fromiter(map(get_lateral, ids), np.float64, n)
        front = np.fromiter(map(get_front, ids), np.float64, n)
        speed = np.fromiter(map(get_speed, ids), np.float64, n)
        self.call_seconds += time.perf_counter() - t0
        # Vehicle and lane rows by dict look-ups the same way; only ids and lanes not seen
        # before take the Python path (and libsumo's getters of a vehicle's constants).
        vrows = _table_rows(ids, self._static, self._vehicle)
        rows = _table_rows(lane_ids, self._lanes, self._lane)
        # every per-vehicle field from the tables and the getters, in one compiled pass
        # (the tables grow in the look-ups above)
        (keys, length, width, truck, group, source_faults, d, s, front, edge, lane_len,
         final) = _vehicle_fields(vrows, rows, self._row_key, self._per_row, self._per_lane, lateral, front)
        if self.position_noise > 0:  # the sensor model, on the straight road's two axes
            s, d = add_position_noise(s, d, self.position_noise, self._noise_rng)
        self._steps += 1
        self._note_departures(now, ids, vrows, lane_ids, (edge, lane_len, front, speed, final))
        if self._steps % FORGET_EVERY == 0 and len(self._static) > n:
            self._forget_departed(ids)
        known = group >= 0
        table = self._lanes_table()
        if table.groups and known.any():
            geo_fields = table.geometry(group, d, s)  # group -1 (unknown): placeholders
        else:  # no lane of anyone can be read: placeholders (every vehicle is left out)
            geo_fields = lane_geometry(np.zeros(n), np.array([0.0, 1.0]))
        snap = Snapshot(key=keys, group=group, s=s, d=d, v_s=speed, length=length, width=width,
                        truck=truck, **geo_fields)
        nb = self._sumo_neighbours(ids, snap, source_faults) if self.neighbour_mode == "sumo" else None
        return ids, snap, nb, source_faults

    def _note_departures(self, now, ids, vrows, lane_ids, arrays) -> None:
        """Compare with the previous read: who is gone, and where were they last seen.
        (A row of the previous read is still its vehicle's: rows are freed only for
        vehicles absent at a read, and reused at a later one.)"""
        self._seen[vrows] = self._steps
        last, self._last = self._last, (now, ids, vrows, lane_ids, arrays)
        self.departures = []
        if last is None:
            return
        t_last, ids_last, rows_last, lanes_last, (edge, lane_len, front, speed, final) = last
        gone = np.flatnonzero(self._seen[rows_last] != self._steps)
        dt = (now - t_last) if now is not None and t_last is not None else float("nan")
        for i in gone.tolist():  # the few that left this step
            remaining = lane_len[i] - front[i] if edge[i] >= 0 and edge[i] == final[i] else \
                (np.inf if edge[i] >= 0 else np.nan)
            self.departures.append(Departure(ids_last[i], lanes_last[i], float(front[i]), float(remaining),
                                             float(speed[i]), dt))

    def _lanes_table(self) -> LaneTable:
        if self._table is None or self._table.groups != len(self._groups):
            keys = sorted(self._groups, key=lambda k: self._groups[k][0])
            self._table = LaneTable([self._groups[k][1] for k in keys], [self._extents.get(k) for k in keys])
        return self._table

    def _sumo_neighbours(self, ids: list[str], snap: Snapshot, faults: np.ndarray) -> Neighbours:
        """Neighbours from SUMO's own search (any network). SUMO's gaps exclude the
        follower's minGap; it is added back so gaps are bumper to bumper. Vehicles the
        source already left out (no lane, unknown edge) are not asked, nor listed."""
        v = self.conn.vehicle
        ok = faults == FAULT_OK
        pos = {ids[i]: i for i in np.flatnonzero(ok).tolist()}
        n = len(ids)
        index = np.full((n, 6), -1, np.int64)
        gap = np.full((n, 6), np.nan)
        alongside = np.full((n, 2), -1, np.int64)
        # getNeighbors modes: bit 1 right, bit 2 leaders -> (slot, mode)
        side = ((2, 2), (3, 0), (4, 3), (5, 1))
        for vid, i in pos.items():
            min_gap = self._static_of(vid)[3]
            lead = v.getLeader(vid, SEARCH_RANGE)
            if lead and lead[0] in pos:
                index[i, 0], gap[i, 0] = pos[lead[0]], lead[1] + min_gap
            fol = v.getFollower(vid, SEARCH_RANGE)
            if fol and fol[0] in pos:
                index[i, 1], gap[i, 1] = pos[fol[0]], fol[1] + self._static_of(fol[0])[3]
            for slot, mode in side:
                found = [(o, g) for o, g in v.getNeighbors(vid, mode) if o in pos]
                if not found:
                    continue
                o, g = min(found, key=lambda t: abs(t[1]))
                g += min_gap if mode & 2 else self._static_of(o)[3]
                if g < 0:  # overlapping: alongside, not ahead or behind
                    alongside[i, 0 if slot < 4 else 1] = pos[o]
                else:
                    index[i, slot], gap[i, slot] = pos[o], g
        return Neighbours(index, gap, alongside)


def _table_rows(keys: list, rows: dict, add) -> np.ndarray:
    """[len(keys)] int64 the cached row of every key: one C-level map of ``rows.get``, and
    ``add(key)`` (which caches it) only for keys not seen before."""
    found = list(map(rows.get, keys))
    if None in found:
        found = [add(k) if r is None else r for k, r in zip(keys, found)]
    return np.array(found, np.int64).reshape(len(keys))


@njit(cache=True)
def _vehicle_fields(vrows, rows, row_key, per_row, per_lane, lateral, front):
    """Per vehicle, from its row of the vehicle table (``vrows``: key; length, width,
    truck, minGap, its route's last edge) and of the lane table (``rows``: group, d of the
    lane centre, s of its edge's start, lane length, edge number, fault code) and the
    lateral and front positions read: key, length, width, truck, group, fault code,
    d = lane centre + lateral offset, s = front + s0 - length / 2, front, edge number,
    lane length, the route's last edge."""
    n = vrows.shape[0]
    keys, group, final, edge = np.empty(n, np.int64), np.empty(n, np.int64), np.empty(n, np.int64), \
        np.empty(n, np.int64)
    length, width, d, s, lane_len = np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    truck = np.empty(n, np.bool_)
    faults = np.empty(n, np.int8)
    for i in range(n):
        vr, lr = vrows[i], rows[i]
        keys[i] = row_key[vr]
        length[i], width[i], truck[i], final[i] = per_row[vr, 0], per_row[vr, 1], per_row[vr, 2] > 0.5, \
            np.int64(per_row[vr, 4])
        group[i], faults[i] = np.int64(per_lane[lr, 0]), np.int8(per_lane[lr, 5])
        d[i] = per_lane[lr, 1] + lateral[i]
        s[i] = front[i] + per_lane[lr, 2] - 0.5 * length[i]
        lane_len[i], edge[i] = per_lane[lr, 3], np.int64(per_lane[lr, 4])
    return keys, length, width, truck, group, faults, d, s, front, edge, lane_len, final
