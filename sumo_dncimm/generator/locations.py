"""The six highD locations as generator layouts, and the envelope they must cover.

``ENVELOPE`` is what real highD contains per location (from the 60 released meta
files, ``shared/spec/highd-envelope.md``): lanes, lane widths, medians, speed limits,
tracks per recording, truck shares, laneId changes per track and mean speeds. Each
:class:`Location` adds what the generator needs to reproduce it: the reference speed
of the drivers' desired speeds, the range of demand, and how often a recording of the
location is congested.

Two uses:

* :func:`nominal_layout` is the shipped network ``networks/location<N>`` (every range
  at its middle, 0.25 m sublanes where that divides the widths);
* :func:`draw_layout` draws one recording's cross-section within the envelope: a
  sublane width ``R`` from ``RESOLUTIONS`` and every lane width an integer multiple of
  it (SUMO's sublane model wants ``R`` to divide the lane width; with ``R`` drawn per
  recording the widths still cover the whole range, e.g. 3.60 = 15 x 0.24,
  4.41 = 21 x 0.21), the median, the speed limit and the position of the road.

Demand per location is vehicles per hour per carriageway, chosen so that a recording
of highD's mean length (1,002 s) holds a highD-like number of tracks:
``tracks = 2 x demand x duration`` (both carriageways).
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .networks import Bottleneck, LayoutSpec, MergeLane

HIGHD_DURATION = (389.0, 1251.0)  # [s] shortest and longest highD recording
HIGHD_MEAN_DURATION = 1002.0  # [s] 16.7 h over 60 recordings
NO_LIMIT = -1.0  # highD's speedLimit where there is none
RESOLUTIONS = tuple(round(0.20 + 0.01 * k, 2) for k in range(11))  # [m] sublane widths drawn from
LANE_JITTER = 0.08  # [m] sd of a lane's width around its carriageway's drawn width
UPPER_TOP = (8.0, 14.0)  # [m] image y of the upper carriageway's outer marking
FREE_FLOW_MAX = 1200.0  # [veh/h/lane] highest demand of a free-flowing recording


@dataclass(frozen=True)
class Location:
    """One highD location: the envelope (``shared/spec/highd-envelope.md``) and the
    generator's settings for it. Ranges are (low, high)."""

    id: int
    recordings: str  # highD recordings of this location
    lanes: tuple[int, int]  # upper, lower (location 6: the upper count includes the merging lane)
    speed_limits: tuple[float, ...]  # [m/s] highD speedLimit values, drawn uniformly; -1 = none
    lane_width: tuple[float, float]  # [m]
    median: tuple[float, float]  # [m]
    tracks: tuple[int, int]  # tracks per recording
    trucks: tuple[float, float]  # [-] share of trucks
    lane_changes_per_track: tuple[float, float]
    mean_speed: tuple[float, float]  # [m/s] per recording
    slowest: float  # [m/s] slowest vehicle seen at the location
    # generator settings
    lane_speed: float  # [m/s] SUMO lane speed = reference of the cars' desired speeds (tuned so that
    # the mean speed lands in the location's range; SUMO's cars drive ~12 % below their desired speed here)
    congested_share: float  # [-] share of its recordings with jams (vehicles near standstill)
    merging_lane: bool = False  # the upper outer lane is a merging lane ending in the section
    merge_lane_width: tuple[float, float] | None = None  # [m] (narrower than the others)
    ramp_share: float = 0.0  # [-] of the upper carriageway's demand entering from the ramp

    @property
    def name(self) -> str:
        return f"location{self.id}"

    @property
    def demand(self) -> tuple[float, float]:
        """[veh/h per carriageway] that gives the location's tracks per recording in a
        recording of highD's mean length, at most ``FREE_FLOW_MAX`` per lane (location 1's
        2,949 tracks would need 5,300 veh/h on three lanes in 1,002 s: its longest
        recordings are longer, and SUMO's drivers are near capacity there)."""
        cap = FREE_FLOW_MAX * self.lanes[1]
        return tuple(min(round(t / (2 * HIGHD_MEAN_DURATION) * 3600.0, -1), cap) for t in self.tracks)

    def congested_demand(self, rng: np.random.Generator) -> float:
        """[veh/h per carriageway] of a congested recording, drawn: above what the
        bottleneck's remaining lanes carry, so the queue reaches back through the section."""
        return float(round(rng.uniform(*CONGESTED_DEMAND_PER_LANE) * self.lanes[1], -1))


