"""The drivers' lateral behaviour: every constant, the vType attributes and the controller.

One module for the generator and for free co-simulation (``cosim/free.py``, ``sweep``), so
that both see the same drivers. Three lateral models, chosen by ``--lateral``:

``sublane`` (default)
    SUMO's SL2015 sublane model does everything. Per driver, a nominal manoeuvre duration
    T and a ramp share r are drawn; lateral speed rises at ``lcAccelLat`` = v / (r T) to
    ``maxSpeedLat`` = d / ((1 - r) T) (d: lane width) and falls again, so a lane change
    lasts about T with no step in lateral speed (r = 0.5: a triangle). Lane wander in lane
    keeping is SUMO's own imperfection ``lcSigma``: an Ornstein-Uhlenbeck error of the
    perceived lateral position (stationary sd lcSigma, time scale (1 - lcSigma) x 100 s,
    scaled by speed / lane speed, SUMO 1.28's ``MSLCM_SL2015::getLateralDrift``) that the
    driver corrects at every action step. Measured on 3+3 traffic with lcSigma 0.2: sd of
    the offset from the lane centre 0.19 m, correlation 0.96 / 0.90 / 0.75 / 0.60 after
    1 / 2 / 5 / 10 s, lateral-speed sd 0.07 m/s (the corrections are small accelerate-stop
    moves, so the wander is a slow drift with a jitter on top). Abandoned manoeuvres come
    from :class:`AbandonController`: at ``abandon_rate`` per vehicle-hour a driver in lane
    keeping is sent towards a marking with ``vehicle.changeSublane`` (SUMO keeps its
    lateral safety gaps while doing it) and returns to its lane centre by itself (measured:
    out to the asked offset in ~2 s, back in ~2 s, peak 0.5 m/s).
``synthetic``
    A second, independent driver model for cross-driver tests. SUMO's plain LC2013 (no
    sublane model: fast) decides car following and when to change lanes; its changes are
    continuous (``--lanechange.duration``, lateral speed ``maxSpeedLat``), so the changer
    occupies both lanes for the whole manoeuvre and traffic in both lanes respects it.
    :mod:`.synthetic` then rewrites the lateral trajectory: a min-jerk profile of drawn
    duration (optionally time-warped: asymmetric) whose centre crosses the marking between
    SUMO's last frame in the old lane and its first in the new one, inside SUMO's own
    manoeuvre window; smooth, bounded lane wander; abandoned excursions.
``mobil``
    A third driver model: the ``synthetic`` one with another logic deciding when to change
    lanes, MOBIL's incentive and safety criteria on IDM accelerations (:mod:`.mobil`),
    SUMO's LC2013 only carrying the changes out. For cross-driver tests of a model trained
    on the other two logics.
``sumo``
    The drivers before these models (SL2015, lane centre held exactly, every lane change a
    ramp of ~2.9 s to the crossing). With ``--position-noise 0`` the files are those of
    earlier versions of the generator, byte for byte.

All drawing uses its own numpy stream (never the demand's), so the choice of lateral
model leaves sizes, speeds and arrival times unchanged.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

LATERAL_MODELS = ("sublane", "synthetic", "mobil", "sumo")
SYNTHETIC_MODELS = ("synthetic", "mobil")  # our lateral trajectories on SUMO's continuous LC2013 changes
DEFAULT_LATERAL = "sublane"

# --- sublane (SL2015): manoeuvre shape ----------------------------------------------
# Nominal duration of a lane change (ramp up, cruise, ramp down over one lane width):
# naturalistic lane changes last about 4-8 s.
SUBLANE_DURATION_CAR = (7.5, 0.2, 5.0, 11.0)  # [s] median, log-sd, min, max
SUBLANE_DURATION_TRUCK = (8.5, 0.15, 6.0, 12.0)  # [s]
SUBLANE_RAMP_SHARE = (0.4, 0.5)  # [-] uniform range: share of T spent accelerating (0.5: triangle)

# --- lane wander ---------------------------------------------------------------------
WANDER_SD = 0.15  # [m] default --wander: a driver's median lateral wander in lane keeping
WANDER_SPREAD = 0.35  # [-] log-sd of the per-driver wander around WANDER_SD
SIGMA_MAX = 0.5  # [m] lcSigma cap (SUMO's OU time scale (1 - lcSigma) x 100 s must stay > 0)

# --- abandoned manoeuvres ------------------------------------------------------------
# No published highD figure: chosen so that about one lateral manoeuvre in ten is
# abandoned (generated traffic has ~30 lane changes per vehicle-hour).
ABANDON_RATE = 5.0  # [1/h] per vehicle in lane keeping (default --abandon-rate)
ABANDON_REACH = (0.55, 0.75)  # [-] uniform: the centre moves this share of half a lane width towards the marking
ABANDON_LEFT_SHARE = 0.65  # [-] of excursions towards the left marking when both sides have a lane
ABANDON_MIN_SPEED = 10.0  # [m/s] slower drivers are not sent (queues)
ABANDON_MAX_SPEED_LAT = 0.05  # [m/s] only drivers this still laterally ...
ABANDON_MAX_OFFSET = 0.3  # [m] ... and this near their lane centre are in lane keeping
ABANDON_MAX_RATE = 3600.0  # [1/h] refused above: the controller draws at most one per vehicle-step

# --- synthetic (LC2013 + our lateral trajectories) ----------------------------------
SYN_DURATION_CAR = (7.5, 0.18, 5.0, 11.0)  # [s] min-jerk duration: median, log-sd, min, max
SYN_DURATION_TRUCK = (8.5, 0.15, 6.0, 12.0)  # [s]
SYN_ASYMMETRY = 0.3  # [-] time warp u + k u (1 - u), k uniform in +-this: crossing at 0.43-0.57 of T
SYN_SUMO_WINDOW_MARGIN = 1.05  # [-] SUMO's manoeuvre window is this much longer than ours
SYN_WANDER_TIME = (1.0, 2.5)  # [s] uniform: time constant of each of the three low-pass stages
WANDER_ROOM_SHARE = 0.45  # [-] wander never takes the body past this share of its room to the marking
WANDER_BOUND = 0.5  # [m] and never more than this from the lane centre
SYN_ABANDON_DURATION = (5.0, 8.0)  # [s] uniform: out and back of an abandoned excursion
SYN_EXCURSION_GAP = 1.0  # [s] least time between an excursion and another manoeuvre of the driver
SYN_EXCURSION_MARGIN = 0.1  # [m] excursion + wander keep the centre this far from the marking
SYN_ALONGSIDE_MARGIN = 1.0  # [m] no excursion while a vehicle on that side is this near lengthwise
LANECHANGE_DURATION = 1.0  # [s] SUMO's --lanechange.duration: switches LC2013 to continuous
# changes; each vehicle's maxSpeedLat then sets its own duration (centre distance / maxSpeedLat)


@dataclass(frozen=True)
class LateralOptions:
    """What ``--lateral``, ``--wander`` and ``--abandon-rate`` asked for."""

    model: str = DEFAULT_LATERAL
    wander: float = WANDER_SD  # [m]
    abandon_rate: float = ABANDON_RATE  # [1/h per vehicle]

    def checked(self) -> "LateralOptions":
        """Self with numbers as floats, or ``ValueError`` naming the bad option."""
        return LateralOptions(check_model(self.model), check_wander(self.wander),
                              check_abandon_rate(self.abandon_rate))

    def as_dict(self) -> dict:
        return {"model": self.model, "wander": self.wander, "abandon_rate": self.abandon_rate}


def check_model(value) -> str:
    if value not in LATERAL_MODELS:
        raise ValueError(f"lateral model must be one of {', '.join(LATERAL_MODELS)}, got {value!r}")
    return value


def check_wander(value) -> float:
    return _non_negative(value, "wander", "metres", SIGMA_MAX)


def check_abandon_rate(value) -> float:
    return _non_negative(value, "abandon rate", "manoeuvres per vehicle-hour", ABANDON_MAX_RATE)


def _non_negative(value, name: str, unit: str, upper: float) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number of {unit} in [0, {upper:g}], got {value!r}") from None
    if isinstance(value, bool) or not math.isfinite(v) or not 0.0 <= v <= upper:
        raise ValueError(f"{name} must be a number of {unit} in [0, {upper:g}], got {value!r}")
    return v


def lateral_rng(seed_words: list[int]) -> np.random.Generator:
    """The drivers' own stream (``seed_words`` + a fixed tag: never the demand's stream)."""
    return np.random.default_rng(np.random.SeedSequence(list(seed_words) + [0x1A7]))


def _lognormal_clipped(rng: np.random.Generator, spec: tuple[float, float, float, float], n: int) -> np.ndarray:
    median, log_sd, lo, hi = spec
    return np.clip(median * np.exp(rng.normal(0.0, log_sd, n)), lo, hi)


def min_jerk(tau: np.ndarray) -> np.ndarray:
    """Min-jerk step s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 on [0, 1] (0 before, 1 after):
    s' and s'' vanish at both ends, so joined pieces have continuous speed and acceleration."""
    t = np.clip(tau, 0.0, 1.0)
    return t * t * t * (10.0 + t * (-15.0 + 6.0 * t))


