"""The straight highways the generated recordings come from (``networks/highway*``).

Each layout is written as plain XML (``.nod.xml``, ``.edg.xml``), built into a
``.net.xml`` by SUMO's netconvert, and described by a ``layout.json`` with the
image-frame geometry, so that other code can read it without parsing SUMO XML.

Conventions (shared with the importer, which builds its networks the same way):

* Image frame as highD: x to the right, y downwards, metres. The recorded section
  is image x in [SECTION_X_MIN, SECTION_X_MAX]. SUMO coordinates: x = x_img,
  y = -y_img (``--offset.disable-normalization`` keeps them).
* One edge per carriageway over lead-in + section + lead-out: ``d1`` (upper,
  highD drivingDirection 1, towards -x) and ``d2`` (lower, direction 2, towards +x),
  each between its own two nodes.
* ``spreadType="right"`` with the edge geometry on the median-side marking, so the
  lanes spread outwards; lane index 0 is the outer (rightmost) lane.

Rebuild the shipped files with ``python -m sumo_dncimm.generator.networks``.
"""
from __future__ import annotations

import json
import subprocess
from dataclasses import dataclass, replace
from pathlib import Path

from ..common.sumo_home import sumo_binary

REPO_ROOT = Path(__file__).resolve().parents[2]
NETWORKS_DIR = REPO_ROOT / "networks"

SECTION_X_MIN = 0.0  # [m] image x where the recorded section starts
SECTION_X_MAX = 420.0  # [m] image x where the recorded section ends (highD: ~420 m)
LEAD_IN = 1600.0  # [m] road before the section: traffic sorts itself out there
LEAD_OUT = 300.0  # [m] road after the section: no end-of-route effects inside it
LATERAL_RESOLUTION = 0.25  # [m] sublane width; divides every lane width below
NETCONVERT_TIMEOUT = 120.0  # [s]
NET_PRECISION = 4  # [digits] of coordinates in the .net.xml


@dataclass(frozen=True)
class MergeLane:
    """The upper carriageway's outer lane exists only between two image x: an on-ramp
    joins at ``x_start`` and the lane ends at ``x_end`` (traffic runs towards -x, so
    ``x_start > x_end``); vehicles on it must change left before it ends. highD
    location 6 has such a lane from about x 414 to 180 m."""

    x_start: float = 414.0  # [m] image x where the ramp joins and the lane begins
    x_end: float = 180.0  # [m] image x where the lane ends
    ramp_length: float = 400.0  # [m] on-ramp before x_start, parallel to the carriageway
    ramp_speed: float = 27.78  # [m/s] lane speed of the ramp (100 km/h)


@dataclass(frozen=True)
class Bottleneck:
    """Both carriageways lose their outer lane ``distance`` downstream of the section
    and run at ``speed`` from there on (roadworks): a demand above what the remaining
    lanes carry queues back through the section, with stop-and-go. (Measured on
    location 1 at 1,150 veh/h/lane, 3 min: 60 km/h gave a mean speed of 11-13 m/s,
    90 km/h 15 m/s; a speed limit of 43 km/h alone, no lane drop, gave homogeneous
    congestion at 12 m/s without a single vehicle below 5 m/s.)

    The drop is a zipper merge (SUMO's ``zipper`` junction: the ending lane continues
    into its neighbour, its vehicles take turns): drivers need not leave the outer
    lane before it ends, so the queue holds all lanes, as upstream of real roadworks
    (with a plain lane end, a vehicle stopped at the end waited there for good and the
    queue locked up)."""

    distance: float = 150.0  # [m] from the section's downstream end to the lane drop
    speed: float = 25.0  # [m/s] lane speed after the drop (90 km/h)
    slow_before: float = 100.0  # [m] the speed limit starts this far before the drop
    lane_drop: bool = True  # the outer lane ends (else only the speed limit)


