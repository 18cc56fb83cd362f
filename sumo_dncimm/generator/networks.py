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

import argparse
import json
import subprocess
from dataclasses import dataclass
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


# Realistic German cross-sections: 3.75 m lanes (RQ 36) and 4.0 m lanes on the
# older 2-lane road; highD's speedLimit is -1 on most of its roads.
LAYOUTS = {
    "highway3x3": LayoutSpec("highway3x3", 1, 10.0, (3.75, 3.75, 3.75), 4.0,
                             (3.75, 3.75, 3.75), lane_speed=36.11, speed_limit=-1.0),
    "highway2x2": LayoutSpec("highway2x2", 2, 12.0, (4.0, 4.0), 3.0, (4.0, 4.0),
                             lane_speed=33.33, speed_limit=33.33),
}
LANES_TO_LAYOUT = {"2": "highway2x2", "3": "highway3x3"}


def _nodes_xml(spec: LayoutSpec) -> str:
    up = spec.upper_markings()
    lo = spec.lower_markings()
    # Geometry on the median-side marking of each carriageway (SUMO y = -image y).
    y1 = -up[-1]
    y2 = -lo[0]
    return (
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        '<nodes xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" '
        'xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/nodes_file.xsd">\n'
        f'    <node id="u0" x="{SECTION_X_MAX + LEAD_IN:.2f}" y="{y1:.2f}" type="priority"/>\n'
        f'    <node id="u1" x="{SECTION_X_MIN - LEAD_OUT:.2f}" y="{y1:.2f}" type="priority"/>\n'
        f'    <node id="l0" x="{SECTION_X_MIN - LEAD_IN:.2f}" y="{y2:.2f}" type="priority"/>\n'
        f'    <node id="l1" x="{SECTION_X_MAX + LEAD_OUT:.2f}" y="{y2:.2f}" type="priority"/>\n'
        '</nodes>\n'
    )


def _edge_xml(edge_id: str, frm: str, to: str, widths_outer_first: list[float],
              speed: float) -> str:
    lanes = "".join(
        f'        <lane index="{i}" width="{w:.2f}" speed="{speed:.2f}"/>\n'
        for i, w in enumerate(widths_outer_first)
    )
    return (f'    <edge id="{edge_id}" from="{frm}" to="{to}" priority="10" '
            f'numLanes="{len(widths_outer_first)}" speed="{speed:.2f}" spreadType="right">\n'
            f'{lanes}    </edge>\n')


def _edges_xml(spec: LayoutSpec) -> str:
    # Lane index 0 is the outer lane: the top lane of the upper carriageway and
    # the bottom lane of the lower one.
    upper_outer_first = list(spec.upper_lane_widths)
    lower_outer_first = list(reversed(spec.lower_lane_widths))
    return (
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        '<edges xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" '
        'xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/edges_file.xsd">\n'
        + _edge_xml("d1", "u0", "u1", upper_outer_first, spec.lane_speed)
        + _edge_xml("d2", "l0", "l1", lower_outer_first, spec.lane_speed)
        + '</edges>\n'
    )


def layout_dict(spec: LayoutSpec) -> dict:
    """The ``layout.json`` content of a layout: image-frame geometry and SUMO ids."""
    return {
        "name": spec.name,
        "locationId": spec.location_id,
        "frame": "image: x right, y down, metres; SUMO x = x_img, y = -y_img",
        "upperLaneMarkings": spec.upper_markings(),
        "lowerLaneMarkings": spec.lower_markings(),
        "sectionX": [SECTION_X_MIN, SECTION_X_MAX],
        "leadIn": LEAD_IN,
        "leadOut": LEAD_OUT,
        "edges": {"upper": "d1", "lower": "d2"},
        "drivingDirection": {"d1": 1, "d2": 2},
        "laneWidths": {  # [m] by SUMO lane index, 0 = outer (rightmost) lane
            "d1": list(spec.upper_lane_widths),
            "d2": list(reversed(spec.lower_lane_widths)),
        },
        "median": spec.median,
        "speedLimit": spec.speed_limit,
        "laneSpeed": spec.lane_speed,
        "lateralResolution": LATERAL_RESOLUTION,
        "netFile": f"{spec.name}.net.xml",
    }


def build_network(spec: LayoutSpec, out_dir: Path | None = None) -> Path:
    """Write the plain XML and layout.json of ``spec`` and build its ``.net.xml``.

    Returns the folder. Raises ``RuntimeError`` with netconvert's message if it fails.
    """
    out = Path(out_dir) if out_dir is not None else NETWORKS_DIR / spec.name
    out.mkdir(parents=True, exist_ok=True)
    nod = out / f"{spec.name}.nod.xml"
    edg = out / f"{spec.name}.edg.xml"
    net = out / f"{spec.name}.net.xml"
    nod.write_text(_nodes_xml(spec))
    edg.write_text(_edges_xml(spec))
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


def main(argv: list[str] | None = None) -> int:
    """Rebuild the shipped networks (all layouts, or those named)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("layouts", nargs="*", metavar="LAYOUT",
                        help=f"layouts to build (default: all of {', '.join(sorted(LAYOUTS))})")
    parser.add_argument("--out", type=Path, default=NETWORKS_DIR,
                        help="parent folder of the layout folders (default: networks/)")
    args = parser.parse_args(argv)
    unknown = [n for n in args.layouts if n not in LAYOUTS]
    if unknown:
        parser.error(f"unknown layout(s) {unknown}; expected some of {sorted(LAYOUTS)}")
    for name in args.layouts or sorted(LAYOUTS):
        folder = build_network(LAYOUTS[name], args.out / name)
        print(f"built {folder}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