def warp(u: np.ndarray, k: np.ndarray) -> np.ndarray:
    """Smooth time warp u + k u (1 - u) (monotone for |k| < 1): k > 0 front-loads the motion."""
    u = np.clip(u, 0.0, 1.0)
    return u + k * u * (1.0 - u)


def crossing_share(k: np.ndarray, q: np.ndarray | float = 0.5) -> np.ndarray:
    """u at which ``min_jerk(warp(u, k))`` reaches q (the marking), for |k| < 1."""
    k = np.asarray(k, dtype=float)
    q = np.broadcast_to(np.asarray(q, dtype=float), k.shape)
    lo, hi = np.zeros(k.shape), np.ones(k.shape)
    for _ in range(50):  # bisection on the monotone min-jerk: exact to 1e-15
        mid = 0.5 * (lo + hi)
        below = min_jerk(mid) < q
        lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
    tau = 0.5 * (lo + hi)
    safe_k = np.where(np.abs(k) < 1e-12, 1.0, k)
    u = ((1.0 + k) - np.sqrt((1.0 + k) ** 2 - 4.0 * k * tau)) / (2.0 * safe_k)
    return np.where(np.abs(k) < 1e-12, tau, u)


@dataclass
class DriverDraw:
    """The drawn lateral behaviour of a fleet: vType attribute text and, for the
    synthetic model, the per-vehicle parameters its post-processing needs."""

    attributes: list[str]  # per vehicle, inserted in its vType
    params: dict[str, np.ndarray]


