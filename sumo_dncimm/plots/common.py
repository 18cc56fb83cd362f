"""What every figure shares: a headless canvas, the colours, and how a figure is saved.

Figures are drawn on :class:`matplotlib.figure.Figure` objects directly (no pyplot), so
they never need a display, never touch a global backend and can be drawn from any
thread. Each figure is written as PNG and SVG with a JSON sidecar holding its caption
and how its case was chosen, so reports (and people) can say what they show.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import matplotlib

matplotlib.use("Agg", force=False)  # headless even if pyplot is imported later by someone
from matplotlib.figure import Figure  # noqa: E402

from .. import settings  # noqa: E402
from ..common.files import atomic_write, write_json  # noqa: E402

MODE_COLOURS = {"LK": "#4d4d4d", "LCL": "#1f77b4", "LCR": "#ff7f0e"}  # as the hook colours vehicles
VARIANT_COLOURS = {"full": "#000000", "likelihood-only": "#2ca02c", "transition-only": "#9467bd",
                   "no-neural": "#8c8c8c"}
VARIANT_STYLES = {"full": "-", "likelihood-only": "--", "transition-only": "-.", "no-neural": ":"}
DPI = 130
SVG_SALT = "sumo-dncimm"  # fixed ids inside SVGs: the same figure gives the same file


@dataclass
class FigureFile:
    """A written figure: ``png`` and ``svg`` paths, its caption and how its case was chosen."""

    kind: str
    name: str
    png: Path
    svg: Path
    caption: str
    selection: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"kind": self.kind, "name": self.name, "png": self.png.name, "svg": self.svg.name,
                "caption": self.caption, "selection": self.selection}


def new_figure(width: float, height: float) -> Figure:
    """A figure in inches with constrained layout (labels never overlap the axes)."""
    return Figure(figsize=(width, height), layout="constrained")


def save(fig: Figure, out: Path, name: str, kind: str, caption: str, selection: dict | None = None
         ) -> FigureFile:
    """Write ``out/name.png``, ``.svg`` and ``.json`` (caption, selection) atomically."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    result = FigureFile(kind, name, out / f"{name}.png", out / f"{name}.svg", caption, selection or {})
    with matplotlib.rc_context({"svg.hashsalt": SVG_SALT}):
        for path, meta in ((result.png, {"Software": None}), (result.svg, {"Date": None})):
            with atomic_write(path) as tmp:
                fig.savefig(tmp, dpi=DPI, metadata=meta)
    write_json(out / f"{name}.json", result.to_dict(), default=str)
    return result


def threshold_and_crossing(ax, crossing: bool = True) -> None:
    """The paper's reference lines: 0.5 decision threshold (dotted), crossing (dashed)."""
    ax.axhline(0.5, color="0.35", lw=0.9, ls=":", zorder=1)
    if crossing:
        ax.axvline(0.0, color="0.15", lw=1.1, ls="--", zorder=1)


def horizon_text(h: int) -> str:
    return f"{h} s horizon IMM" + (" (headline)" if h == settings.HEADLINE_HORIZON_S else "")


def short_hash(sha: str | None) -> str:
    return sha[:12] if sha else "unknown"
