"""The feature schema: the 186 named features with their units, in their order.

The calibration network's input g_t: 72 *instant* features (:mod:`.instant`), 111
*history* statistics over the last 1 s (:mod:`.history`) and the prediction-horizon
indicator (3, one-hot, added by the model per horizon). The bounds the features are
clipped to are named here, because the descriptions state them.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import settings
from ..snapshot import ALONGSIDE, NEIGHBOURS

FEATURE_SCHEMA_VERSION = 2
HISTORY_FRAMES = int(round(settings.HISTORY_S * settings.FRAME_RATE)) + 1  # t-25 .. t
TLC_MAX = 10.0  # [s] time to line crossing reported when not moving toward the line
THW_MAX = 10.0  # [s] time headway reported for no neighbour
GAP_MIN = -10.0  # [m] overlapping bounding boxes (real data) give small negative gaps
LATERAL_SPEED_MIN = 0.05  # [m/s] below this a vehicle is not moving toward a marking
SPEED_MIN = 1.0  # [m/s] speeds below this do not divide gaps (standstill)


@dataclass(frozen=True)
class Feature:
    name: str
    unit: str
    source: str


def _schema() -> tuple[list[Feature], list[Feature], list[Feature]]:
    target = [
        Feature("v_s", "m/s", "speed along the carriageway"),
        Feature("v_d", "m/s", "lateral speed, + to the left (Kalman filter on d)"),
        Feature("a_s", "m/s^2", "longitudinal acceleration (slope of v_s over 0.16 s)"),
        Feature("a_d", "m/s^2", "lateral acceleration (Kalman filter on d)"),
        Feature("d", "m", "lateral position from the carriageway's right edge"),
        Feature("d_offset", "m", "lateral offset from the own lane centre, + left"),
        Feature("dist_left", "m", "vehicle's left side to the lane's left marking"),
        Feature("dist_right", "m", "vehicle's right side to the lane's right marking"),
        Feature("lane_width", "m", "width of the own lane"),
        Feature("left_lane_width", "m", "width of the left neighbour lane (0: none)"),
        Feature("right_lane_width", "m", "width of the right neighbour lane (0: none)"),
        Feature("lane_end_gap", "m", f"distance along the road to where the own lane ends (<= "
                f"{settings.NEIGHBOUR_RANGE:g}, {settings.NEIGHBOUR_RANGE:g} if it does not end within that; "
                "0 once past its end)"),
        Feature("tlc_left", "s", f"time to cross the left marking at v_d (<= {TLC_MAX:g})"),
        Feature("tlc_right", "s", f"time to cross the right marking at v_d (<= {TLC_MAX:g})"),
        Feature("lane_index", "-", "own lane counted from the right (0)"),
        Feature("lane_ends", "0/1", f"the own lane ends within {settings.NEIGHBOUR_RANGE:g} m ahead (a merging lane)"),
        Feature("n_lanes", "-", "lanes of the carriageway"),
        Feature("has_left_lane", "0/1", "a lane exists to the left"),
        Feature("has_right_lane", "0/1", "a lane exists to the right"),
        Feature("length", "m", "vehicle length"),
        Feature("width", "m", "vehicle width"),
        Feature("truck", "0/1", "vehicle class is truck"),
    ]
    nb = []
    for slot in NEIGHBOURS:
        lead = slot.endswith("receding")
        nb += [
            Feature(f"{slot}.exists", "0/1", f"a {slot} vehicle exists"),
            Feature(f"{slot}.gap", "m", f"net bumper gap (<= {settings.NEIGHBOUR_RANGE:g}, "
                    f"{settings.NEIGHBOUR_RANGE:g} if none)"),
            Feature(f"{slot}.dv", "m/s", "its speed minus the ego's (0 if none)"),
            Feature(f"{slot}.dd", "m", "its d minus the ego's (0 if none)"),
            Feature(f"{slot}.dv_d", "m/s", "its lateral speed minus the ego's (0 if none)"),
            Feature(f"{slot}.thw", "s", ("gap / ego speed" if lead else "gap / its speed") +
                    f" (<= {THW_MAX:g})"),
            Feature(f"{slot}.ttc", "s", f"gap / closing speed (<= {settings.TTC_MAX:g}, "
                    f"{settings.TTC_MAX:g} if not closing)"),
        ]
    for slot in ALONGSIDE:
        nb += [
            Feature(f"{slot}.exists", "0/1", f"a vehicle overlaps the ego in the {slot[:-9]} lane"),
            Feature(f"{slot}.dv", "m/s", "its speed minus the ego's (0 if none)"),
            Feature(f"{slot}.dd", "m", "its d minus the ego's (0 if none)"),
            Feature(f"{slot}.dv_d", "m/s", "its lateral speed minus the ego's (0 if none)"),
        ]
    by_name = {f.name: f for f in target + nb}
    channels = [by_name[n] for n in ("v_s", "v_d", "a_s", "a_d", "d", "d_offset", "dist_left",
                                     "dist_right", "lane_end_gap")]
    for slot in NEIGHBOURS:
        channels += [by_name[f"{slot}.{k}"] for k in ("exists", "gap", "dv", "ttc")]
    for slot in ALONGSIDE:
        channels += [by_name[f"{slot}.{k}"] for k in ("exists", "dv")]
    return target, nb, channels


_TARGET, _NEIGHBOUR, _CHANNELS = _schema()
INSTANT = _TARGET + _NEIGHBOUR


def _stat_unit(stat: str, unit: str) -> str:
    if stat != "slope":
        return unit
    return "1/s" if unit in ("-", "0/1") else f"{unit}/s"


HISTORY = [Feature(f"hist.{stat}.{c.name}", _stat_unit(stat, c.unit),
                   f"{stat} over the last {settings.HISTORY_S:g} s of {c.name}")
           for stat in ("mean", "std", "slope") for c in _CHANNELS]
HORIZON = [Feature(f"horizon_{h}s", "0/1", f"prediction horizon is {h} s")
           for h in settings.HORIZONS_S]
FEATURES: list[Feature] = INSTANT + HISTORY + HORIZON
N_FEATURES = len(FEATURES)
N_BASE = N_FEATURES - len(HORIZON)  # everything but the horizon indicator
CHANNEL_INDEX = [INSTANT.index(c) for c in _CHANNELS]
assert N_FEATURES == 186, N_FEATURES



def feature_table_markdown() -> str:
    """The README's table of all features."""
    lines = ["| # | name | unit | source |", "|---|---|---|---|"]
    lines += [f"| {i} | `{f.name}` | {f.unit} | {f.source} |" for i, f in enumerate(FEATURES)]
    return "\n".join(lines)


def horizon_onehot(horizon_index: np.ndarray) -> np.ndarray:
    """[N, 3] one-hot of the horizon index (0 -> 1 s, 1 -> 2 s, 2 -> 3 s)."""
    return np.eye(len(settings.HORIZONS_S), dtype=np.float32)[np.asarray(horizon_index)]
