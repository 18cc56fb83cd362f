"""``sumo-dncimm cosim`` and ``sweep``: run, score the log, write the metrics."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from .. import settings
from ..common.files import atomic_write, write_json, write_text
from ..evaluation.score import format_report, score
from ..model.modelfile import load_model
from ..pretrained import pretrained_path
from ..progress import say
from ..sources.recording import load_imported
from ..training.samples import recording_samples


def _model(model):
    path = Path(model) if model else pretrained_path()
    loaded, info = load_model(path, kind="dncimm")  # validated before SUMO starts or RUN is made
    return path, loaded, info


def cosim_replay(folder: Path, model=None, out: Path = Path("run"), log_format: str = "parquet",
                 gui: bool = False, fcd: bool = False, compare_offline: bool = False,
                 neighbours: str = "geometry") -> dict:
    from ..cosim.replay import replay, replay_log_posteriors

    rec = load_imported(folder)  # checks the folder before SUMO starts
    path, loaded, info = _model(model)
    summary = replay(folder, path, out, log_format, gui, fcd, neighbours)
    lm = replay_log_posteriors(rec, out)
    samples = recording_samples(rec)
    metrics = score([rec], [lm], samples)
    metrics["model"] = {"file": str(path), "variant": loaded.variant, "sha256": info.get("file_sha256")}
    metrics["run"] = summary
    if compare_offline:
        metrics["consistency"] = consistency(rec, loaded, lm, samples, metrics)
    write_json(out / "metrics.json", metrics)
    print(format_report("DNC-IMM in SUMO (this run)", metrics))
    _report(out, metrics, path)
    _where(out, rec.folder / f"{rec.rid}.sumocfg", summary)
    return metrics


def _report(out: Path, metrics: dict, model_path: Path) -> None:
    from ..reports.builders import cosim_report

    cosim_report(Path(out), metrics, model_path)


def consistency(rec, model, lm_cosim: np.ndarray, samples: pd.DataFrame, metrics_cosim: dict) -> dict:
    """Co-simulation vs offline evaluation of the same recording and model."""
    from ..evaluation.offline import run_recording

    offline = run_recording(model, rec)
    m_off = score([rec], [offline.log_mu], samples)
    rows, hz = samples["row"].to_numpy(), samples["horizon"].to_numpy()
    diff = np.abs(np.exp(lm_cosim[rows, hz]) - np.exp(offline.log_mu[rows, hz])).max(axis=1)
    per_h = {h: {"cosim": metrics_cosim["horizons"][h]["macro_f1"], "offline": m_off["horizons"][h]["macro_f1"],
                 "abs_diff": abs(metrics_cosim["horizons"][h]["macro_f1"] - m_off["horizons"][h]["macro_f1"])}
             for h in metrics_cosim["horizons"]}
    out = {"macro_f1": per_h, "posterior_abs_diff_at_samples": {
        "median": float(np.median(diff)) if len(diff) else 0.0,
        "max": float(diff.max()) if len(diff) else 0.0, "samples": int(len(diff))}}
    say("consistency with offline evaluation: macro F1 |diff| " +
        ", ".join(f"{h} s {v['abs_diff']:.4f}" for h, v in per_h.items()) +
        f"; posterior |diff| at samples median {out['posterior_abs_diff_at_samples']['median']:.2e}, "
        f"max {out['posterior_abs_diff_at_samples']['max']:.2e}")
    return out


def _where(out: Path, cfg: Path | None, summary: dict) -> None:
    say(f"outputs: {out.resolve()} (predictions log, metrics.json, run.json, faults.csv)")
    if cfg is not None:
        say(f"to watch it: sumo-gui -c {cfg.resolve()}   (or: sumo-dncimm cosim ... --gui)")
    if "real_time_factor" in summary:
        say(f"replayed at {summary['real_time_factor']:.1f}x real time; hook "
            f"{summary['hook_us_per_vehicle_step']:.0f} us per vehicle-step")


def cosim_free(network: str, demand: float, minutes: float, model=None, out: Path = Path("run"),
               seed: int = settings.SEED, sublane: bool = True, log_format: str = "parquet",
               gui: bool = False, fcd: bool = False, quiet: bool = False) -> dict:
    from ..cosim.free import free, resolve_network, run_as_recording

    resolve_network(network)  # an unknown network is a user's mistake: say so first
    path, loaded, info = _model(model)
    summary = free(network, demand, minutes, path, out, seed, sublane, log_format, gui, fcd,
                   progress=not quiet)
    rec, lm, wish, _ = run_as_recording(Path(out))
    samples = recording_samples(rec, seed=seed)
    metrics = score([rec], [lm], samples)
    sumo_lm = np.log(np.where(np.eye(3, dtype=bool)[wish], 1.0, 1e-6)).astype(np.float32)
    metrics["sumo_own_wish"] = score([rec], [np.repeat(sumo_lm[:, None], lm.shape[1], axis=1)], samples)
    metrics["model"] = {"file": str(path), "variant": loaded.variant, "sha256": info.get("file_sha256")}
    metrics["run"] = summary
    write_json(Path(out) / "metrics.json", metrics)
    _report(Path(out), metrics, path)
    if not quiet:
        print(format_report(f"DNC-IMM, free traffic {demand:g} veh/h (this run)", metrics))
        h = metrics["sumo_own_wish"]["horizons"]
        say("SUMO's own lane-change wish as a predictor: macro F1 " +
            " / ".join(f"{h[k]['macro_f1']:.3f}" for k in h) + " (1/2/3 s)")
        _where(Path(out), None, summary)
    return metrics


def sweep(network: str, demands: list[float], minutes: float, model=None, out: Path = Path("sweep"),
          seed: int = settings.SEED, sublane: bool = True) -> pd.DataFrame:
    """One free run per demand; a table (CSV, Markdown) and a PNG plot against density.

    Density, space-mean speed and flow are measured in the network's 420 m section (on a
    network with a downstream bottleneck, such as the default ``highway3x3-bottleneck``,
    the queue reaches back through it at high demand: free flow, capacity, stop-and-go);
    the figure marks where free flow ends (the density of the largest flow)."""
    from ..plots.sweep import free_flow_end

    out = Path(out)
    rows = []
    for demand in demands:
        say(f"--- demand {demand:g} veh/h per carriageway ---")
        m = cosim_free(network, demand, minutes, model, out / f"demand-{demand:g}", seed, sublane, quiet=True)
        run = m["run"]
        row = {"demand_veh_per_h": demand,
               # the section's density where measured (the whole road's otherwise)
               "density_veh_per_km_lane": run.get("section_density_veh_per_km_lane", run["density_veh_per_km_lane"]),
               "road_density_veh_per_km_lane": run["density_veh_per_km_lane"],
               "mean_vehicles": run["mean_vehicles"], "lane_changes": int(m["horizons"]["1"]["support"]["LCL"]
                                                                     + m["horizons"]["1"]["support"]["LCR"])}
        for key in ("section_speed_m_s", "section_flow_veh_per_h_lane", "section_min_speed_m_s",
                    "section_slow_share"):
            if key in run:
                row[key] = run[key]
        for h, mh in m["horizons"].items():
            row[f"macro_f1_{h}s"] = mh["macro_f1"]
            row[f"false_alarms_per_h_{h}s"] = mh["false_alarms_per_hour"]
            row[f"robust_time_{h}s"] = mh["robust_prediction_time_s"]["median"]
            row[f"sumo_wish_macro_f1_{h}s"] = m["sumo_own_wish"]["horizons"][h]["macro_f1"]
        rows.append(row)
    table = pd.DataFrame(rows)
    out.mkdir(parents=True, exist_ok=True)
    with atomic_write(out / "sweep.csv") as tmp:
        table.to_csv(tmp, index=False)
    k_end = free_flow_end(table)
    note = (f"Free flow ends at {k_end:.1f} veh/km/lane (the density of the largest flow; denser runs are "
            "congested).\n" if k_end is not None else "Free flow never ended in this sweep.\n")
    write_text(out / "sweep.md", (table.to_markdown(index=False, floatfmt=".3f") + "\n"
                                  if _has_tabulate() else table.to_string(index=False) + "\n") + "\n" + note)
    plot_sweep(table, out / "sweep.png", k_end)
    print(table.to_string(index=False, float_format=lambda v: f"{v:.3f}"))
    say(note.strip())
    say(f"wrote {out / 'sweep.csv'}, sweep.md and sweep.png")
    from ..reports.builders import sweep_report

    sweep_report(out, table, network, minutes, model, seed, sublane)
    return table


def _has_tabulate() -> bool:
    import importlib.util

    return importlib.util.find_spec("tabulate") is not None


def plot_sweep(table: pd.DataFrame, path: Path, free_flow_end: float | None = None) -> None:
    """The quick PNG beside sweep.csv: macro F1, false alarms per hour, robust time and
    (where measured) the section's speed against density; free flow's end marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = table["density_veh_per_km_lane"]
    traffic = "section_speed_m_s" in table
    fig, axes = plt.subplots(1, 4 if traffic else 3, figsize=(17 if traffic else 13, 3.8), constrained_layout=True)
    for h in settings.HORIZONS_S:
        axes[0].plot(x, table[f"macro_f1_{h}s"], "o-", label=f"{h} s")
        axes[1].plot(x, table[f"false_alarms_per_h_{h}s"], "o-", label=f"{h} s")
        axes[2].plot(x, table[f"robust_time_{h}s"], "o-", label=f"{h} s")
    axes[0].set_ylabel("macro F1")
    axes[0].set_ylim(0, 1.02)
    axes[1].set_ylabel("false alarms per hour of lane keeping")
    axes[2].set_ylabel("robust prediction time, median [s]")
    if traffic:
        axes[3].plot(x, table["section_speed_m_s"], "ko-")
        axes[3].set_ylabel("space-mean speed in the section [m/s]")
        axes[3].set_ylim(0, None)
    for ax in axes:
        ax.set_xlabel("traffic density [veh/km/lane]")
        ax.grid(alpha=0.3)
        if free_flow_end is not None:
            ax.axvline(free_flow_end, color="#b2182b", ls=":", label="free flow ends")
        if ax.get_legend_handles_labels()[0]:
            ax.legend(title="horizon" if ax is not axes[-1] or not traffic else None, fontsize=8)
    fig.suptitle("DNC-IMM in free SUMO traffic against density")
    with atomic_write(path) as tmp:
        fig.savefig(tmp, dpi=120)
    plt.close(fig)
