"""The batch's merged table as Markdown and its report (``batch.md``, ``report.md``,
``report.html``): results per run, failures with their logs, density figures of the
free runs, links to every run's own report, and the spec that produced it all."""
from __future__ import annotations

import os
from pathlib import Path

import pandas as pd

from ... import settings
from ...common.files import write_text
from ...plots.sweep import plot_sweep
from ...progress import say
from ...reports.builders import FIGURES, add_figures, versions_settings
from ...reports.report import Report, command_line, fmt, md_table
from ..figures import attempt

SUMMARY_COLUMNS = (["job", "status", "attempts", "wall_s", "density_veh_per_km_lane"] +
                   [f"macro_f1_{h}s" for h in settings.HORIZONS_S] + ["mean_macro_f1"] +
                   [f"robust_time_{settings.HEADLINE_HORIZON_S}s",
                    f"false_alarms_per_h_{settings.HEADLINE_HORIZON_S}s"])


def summary_table(table: pd.DataFrame, out: Path) -> str:
    """The main columns per run, with a link to each run's report."""
    cols = [c for c in SUMMARY_COLUMNS if c in table]
    rows = []
    for _, r in table.iterrows():
        cells = [fmt(r[c], 3) if isinstance(r[c], float) else r[c] for c in cols]
        report = out / "runs" / r["job"] / "report.html"
        cells.append(f"[report]({os.path.relpath(report, out)})" if report.exists() else "-")
        rows.append(cells)
    return md_table(cols + ["run report"], rows)


def density_groups(table: pd.DataFrame) -> list[tuple[str, pd.DataFrame]]:
    """Free runs grouped by (network, model, minutes) with two or more demands; seeds
    averaged per demand, so each group is one sweep."""
    free = table[(table["kind"] == "free") & (table["status"] == "ok")]
    if free.empty or "density_veh_per_km_lane" not in free:
        return []
    groups = []
    for (net, model, minutes), g in free.groupby(["network", "model", "minutes"], sort=True):
        numeric = g.select_dtypes("number").drop(columns=["seed", "attempts"], errors="ignore")
        agg = numeric.groupby(g["demand_veh_per_h"]).mean().drop(columns=["demand_veh_per_h"], errors="ignore")
        agg = agg.reset_index()
        if len(agg) >= 2:
            seeds = sorted(g["seed"].unique().tolist())
            groups.append((f"{net}, model {model}, {minutes:g} min per run, seed{'s' if len(seeds) > 1 else ''} "
                           f"{', '.join(map(str, seeds))}{' (mean)' if len(seeds) > 1 else ''}", agg))
    return groups


def batch_report(spec, result) -> Path:
    """Write ``batch.md`` and ``report.md`` / ``report.html`` in the batch's out folder."""
    out = spec.out
    table = result.table
    write_text(out / "batch.md", f"# Batch {spec.name}\n\n" + summary_table(table, out) + "\n")
    n_fail = len(result.failed)
    retried = sorted({a["name"] for a in result.attempts if a["attempt"] > 1})
    rep = Report(f"Batch {spec.name}: {len(table)} co-simulation runs")
    rep.text(f"{len(table) - n_fail} ok, {n_fail} failed; {len(retried)} retried; {result.wall_s:.1f} s on "
             f"{result.executor}. Every run is its own `sumo-dncimm cosim` process; its folder under `runs/` "
             "holds its prediction log, metrics and report.")
    rep.section("Results per run (this batch)")
    rep.text(summary_table(table, out))
    rep.text("Macro F1 of the scored samples per horizon IMM; robust prediction time (median) [s] and false "
             "alarms per hour of lane keeping at the headline horizon. All columns: `batch.csv`.")
    rep.paper_reference(["DNC-IMM"])
    if n_fail or retried:
        rep.section("Failures and retries")
        rows = []
        for a in result.attempts:
            if not a["ok"]:
                rows.append([a["name"], a["attempt"], a["error"], f"[log]({os.path.relpath(a['log'], out)})"])
        rep.table(["run", "attempt", "error", "log"], rows)
    groups = density_groups(table)
    if groups:
        rep.section("Free traffic against density")
        for k, (label, agg) in enumerate(groups):
            add_figures(rep, out, [attempt("density", plot_sweep, agg, out / FIGURES, f"density-{k + 1}", label)])
    rep.settings({"spec": str(spec.path), "spec sha256": spec.sha256, "executor": result.executor,
                  "retries per run": spec.retries, "timeout per run [min]": f"{spec.timeout_s / 60:g}",
                  "threads per run": spec.threads_per_run,
                  **{f"model {k}": f"{v}" for k, v in spec.models.items()},
                  **{f"model {k} sha256": table.loc[table["model"] == k, "model_sha256"].dropna().iloc[0]
                     for k in spec.models if "model_sha256" in table
                     and not table.loc[table["model"] == k, "model_sha256"].dropna().empty},
                  "command": command_line(), **versions_settings()})
    rep.section("The spec", 3)
    rep.code(spec.text)
    path = rep.write(out)
    say(f"report: {path} and {path.with_suffix('.html').name}")
    return path
