"""Macro F1, robust prediction time and false alarms per hour against traffic density,
from a sweep folder's ``sweep.csv`` (``sumo-dncimm sweep``) or any table with its columns
(a batch's ``batch.csv`` of free runs); with the section's speed and flow measured, a
fourth panel shows the speed-density relation and every panel marks where free flow
ends (:func:`free_flow_end`)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.lines import Line2D

from .. import settings
from ..common.errors import InputError
from .common import FigureFile, new_figure, save

REQUIRED = ["density_veh_per_km_lane"] + [f"{k}_{h}s" for h in settings.HORIZONS_S
                                          for k in ("macro_f1", "robust_time", "false_alarms_per_h")]
HORIZON_COLOURS = {1: "#1b9e77", 2: "#d95f02", 3: "#7570b3"}
HORIZON_MARKERS = {1: "o", 2: "s", 3: "^"}


def read_sweep(path: Path) -> tuple[pd.DataFrame, Path]:
    """(table, csv path) of a sweep folder or CSV, checked for the columns drawn."""
    path = Path(path)
    csv = path / "sweep.csv" if path.is_dir() else path
    if not csv.exists():
        raise InputError("not found", file=csv, expected="a sweep folder with sweep.csv (sumo-dncimm sweep)")
    try:
        table = pd.read_csv(csv)
    except Exception as exc:  # pandas raises several kinds for a file that is not a CSV
        raise InputError(f"not a readable CSV ({type(exc).__name__})", file=csv, expected="sweep.csv") from None
    missing = [c for c in REQUIRED if c not in table]
    if missing:
        raise InputError(f"missing column(s) {', '.join(missing)}", file=csv, column=missing[0],
                         expected="the columns of sumo-dncimm sweep's sweep.csv")
    if len(table) == 0:
        raise InputError("no rows", file=csv, expected="one row per demand")
    return table.sort_values("density_veh_per_km_lane").reset_index(drop=True), csv


CONGESTED_SPEED_SHARE = 0.7  # [-] of the free-flow speed: slower runs are congested


def free_flow_end(table: pd.DataFrame) -> float | None:
    """Density [veh/km/lane] where free flow ends: that of the densest run still at
    ``CONGESTED_SPEED_SHARE`` or more of the free-flow speed (that of the sparsest run),
    below the first run that is slower; None when the sweep never leaves free flow or the
    speed was not measured.

    Not the density of the largest flow: behind a bottleneck the queue in the section
    carries the bottleneck's discharge flow, which can exceed the flow of the last free
    runs, so the largest flow may lie deep in congestion.
    """
    if not {"section_flow_veh_per_h_lane", "section_speed_m_s"} <= set(table):
        return None
    t = table.dropna(subset=["section_flow_veh_per_h_lane", "section_speed_m_s"])
    t = t.sort_values("density_veh_per_km_lane").reset_index(drop=True)
    if len(t) < 2:
        return None
    free = (t["section_speed_m_s"] >= CONGESTED_SPEED_SHARE * float(t["section_speed_m_s"].iloc[0])).to_numpy()
    if free.all():
        return None
    first_congested = int(np.argmin(free))
    return float(t["density_veh_per_km_lane"].iloc[first_congested - 1]) if first_congested > 0 else None


def _settings_of(csv: Path) -> str:
    """Network, minutes and seed from the sweep's run folders, when there."""
    for run in sorted(csv.parent.glob("demand-*/run.json")):
        meta = json.loads(run.read_text())
        return (f"{meta.get('network', '?')}, {meta.get('minutes', 0):g} min per demand after "
                f"warm-up, seed {meta.get('seed', '?')}")
    return csv.parent.name