@dataclass(frozen=True)
class LayoutSpec:
    """Cross-section of one layout, in image metres (markings increase downwards)."""

    name: str
    location_id: int  # written as locationId into recordingMeta
    upper_top: float  # [m] image y of the outer marking of the upper carriageway
    upper_lane_widths: tuple[float, ...]  # [m] from the top marking down to the median
    median: float  # [m] between the two carriageways' inner markings
    lower_lane_widths: tuple[float, ...]  # [m] from the median down to the bottom marking
    lane_speed: float  # [m/s] SUMO lane speed (reference speed of speedFactor)
    speed_limit: float  # [m/s] highD's speedLimit column; -1 = no limit
    lateral_resolution: float = LATERAL_RESOLUTION  # [m] must divide every lane width
    merge: MergeLane | None = None  # upper outer lane only between two x (location 6)
    bottleneck: Bottleneck | None = None  # lane drop downstream of the section

    def upper_markings(self) -> list[float]:
        ys = [self.upper_top]
        for w in self.upper_lane_widths:
            ys.append(ys[-1] + w)
        return [round(y, 2) for y in ys]

    def lower_markings(self) -> list[float]:
        ys = [self.upper_markings()[-1] + self.median]
        for w in self.lower_lane_widths:
            ys.append(ys[-1] + w)
        return [round(y, 2) for y in ys]

    def widths_outer_first(self, direction: int) -> list[float]:
        """Lane widths of a carriageway by lane from the right (0 = outer lane)."""
        return list(self.upper_lane_widths) if direction == 1 else list(reversed(self.lower_lane_widths))

    @property
    def lead_out(self) -> float:
        """[m] road after the section (longer behind a bottleneck: room for the merge)."""
        return LEAD_OUT + (self.bottleneck.distance if self.bottleneck else 0.0)

    def chain_x(self, direction: int) -> tuple[float, float]:
        """Image x where the carriageway's first edge starts and its last edge ends."""
        if direction == 1:
            return SECTION_X_MAX + LEAD_IN, SECTION_X_MIN - self.lead_out
        return SECTION_X_MIN - LEAD_IN, SECTION_X_MAX + self.lead_out


# Realistic German cross-sections: 3.75 m lanes (RQ 36) and 4.0 m lanes on the
# older 2-lane road; highD's speedLimit is -1 on most of its roads.
LAYOUTS = {
    "highway3x3": LayoutSpec("highway3x3", 1, 10.0, (3.75, 3.75, 3.75), 4.0,
                             (3.75, 3.75, 3.75), lane_speed=36.11, speed_limit=-1.0),
    "highway2x2": LayoutSpec("highway2x2", 2, 12.0, (4.0, 4.0), 3.0, (4.0, 4.0),
                             lane_speed=33.33, speed_limit=33.33),
}
# highway3x3 with a downstream bottleneck: the density sweep reaches congestion on it.
LAYOUTS["highway3x3-bottleneck"] = replace(LAYOUTS["highway3x3"], name="highway3x3-bottleneck",
                                           bottleneck=Bottleneck())
LANES_TO_LAYOUT = {"2": "highway2x2", "3": "highway3x3"}
EDGE_IDS = {1: "d1", 2: "d2"}  # SUMO ids must not contain '_'
RAMP_EDGE = "r1"


@dataclass(frozen=True)
class Segment:
    """One SUMO edge of a carriageway: the lanes from ``lane_offset`` outwards-in exist
    on it (its lane index k is the carriageway's lane k + lane_offset)."""

    edge: str
    direction: int
    x_from: float  # [m] image x where it starts (in the direction of travel)
    x_to: float  # [m] image x where it ends
    lane_offset: int
    n_lanes: int
    speed: float  # [m/s]

    @property
    def length(self) -> float:
        return abs(self.x_to - self.x_from)


def segments(spec: LayoutSpec, direction: int) -> list[Segment]:
    """The edges of one carriageway in the direction of travel, split where its outer
    lane begins or ends (merging lane, bottleneck) or its speed changes."""
    n = len(spec.widths_outer_first(direction))
    x0, x1 = spec.chain_x(direction)
    sign = -1.0 if direction == 1 else 1.0  # image x of travel
    # (travel distance from x0, lane offset from there on, speed from there on)
    cuts: list[tuple[float, int, float]] = [(0.0, 0, spec.lane_speed)]
    offset, speed = 0, spec.lane_speed
    if spec.merge is not None and direction == 1:
        cuts[0] = (0.0, 1, spec.lane_speed)
        cuts.append((x0 - spec.merge.x_start, 0, spec.lane_speed))
        cuts.append((x0 - spec.merge.x_end, 1, spec.lane_speed))
    if spec.bottleneck is not None:
        b = spec.bottleneck
        drop = sign * ((SECTION_X_MIN - b.distance if direction == 1 else SECTION_X_MAX + b.distance) - x0)
        last_offset = cuts[-1][1]
        cuts.append((drop - b.slow_before, last_offset, b.speed))
        if b.lane_drop:
            cuts.append((drop, last_offset + 1, b.speed))
    cuts.sort(key=lambda c: c[0])
    total = abs(x1 - x0)
    out: list[Segment] = []
    for k, (start, offset, speed) in enumerate(cuts):
        end = cuts[k + 1][0] if k + 1 < len(cuts) else total
        out.append(Segment("", direction, x0 + sign * start, x0 + sign * end, offset, n - offset, speed))
    if len(out) == 1:
        return [Segment(EDGE_IDS[direction], *[getattr(out[0], f) for f in
                                                ("direction", "x_from", "x_to", "lane_offset",
                                                 "n_lanes", "speed")])]
    letters = "abcdefghij"
    return [Segment(f"{EDGE_IDS[direction]}{letters[i]}", s.direction, s.x_from, s.x_to,
                    s.lane_offset, s.n_lanes, s.speed) for i, s in enumerate(out)]


