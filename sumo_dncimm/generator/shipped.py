"""The shipped networks: every layout (the two fixed highways and the six highD
locations) and ``python -m sumo_dncimm.generator.shipped [LAYOUT ...]``, which rebuilds
``networks/``.

Apart from :mod:`.networks` (layout types and the builder) and :mod:`.locations` (which
builds on those types) so that neither imports the other back.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from .locations import LOCATION_LAYOUTS
from .networks import LAYOUTS, NETWORKS_DIR, LayoutSpec, build_network


def shipped_layouts() -> dict[str, LayoutSpec]:
    """Every shipped layout: the two fixed highways and the six highD locations."""
    return {**LAYOUTS, **LOCATION_LAYOUTS}


def main(argv: list[str] | None = None) -> int:
    """Rebuild the shipped networks (all layouts, or those named)."""
    shipped = shipped_layouts()
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("layouts", nargs="*", metavar="LAYOUT",
                        help=f"layouts to build (default: all of {', '.join(sorted(shipped))})")
    parser.add_argument("--out", type=Path, default=NETWORKS_DIR,
                        help="parent folder of the layout folders (default: networks/)")
    args = parser.parse_args(argv)
    unknown = [n for n in args.layouts if n not in shipped]
    if unknown:
        parser.error(f"unknown layout(s) {unknown}; expected some of {sorted(shipped)}")
    for name in args.layouts or sorted(shipped):
        folder = build_network(shipped[name], args.out / name)
        print(f"built {folder}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
