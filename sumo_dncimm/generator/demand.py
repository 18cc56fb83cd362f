"""Traffic demand of one generated recording: every vehicle drawn with numpy.

Each vehicle gets its own vType, so that its size, desired speed and driving style
(car following and lane changing) are drawn per vehicle rather than from a few
classes. All randomness comes from the numpy generator handed in, so the route
file is a pure function of the seed.

``demand`` is vehicles per hour *per carriageway* (the upper and the lower
carriageway each receive that flow, as independent Poisson arrivals).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .drivers import DriverDraw, LateralOptions, draw_lateral, lateral_rng

TRUCK_SHARE = 0.18  # [-] share of trucks in the demand (highD: at least 70% cars)

# Sizes. highD's width column is the length, its height the width.
CAR_LENGTH = (4.6, 0.45, 3.6, 5.6)  # [m] mean, sd, min, max
CAR_WIDTH = (1.85, 0.09, 1.6, 2.1)  # [m]
SEMI_SHARE = 0.65  # [-] trucks that are tractor-semitrailers (the rest rigid trucks)
SEMI_LENGTH = (16.2, 0.7, 14.0, 18.75)  # [m]
RIGID_LENGTH = (10.5, 1.2, 8.0, 13.0)  # [m]
TRUCK_WIDTH = (2.5, 0.04, 2.4, 2.6)  # [m]

# Desired speeds: a car's is speedFactor x lane speed; a truck's is its maxSpeed
# (German trucks are limited to 80 km/h and mostly drive 85-90 km/h).
CAR_SPEED_FACTOR = (1.05, 0.13, 0.75, 1.45)  # [-] of the lane speed
TRUCK_MAX_SPEED = (24.8, 0.9, 22.5, 27.0)  # [m/s]
CAR_MAX_SPEED = 70.0  # [m/s] technical limit, never binding

# Car following (IDM: smooth accelerations, no per-step dawdling noise).
CAR_ACCEL = (1.4, 0.3, 0.8, 2.2)  # [m/s^2] IDM a
CAR_DECEL = (2.5, 0.3, 1.8, 3.2)  # [m/s^2] IDM b
CAR_TAU = (1.2, 0.25, 0.7, 1.9)  # [s] IDM desired time headway
TRUCK_ACCEL = (0.6, 0.1, 0.4, 0.9)  # [m/s^2]
TRUCK_DECEL = (2.0, 0.2, 1.5, 2.5)  # [m/s^2]
TRUCK_TAU = (1.7, 0.25, 1.2, 2.3)  # [s]
MIN_GAP = 2.5  # [m] standstill gap

# Lateral behaviour of the ``sumo`` lateral model (sublane model SL2015; the other
# lateral models draw theirs in drivers.py, from their own stream). SUMO moves laterally at up to
# maxSpeedLat, reached and left with lcAccelLat: a low lateral acceleration makes
# the lateral speed ramp up and down over seconds, close to real drivers' bell
# profile, and the per-vehicle spread widens the range of durations.
CAR_MAX_SPEED_LAT = (0.95, 0.18, 0.55, 1.4)  # [m/s]
CAR_ACCEL_LAT = (0.42, 0.1, 0.22, 0.7)  # [m/s^2]
TRUCK_MAX_SPEED_LAT = (0.7, 0.1, 0.5, 0.9)  # [m/s]
TRUCK_ACCEL_LAT = (0.3, 0.06, 0.2, 0.42)  # [m/s^2]
# Eagerness (lognormal around 1 = SUMO's default), drawn per vehicle.
CAR_SPEED_GAIN = (3.0, 0.4)  # [-] median, log-sd of lcSpeedGain
CAR_KEEP_RIGHT = (2.0, 0.4)  # [-] lcKeepRight
CAR_ASSERTIVE = (1.6, 0.2)  # [-] lcAssertive
TRUCK_SPEED_GAIN = (0.3, 0.4)  # [-] trucks rarely overtake ...
TRUCK_KEEP_RIGHT = (5.0, 0.3)  # [-] ... and go back right at once
MIN_GAP_LAT = 0.6  # [m] lateral safety gap (SUMO default)
# With SUMO's defaults (1, 0) about 4.5% of vehicle-steps on a busy 2+2 road sit
# still within 0.7 m of a marking ('stay, sublane'): a strong wish to re-centre
# and no speed gain credited to straddling bring that down to ~0.6%, mostly
# drivers waiting for a gap to open.
LC_SUBLANE = 10.0  # [-] eagerness to return to the lane centre (SUMO default 1)
LC_LANE_DISCIPLINE = 1.0  # [-] reluctance to straddle a marking for speed gain (default 0)
# Drivers entering by an on-ramp must merge before their lane ends. With the eagerness
# above, a truck that reached the end of a merging lane at standstill waited for good
# (SUMO's drivers on the next lane do not open a gap for it) and the ramp backed up:
# ramp drivers accept shorter gaps the longer they are blocked (lcImpatience, reached
# within lcTimeToImpatience) and push in more assertively (measured on location 6 at
# 2,200 veh/h: 0 of ~300 d1b vehicle-seconds below 5 m/s, against 5-58 %).
RAMP_IMPATIENCE = 1.0  # [-] lcImpatience of ramp drivers
RAMP_TIME_TO_IMPATIENCE = 5.0  # [s] lcTimeToImpatience
RAMP_ASSERTIVE = 3.0  # [-] lcAssertive
# With SUMO's strategic eagerness (1) ramp drivers all merged within the lane's first
# 130 m (x 283-347 of 414-180, 10-90 %): the imported lane then ended 120 m early.
# At 0.1 they merge along the lane (x 207-337, the last at 181; 1-2 % of its
# vehicle-seconds below 5 m/s at 1,800-2,400 veh/h), as drivers do on an acceleration lane.
RAMP_STRATEGIC = 0.1  # [-] lcStrategic of ramp drivers
CAR_FOLLOW_MODEL = "IDM"
ACTION_STEP_LENGTH = 0.2  # [s] how often drivers decide: a reaction time, and 2.5x faster than every step


@dataclass
class Fleet:
    """The drawn vehicles, index = SUMO vehicle id (``"0"``, ``"1"``, ...)."""

    depart: np.ndarray  # [s] departure times, increasing
    direction: np.ndarray  # highD drivingDirection, 1 (edge d1) or 2 (edge d2)
    truck: np.ndarray  # bool
    length: np.ndarray  # [m], 2 decimals
    width: np.ndarray  # [m], 2 decimals
    lateral: dict = field(default_factory=dict)  # per-vehicle lateral parameters (drivers.DriverDraw.params)

    def __len__(self) -> int:
        return len(self.depart)


def _normal(rng: np.random.Generator, spec: tuple[float, float, float, float], n: int) -> np.ndarray:
    mean, sd, lo, hi = spec
    return np.clip(rng.normal(mean, sd, n), lo, hi)


def _lognormal(rng: np.random.Generator, spec: tuple[float, float], n: int) -> np.ndarray:
    median, log_sd = spec
    return median * np.exp(rng.normal(0.0, log_sd, n))


def draw_fleet_and_write_routes(rng: np.random.Generator, demand: float, sim_end: float,
                                route_file: Path, truck_share: float = TRUCK_SHARE,
                                routes: dict[int, str] | None = None,
                                ramp: tuple[str, float] | None = None,
                                lateral: LateralOptions | None = None,
                                lateral_seed: list[int] | None = None, lane_width: float = 3.75) -> Fleet:
    """Draw Poisson arrivals on both carriageways up to ``sim_end`` [s] and write
    one vType and one vehicle per arrival to ``route_file``.

    ``routes``: the edges of each direction's route (default one edge, ``d1`` / ``d2``);
    ``ramp``: (edges, share): that share of direction 1's vehicles enters by the
    on-ramp route instead (the layout's merging lane).
    ``lateral``: the drivers' lateral model (default: the ``sumo`` model, SUMO's own);
    its per-vehicle values come from a stream of their own seeded by ``lateral_seed``
    (``rng`` draws exactly the same numbers whatever the model). ``lane_width`` [m]:
    the narrowest distance between lane centres of the road.
    """
    rate = demand / 3600.0  # [1/s] per carriageway
    times, dirs = [], []
    for direction in (1, 2):
        # Enough gaps for sim_end with a wide margin; cut afterwards.
        n = int(rate * sim_end * 1.3 + 50)
        t = np.cumsum(rng.exponential(1.0 / rate, n))
        t = t[t < sim_end]
        times.append(t)
        dirs.append(np.full(len(t), direction))
    depart = np.concatenate(times)
    direction = np.concatenate(dirs)
    order = np.argsort(depart, kind="stable")
    depart, direction = depart[order], direction[order]
    n = len(depart)

    truck = rng.random(n) < truck_share
    semi = rng.random(n) < SEMI_SHARE
    length = np.where(truck, np.where(semi, _normal(rng, SEMI_LENGTH, n), _normal(rng, RIGID_LENGTH, n)),
                      _normal(rng, CAR_LENGTH, n))
    width = np.where(truck, _normal(rng, TRUCK_WIDTH, n), _normal(rng, CAR_WIDTH, n))
    length, width = np.round(length, 2), np.round(width, 2)

    speed_factor = np.where(truck, 1.0, _normal(rng, CAR_SPEED_FACTOR, n))
    max_speed = np.where(truck, _normal(rng, TRUCK_MAX_SPEED, n), CAR_MAX_SPEED)
    accel = np.where(truck, _normal(rng, TRUCK_ACCEL, n), _normal(rng, CAR_ACCEL, n))
    decel = np.where(truck, _normal(rng, TRUCK_DECEL, n), _normal(rng, CAR_DECEL, n))
    tau = np.where(truck, _normal(rng, TRUCK_TAU, n), _normal(rng, CAR_TAU, n))
    speed_lat = np.where(truck, _normal(rng, TRUCK_MAX_SPEED_LAT, n), _normal(rng, CAR_MAX_SPEED_LAT, n))
    accel_lat = np.where(truck, _normal(rng, TRUCK_ACCEL_LAT, n), _normal(rng, CAR_ACCEL_LAT, n))
    speed_gain = np.where(truck, _lognormal(rng, TRUCK_SPEED_GAIN, n), _lognormal(rng, CAR_SPEED_GAIN, n))
    keep_right = np.where(truck, _lognormal(rng, TRUCK_KEEP_RIGHT, n), _lognormal(rng, CAR_KEEP_RIGHT, n))
    assertive = _lognormal(rng, CAR_ASSERTIVE, n)
    impatience = ""
    options = lateral if lateral is not None else LateralOptions("sumo")
    drawn: DriverDraw = draw_lateral(options, lateral_rng(lateral_seed or [0]), truck, speed_lat, accel_lat,
                                     lane_width)

    # Every vehicle enters on the lane with the most room, at the speed of the last
    # vehicle there: a fixed lane, or entering at the highest safe speed, is often
    # refused, and SUMO then holds back every later vehicle of that edge (a
    # backlog that drops vehicles). The lead-in sorts speeds and lanes out;
    # trucks move to the outer lane within it (their lcKeepRight is high).
    route = direction.astype(str)
    edges = {1: "d1", 2: "d2", **(routes or {})}
    lines = ['<?xml version="1.0" encoding="UTF-8"?>', "<routes>",
             f'    <route id="r1" edges="{edges[1]}"/>', f'    <route id="r2" edges="{edges[2]}"/>']
    if ramp is not None:  # drawn last: the other draws stay those of a layout without a ramp
        on_ramp = (direction == 1) & (rng.random(n) < ramp[1])
        route = np.where(on_ramp, "1ramp", route)
        assertive = np.where(on_ramp, RAMP_ASSERTIVE, assertive)
        impatience = np.where(on_ramp, f' lcImpatience="{RAMP_IMPATIENCE}" '
                                       f'lcTimeToImpatience="{RAMP_TIME_TO_IMPATIENCE}" '
                                       f'lcStrategic="{RAMP_STRATEGIC}"', "")
        lines.append(f'    <route id="r1ramp" edges="{ramp[0]}"/>')
    for i in range(n):  # writing XML is inherently per vehicle
        vclass = "truck" if truck[i] else "passenger"
        lines.append(
            f'    <vType id="t{i}" vClass="{vclass}" carFollowModel="{CAR_FOLLOW_MODEL}" actionStepLength="{ACTION_STEP_LENGTH}" '
            f'length="{length[i]:.2f}" width="{width[i]:.2f}" minGap="{MIN_GAP:.1f}" '
            f'maxSpeed="{max_speed[i]:.3f}" accel="{accel[i]:.3f}" decel="{decel[i]:.3f}" '
            f'emergencyDecel="9.0" tau="{tau[i]:.3f}" '
            f'{drawn.attributes[i]} '
            f'lcSpeedGain="{speed_gain[i]:.3f}" lcKeepRight="{keep_right[i]:.3f}" '
            f'lcAssertive="{assertive[i]:.3f}" minGapLat="{MIN_GAP_LAT:.2f}" '
            f'lcSublane="{LC_SUBLANE}" lcLaneDiscipline="{LC_LANE_DISCIPLINE}" '
            f'latAlignment="center"{impatience[i] if len(impatience) else ""}/>')
        lines.append(
            f'    <vehicle id="{i}" type="t{i}" route="r{route[i]}" depart="{depart[i]:.2f}" '
            f'departLane="free" departSpeed="last" departPosLat="center" '
            f'speedFactor="{speed_factor[i]:.4f}"/>')
    lines.append("</routes>")
    Path(route_file).write_text("\n".join(lines) + "\n")
    return Fleet(depart=depart, direction=direction, truck=truck, length=length, width=width,
                 lateral=drawn.params)