# Vehicles per hour and lane of a congested recording: the bottleneck (one lane less,
# 90 km/h) carries less, and the queue grows back through the section within a minute.
CONGESTED_DEMAND_PER_LANE = (1000.0, 1300.0)  # [veh/h/lane]

LOCATIONS = {loc.id: loc for loc in (
    Location(1, "11-14, 25-57", (3, 3), (33.33,), (3.60, 4.41), (5.27, 6.10), (1410, 2949), (0.08, 0.25),
             (0.051, 0.160), (17.5, 31.4), 0.0, lane_speed=35.0, congested_share=5 / 37),
    Location(2, "01-03", (2, 2), (NO_LIMIT,), (3.84, 4.08), (4.57, 4.69), (914, 1113), (0.18, 0.25),
             (0.112, 0.133), (30.7, 31.7), 17.2, lane_speed=37.0, congested_share=0.0),
    Location(3, "04-06", (3, 3), (36.11,), (3.56, 4.00), (1.91, 2.00), (1163, 1368), (0.27, 0.29),
             (0.218, 0.225), (31.1, 31.5), 20.1, lane_speed=39.0, congested_share=0.0),
    Location(4, "07-10", (3, 3), (NO_LIMIT,), (3.53, 4.06), (4.86, 5.04), (855, 1620), (0.18, 0.22),
             (0.156, 0.174), (34.0, 34.9), 17.2, lane_speed=39.0, congested_share=0.0),
    Location(5, "15-24", (2, 2), (NO_LIMIT,), (3.72, 4.21), (4.68, 4.92), (607, 1314), (0.16, 0.23),
             (0.087, 0.158), (29.1, 33.0), 16.7, lane_speed=37.0, congested_share=0.0),
    Location(6, "58-60", (4, 3), (NO_LIMIT, NO_LIMIT, 33.33), (3.12, 4.06), (4.75, 4.92), (714, 1467),
             (0.18, 0.22), (0.163, 0.192), (30.5, 31.5), 0.0, lane_speed=35.0, congested_share=1 / 3,
             merging_lane=True, merge_lane_width=(3.12, 3.50), ramp_share=0.12),
)}
LOCATION_NAMES = {loc.name: loc for loc in LOCATIONS.values()}


def _multiples(lo: float, hi: float, r: float) -> np.ndarray:
    """Lane widths in [lo, hi] that are whole multiples of the sublane width r."""
    k = np.arange(int(np.ceil(lo / r - 1e-9)), int(np.floor(hi / r + 1e-9)) + 1)
    return np.round(k * r, 2)


def _lane_ranges(loc: Location) -> list[tuple[tuple[float, float], int]]:
    """(width range, count) groups: the merging lane, then the other lanes."""
    if loc.merging_lane:
        return [(loc.merge_lane_width, 1), ((loc.merge_lane_width[1], loc.lane_width[1]), loc.lanes[0] - 1)]
    return [(loc.lane_width, loc.lanes[0])]


def _usable_resolutions(loc: Location) -> list[float]:
    ranges = [r for r, _ in _lane_ranges(loc)] + [loc.lane_width]
    return [r for r in RESOLUTIONS if all(len(_multiples(lo, hi, r)) for lo, hi in ranges)]


def _snap(target: np.ndarray, lo: float, hi: float, r: float) -> np.ndarray:
    allowed = _multiples(lo, hi, r)
    return allowed[np.abs(allowed[None, :] - target[:, None]).argmin(axis=1)]


def _carriageway_widths(loc: Location, n: int, upper: bool, r: float,
                        rng: np.random.Generator | None) -> list[float]:
    """Lane widths from the top marking down (upper: outer lane first; lower: median
    side first), each a multiple of r. Without rng: the middle of each range."""
    main = (loc.merge_lane_width[1], loc.lane_width[1]) if loc.merging_lane else loc.lane_width
    groups = _lane_ranges(loc) if upper else [(main, n)]
    out: list[float] = []
    for (lo, hi), count in groups:
        if rng is None:
            target = np.full(count, 0.5 * (lo + hi))
        else:
            base = rng.uniform(lo, hi)
            target = np.clip(base + rng.normal(0.0, LANE_JITTER, count), lo, hi)
        out += _snap(target, lo, hi, r).tolist()
    return out


