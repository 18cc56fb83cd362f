"""A SUMO network rebuilt from a recording's lane markings.

Both carriageways are straight one-way edges (``d1`` upper, towards -x; ``d2`` lower,
towards +x) spanning lead-in, the recorded section and lead-out, with the real lane
widths and the median between them. A carriageway whose outer lane exists only on part
of the road (:mod:`highd_import.lanes`: location 6's merging lane) is a chain of edges
(``d1a``, ``d1b``, ...) split where that lane begins and ends: the lane is built only
there, it has no successor where it ends (SUMO's drivers must leave it), and where it
begins inside the road an on-ramp (``r1`` / ``r2``) feeds it. Every edge carries its
place in the carriageway as parameters (``dncimm.carriageway``, ``dncimm.s0``,
``dncimm.laneOffset``; a ramp also ``dncimm.ramp``) so that a reader of the running network can put its vehicles
into the carriageway's road frame. SUMO's y axis points up, highD's down, so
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
RAMP_LENGTH = 100.0  # [m] on-ramp feeding an outer lane that begins inside the road


def _write_xml(root: etree._Element, path: Path) -> None:
    etree.ElementTree(root).write(str(path), pretty_print=True, xml_declaration=True,
                                  encoding="UTF-8")


def lane_speed(speed_limit: float) -> float:
    return float(speed_limit) if speed_limit and speed_limit > 0 else NO_LIMIT_SPEED


def write_plain_network(road: RoadGeometry, folder: Path, name: str, speed_limit: float) -> tuple[Path, ...]:
    """Write ``name.nod.xml``, ``name.edg.xml`` (and ``name.con.xml`` where a carriageway
    is a chain of edges); return their paths."""
    nodes = etree.Element("nodes")
    edges = etree.Element("edges")
    connections = etree.Element("connections")
    speed = f"{lane_speed(speed_limit):.3f}"
    for cw in (road.upper, road.lower):
        y = -cw.median_y
        segs = road.segments(cw.direction)
        ids = [f"{cw.edge_id}n{k}" for k in range(len(segs) + 1)] if len(segs) > 1 else \
            [f"{cw.edge_id}start", f"{cw.edge_id}end"]
        xs = [road.x_of_s(cw.direction, segs[0].s_from)] + [road.x_of_s(cw.direction, g.s_to) for g in segs]
        for node, x in zip(ids, xs):
            etree.SubElement(nodes, "node", id=node, x=f"{float(x):.3f}", y=f"{y:.3f}", type="priority")
        for k, g in enumerate(segs):
            edge = etree.SubElement(edges, "edge", id=g.edge, attrib={"from": ids[k], "to": ids[k + 1]},
                                    numLanes=str(g.n_lanes), speed=speed, spreadType="right",
                                    priority="10")
            for j, w in enumerate(cw.widths[g.lane_offset:]):
                etree.SubElement(edge, "lane", index=str(j), width=f"{w:.3f}", speed=speed)
            for key, value in (("dncimm.carriageway", str(cw.direction)), ("dncimm.s0", f"{g.s_from:.3f}"),
                               ("dncimm.laneOffset", str(g.lane_offset))):
                etree.SubElement(edge, "param", key=key, value=value)
        for a, b in zip(segs[:-1], segs[1:]):
            for lane in range(max(a.lane_offset, b.lane_offset), a.lane_offset + a.n_lanes):
                etree.SubElement(connections, "connection", attrib={
                    "from": a.edge, "to": b.edge, "fromLane": str(lane - a.lane_offset),
                    "toLane": str(lane - b.lane_offset)})
        begins = [g for g in segs[1:] if g.lane_offset == 0]
        if begins:  # the outer lane begins inside the road: an on-ramp feeds it
            g = begins[0]
            ramp = f"r{cw.direction}"
            x1 = float(road.x_of_s(cw.direction, g.s_from))
            x0 = float(road.x_of_s(cw.direction, g.s_from - RAMP_LENGTH))
            y_left = -(cw.markings[1] if cw.direction == 1 else cw.markings[-2])  # its left border
            etree.SubElement(nodes, "node", id=f"{ramp}start", x=f"{x0:.3f}", y=f"{y_left:.3f}",
                             type="priority")
            edge = etree.SubElement(edges, "edge", id=ramp, attrib={"from": f"{ramp}start",
                                                                   "to": ids[segs.index(g)]},
                                    numLanes="1", speed=speed, spreadType="right", priority="10",
                                    shape=f"{x0:.3f},{y_left:.3f} {x1:.3f},{y_left:.3f}",
                                    length=f"{RAMP_LENGTH:.3f}")
            etree.SubElement(edge, "lane", index="0", width=f"{cw.widths[0]:.3f}", speed=speed)
            for key, value in (("dncimm.carriageway", str(cw.direction)),
                               ("dncimm.s0", f"{g.s_from - RAMP_LENGTH:.3f}"), ("dncimm.laneOffset", "0"),
                               ("dncimm.ramp", "1")):
                etree.SubElement(edge, "param", key=key, value=value)
            etree.SubElement(connections, "connection", attrib={"from": ramp, "to": g.edge,
                                                                "fromLane": "0", "toLane": "0"})
    nod, edg = folder / f"{name}.nod.xml", folder / f"{name}.edg.xml"
    _write_xml(nodes, nod)
    _write_xml(edges, edg)
    if len(connections) == 0:
        return nod, edg
    con = folder / f"{name}.con.xml"
    _write_xml(connections, con)
    return nod, edg, con


def build_network(road: RoadGeometry, folder: Path, name: str, speed_limit: float) -> Path:
    """Write the plain XML and run netconvert; return the ``.net.xml`` path."""
    nod, edg, *con = write_plain_network(road, folder, name, speed_limit)
    net = folder / f"{name}.net.xml"
    cmd = [sumo_binary("netconvert"), "--node-files", str(nod), "--edge-files", str(edg),
           "--output-file", str(net), "--offset.disable-normalization", "true",
           "--no-turnarounds", "true", "--precision", "4"]
    if con:  # a chain of edges: they meet end to end, no junction area may shorten them
        cmd += ["--connection-files", str(con[0]), "--default.junctions.radius", "0",
                "--junctions.corner-detail", "0"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0 or not net.exists():
        raise RuntimeError(f"netconvert failed for {edg}:\n{proc.stderr.strip()}")
    if "Warning" in proc.stderr:
        raise RuntimeError(f"netconvert warned for {edg}:\n{proc.stderr.strip()}")
    return net
