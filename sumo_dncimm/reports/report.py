"""A report: Markdown blocks written as ``report.md`` and ``report.html`` side by side.

Figures are linked relatively (PNG shown, SVG linked), so the folder can be moved or
zipped whole. The paper's figures are always a table of their own, headed as the
paper's results on real highD, never mixed into the rows of this run.
"""
from __future__ import annotations

import os
import platform
import sys
import time
from importlib import metadata
from pathlib import Path

from ..common.files import write_text
from .markdown import to_html
from .tables import PAPER_HIGHD

PACKAGES = ("sumo-dncimm", "eclipse-sumo", "libsumo", "torch", "numpy", "pandas", "pyarrow", "matplotlib",
            "dask", "distributed")
PAPER_NOTE = ("These are Byun & Kong's published figures on the **real highD** dataset (43/5/12 recordings), "
              "copied from the paper for reference (the 2-3 s and Mean columns computed from its per-horizon "
              "values). They were not produced by this run and are not comparable one to one: the rows above "
              "are measured on the data named in this report.")


def md_escape(value) -> str:
    return str(value).replace("|", "\\|").replace("\n", " ")


def md_table(header: list[str], rows: list[list]) -> str:
    """A pipe table; cells are escaped."""
    lines = ["| " + " | ".join(md_escape(h) for h in header) + " |",
             "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(md_escape(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def fmt(value, digits: int = 4) -> str:
    """Numbers for tables: NaN / None as '-'."""
    if value is None:
        return "-"
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, int):
        return str(value)
    try:
        v = float(value)
    except (TypeError, ValueError):
        return str(value)
    return "-" if v != v else f"{v:.{digits}f}"


def versions() -> dict:
    """Versions of Python and the packages that shape the numbers."""
    out = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            pass
    return out


class Report:
    """Markdown built block by block; :meth:`write` gives ``.md`` and ``.html``."""

    def __init__(self, title: str):
        self.title = title
        self.blocks: list[str] = [f"# {title}", f"Written {time.strftime('%Y-%m-%d %H:%M:%S')} by "
                                  f"sumo-dncimm {versions().get('sumo-dncimm', '?')}."]
        self._figures = 0

    def section(self, heading: str, level: int = 2) -> "Report":
        self.blocks.append("#" * level + " " + heading)
        return self

    def text(self, markdown: str) -> "Report":
        self.blocks.append(markdown.strip())
        return self

    def table(self, header: list[str], rows: list[list]) -> "Report":
        self.blocks.append(md_table(header, rows))
        return self

    def bullets(self, items: list[str]) -> "Report":
        self.blocks.append("\n".join(f"- {md_escape(i)}" for i in items))
        return self

    def code(self, text: str) -> "Report":
        self.blocks.append("```\n" + text.rstrip() + "\n```")
        return self

    def figure(self, fig, folder: Path) -> "Report":
        """A figure (:class:`~sumo_dncimm.plots.common.FigureFile`) linked relative to ``folder``."""
        self._figures += 1
        png = os.path.relpath(fig.png, folder)
        svg = os.path.relpath(fig.svg, folder)
        self.blocks.append(f"![{fig.kind} figure]({Path(png).as_posix()})")
        self.blocks.append(f"*Figure {self._figures}. {fig.caption.replace('*', '')}* "
                           f"([SVG]({Path(svg).as_posix()}))")
        return self

    def note(self, text: str) -> "Report":
        self.blocks.append(f"*{text.replace('*', '')}*")
        return self

    def paper_reference(self, names: list[str] | None = None) -> "Report":
        """The paper's real-highD macro F1, in a table of its own, labelled as such."""
        self.section("Reference only: the paper's results on real highD (not this run)", 3)
        rows = []
        for name, (a, b, c) in PAPER_HIGHD.items():
            if names is None or name in names:
                rows.append([f"{name} (paper, real highD)", fmt(a), fmt(b), fmt(c), fmt((b + c) / 2),
                             fmt((a + b + c) / 3)])
        self.table(["Method (source)", "F1@1s", "F1@2s", "F1@3s", "2-3 s", "Mean"], rows)
        self.text(PAPER_NOTE)
        return self

    def settings(self, entries: dict, heading: str = "Settings that produced these results") -> "Report":
        self.section(heading)
        self.table(["setting", "value"], [[k, v] for k, v in entries.items() if v is not None])
        return self

    def markdown(self) -> str:
        return "\n\n".join(self.blocks) + "\n"

    def write(self, folder: Path, stem: str = "report") -> Path:
        """Write ``folder/stem.md`` and ``folder/stem.html`` (atomically); returns the .md path."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        md = self.markdown()
        for suffix, text in ((".md", md), (".html", to_html(md, self.title))):
            write_text(folder / f"{stem}{suffix}", text)
        return folder / f"{stem}.md"


def command_line() -> str:
    """How this process was started, for the settings table."""
    argv = list(sys.argv)
    if argv and argv[0].endswith(("sumo-dncimm", "cli.py", "__main__.py")):
        argv[0] = "sumo-dncimm"
    return " ".join(argv)