def layout_of(loc: Location, lane_r: float, upper: list[float], lower: list[float], median: float,
              limit: float, top: float, name: str | None = None) -> LayoutSpec:
    merge = MergeLane() if loc.merging_lane else None
    return LayoutSpec(name or loc.name, loc.id, round(top, 2), tuple(upper), round(median, 2), tuple(lower),
                      lane_speed=loc.lane_speed, speed_limit=limit, lateral_resolution=lane_r,
                      merge=merge)


def nominal_layout(loc: Location) -> LayoutSpec:
    """The shipped network of a location: every range at its middle (0.25 m sublanes
    where a multiple of 0.25 m lies in every width range)."""
    usable = _usable_resolutions(loc)
    r = 0.25 if 0.25 in usable else usable[len(usable) // 2]
    upper = _carriageway_widths(loc, loc.lanes[0], True, r, None)
    lower = _carriageway_widths(loc, loc.lanes[1], False, r, None)
    return layout_of(loc, r, upper, lower, 0.5 * sum(loc.median), loc.speed_limits[0], 10.0)


def draw_layout(loc: Location, rng: np.random.Generator, congested: bool = False,
                name: str | None = None) -> LayoutSpec:
    """One recording's cross-section within the location's envelope (see the module
    docstring); ``congested`` adds the downstream bottleneck."""
    usable = _usable_resolutions(loc)
    r = float(usable[int(rng.integers(len(usable)))])
    upper = _carriageway_widths(loc, loc.lanes[0], True, r, rng)
    lower = _carriageway_widths(loc, loc.lanes[1], False, r, rng)
    median = float(rng.uniform(*loc.median))
    limit = float(loc.speed_limits[int(rng.integers(len(loc.speed_limits)))])
    top = float(rng.uniform(*UPPER_TOP))
    spec = layout_of(loc, r, upper, lower, median, limit, top, name)
    return replace(spec, bottleneck=Bottleneck()) if congested else spec


LOCATION_LAYOUTS = {loc.name: nominal_layout(loc) for loc in LOCATIONS.values()}


def parse_locations(text: str) -> list[int] | str:
    """``"1-6"``, ``"1,3,6"``, ``"6"`` -> location ids; ``"mixed"`` -> ``"mixed"`` (all six,
    drawn per recording in proportion to their highD recordings); ``"highd"`` -> ``"highd"``
    (recording k at the location of highD's recording k)."""
    if text in ("mixed", "highd"):
        return text
    out: list[int] = []
    for part in str(text).split(","):
        part = part.strip()
        lo, _, hi = part.partition("-")
        try:
            a, b = int(lo), int(hi or lo)
        except ValueError:
            raise ValueError(f"locations must be ids 1-6, ranges like 1-6 or 'mixed', got {text!r}") from None
        if not (1 <= a <= b <= 6):
            raise ValueError(f"locations must be ids 1-6, ranges like 1-6 or 'mixed', got {text!r}")
        out += [k for k in range(a, b + 1) if k not in out]
    return out


HIGHD_RECORDINGS = {1: 37, 2: 3, 3: 3, 4: 4, 5: 10, 6: 3}  # recordings per location in highD


def highd_location_of() -> dict[int, int]:
    """highD's recording number -> its location (from each location's ``recordings``)."""
    out = {}
    for loc in LOCATIONS.values():
        for part in loc.recordings.split(","):
            lo, _, hi = part.strip().partition("-")
            out.update({k: loc.id for k in range(int(lo), int(hi or lo) + 1)})
    return dict(sorted(out.items()))


def locations_for(recordings: int, locations: list[int] | str, seed: int) -> list[int]:
    """Location per recording: cycling through the given ids (from one drawn from the
    seed), for ``mixed`` drawn in proportion to highD's recordings per location, for
    ``highd`` recording k at highD recording k's location (at most highD's 60)."""
    if locations == "highd":
        where = highd_location_of()
        if recordings > len(where):
            raise ValueError(f"--locations highd gives recording k highD recording k's location: at most "
                             f"{len(where)} recordings, got {recordings}")
        return [where[k] for k in range(1, recordings + 1)]
    rng = np.random.default_rng(np.random.SeedSequence([seed, 10**9 + 6]))
    if locations == "mixed":
        ids = np.array(sorted(HIGHD_RECORDINGS))
        p = np.array([HIGHD_RECORDINGS[k] for k in ids], float)
        return [int(k) for k in rng.choice(ids, size=recordings, p=p / p.sum())]
    first = int(rng.integers(len(locations)))
    return [locations[(first + i) % len(locations)] for i in range(recordings)]
