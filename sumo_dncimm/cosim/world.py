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
"""
from __future__ import annotations


import numpy as np

from ..snapshot import Neighbours, Snapshot, lane_geometry

TRUCK_CLASSES = ("truck", "trailer", "bus", "coach", "delivery")
SEARCH_RANGE = 150.0  # [m] how far SUMO looks for leaders/followers (sumo neighbour mode)


class SumoWorld:
    """Reads all vehicles of a running SUMO (``conn`` = the libsumo or traci module)."""

    def __init__(self, conn, neighbours: str = "geometry"):
        if neighbours not in ("geometry", "sumo"):
            raise ValueError("neighbours must be 'geometry' or 'sumo'")
        self.conn = conn
        self.neighbour_mode = neighbours
        self._key_of: dict[str, int] = {}
        self._next_key = 1
        self._static: dict[str, tuple[float, float, bool, float]] = {}  # length, width, truck, minGap
        self._edges: dict[str, tuple[int, np.ndarray]] = {}  # edge -> (group, lane boundaries)
        self._lanes: dict[str, tuple[int, float]] = {}  # lane -> (group, d of its centre)

    # --- caches ---------------------------------------------------------------------
    def key(self, vid: str) -> int:
        k = self._key_of.get(vid)
        if k is None:
            k = self._key_of[vid] = self._next_key
            self._next_key += 1
        return k

    def forget(self, vids) -> None:
        """Drop cached data of vehicles that left (their keys are never reused)."""
        for v in vids:
            self._key_of.pop(v, None)
            self._static.pop(v, None)

    def _edge(self, edge: str) -> tuple[int, np.ndarray]:
        geo = self._edges.get(edge)
        if geo is None:
            c = self.conn
            n = c.edge.getLaneNumber(edge)
            widths = np.array([c.lane.getWidth(f"{edge}_{k}") for k in range(n)])
            geo = self._edges[edge] = (len(self._edges), np.r_[0.0, np.cumsum(widths)])
        return geo

    def _static_of(self, vid: str) -> tuple[float, float, bool, float]:
        st = self._static.get(vid)
        if st is None:
            v = self.conn.vehicle
            st = self._static[vid] = (v.getLength(vid), v.getWidth(vid),
                                      v.getVehicleClass(vid) in TRUCK_CLASSES, v.getMinGap(vid))
        return st

    # --- one step ---------------------------------------------------------------------
    def _lane(self, lane_id: str) -> tuple[int, float]:
        """(edge group, d of the lane centre) of a lane, cached."""
        hit = self._lanes.get(lane_id)
        if hit is None:
            edge, _, idx = lane_id.rpartition("_")
            g, bounds = self._edge(edge)
            k = min(int(idx) if idx.isdigit() else 0, len(bounds) - 2)
            hit = self._lanes[lane_id] = (g, 0.5 * (bounds[k] + bounds[k + 1]))
        return hit

    def read(self) -> tuple[list[str], Snapshot, Neighbours | None]:
        """(vehicle ids, snapshot, neighbours or None for geometry) of the current step."""
        v = self.conn.vehicle
        ids = list(v.getIDList())
        n = len(ids)
        rows = []
        lane_of, static_of, key_of = self._lane, self._static_of, self.key
        for vid in ids:  # libsumo has no batched getters: one call per value
            group, centre = lane_of(v.getLaneID(vid))
            length, width, truck, _ = static_of(vid)
            rows.append((key_of(vid), group, centre + v.getLateralLanePosition(vid),
                         v.getLanePosition(vid) - 0.5 * length, v.getSpeed(vid), length, width, truck))
        if n:
            cols = list(zip(*rows))
            keys, group = np.array(cols[0], np.int64), np.array(cols[1], np.int64)
            d, s, speed = np.array(cols[2]), np.array(cols[3]), np.array(cols[4])
            length, width, truck = np.array(cols[5]), np.array(cols[6]), np.array(cols[7], bool)
        else:
            keys = group = np.empty(0, np.int64)
            d = s = speed = length = width = np.empty(0)
            truck = np.empty(0, bool)
        geo_fields: dict[str, np.ndarray] = {}
        for g, bounds in self._group_bounds(np.unique(group)):
            m = np.flatnonzero(group == g) if len(self._edges) > 1 else slice(None)
            for name, val in lane_geometry(d[m], bounds).items():
                if name not in geo_fields:
                    geo_fields[name] = np.empty(n, val.dtype)
                geo_fields[name][m] = val
        if n == 0:
            geo_fields = lane_geometry(np.empty(0), np.array([0.0, 1.0]))
        snap = Snapshot(key=keys, group=group, s=s, d=d, v_s=speed, length=length, width=width,
                        truck=truck, **geo_fields)
        nb = self._sumo_neighbours(ids, snap) if self.neighbour_mode == "sumo" else None
        return ids, snap, nb

    def _group_bounds(self, groups: np.ndarray):
        by_group = {g: b for g, b in self._edges.values()}
        return [(int(g), by_group[int(g)]) for g in groups]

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
