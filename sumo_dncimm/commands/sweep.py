"""``sumo-dncimm sweep``: one free co-simulation per demand; a table and a figure against density."""
from __future__ import annotations

import importlib.util
import json
import shutil
from pathlib import Path

import pandas as pd

from .. import settings
from ..common.files import atomic_write, write_text
from ..cosim.free import WARMUP_S, resolve_network
from ..evaluation.metrics import Metrics
from ..plots.sweep import free_flow_end, plot_sweep
from ..progress import say
from ..reports.builders import FIGURES, sweep_report
from ..reports.tables import horizon_columns, lane_changes_scored
from .cosim import cosim_free
from .figures import attempt

# [s] before each sweep run is scored: at 5,000 veh/h the queue of highway3x3-bottleneck
# needs about 200 s to grow back over the section (measured: with 120 s the congested runs
# caught the queue arriving, and the section's flow still rose with demand).
SWEEP_WARMUP_S = 420.0


def sweep(network: str, demands: list[float], minutes: float, model=None, out: Path = Path("sweep"),
          seed: int = settings.SEED, sublane: bool = True, resume: bool = False,
          warmup: float | None = None) -> pd.DataFrame:
    """One free run per demand; a table (CSV, Markdown) and the figure against density
    (``sweep.png``, also in the report).

    Density, space-mean speed and flow are measured in the network's 420 m section (on a
    network with a downstream bottleneck, such as the default ``highway3x3-bottleneck``,
    the queue reaches back through it at high demand: free flow, capacity, stop-and-go);
    the figure marks where free flow ends (``plots.sweep.free_flow_end``: the densest run still
    near the free-flow speed). ``warmup``
    [s] of SUMO alone before each run is scored; by default ``SWEEP_WARMUP_S`` on a
    network with a bottleneck (long enough for a queue to cover the section, so that a
    congested run measures the queue, not its arrival), free mode's 120 s otherwise.

    ``resume``: a demand whose run folder holds a finished run of the same network,
    minutes, seed and lane-change model is read, not run again (an unfinished one is
    removed and run)."""
    if warmup is None:
        warmup = SWEEP_WARMUP_S if "bottleneck" in resolve_network(network)[1] else WARMUP_S
    out = Path(out)
    rows = []
    for demand in demands:
        folder = out / f"demand-{demand:g}"
        done = _finished_run(folder, network, minutes, seed, sublane, warmup) if resume else None
        if done is not None:
            say(f"--- demand {demand:g} veh/h per carriageway: read from {folder} ---")
            m = Metrics.from_dict(done)
        else:
            say(f"--- demand {demand:g} veh/h per carriageway ---")
            if resume and folder.exists():
                shutil.rmtree(folder)
            m = cosim_free(network, demand, minutes, model, folder, seed, sublane, quiet=True, warmup=warmup)
        run = m.run
        row = {"demand_veh_per_h": demand,
               # the section's density where measured (the whole road's otherwise)
               "density_veh_per_km_lane": run.get("section_density_veh_per_km_lane", run["density_veh_per_km_lane"]),
               "road_density_veh_per_km_lane": run["density_veh_per_km_lane"],
               "mean_vehicles": run["mean_vehicles"], "lane_changes": lane_changes_scored(m)}
        for key in ("section_speed_m_s", "section_flow_veh_per_h_lane", "section_min_speed_m_s",
                    "section_slow_share"):
            if key in run:
                row[key] = run[key]
        rows.append({**row, **horizon_columns(m)})
    table = pd.DataFrame(rows)
    out.mkdir(parents=True, exist_ok=True)
    with atomic_write(out / "sweep.csv") as tmp:
        table.to_csv(tmp, index=False)
    k_end = free_flow_end(table)
    note = (f"Free flow ends at {k_end:.1f} veh/km/lane (the densest run still at 70 % or more of the "
            "free-flow speed; the next denser run is congested).\n" if k_end is not None else "Free flow never ended in this sweep.\n")
    write_text(out / "sweep.md", (table.to_markdown(index=False, floatfmt=".3f") + "\n"
                                  if importlib.util.find_spec("tabulate") else table.to_string(index=False) + "\n")
               + "\n" + note)
    figure = attempt("sweep", plot_sweep, out / "sweep.csv", out / FIGURES, "sweep-density")
    if not isinstance(figure, str):
        with atomic_write(out / "sweep.png") as tmp:
            shutil.copyfile(figure.png, tmp)
    print(table.to_string(index=False, float_format=lambda v: f"{v:.3f}"))
    say(note.strip())
    say(f"wrote {out / 'sweep.csv'}, sweep.md and sweep.png")
    sweep_report(out, table, network, minutes, model, seed, sublane, [figure])
    return table


def _finished_run(folder: Path, network: str, minutes: float, seed: int, sublane: bool,
                  warmup: float = WARMUP_S) -> dict | None:
    """The metrics JSON of a finished free run in ``folder`` made with these settings, else None."""
    metrics, record = folder / "metrics.json", folder / "run.json"
    if not (metrics.exists() and record.exists()):
        return None
    meta = json.loads(record.read_text())
    same = (meta.get("finished") and Path(str(meta.get("network"))).name == Path(network).name
            and meta.get("minutes") == minutes and meta.get("seed") == seed and meta.get("sublane") == sublane
            and meta.get("warmup_s") == warmup)
    return json.loads(metrics.read_text()) if same else None
