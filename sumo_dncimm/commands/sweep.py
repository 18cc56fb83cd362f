"""``sumo-dncimm sweep``: one free co-simulation per demand; a table and a figure against density."""
from __future__ import annotations

import importlib.util
import shutil
from pathlib import Path

import pandas as pd

from .. import settings
from ..common.files import atomic_write, write_text
from ..plots.sweep import plot_sweep
from ..progress import say
from ..reports.builders import FIGURES, sweep_report
from ..reports.tables import horizon_columns, lane_changes_scored
from .cosim import cosim_free
from .figures import attempt


def sweep(network: str, demands: list[float], minutes: float, model=None, out: Path = Path("sweep"),
          seed: int = settings.SEED, sublane: bool = True) -> pd.DataFrame:
    """One free run per demand; a table (CSV, Markdown) and the figure against density
    (``sweep.png``, also in the report)."""
    out = Path(out)
    rows = []
    for demand in demands:
        say(f"--- demand {demand:g} veh/h per carriageway ---")
        m = cosim_free(network, demand, minutes, model, out / f"demand-{demand:g}", seed, sublane, quiet=True)
        rows.append({"demand_veh_per_h": demand, "density_veh_per_km_lane": m.run["density_veh_per_km_lane"],
                     "mean_vehicles": m.run["mean_vehicles"], "lane_changes": lane_changes_scored(m),
                     **horizon_columns(m)})
    table = pd.DataFrame(rows)
    out.mkdir(parents=True, exist_ok=True)
    with atomic_write(out / "sweep.csv") as tmp:
        table.to_csv(tmp, index=False)
    write_text(out / "sweep.md", table.to_markdown(index=False, floatfmt=".3f") + "\n"
               if importlib.util.find_spec("tabulate") else table.to_string(index=False) + "\n")
    figure = attempt("sweep", plot_sweep, out / "sweep.csv", out / FIGURES, "sweep-density")
    if not isinstance(figure, str):
        with atomic_write(out / "sweep.png") as tmp:
            shutil.copyfile(figure.png, tmp)
    print(table.to_string(index=False, float_format=lambda v: f"{v:.3f}"))
    say(f"wrote {out / 'sweep.csv'}, sweep.md and sweep.png")
    sweep_report(out, table, network, minutes, model, seed, sublane, [figure])
    return table
