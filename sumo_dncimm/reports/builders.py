"""The reports of ``evaluate``, ``ablate``, ``cosim`` and ``sweep``.

Each writes ``report.md`` and ``report.html`` beside the command's outputs, with its
figures in ``report-figures/``: the metrics of this run, the paper's real-highD rows in
a table of their own, the figures, and the settings that produced them (model file and
hash, recordings, seeds, versions, command line). The commands draw the figures and hand
them over; a figure that could not be drawn arrives as a note (a string) and is shown as
one.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .. import settings
from ..evaluation.metrics import Metrics, speed_bins_text
from ..model.dncimm import VARIANT_NAMES
from ..plots.common import FigureFile
from ..plots.sweep import free_flow_end
from ..progress import say
from .report import Report, command_line, fmt, versions
from .tables import false_alarms_cell, speed_recall_cell

FIGURES = "report-figures"
METRIC_HEADER = ["Method (source)", "F1@1s", "F1@2s", "F1@3s", "2-3 s", "Mean",
                 "false alarms / h of LK (1 / 2 / 3 s)"]


def metric_row(name: str, metrics: Metrics) -> list:
    h = metrics.horizons
    return [name] + [fmt(h[k].macro_f1) if k in h else "-" for k in settings.HORIZONS_S] + \
        [fmt(metrics.macro_f1_2_3s), fmt(metrics.mean_macro_f1), false_alarms_cell(metrics)]


def metric_rows(name: str, metrics: Metrics) -> list[list]:
    """The argmax row and, when scored, the decision rule's (dncimm.intention)."""
    rows = [metric_row(name, metrics)]
    if metrics.decision is not None:
        rows.append(metric_row(f"{name}, decision rule", metrics.decision))
    return rows


def horizon_rows(metrics: Metrics) -> list[list]:
    rows = []
    for h, m in metrics.horizons.items():
        sup, rpt = m.support, m.robust_prediction_time_s
        rows.append([f"{h} s", fmt(m.f1["LK"], 3), fmt(m.f1["LCL"], 3), fmt(m.f1["LCR"], 3),
                     f"{sup['LK']}/{sup['LCL']}/{sup['LCR']}", fmt(rpt.median, 2), fmt(rpt.mean, 2),
                     rpt.events, fmt(m.false_alarms_per_hour, 1), fmt(100 * m.reversed_after_crossing, 0),
                     fmt(m.ece, 3), speed_recall_cell(m.recall_by_lateral_speed) if m.recall_by_lateral_speed else "-"])
    return rows


HORIZON_HEADER = ["horizon", "F1 LK", "F1 LCL", "F1 LCR", "samples LK/LCL/LCR", "robust pred. time median [s]",
                  "mean [s]", "lane changes", "false alarms per h of LK", "reversed after crossing [%]", "ECE",
                  f"lane-change recall (samples) at lateral speed toward the target {speed_bins_text()} m/s"]


def _model_settings(path, info: dict, sha: str | None = None) -> dict:
    cfg = info.get("config", {}) if info else {}
    split = info.get("split", {}) if info else {}
    return {
        "model file": str(path) if path else None,
        "model sha256": sha or (info or {}).get("file_sha256"),
        "model variant": (info or {}).get("variant"),
        "model trained on": (info or {}).get("data"),
        "training split (train / val / test)": " / ".join(",".join(split.get(k, [])) or "-"
                                                          for k in ("train", "val", "test")) if split else None,
        "training seed, epochs": f"{cfg.get('seed')}, {cfg.get('epochs')}" if cfg else None,
    }


def versions_settings() -> dict:
    return {f"version {k}": v for k, v in versions().items()}


def add_figures(rep: Report, folder: Path, figures: list[FigureFile | str]) -> None:
    """The figures (or, for those not drawn, their notes) into the report."""
    for fig in figures:
        if isinstance(fig, str):
            rep.note(fig)
        else:
            rep.figure(fig, folder)


def _finish(rep: Report, folder: Path) -> Path:
    path = rep.write(folder)
    say(f"report: {path} and {path.with_suffix('.html').name}")
    return path


# --- evaluate -----------------------------------------------------------------------------------
def evaluation_report(out_json: Path, metrics: Metrics, rids: list[str], model_path, info: dict, data: Path,
                      name: str, figures: list[FigureFile | str]) -> Path:
    """``report.md`` / ``.html`` beside the metrics JSON of ``evaluate``."""
    folder = Path(out_json).parent
    rids = ", ".join(rids)
    rep = Report(f"Offline evaluation of {name} on recordings {rids}")
    rep.section("Macro F1 (this run)")
    rep.table(METRIC_HEADER, metric_rows(f"{name} (this run)", metrics))
    rep.paper_reference()
    rep.section("Per horizon (this run)")
    rep.table(HORIZON_HEADER, horizon_rows(metrics))
    rep.section("Figures")
    add_figures(rep, folder, figures)
    rep.settings({**_model_settings(model_path, info), "evaluated on": str(Path(data).resolve()),
                  "recordings": rids, "scored samples": metrics.n_samples,
                  "LK samples per LC sample (scoring)": settings.LK_RATIO,
                  "sampling seed (scoring)": settings.SEED, "metrics file": Path(out_json).name,
                  "seconds": fmt(metrics.seconds, 1), "command": command_line(),
                  **versions_settings()})
    return _finish(rep, folder)


