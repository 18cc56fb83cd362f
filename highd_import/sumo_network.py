"""A SUMO network rebuilt from a recording's lane markings.

Both carriageways are straight one-way edges (``d1`` upper, towards -x; ``d2`` lower,
towards +x) spanning lead-in, the recorded section and lead-out, with the real lane
widths and the median between them. SUMO's y axis points up, highD's down, so
y_sumo = -y_image. With ``spreadType="right"`` the edge geometry is the edge's left
border, so each edge runs along its median-side marking and its lanes fill the space
to the driver's right exactly as the markings do. Plain XML is written with lxml and
built by netconvert from the eclipse-sumo package.
"""
from __future__ import annotations

import subprocess
from pathlib import Path

from lxml import etree

from sumo_dncimm.common.sumo_home import sumo_binary

from .roadframe import RoadGeometry

NO_LIMIT_SPEED = 250 / 3.6  # [m/s] lane speed where highD gives no limit (speedLimit -1)


def _write_xml(root: etree._Element, path: Path) -> None:
    etree.ElementTree(root).write(str(path), pretty_print=True, xml_declaration=True,
                                  encoding="UTF-8")


def lane_speed(speed_limit: float) -> float:
    return float(speed_limit) if speed_limit and speed_limit > 0 else NO_LIMIT_SPEED


def write_plain_network(road: RoadGeometry, folder: Path, name: str, speed_limit: float) -> tuple[Path, Path]:
    """Write ``name.nod.xml`` and ``name.edg.xml``; return their paths."""
    nodes = etree.Element("nodes")
    edges = etree.Element("edges")
    speed = f"{lane_speed(speed_limit):.3f}"
    for cw in (road.upper, road.lower):
        y = -cw.median_y
        start_x = road.edge_start_x(cw.direction)
        end_x = start_x + (road.edge_length if cw.direction == 2 else -road.edge_length)
        a, b = f"{cw.edge_id}start", f"{cw.edge_id}end"
        etree.SubElement(nodes, "node", id=a, x=f"{start_x:.3f}", y=f"{y:.3f}", type="priority")
        etree.SubElement(nodes, "node", id=b, x=f"{end_x:.3f}", y=f"{y:.3f}", type="priority")
        edge = etree.SubElement(edges, "edge", id=cw.edge_id, attrib={"from": a, "to": b},
                                numLanes=str(cw.n_lanes), speed=speed, spreadType="right",
                                priority="10")
        for k, w in enumerate(cw.widths):
            etree.SubElement(edge, "lane", index=str(k), width=f"{w:.3f}", speed=speed)
    nod, edg = folder / f"{name}.nod.xml", folder / f"{name}.edg.xml"
    _write_xml(nodes, nod)
    _write_xml(edges, edg)
    return nod, edg


def build_network(road: RoadGeometry, folder: Path, name: str, speed_limit: float) -> Path:
    """Write the plain XML and run netconvert; return the ``.net.xml`` path."""
    nod, edg = write_plain_network(road, folder, name, speed_limit)
    net = folder / f"{name}.net.xml"
    cmd = [sumo_binary("netconvert"), "--node-files", str(nod), "--edge-files", str(edg),
           "--output-file", str(net), "--offset.disable-normalization", "true",
           "--no-turnarounds", "true", "--precision", "4"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0 or not net.exists():
        raise RuntimeError(f"netconvert failed for {edg}:\n{proc.stderr.strip()}")
    if "Warning" in proc.stderr:
        raise RuntimeError(f"netconvert warned for {edg}:\n{proc.stderr.strip()}")
    return net
