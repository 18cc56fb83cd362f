"""MOBIL lane-change decisions (Kesting, Treiber & Helbing 2007) for the ``mobil`` drivers.

A third lane-change logic beside SUMO's SL2015 (``--lateral sublane``) and LC2013
(``synthetic``), for cross-driver tests of a model trained on the other two. SUMO's LC2013
only carries out the changes this controller asks for, continuously as in ``synthetic``
(whose lateral trajectories then replace SUMO's); its own speed-gain and keep-right
decisions are off, its strategic ones (leaving a merging lane) stay on.

Accelerations are IDM's (the generator's car-following model), with each vehicle's own
parameters::

    a(v, s, dv) = a_max [1 - (v / v0)^4 - (s* / s)^2],   s* = s0 + max(0, v T + v dv / (2 sqrt(a_max b)))

(s net gap to the leader, dv = v - v_leader; no leader: the free-road term only). Vehicle c
changing to a lane where n would follow it, leaving o behind, with ~ the accelerations
after the change::

    incentive   (a~_c - a_c) + p [(a~_n - a_n) + (a~_o - a_o)]  >  A_THRESHOLD + bias
    safety      a~_n  >=  -B_SAFE

with the politeness p drawn per driver and the European keep-right bias: +A_BIAS to the
left, -A_BIAS to the right. Each driver decides every DECISION_INTERVAL, on its own phase,
and not again within COOLDOWN of its last request (SUMO refuses some by its own gap rules:
117 changes came of 464 requests in a test run). Unlike the other drivers (0.2 s), these
act at every simulation step: SUMO 1.28 crashes with TraCI lane changes otherwise.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

DECISION_INTERVAL = 1.0  # [s] how often a driver weighs a change
COOLDOWN = 12.0  # [s] no new decision after a request (the synthetic manoeuvre lasts 5-11 s)
POLITENESS = (0.3, 0.8)  # [-] uniform, per driver
A_THRESHOLD = 1.0  # [m/s^2] least net gain that makes a change worth it (0.11-0.17 changes per track at location 1,
# highD's 0.05-0.16; README: realism)
A_BIAS = 0.3  # [m/s^2] keep-right bias (European rules)
B_SAFE = 4.0  # [m/s^2] the new follower may be made to brake at most this hard
IDM_DELTA = 4.0  # [-] IDM's acceleration exponent
LOOK = 150.0  # [m] leaders and followers searched this far
REQUEST_HOLD = 0.5  # [s] how long SUMO keeps a requested lane: long enough to start the change (a
# request held for the whole manoeuvre pins drivers to lanes and blocked the entries: 36 s of
# insertion delay against 1.7 s, measured)
# SUMO lane-change mode: strategic 1 (bits 0-1: leaving a lane that ends), cooperative 0
# (with 1, LC2013 moved middle-lane drivers aside on its own: 24 of 79 changes in a test run),
# speed gain 0, keep right 0, TraCI requests respect others' safe gaps 2 (bits 8-9)
LANE_CHANGE_MODE = 1 | (2 << 8)


def idm_acceleration(v, s, dv, v0, a_max, b, T, s0):
    """IDM acceleration [m/s^2] of arrays (see the module docstring); ``s`` inf: no leader."""
    s_star = s0 + np.maximum(0.0, v * T + v * dv / (2.0 * np.sqrt(a_max * b)))
    free = 1.0 - (v / np.maximum(v0, 0.1)) ** IDM_DELTA
    interaction = np.where(np.isfinite(s), (s_star / np.maximum(s, 0.1)) ** 2, 0.0)
    return a_max * (free - interaction)


def mobil_gain(c: dict, lead_old: dict, lead_new: dict, foll_old: dict, foll_new: dict,
               politeness) -> tuple[np.ndarray, np.ndarray]:
    """(incentive [m/s^2] before threshold and bias, a~_n [m/s^2]) of changes of B vehicles.

    Every argument is a dict of arrays [B]: ``c`` the changer (v, v0, a_max, b, T, s0,
    length); ``lead_old`` / ``lead_new`` its leaders in the old and the target lane (v, gap:
    net gap from c, inf if none); ``foll_old`` / ``foll_new`` its followers there (v, gap:
    net gap to c, inf if none, and their own v0, a_max, b, T, s0). A missing follower
    counts with no change of acceleration.
    """
    def idm(who, s, v_lead):
        return idm_acceleration(who["v"], s, who["v"] - v_lead, who["v0"], who["a_max"], who["b"], who["T"], who["s0"])
    a_c = idm(c, lead_old["gap"], lead_old["v"])
    a_c_new = idm(c, lead_new["gap"], lead_new["v"])
    n_exists = np.isfinite(foll_new["gap"])
    o_exists = np.isfinite(foll_old["gap"])
    # n follows the target lane's leader now, and c after the change
    a_n = idm(foll_new, foll_new["gap"] + c["length"] + lead_new["gap"], lead_new["v"])
    a_n_new = idm(foll_new, foll_new["gap"], c["v"])
    # o follows c now, and c's old leader after it
    a_o = idm(foll_old, foll_old["gap"], c["v"])
    a_o_new = idm(foll_old, foll_old["gap"] + c["length"] + lead_old["gap"], lead_old["v"])
    d_n = np.where(n_exists, a_n_new - a_n, 0.0)
    d_o = np.where(o_exists, a_o_new - a_o, 0.0)
    incentive = (a_c_new - a_c) + politeness * (d_n + d_o)
    return incentive, np.where(n_exists, a_n_new, 0.0)


def choose(incentive_left, safe_left, possible_left, incentive_right, safe_right, possible_right) -> np.ndarray:
    """[B] -1 right, 0 stay, +1 left: the better of the changes that are possible, safe
    and worth it (left against A_THRESHOLD + A_BIAS, right against A_THRESHOLD - A_BIAS)."""
    gain_l = np.where(possible_left & safe_left, incentive_left - (A_THRESHOLD + A_BIAS), -np.inf)
    gain_r = np.where(possible_right & safe_right, incentive_right - (A_THRESHOLD - A_BIAS), -np.inf)
    out = np.zeros(len(gain_l), np.int64)
    out[(gain_l > 0) & (gain_l >= gain_r)] = 1
    out[(gain_r > 0) & (gain_r > gain_l)] = -1
    return out


class _Seen(NamedTuple):
    """A deciding driver and the vehicles around it (getLeader / getFollower / getNeighbors'
    (id, dist), or None)."""

    vid: str
    lane: int
    n_lanes: int
    leader: tuple | None
    follower: tuple | None
    left_leader: tuple | None
    left_follower: tuple | None
    right_leader: tuple | None
    right_follower: tuple | None


class _Driver(NamedTuple):
    """What the controller keeps of a vehicle from its insertion on."""

    a_max: float  # [m/s^2] SUMO's accel
    b: float  # [m/s^2] SUMO's decel (IDM's comfortable deceleration)
    T: float  # [s] SUMO's tau (IDM's time headway)
    s0: float  # [m] SUMO's minGap
    length: float  # [m]
    politeness: float  # [-] MOBIL's p, drawn
    phase: int  # [steps] the step of each decision interval on which it decides


class MobilController:
    """Asks SUMO for MOBIL's lane changes (``conn``: libsumo or traci), every step.

    The drivers whose phase falls on this step decide (1 / DECISION_INTERVAL of them a
    second, kept per phase so that a step reads only those), unless in a lane change or
    within COOLDOWN of their last request: their own data, their leaders' and followers' in
    their lane and on either side (libsumo's getters: it has no batched form), then the
    gains of all of them at once.
    """

    def __init__(self, rng: np.random.Generator, step_length: float):
        self.rng = rng
        self.step_length = step_length
        self.period = max(1, int(round(DECISION_INTERVAL / step_length)))
        self.cooldown = int(round(COOLDOWN / step_length))
        self.steps = 0
        self.commands: list[tuple[int, str, int]] = []  # (step, vehicle, lane index asked for)
        self.drivers: dict[str, _Driver] = {}
        self.phases: list[dict[str, None]] = [{} for _ in range(self.period)]  # phase -> its drivers, in order
        self.last_request: dict[str, int] = {}
        self.lanes: dict[str, int] = {}  # edge -> lane count

    def depart(self, conn, vids) -> None:
        """Take over the lane-change decisions of the vehicles just inserted."""
        v = conn.vehicle
        for vid in vids:
            v.setLaneChangeMode(vid, LANE_CHANGE_MODE)
            # SUMO 1.28 crashes (segfault in simulationStep, measured) when a TraCI
            # changeLane meets continuous changes and an action step longer than the
            # simulation step: these drivers act every step
            v.setActionStepLength(vid, self.step_length)
            politeness = float(self.rng.uniform(*POLITENESS))
            phase = int(self.rng.integers(self.period))
            self.drivers[vid] = _Driver(v.getAccel(vid), v.getDecel(vid), v.getTau(vid), v.getMinGap(vid),
                                        v.getLength(vid), politeness, phase)
            self.phases[phase][vid] = None

    def arrive(self, vids) -> None:
        for vid in vids:
            d = self.drivers.pop(vid, None)
            if d is not None:
                del self.phases[d.phase][vid]
            self.last_request.pop(vid, None)

    def step(self, conn) -> int:
        """This step's decisions; returns how many changes were asked for."""
        self.steps += 1
        due = [vid for vid in self.phases[self.steps % self.period]
               if self.steps - self.last_request.get(vid, -self.cooldown) >= self.cooldown]
        if not due:
            return 0
        v = conn.vehicle
        seen = []
        for vid in due:  # libsumo has no batched getters; the gains below are batched
            edge = v.getRoadID(vid)
            if not edge or edge.startswith(":") or abs(v.getLateralSpeed(vid)) > 1e-6:
                continue  # on a junction, or in a continuous change
            if edge not in self.lanes:
                self.lanes[edge] = conn.edge.getLaneNumber(edge)
            seen.append(_Seen(vid, v.getLaneIndex(vid), self.lanes[edge], v.getLeader(vid, LOOK),
                              v.getFollower(vid, LOOK), _nearest(v.getNeighbors(vid, 1)),
                              _nearest(v.getNeighbors(vid, 3)), _nearest(v.getNeighbors(vid, 0)),
                              _nearest(v.getNeighbors(vid, 2))))  # getNeighbors: bit 0 left, bit 1 followers
        if not seen:
            return 0
        c = self._changers(conn, [r.vid for r in seen])
        lead_old = self._others(conn, [r.leader for r in seen], c["s0"])
        foll_old = self._others(conn, [r.follower for r in seen], None)
        lane = np.array([r.lane for r in seen])
        n_lanes = np.array([r.n_lanes for r in seen])
        gains = {}
        with np.errstate(invalid="ignore"):  # missing followers: NaN, masked in mobil_gain
            for side in ("left", "right"):
                lead_new = self._others(conn, [getattr(r, f"{side}_leader") for r in seen], c["s0"])
                foll_new = self._others(conn, [getattr(r, f"{side}_follower") for r in seen], None)
                gains[side] = mobil_gain(c, lead_old, lead_new, foll_old, foll_new, c["politeness"])
        decision = choose(gains["left"][0], gains["left"][1] >= -B_SAFE, lane + 1 < n_lanes,
                          gains["right"][0], gains["right"][1] >= -B_SAFE, lane > 0)
        asked = 0
        for r, d in zip(seen, decision):
            if d:
                v.changeLane(r.vid, int(r.lane + d), REQUEST_HOLD)
                self.last_request[r.vid] = self.steps
                self.commands.append((self.steps, r.vid, int(r.lane + d)))
                asked += 1
        return asked

    def _changers(self, conn, vids) -> dict:
        v = conn.vehicle
        drivers = [self.drivers[vid] for vid in vids]
        out = {k: np.array([getattr(d, k) for d in drivers], dtype=float)
               for k in ("a_max", "b", "T", "s0", "length", "politeness")}
        out["v"] = np.array([v.getSpeed(vid) for vid in vids])
        out["v0"] = np.array([v.getAllowedSpeed(vid) for vid in vids])
        return out

    def _others(self, conn, found, s0_changer) -> dict:
        """Arrays of the vehicles ``found`` ((id, dist) or None each). SUMO's dist runs, for
        a leader, from the changer's front plus its minGap (``s0_changer`` given), for a
        follower to the follower's front plus its own minGap: either way the net gap adds
        that minGap. No vehicle: gap inf (and NaN parameters)."""
        n = len(found)
        out = {k: np.full(n, np.nan) for k in ("v", "v0", "a_max", "b", "T", "s0")}
        out["gap"] = np.full(n, np.inf)
        v = conn.vehicle
        for i, f in enumerate(found):
            d = self.drivers.get(f[0]) if f and f[0] else None
            if d is None:
                continue
            out["v"][i], out["v0"][i] = v.getSpeed(f[0]), v.getAllowedSpeed(f[0])
            out["a_max"][i], out["b"][i], out["T"][i], out["s0"][i] = d.a_max, d.b, d.T, d.s0
            out["gap"][i] = float(f[1]) + (s0_changer[i] if s0_changer is not None else d.s0)
        return out


def _nearest(neigh) -> tuple | None:
    """The nearest of getNeighbors' (id, dist) pairs, or None."""
    if not neigh:
        return None
    return min(neigh, key=lambda p: p[1])