# --- ablate -------------------------------------------------------------------------------------
def ablation_report(out: Path, results: dict, split: dict, data: Path, label: str, epochs: int, seed: int,
                    lk_ratio: float, figures: list[FigureFile | str]) -> Path:
    """``report.md`` / ``.html`` in the ``ablate`` output folder."""
    out = Path(out)
    rep = Report(f"Component ablation on {label}")
    rep.text(f"Test recordings: {', '.join(split['test'])}; trained on {', '.join(split['train'])}, "
             f"validated on {', '.join(split['val'])}.")
    rep.section("Macro F1 (this run)")
    rep.table(METRIC_HEADER, [row for v, r in results.items()
                              for row in metric_rows(f"{VARIANT_NAMES[v]} (this run)", r["metrics"])])
    rep.paper_reference()
    rep.section("Training and lead time (this run)")
    rows = []
    for v, r in results.items():
        m2 = r["metrics"].horizons.get(settings.HEADLINE_HORIZON_S)
        rows.append([VARIANT_NAMES[v], fmt(r["train_seconds"], 1), r.get("kept", r["best_epoch"]),
                     fmt(m2.robust_prediction_time_s.median if m2 else None, 2),
                     fmt(m2.false_alarms_per_hour if m2 else None, 1),
                     (r["metrics"].model or {}).get("sha256", "")[:12]])
    rep.table(["Method", "train time [s]", "weights kept (epochs)", f"robust pred. time @{settings.HEADLINE_HORIZON_S} s "
               "(median) [s]", f"false alarms/h @{settings.HEADLINE_HORIZON_S} s", "model sha256"], rows)
    rep.section("Figures")
    add_figures(rep, out, figures)
    entries = {"data": str(Path(data).resolve()), "split train": ",".join(split["train"]),
               "split validation": ",".join(split["val"]), "split test": ",".join(split["test"]),
               "epochs": epochs, "seed": seed, "LK samples per LC sample": lk_ratio}
    for v, r in results.items():
        entries[f"model {v}"] = f"{Path(r['model']).name} (sha256 {(r['metrics'].model or {}).get('sha256')})"
    rep.settings({**entries, "command": command_line(), **versions_settings()})
    return _finish(rep, out)


# --- cosim ---------------------------------------------------------------------------------------
def _run_settings(run: Path, metrics: Metrics) -> dict:
    meta = json.loads((Path(run) / "run.json").read_text()) if (Path(run) / "run.json").exists() else {}
    s = meta.get("settings", {})
    entries = {"mode": meta.get("mode"), "recording": meta.get("recording"), "source": meta.get("source"),
               "network": meta.get("network"), "demand [veh/h per carriageway]": meta.get("demand_veh_per_h"),
               "minutes after warm-up": meta.get("minutes"), "warm-up [s]": meta.get("warmup_s"),
               "seed": meta.get("seed"), "sublane model": meta.get("sublane"),
               "neighbours": s.get("neighbours"), "step length [s]": s.get("step_length_s"),
               "headline horizon [s]": s.get("headline_horizon_s"), "SUMO": meta.get("sumo_version"),
               "SUMO command": " ".join(map(str, meta.get("command", []))) or None,
               "interface": meta.get("versions", {}).get("interface")}
    model = metrics.model or {}
    entries.update({"model file": model.get("file"), "model sha256": model.get("sha256"),
                    "model variant": model.get("variant")})
    return entries


def run_title(meta: dict) -> str:
    """What a co-simulation run was, from its run.json."""
    if meta.get("mode") == "free":
        return f"free traffic on {meta.get('network')} at {meta.get('demand_veh_per_h', 0):g} veh/h"
    return f"replay of recording {meta.get('recording')}"