def _node_id(direction: int, k: int) -> str:
    return f"{'u' if direction == 1 else 'l'}{k}"


def _median_y(spec: LayoutSpec, direction: int) -> float:
    """SUMO y of the carriageway's median-side marking: the edges' geometry."""
    return -spec.upper_markings()[-1] if direction == 1 else -spec.lower_markings()[0]


def _nodes_xml(spec: LayoutSpec) -> str:
    lines = []
    for direction in (1, 2):
        segs = segments(spec, direction)
        y = _median_y(spec, direction)
        xs = [segs[0].x_from] + [s.x_to for s in segs]
        zipper = {k + 1 for k, (a, b) in enumerate(zip(segs[:-1], segs[1:])) if _is_drop(spec, a, b)}
        lines += [f'    <node id="{_node_id(direction, k)}" x="{x:.2f}" y="{y:.2f}" '
                  f'type="{"zipper" if k in zipper else "priority"}"/>\n'
                  for k, x in enumerate(xs)]
    if spec.merge is not None:
        x = spec.merge.x_start + spec.merge.ramp_length
        lines.append(f'    <node id="{RAMP_EDGE}s" x="{x:.2f}" y="{_ramp_y(spec):.2f}" type="priority"/>\n')
    return (
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        '<nodes xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" '
        'xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/nodes_file.xsd">\n'
        + "".join(lines) + '</nodes>\n'
    )


def _ramp_y(spec: LayoutSpec) -> float:
    """SUMO y of the ramp's left border: the marking between the merging lane and the next."""
    return -spec.upper_markings()[1]


def _edge_xml(edge_id: str, frm: str, to: str, widths_outer_first: list[float],
              speed: float, extra: str = "", params: dict | None = None) -> str:
    lanes = "".join(
        f'        <lane index="{i}" width="{w:.2f}" speed="{speed:.2f}"/>\n'
        for i, w in enumerate(widths_outer_first)
    ) + "".join(f'        <param key="{k}" value="{v}"/>\n' for k, v in (params or {}).items())
    return (f'    <edge id="{edge_id}" from="{frm}" to="{to}" priority="10" '
            f'numLanes="{len(widths_outer_first)}" speed="{speed:.2f}" spreadType="right"{extra}>\n'
            f'{lanes}    </edge>\n')


def _edges_xml(spec: LayoutSpec) -> str:
    # Lane index 0 is the outer lane: the top lane of the upper carriageway and
    # the bottom lane of the lower one.
    body = []
    chained = _chained(spec)
    for direction in (1, 2):
        widths = spec.widths_outer_first(direction)
        x0 = spec.chain_x(direction)[0]
        for k, s in enumerate(segments(spec, direction)):
            body.append(_edge_xml(s.edge, _node_id(direction, k), _node_id(direction, k + 1),
                                  widths[s.lane_offset:], s.speed,
                                  params=_place(direction, abs(s.x_from - x0), s.lane_offset) if chained else None))
    if spec.merge is not None:
        m = spec.merge
        x0, x1, y = m.x_start + m.ramp_length, m.x_start, _ramp_y(spec)
        merge_node = _node_id(1, [s.x_from for s in segments(spec, 1)].index(m.x_start))
        # Parallel to the carriageway, on the merging lane's band; an explicit shape and
        # length keep SUMO's lane positions equal to the distance travelled.
        body.append(_edge_xml(RAMP_EDGE, f"{RAMP_EDGE}s", merge_node, [spec.upper_lane_widths[0]],
                              m.ramp_speed, f' shape="{x0:.2f},{y:.2f} {x1:.2f},{y:.2f}" '
                                            f'length="{m.ramp_length:.2f}"',
                              params={**_place(1, spec.chain_x(1)[0] - x0, 0), "dncimm.ramp": 1}))
    return (
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        '<edges xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" '
        'xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/edges_file.xsd">\n'
        + "".join(body) + '</edges>\n'
    )