def draw_lateral(options: LateralOptions, rng: np.random.Generator, truck: np.ndarray,
                 sumo_speed_lat: np.ndarray, sumo_accel_lat: np.ndarray,
                 lane_width: float) -> DriverDraw:
    """Lateral vType attributes of every vehicle.

    ``sumo_speed_lat`` / ``sumo_accel_lat`` [m/s, m/s^2] are the demand's own draws (the
    ``sumo`` model's values); ``lane_width`` [m] is the narrowest lane-centre distance of
    the road (a lane change covers one).
    """
    n = len(truck)
    if options.model == "sumo":
        return DriverDraw([f'maxSpeedLat="{sumo_speed_lat[i]:.3f}" lcAccelLat="{sumo_accel_lat[i]:.3f}"'
                           for i in range(n)], {})
    if options.model == "sublane":
        duration = np.where(truck, _lognormal_clipped(rng, SUBLANE_DURATION_TRUCK, n),
                            _lognormal_clipped(rng, SUBLANE_DURATION_CAR, n))
        ramp = rng.uniform(*SUBLANE_RAMP_SHARE, n)
        speed_lat = lane_width / ((1.0 - ramp) * duration)
        accel_lat = speed_lat / (ramp * duration)
        sigma = np.minimum(options.wander * np.exp(rng.normal(0.0, WANDER_SPREAD, n)), SIGMA_MAX)
        attrs = [f'maxSpeedLat="{speed_lat[i]:.3f}" lcAccelLat="{accel_lat[i]:.3f}" lcSigma="{sigma[i]:.3f}"'
                 for i in range(n)]
        return DriverDraw(attrs, {"duration": duration, "speed_lat": speed_lat, "accel_lat": accel_lat,
                                  "sigma": sigma})
    # synthetic: SUMO's continuous change must enclose ours whatever the asymmetry drawn later
    duration = np.where(truck, _lognormal_clipped(rng, SYN_DURATION_TRUCK, n),
                        _lognormal_clipped(rng, SYN_DURATION_CAR, n))
    u_extreme = float(crossing_share(np.array([SYN_ASYMMETRY]))[0])
    window = 2.0 * max(u_extreme, 1.0 - u_extreme) * SYN_SUMO_WINDOW_MARGIN
    speed_lat = lane_width / (window * duration)
    wander = options.wander * np.exp(rng.normal(0.0, WANDER_SPREAD, n))
    wander_time = rng.uniform(*SYN_WANDER_TIME, n)
    attrs = [f'maxSpeedLat="{speed_lat[i]:.3f}" lcAccelLat="{sumo_accel_lat[i]:.3f}"' for i in range(n)]
    return DriverDraw(attrs, {"duration": duration, "speed_lat": np.round(speed_lat, 3),
                              "wander": wander, "wander_time": wander_time})