def plot_sweep(path: Path | pd.DataFrame, out: Path, name: str = "sweep-density", label: str | None = None
               ) -> FigureFile:
    """Three panels against density: macro F1 (with SUMO's own wish dashed where logged),
    median robust prediction time, false alarms per hour of lane keeping."""
    if isinstance(path, pd.DataFrame):
        table, csv = path, None
    else:
        table, csv = read_sweep(path)
    label = label or (_settings_of(csv) if csv is not None else "")
    x = table["density_veh_per_km_lane"].to_numpy()
    traffic = "section_speed_m_s" in table
    fig = new_figure(18.5 if traffic else 14, 4.8)
    axes = fig.subplots(1, 4 if traffic else 3)
    wish = all(f"sumo_wish_macro_f1_{h}s" in table for h in settings.HORIZONS_S)
    for h in settings.HORIZONS_S:
        # Horizons often coincide: decreasing marker sizes keep every one visible.
        style = dict(color=HORIZON_COLOURS[h], marker=HORIZON_MARKERS[h], ms=9 - 2 * settings.HORIZONS_S.index(h),
                     lw=1.6, alpha=0.9)
        axes[0].plot(x, table[f"macro_f1_{h}s"], **style)
        if wish:
            axes[0].plot(x, table[f"sumo_wish_macro_f1_{h}s"], **{**style, "ls": "--", "lw": 1.0, "alpha": 0.55,
                                                                  "mfc": "none"})
        axes[1].plot(x, table[f"robust_time_{h}s"], **style)
        axes[2].plot(x, table[f"false_alarms_per_h_{h}s"], **style)
    axes[0].set_ylabel("macro F1 [-]")
    axes[0].set_ylim(0, 1.05)
    axes[0].set_title("(a) macro F1 of the scored samples", fontsize=10)
    axes[1].set_ylabel("robust prediction time, median [s]")
    axes[1].set_title("(b) lead time of the lane changes", fontsize=10)
    axes[2].set_ylabel("false alarms per hour of lane keeping [1/h]")
    axes[2].set_title("(c) LCL/LCR onsets while keeping the lane", fontsize=10)
    k_end = free_flow_end(table)
    if traffic:
        ax = axes[3]
        ax.plot(x, table["section_speed_m_s"], color="k", marker="o", lw=1.6, label="space-mean speed")
        ax.set_ylabel("speed in the section [m/s]")
        ax.set_ylim(0, max(40.0, float(np.nanmax(table["section_speed_m_s"])) * 1.1))
        ax.set_title("(d) traffic state: speed and flow", fontsize=10)
        flow = ax.twinx()
        flow.plot(x, table["section_flow_veh_per_h_lane"], color="0.55", marker="s", ls="--", lw=1.2)
        flow.set_ylabel("flow q = k v [veh/h/lane]", color="0.4")
        flow.set_ylim(0, None)
    for ax in axes:
        ax.set_xlabel("traffic density [veh/km/lane]")
        ax.grid(alpha=0.3)
        if k_end is not None:
            ax.axvline(k_end, color="#b2182b", ls=":", lw=1.4)
            ax.axvspan(k_end, max(float(np.nanmax(x)), k_end) * 1.02, color="#b2182b", alpha=0.06, lw=0)
    handles = [Line2D([], [], color=HORIZON_COLOURS[h], marker=HORIZON_MARKERS[h], label=f"{h} s horizon IMM")
               for h in settings.HORIZONS_S]
    handles.append(Line2D([], [], color="0.3", label="solid: DNC-IMM"))
    if wish:
        handles.append(Line2D([], [], color="0.3", ls="--", lw=1.0, label="dashed: SUMO's own lane-change wish"))
    if k_end is not None:
        handles.append(Line2D([], [], color="#b2182b", ls=":", label=f"free flow ends ({k_end:.1f} veh/km/lane, "
                                                                     "last free run); shaded: congested"))
    fig.legend(handles=handles, loc="outside lower center", ncol=len(handles), fontsize=9, frameon=False)
    if "demand_veh_per_h" in table:  # the demand that gave each density, on top of (a)
        top = axes[0].secondary_xaxis("top")
        top.set_xticks(x, [f"{d:g}" for d in table["demand_veh_per_h"]], fontsize=7)
        top.set_xlabel("demand [veh/h per carriageway]", fontsize=8)
    fig.suptitle(f"DNC-IMM in free SUMO traffic against density ({label})", fontsize=11)
    caption = (f"Macro F1, median robust prediction time and false alarms per hour of lane keeping against "
               f"the mean traffic density, one free co-simulation per demand ({label}); lines per horizon IMM"
               + ("; dashed in (a): SUMO's own lane-change wish scored as a predictor." if
                  "sumo_wish_macro_f1_1s" in table else ".")
               + (" (d): space-mean speed and flow in the 420 m section." if traffic else "")
               + (f" Free flow ends at {k_end:.1f} veh/km/lane, the densest run still at {CONGESTED_SPEED_SHARE:.0%} "
                  f"or more of the free-flow speed (the next denser run is slower: congested, shaded)." if k_end is not None else "")
               + f" Points: {len(table)}.")
    return save(fig, out, name, "sweep", caption, {"csv": str(csv) if csv else None, "points": int(len(table)),
                                                   "free_flow_end_veh_per_km_lane": k_end})