def _is_drop(spec: LayoutSpec, a: Segment, b: Segment) -> bool:
    """Whether the outer lane of ``a`` ends into the bottleneck's zipper at ``b``."""
    return spec.bottleneck is not None and b.lane_offset > a.lane_offset and b.speed == spec.bottleneck.speed


def _chained(spec: LayoutSpec) -> bool:
    return spec.merge is not None or any(len(segments(spec, d)) > 1 for d in (1, 2))


def _place(direction: int, s0: float, lane_offset: int) -> dict:
    """Edge parameters that place an edge of a chain in its carriageway's road frame
    (read by :class:`sumo_dncimm.sources.sumo.SumoWorld`): s of its start [m] along the
    carriageway, and the carriageway lane of its lane 0 (an on-ramp is marked
    ``dncimm.ramp``: it runs beside the carriageway, it is not one of its lanes)."""
    return {"dncimm.carriageway": direction, "dncimm.s0": f"{s0:.2f}", "dncimm.laneOffset": lane_offset}


def _connections_xml(spec: LayoutSpec) -> str | None:
    """Lane-to-lane links where a carriageway changes edges: the same carriageway lane
    continues; a lane that ends has none (SUMO's drivers must leave it)."""
    lines = []
    for direction in (1, 2):
        segs = segments(spec, direction)
        for a, b in zip(segs[:-1], segs[1:]):
            for lane in range(max(a.lane_offset, b.lane_offset), a.lane_offset + a.n_lanes):
                lines.append(f'    <connection from="{a.edge}" to="{b.edge}" '
                             f'fromLane="{lane - a.lane_offset}" toLane="{lane - b.lane_offset}"/>\n')
            if _is_drop(spec, a, b):  # the ending lane zips into its neighbour
                lines.append(f'    <connection from="{a.edge}" to="{b.edge}" fromLane="0" toLane="0"/>\n')
    if spec.merge is not None:
        target = next(s for s in segments(spec, 1) if s.x_from == spec.merge.x_start)
        lines.append(f'    <connection from="{RAMP_EDGE}" to="{target.edge}" fromLane="0" toLane="0"/>\n')
    if not lines:
        return None
    return ('<?xml version="1.0" encoding="UTF-8"?>\n'
            '<connections xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" '
            'xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/connections_file.xsd">\n'
            + "".join(lines) + '</connections>\n')


def lane_extents(spec: LayoutSpec, direction: int) -> list[list[float]]:
    """Per lane from the right: image x [begin, end] in the direction of travel over
    which the lane exists (the ramp that feeds a merging lane not counted)."""
    segs = segments(spec, direction)
    out = []
    for lane in range(len(spec.widths_outer_first(direction))):
        on = [s for s in segs if s.lane_offset <= lane < s.lane_offset + s.n_lanes]
        out.append([on[0].x_from, on[-1].x_to])
    return out


