"""SUMO routes and configuration for replaying a recording exactly.

One vType per track (its own length, width and class) and one vehicle per track,
named by its highD id, departing at its first frame at its first recorded position
and speed. ``insertionChecks="none"`` lets it enter where it really was even when real
gaps are shorter than SUMO's safety gaps; the replay then places it frame by frame.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from lxml import etree

from .roadframe import RoadGeometry
from .sumo_network import lane_speed

STEP_LENGTH = 0.04  # [s] one highD frame
SPEED_MARGIN = 1.1  # [-] headroom of a vType's maxSpeed over the track's top speed

# Options an exact replay needs (see shared/spec/sumo-notes.md): real trajectories
# overlap SUMO's safety gaps, so collisions are not acted on and nobody teleports.
REPLAY_OPTIONS = {
    "step-length": f"{STEP_LENGTH}",
    "collision.action": "none",
    "time-to-teleport": "-1",
    "max-depart-delay": "0",
}


def vtype_id(track_id: int) -> str:
    return f"track{int(track_id)}"


def write_routes(table: pd.DataFrame, tracks_meta: pd.DataFrame, road: RoadGeometry,
                 speed_limit: float, frame_rate: int, path: Path) -> Path:
    """Write the route file of a recording from its road table (sorted by id, frame)."""
    first = table.groupby("id", sort=False).head(1).copy()
    first["initialFrame"] = first["frame"]
    first = first.sort_values(["frame", "id"], kind="stable")
    meta = tracks_meta.loc[first["id"].to_numpy()]
    speed = lane_speed(speed_limit)

    root = etree.Element("routes")
    for tid, cls, length, width, vmax in zip(first["id"], meta["class"], first["length"],
                                             first["width"], meta["maxXVelocity"]):
        top = max(float(vmax) * SPEED_MARGIN, 1.0)
        etree.SubElement(root, "vType", id=vtype_id(tid),
                         vClass="truck" if cls == "Truck" else "passenger",
                         guiShape="truck" if cls == "Truck" else "passenger",
                         length=f"{float(length):.3f}", width=f"{float(width):.3f}",
                         minGap="0", maxSpeed=f"{max(top, 10.0):.3f}",
                         speedFactor=f"{max(1.0, top / speed):.4f}", speedDev="0")
    # One route per carriageway and edge it may start on (a carriageway split where its
    # outer lane begins or ends is a chain of edges: a track starts on the edge of its
    # first front-bumper position).
    segs = {cw.direction: road.segments(cw.direction) for cw in (road.upper, road.lower)}
    for d, chain in segs.items():
        for k, g in enumerate(chain):
            etree.SubElement(root, "route", id=f"r{g.edge}", edges=" ".join(c.edge for c in chain[k:]))
    centres = {cw.direction: cw.centres for cw in (road.upper, road.lower)}
    for row in first.itertuples(index=False):
        lane = int(row.lane)
        pos_lat = row.d - centres[int(row.direction)][lane]
        front = row.s + 0.5 * row.length
        chain = segs[int(row.direction)]
        g = chain[max(int(np.searchsorted([c.s_from for c in chain], front, side="right")) - 1, 0)]
        etree.SubElement(root, "vehicle", id=str(int(row.id)), type=vtype_id(row.id),
                         route=f"r{g.edge}",
                         depart=f"{(row.frame - 1) / frame_rate:.2f}",
                         departLane=str(max(lane - g.lane_offset, 0)), departPos=f"{front - g.s_from:.3f}",
                         departPosLat=f"{round(pos_lat, 3) + 0.0:.3f}",
                         departSpeed=f"{max(float(row.v_s), 0.0):.3f}",
                         insertionChecks="none")
    etree.ElementTree(root).write(str(path), pretty_print=True, xml_declaration=True,
                                  encoding="UTF-8")
    return path


def write_sumocfg(path: Path, net_file: str, route_file: str, end_time: float) -> Path:
    """A configuration that `sumo -c` and the replay both run."""
    root = etree.Element("configuration")
    inp = etree.SubElement(root, "input")
    etree.SubElement(inp, "net-file", value=net_file)
    etree.SubElement(inp, "route-files", value=route_file)
    tim = etree.SubElement(root, "time")
    etree.SubElement(tim, "begin", value="0")
    etree.SubElement(tim, "end", value=f"{end_time:.2f}")
    etree.SubElement(tim, "step-length", value=REPLAY_OPTIONS["step-length"])
    proc = etree.SubElement(root, "processing")
    for key in ("collision.action", "time-to-teleport", "max-depart-delay"):
        etree.SubElement(proc, key, value=REPLAY_OPTIONS[key])
    rep = etree.SubElement(root, "report")
    etree.SubElement(rep, "no-step-log", value="true")
    etree.ElementTree(root).write(str(path), pretty_print=True, xml_declaration=True,
                                  encoding="UTF-8")
    return path

