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
"""
from __future__ import annotations

import numpy as np

from ..snapshot import LaneTable, Neighbours, Snapshot

TRUCK_CLASSES = ("truck", "trailer", "bus", "coach", "delivery")
SEARCH_RANGE = 150.0  # [m] how far SUMO looks for leaders/followers (sumo neighbour mode)
FORGET_EVERY = 250  # [steps] how often the cache drops vehicles that left


class SumoWorld:
    """Reads all vehicles of a running SUMO (``conn`` = the libsumo or traci module)."""

    def __init__(self, conn, neighbours: str = "geometry"):
        if neighbours not in ("geometry", "sumo"):
            raise ValueError("neighbours must be 'geometry' or 'sumo'")
        self.conn = conn
        self.neighbour_mode = neighbours
        self._next_key = 1
        self._static: dict[str, tuple] = {}  # vid -> key, length, width, truck, minGap
        self._steps = 0
        self._table: LaneTable | None = None
        self._edges: dict[str, tuple[int, np.ndarray, float, int]] = {}  # edge -> (group, boundaries, s0, lane offset)
        self._groups: dict[object, tuple[int, np.ndarray]] = {}  # carriageway or edge -> (group, boundaries)
        self._lanes: dict[str, tuple[int, float, float]] = {}  # lane -> (group, d of its centre, s0)
        self._extents: dict[object, tuple[np.ndarray, np.ndarray]] = {}  # carriageway -> lane s ranges

    # --- caches ---------------------------------------------------------------------
    def _vehicle(self, vid: str) -> tuple[int, float, float, bool, float]:
        """(key, length, width, truck, minGap) of a vehicle, read once."""
        st = self._static.get(vid)
        if st is None:
            v = self.conn.vehicle
            st = self._static[vid] = (self._next_key, v.getLength(vid), v.getWidth(vid),
                                      v.getVehicleClass(vid) in TRUCK_CLASSES, v.getMinGap(vid))
            self._next_key += 1
        return st

    def _static_of(self, vid: str) -> tuple[float, float, bool, float]:
        return self._vehicle(vid)[1:]

    def _forget_departed(self, ids) -> None:
        """Drop cached data of vehicles that left (their keys are never reused)."""
        present = set(ids)
        for vid in [v for v in self._static if v not in present]:
            del self._static[vid]

    def _edge(self, edge: str) -> tuple[int, np.ndarray, float, int]:
        """(group, lane boundaries of its carriageway, s of its start, lane offset) of an edge."""
        geo = self._edges.get(edge)
        if geo is None:
            c = self.conn
            n = c.edge.getLaneNumber(edge)
            widths = np.array([c.lane.getWidth(f"{edge}_{k}") for k in range(n)])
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
        the s range where each of its lanes exists (begin, end; ``-inf`` / ``inf`` where
        the lane runs to the start / end of the chain, as the importer's extents do)."""
        c = self.conn
        widths: dict[int, float] = {}
        spans: dict[int, list[float]] = {}
        first, last = np.inf, -np.inf
        for e in c.edge.getIDList():
            if e.startswith(":") or c.edge.getParameter(e, "dncimm.carriageway") != carriageway:
                continue
            off = int(c.edge.getParameter(e, "dncimm.laneOffset") or 0)
            s0 = float(c.edge.getParameter(e, "dncimm.s0") or 0.0)
            s1 = s0 + c.lane.getLength(f"{e}_0")
            first, last = min(first, s0), max(last, s1)
            for k in range(c.edge.getLaneNumber(e)):
                widths.setdefault(k + off, c.lane.getWidth(f"{e}_{k}"))
                span = spans.setdefault(k + off, [np.inf, -np.inf])
                span[0], span[1] = min(span[0], s0), max(span[1], s1)
        lanes = sorted(widths)
        w = np.array([widths[k] for k in lanes])
        begin = np.array([-np.inf if spans[k][0] <= first else spans[k][0] for k in lanes])
        end = np.array([np.inf if spans[k][1] >= last else spans[k][1] for k in lanes])
        return np.r_[0.0, np.cumsum(w)], (begin, end)

    def _lane(self, lane_id: str) -> tuple[int, float, float]:
        """(group, d of the lane centre, s of its edge's start) of a lane, cached."""
        hit = self._lanes.get(lane_id)
        if hit is None:
            edge, _, idx = lane_id.rpartition("_")
            g, bounds, s0, offset = self._edge(edge)
            k = min((int(idx) if idx.isdigit() else 0) + offset, len(bounds) - 2)
            hit = self._lanes[lane_id] = (g, 0.5 * (bounds[k] + bounds[k + 1]), s0)
        return hit

    # --- one step ---------------------------------------------------------------------
    def read(self) -> tuple[list[str], Snapshot, Neighbours | None]:
        """(vehicle ids, snapshot, neighbours or None for geometry) of the current step."""
        v = self.conn.vehicle
        ids = list(v.getIDList())
        n = len(ids)
        # libsumo has no batched getters: one call per value, one comprehension per
        # quantity (cheaper than a Python loop building tuples).
        static, lanes = self._static, self._lanes
        st = np.array([static.get(x) or self._vehicle(x) for x in ids], np.float64).reshape(n, 5)
        lane_ids = [v.getLaneID(x) for x in ids]
        ln = np.array([lanes.get(x) or self._lane(x) for x in lane_ids], np.float64).reshape(n, 3)
        keys, length, width, truck = st[:, 0].astype(np.int64), st[:, 1], st[:, 2], st[:, 3] > 0.5
        group = ln[:, 0].astype(np.int64)
        d = ln[:, 1] + np.array([v.getLateralLanePosition(x) for x in ids], np.float64)
        s = np.array([v.getLanePosition(x) for x in ids], np.float64) + ln[:, 2] - 0.5 * length
        speed = np.array([v.getSpeed(x) for x in ids], np.float64)
        self._steps += 1
        if self._steps % FORGET_EVERY == 0 and len(static) > n:
            self._forget_departed(ids)
        geo_fields = self._lanes_table().geometry(group, d, s)
        snap = Snapshot(key=keys, group=group, s=s, d=d, v_s=speed, length=length, width=width,
                        truck=truck, **geo_fields)
        nb = self._sumo_neighbours(ids, snap) if self.neighbour_mode == "sumo" else None
        return ids, snap, nb

    def _lanes_table(self) -> LaneTable:
        if self._table is None or self._table.groups != len(self._groups):
            keys = sorted(self._groups, key=lambda k: self._groups[k][0])
            self._table = LaneTable([self._groups[k][1] for k in keys], [self._extents.get(k) for k in keys])
        return self._table

    def _sumo_neighbours(self, ids: list[str], snap: Snapshot) -> Neighbours:
        """Neighbours from SUMO's own search (any network). SUMO's gaps exclude the
        follower's minGap; it is added back so gaps are bumper to bumper."""
        v = self.conn.vehicle
        pos = {vid: i for i, vid in enumerate(ids)}
        n = len(ids)
        index = np.full((n, 6), -1, np.int64)
        gap = np.full((n, 6), np.nan)
        alongside = np.full((n, 2), -1, np.int64)
        # getNeighbors modes: bit 1 right, bit 2 leaders -> (slot, mode)
        side = ((2, 2), (3, 0), (4, 3), (5, 1))
        for i, vid in enumerate(ids):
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