def layout_dict(spec: LayoutSpec) -> dict:
    """The ``layout.json`` content of a layout: image-frame geometry and SUMO ids."""
    segs = {1: segments(spec, 1), 2: segments(spec, 2)}
    out = {
        "name": spec.name,
        "locationId": spec.location_id,
        "frame": "image: x right, y down, metres; SUMO x = x_img, y = -y_img",
        "upperLaneMarkings": spec.upper_markings(),
        "lowerLaneMarkings": spec.lower_markings(),
        "sectionX": [SECTION_X_MIN, SECTION_X_MAX],
        "leadIn": LEAD_IN,
        "leadOut": spec.lead_out,
        # the route of each carriageway (its edges in the direction of travel)
        "edges": {"upper": " ".join(s.edge for s in segs[1]),
                  "lower": " ".join(s.edge for s in segs[2])},
        "drivingDirection": {"d1": 1, "d2": 2},
        "laneWidths": {  # [m] by lane from the right, 0 = outer (rightmost) lane
            "d1": spec.widths_outer_first(1),
            "d2": spec.widths_outer_first(2),
        },
        "median": spec.median,
        "speedLimit": spec.speed_limit,
        "laneSpeed": spec.lane_speed,
        "lateralResolution": spec.lateral_resolution,
        "netFile": f"{spec.name}.net.xml",
    }
    if len(segs[1]) > 1 or len(segs[2]) > 1 or spec.merge is not None:
        seg_info = {s.edge: {"direction": s.direction, "laneOffset": s.lane_offset, "lanes": s.n_lanes,
                             "x": [s.x_from, s.x_to], "speed": s.speed}
                    for d in (1, 2) for s in segs[d]}
        if spec.merge is not None:
            m = spec.merge
            seg_info[RAMP_EDGE] = {"direction": 1, "laneOffset": 0, "lanes": 1,
                                   "x": [m.x_start + m.ramp_length, m.x_start], "speed": m.ramp_speed,
                                   "ramp": True}
            merge_edge = next(s.edge for s in segs[1] if s.x_from == m.x_start)
            out["ramps"] = {"upper": " ".join([RAMP_EDGE] + [s.edge for s in segs[1]
                                                              if (s.x_from <= m.x_start)])}
            out["mergingLane"] = {"carriageway": "d1", "lane": 0, "xStart": m.x_start, "xEnd": m.x_end,
                                  "edge": merge_edge}
        out["segments"] = seg_info
        out["laneExtents"] = {"d1": lane_extents(spec, 1), "d2": lane_extents(spec, 2)}
        if spec.bottleneck is not None:
            b = spec.bottleneck
            out["bottleneck"] = {"distance": b.distance, "speed": b.speed, "slowBefore": b.slow_before}
    return out


def build_network(spec: LayoutSpec, out_dir: Path | None = None) -> Path:
    """Write the plain XML and layout.json of ``spec`` and build its ``.net.xml``.

    Returns the folder. Raises ``RuntimeError`` with netconvert's message if it fails.
    """
    out = Path(out_dir) if out_dir is not None else NETWORKS_DIR / spec.name
    out.mkdir(parents=True, exist_ok=True)
    for w in spec.upper_lane_widths + spec.lower_lane_widths:
        k = w / spec.lateral_resolution
        if abs(k - round(k)) > 1e-6:
            raise ValueError(f"{spec.name}: lateral resolution {spec.lateral_resolution} m does not "
                             f"divide lane width {w} m")
    nod = out / f"{spec.name}.nod.xml"
    edg = out / f"{spec.name}.edg.xml"
    con = out / f"{spec.name}.con.xml"
    net = out / f"{spec.name}.net.xml"
    nod.write_text(_nodes_xml(spec))
    edg.write_text(_edges_xml(spec))
    connections = _connections_xml(spec)
    cmd = [
        sumo_binary("netconvert"),
        "--node-files", str(nod), "--edge-files", str(edg),
        "--output-file", str(net),
        "--offset.disable-normalization", "true",
        "--no-turnarounds", "true",
        "--no-internal-links", "true",
        # The default 2 decimals would round lane centres such as 11.875 and move
        # SUMO's lane borders off the markings by 5 mm.
        "--precision", str(NET_PRECISION),
        # Keeps the file byte-identical between rebuilds.
        "--output.street-names", "false", "--write-license", "false",
        "--no-warnings", "true",
    ]
    if connections is not None:
        con.write_text(connections)
        # Edges meet end to end: no junction area may shorten them.
        cmd += ["--connection-files", str(con), "--default.junctions.radius", "0",
                "--junctions.corner-detail", "0"]
    else:
        con.unlink(missing_ok=True)
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=NETCONVERT_TIMEOUT)
    if proc.returncode != 0:
        raise RuntimeError(f"netconvert failed for {spec.name}: {proc.stderr.strip()}")
    _strip_generated_header(net)
    (out / "layout.json").write_text(json.dumps(layout_dict(spec), indent=2) + "\n")
    return out


def _strip_generated_header(net: Path) -> None:
    """Drop netconvert's comment with the date and absolute paths (reproducible files)."""
    text = net.read_text()
    start = text.find("<!--")
    end = text.find("-->", start)
    if start != -1 and end != -1 and start < text.find("<net"):
        text = text[:start] + text[end + 3:].lstrip("\n")
    net.write_text(text)


def load_layout(name: str, networks_dir: Path | None = None) -> dict:
    """Read ``networks/<name>/layout.json``; ``netPath`` is added as an absolute path."""
    folder = Path(networks_dir) if networks_dir is not None else NETWORKS_DIR
    path = folder / name / "layout.json"
    layout = json.loads(path.read_text())
    layout["netPath"] = str(path.parent / layout["netFile"])
    return layout