def sumo_lateral_args(model: str, lateral_resolution: float) -> list[str]:
    """SUMO options of a lateral model: the sublane model, or LC2013 with continuous changes."""
    if model in SYNTHETIC_MODELS:
        return ["--lanechange.duration", f"{LANECHANGE_DURATION}"]
    return ["--lateral-resolution", f"{lateral_resolution}"]


class AbandonController:
    """Abandoned manoeuvres in SUMO's sublane model, for any running simulation.

    Each step the number of drivers to send is drawn at once (binomial over the vehicles
    on the road, p = rate x step / 3600 s); only those few are read and commanded, so
    the cost per step does not grow with the traffic. A sent driver must be in lane
    keeping (nearly still laterally, near its lane centre, not slow) and have a lane on
    the chosen side; ``vehicle.changeSublane`` moves it towards that marking until its
    centre is ``reach`` x half a lane width off the lane centre, and SUMO's lane
    alignment brings it back (the centre never reaches the marking: no lane change).
    """

    def __init__(self, rate_per_h: float, rng: np.random.Generator, step_length: float):
        self.p = float(rate_per_h) * step_length / 3600.0
        self.rng = rng
        self.sent = 0  # manoeuvres commanded
        self.steps = 0  # calls of step()
        self.commands: list[tuple[int, str, float]] = []  # (step, vehicle, target offset [m])

    def step(self, conn) -> int:
        """Send this step's drivers (``conn``: libsumo or traci); returns how many."""
        self.steps += 1
        if self.p <= 0.0:
            return 0
        count = conn.vehicle.getIDCount()
        k = int(self.rng.binomial(count, self.p)) if count else 0
        if k == 0:
            return 0
        ids = conn.vehicle.getIDList()  # only on the rare steps that send someone
        chosen = self.rng.choice(count, size=k, replace=False)
        side_draw = self.rng.random(k)
        reach = self.rng.uniform(*ABANDON_REACH, k)
        sent = 0
        for j in range(k):  # k is 0 or 1 almost always
            vid = ids[int(chosen[j])]
            v = conn.vehicle
            if (v.getSpeed(vid) < ABANDON_MIN_SPEED or abs(v.getLateralSpeed(vid)) > ABANDON_MAX_SPEED_LAT
                    or abs(v.getLateralLanePosition(vid)) > ABANDON_MAX_OFFSET):
                continue
            lane_id = v.getLaneID(vid)
            index = v.getLaneIndex(vid)
            lanes = conn.edge.getLaneNumber(v.getRoadID(vid))
            left, right = index < lanes - 1, index > 0
            if not (left or right):
                continue
            go_left = left and (not right or side_draw[j] < ABANDON_LEFT_SHARE)
            offset = reach[j] * 0.5 * conn.lane.getWidth(lane_id)
            target = offset if go_left else -offset
            v.changeSublane(vid, target - v.getLateralLanePosition(vid))
            self.commands.append((self.steps, vid, target))
            sent += 1
        self.sent += sent
        return sent