def cosim_report(run: Path, metrics: Metrics, figures: list[FigureFile | str]) -> Path:
    """``report.md`` / ``.html`` in a co-simulation run folder."""
    run = Path(run)
    summary = metrics.run or {}
    meta = json.loads((run / "run.json").read_text()) if (run / "run.json").exists() else {}
    free = meta.get("mode") == "free"
    what = run_title(meta)
    rep = Report(f"DNC-IMM in SUMO: {what}")
    rep.section("Macro F1 (this run)")
    rows = metric_rows("DNC-IMM in SUMO (this run)", metrics)
    if metrics.sumo_own_wish is not None:
        rows.append(metric_row("SUMO's own lane-change wish (this run)", metrics.sumo_own_wish))
    rep.table(METRIC_HEADER, rows)
    if free:
        rep.text("Free-traffic truth is the lane crossings observed in the run; SUMO's own wish "
                 "(`getLaneChangeState`) is scored as a predictor beside the model.")
    rep.paper_reference(["DNC-IMM"])
    rep.section("Per horizon (this run)")
    rep.table(HORIZON_HEADER, horizon_rows(metrics))
    if metrics.consistency is not None:
        c = metrics.consistency
        rep.section("Consistency with the offline evaluation")
        rep.table(["horizon", "macro F1 in SUMO", "macro F1 offline", "|difference|"],
                  [[f"{h} s", fmt(v["cosim"]), fmt(v["offline"]), fmt(v["abs_diff"], 6)]
                   for h, v in c["macro_f1"].items()])
        d = c["posterior_abs_diff_at_samples"]
        rep.text(f"Posterior |difference| at the {d['samples']} scored samples: median {d['median']:.2e}, "
                 f"max {d['max']:.2e}.")
    rep.section("Run")
    faults = summary.get("faults", {})
    rep.table(["quantity", "value"], [row for row in [
        ["steps", summary.get("steps")], ["vehicle-steps", summary.get("vehicle_steps")],
        ["wall time [s]", fmt(summary.get("wall_seconds"), 1)],
        ["real-time factor", fmt(summary.get("real_time_factor"), 2)],
        ["hook time per vehicle-step [us]", fmt(summary.get("hook_us_per_vehicle_step"), 0)],
        ["mean vehicles", fmt(summary.get("mean_vehicles"), 1)],
        ["density [veh/km/lane]", fmt(summary.get("density_veh_per_km_lane"), 2)],
        ["faults", ", ".join(f"{k} {v}" for k, v in faults.items()) or "none"]]
        if row[1] not in (None, "-")])
    rep.section("Figures")
    add_figures(rep, run, figures)
    rep.settings({**_run_settings(run, metrics), "command": command_line(), **versions_settings()})
    return _finish(rep, run)


# --- sweep -----------------------------------------------------------------------------------------
def sweep_report(out: Path, table, network: str, minutes: float, model_path, seed: int, sublane: bool,
                 figures: list[FigureFile | str]) -> Path:
    """``report.md`` / ``.html`` in a sweep folder: the table, the figure, links to each run's report."""
    out = Path(out)
    rep = Report(f"DNC-IMM in free SUMO traffic against density ({network})")
    rep.section("Results per demand (this run)")
    cols = ["demand_veh_per_h", "density_veh_per_km_lane", "section_speed_m_s", "section_flow_veh_per_h_lane",
            "mean_vehicles", "lane_changes"] + \
        [f"macro_f1_{h}s" for h in settings.HORIZONS_S] + [f"false_alarms_per_h_{h}s" for h in settings.HORIZONS_S] + \
        [f"robust_time_{h}s" for h in settings.HORIZONS_S]
    cols = [c for c in cols if c in table]
    rows = []
    for _, r in table.iterrows():
        run = f"demand-{r['demand_veh_per_h']:g}"
        link = f"[report]({run}/report.html)" if (out / run / "report.html").exists() else "-"
        rows.append([fmt(r[c], 3) if isinstance(r[c], (float, np.floating)) else r[c] for c in cols] + [link])
    rep.table(cols + ["run"], rows)
    rep.text("Columns: density, space-mean speed [m/s] and flow [veh/h/lane] in the 420 m section; macro F1 of "
             "the scored samples, false alarms per hour of lane keeping and median robust prediction time [s], "
             "per horizon IMM. Each run's own report has its confusion matrices and mode-probability figure.")
    k_end = free_flow_end(table)
    rep.text(f"Free flow ends at {k_end:.1f} veh/km/lane (the densest run still at 70 % or more of the "
             "free-flow speed; the next denser run is congested)." if k_end is not None else "Free flow did not end within this sweep.")
    rep.paper_reference(["DNC-IMM"])
    rep.section("Figures")
    add_figures(rep, out, figures)
    sha = None
    first = sorted(out.glob("demand-*/metrics.json"))
    if first:
        sha = json.loads(first[0].read_text()).get("model", {}).get("sha256")
    rep.settings({"network": network, "demands [veh/h per carriageway]": ", ".join(f"{d:g}" for d in
                                                                                   table["demand_veh_per_h"]),
                  "minutes per demand after warm-up": minutes, "seed": seed, "sublane model": sublane,
                  "model file": str(model_path) if model_path else "the shipped model", "model sha256": sha,
                  "command": command_line(), **versions_settings()})
    return _finish(rep, out)
