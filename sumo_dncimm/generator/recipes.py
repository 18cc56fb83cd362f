"""What each generated recording is made of: road, traffic state, demand, trucks, length.

A *recipe* is drawn per recording in the parent process (a pure function of the seed
and the recording's number, so the worker processes need nothing else) and handed to
the worker as JSON:

* ``layout``: a shipped network (``highway3x3``, ``location6``, ...), or
* ``location``: a highD location whose cross-section is drawn for this recording
  within the envelope (:func:`.locations.draw_layout`) and built into a network of
  its own;
* ``congested``: the road gets a downstream bottleneck (the outer lane zips into its
  neighbour 150 m after the section, 90 km/h from 100 m before that) and the demand
  exceeds what its remaining lanes carry, so a queue with stop-and-go reaches back
  through the section;
* ``demand`` [veh/h per carriageway], ``truckShare``, ``rampShare`` (location 6: the
  share of the upper carriageway entering by the on-ramp), ``minutes``.
"""
from __future__ import annotations

import contextlib
import tempfile
from dataclasses import replace
from pathlib import Path
from typing import Iterator

import numpy as np

from .demand import TRUCK_SHARE
from .locations import HIGHD_DURATION, LOCATIONS, draw_layout, locations_for
from .networks import Bottleneck, build_network, load_layout
from .shipped import shipped_layouts

TRAFFIC = ("free", "congested", "mixed")


def _rng(seed: int, index: int) -> np.random.Generator:
    # Its own stream: the demand and SUMO seeds of a recording stay what they were.
    return np.random.default_rng(np.random.SeedSequence([seed, index, 2]))


def location_recipe(loc_id: int, index: int, seed: int, traffic: str, demand: float | None,
                    minutes: float | str) -> dict:
    """Recipe of recording ``index`` at highD location ``loc_id``: drawn cross-section,
    truck share in the location's range, demand in its range (or ``demand``), congested
    by ``traffic`` (``mixed``: with the location's share of congested recordings)."""
    loc = LOCATIONS[loc_id]
    rng = _rng(seed, index)
    congested = traffic == "congested" or (traffic == "mixed" and rng.random() < loc.congested_share)
    if demand is None:
        demand = loc.congested_demand(rng) if congested else float(round(rng.uniform(*loc.demand), -1))
    return {"location": loc_id, "congested": bool(congested), "demand": float(demand),
            "truckShare": round(float(rng.uniform(*loc.trucks)), 3), "rampShare": loc.ramp_share,
            "minutes": _minutes(minutes, rng), "layoutSeed": [seed, index, 3]}


def layout_recipe(name: str, index: int, seed: int, traffic: str, demand: float,
                  minutes: float | str) -> dict:
    """Recipe of recording ``index`` on the shipped layout ``name`` (``--lanes``)."""
    rng = _rng(seed, index)
    congested = traffic == "congested" or (traffic == "mixed" and rng.random() < 0.5)
    return {"layout": name, "congested": bool(congested), "demand": float(demand),
            "truckShare": TRUCK_SHARE, "rampShare": 0.0, "minutes": _minutes(minutes, rng)}


def _minutes(minutes: float | str, rng: np.random.Generator) -> float:
    """Fixed minutes, or ``"highd"``: drawn uniformly over highD's recording lengths."""
    if minutes == "highd":
        return round(float(rng.uniform(*HIGHD_DURATION)) / 60.0, 2)
    return float(minutes)


def plan_recordings(recordings: int, seed: int, traffic: str, minutes: float | str,
                    layouts: list[str] | None = None, locations: list[int] | str | None = None,
                    demand_of=None) -> list[dict]:
    """One recipe per recording: on shipped ``layouts`` (one name per recording, with
    ``demand_of(name)``) or at highD ``locations`` (ids or ``"mixed"``; ``demand_of(None)``
    is the demand, None for the location's own)."""
    if traffic not in TRAFFIC:
        raise ValueError(f"traffic must be one of {', '.join(TRAFFIC)}, got {traffic!r}")
    if locations is not None:
        ids = locations_for(recordings, locations, seed)
        return [location_recipe(k, i + 1, seed, traffic, demand_of(None) if demand_of else None, minutes)
                for i, k in enumerate(ids)]
    return [layout_recipe(name, i + 1, seed, traffic, demand_of(name), minutes)
            for i, name in enumerate(layouts)]


def recipe_name(recipe: dict) -> str:
    """Layout name the stats report: the shipped layout or ``location<N>``."""
    name = recipe.get("layout") or f"location{recipe['location']}"
    return name + (" congested" if recipe.get("congested") else "")


@contextlib.contextmanager
def recipe_layout(recipe: dict, workdir: Path) -> Iterator[dict]:
    """The layout dict (``layout.json`` + ``netPath``) of a recipe: a shipped network as
    it is, or one built for this recording in a temporary folder under ``workdir``."""
    if "location" in recipe:
        spec = draw_layout(LOCATIONS[recipe["location"]],
                           np.random.default_rng(np.random.SeedSequence(recipe["layoutSeed"])),
                           congested=recipe.get("congested", False))
    elif recipe.get("congested"):
        spec = replace(shipped_layouts()[recipe["layout"]], bottleneck=Bottleneck())
    else:
        yield load_layout(recipe["layout"])
        return
    with tempfile.TemporaryDirectory(prefix=".sumo-run-net-", dir=workdir) as tmp:
        folder = build_network(spec, Path(tmp) / spec.name)
        yield load_layout(spec.name, folder.parent)
