"""``sumo-dncimm cosim``: a replay or free traffic in SUMO with the hook; the log scored,
the metrics, report and figures written."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from .. import settings
from ..common.files import write_json
from ..cosim.free import WARMUP_S, free, resolve_network, run_as_recording
from ..cosim.record import parts_line
from ..cosim.replay import replay, replay_log_posteriors
from ..evaluation.metrics import Metrics
from ..evaluation.offline import run_recording
from ..evaluation.score import score
from ..model.modelfile import load_model
from ..plots.common import FigureFile
from ..plots.confusion import plot_confusion
from ..pretrained import pretrained_path
from ..progress import say
from ..reports.builders import FIGURES, cosim_report, run_title
from ..reports.tables import format_report
from ..sources.recording import load_imported
from ..training.samples import recording_samples
from .figures import attempt, calibration_figure, modes_figure, run_source


def _model(model):
    path = Path(model) if model else pretrained_path()
    loaded, info = load_model(path, kind="dncimm")  # validated before SUMO starts or RUN is made
    return path, loaded, info


def cosim_replay(folder: Path, model=None, out: Path = Path("run"), log_format: str = "parquet",
                 gui: bool = False, fcd: bool = False, compare_offline: bool = False,
                 neighbours: str = "geometry", position_noise: float = 0.0, parameters: str = "all",
                 decision=None) -> Metrics:
    rec = load_imported(folder)  # checks the folder before SUMO starts
    path, loaded, info = _model(model)
    summary = replay(folder, path, out, log_format, gui, fcd, neighbours, position_noise=position_noise,
                     parameters=parameters, decision=decision)
    lm = replay_log_posteriors(rec, out)
    samples = recording_samples(rec)
    metrics = score([rec], [lm], samples, rule=decision)
    metrics.model = {"file": str(path), "variant": loaded.variant, "sha256": info.get("file_sha256")}
    metrics.run = summary
    if compare_offline:
        metrics.consistency = consistency(rec, loaded, lm, samples, metrics, decision)
    write_json(out / "metrics.json", metrics.to_dict())
    print(format_report("DNC-IMM in SUMO (this run)", metrics))
    _report(out, metrics, path)
    _where(out, rec.folder / f"{rec.rid}.sumocfg", summary)
    return metrics


def _report(run: Path, metrics: Metrics, model_path: Path) -> None:
    cosim_report(Path(run), metrics, cosim_figures(Path(run), metrics, model_path))


def cosim_figures(run: Path, metrics: Metrics, model_path: Path | None) -> list[FigureFile | str]:
    """The figures of a run's report: confusion matrices, and from its log the mode
    probabilities (and, of a replay, the calibration case)."""
    figs = run / FIGURES
    meta = json.loads((run / "run.json").read_text()) if (run / "run.json").exists() else {}
    model = metrics.model or {}
    out = [attempt("confusion", plot_confusion, metrics, figs, "confusion",
                   f"{run_title(meta)}, model {model.get('variant', '?')} {str(model.get('sha256'))[:12]}")]
    try:
        source = run_source(run, model_path)
    except Exception as exc:
        return out + [f"figures from the prediction log not drawn: {exc}"]
    out.append(attempt("mode probability", modes_figure, source, None, figs))
    if source.kind == "replay" and source.model is not None:
        out.append(attempt("calibration", calibration_figure, source, None, figs))
    return out


def consistency(rec, model, lm_cosim: np.ndarray, samples: pd.DataFrame, metrics_cosim: Metrics,
                decision=None) -> dict:
    """Co-simulation vs offline evaluation of the same recording and model."""
    offline = run_recording(model, rec)
    m_off = score([rec], [offline.log_mu], samples, rule=decision)
    rows, hz = samples["row"].to_numpy(), samples["horizon"].to_numpy()
    diff = np.abs(np.exp(lm_cosim[rows, hz]) - np.exp(offline.log_mu[rows, hz])).max(axis=1)
    per_h = {str(h): {"cosim": m.macro_f1, "offline": m_off.horizons[h].macro_f1,
                      "abs_diff": abs(m.macro_f1 - m_off.horizons[h].macro_f1)}
             for h, m in metrics_cosim.horizons.items()}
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
        shares = parts_line(summary)
        if shares:
            say(f"  ({shares})")


def cosim_free(network: str, demand: float, minutes: float, model=None, out: Path = Path("run"),
               seed: int = settings.SEED, sublane: bool = True, log_format: str = "parquet",
               gui: bool = False, fcd: bool = False, quiet: bool = False, warmup: float | None = None,
               position_noise: float = 0.0, parameters: str = "all", decision=None) -> Metrics:
    resolve_network(network)  # an unknown network is a user's mistake: say so first
    path, loaded, info = _model(model)
    summary = free(network, demand, minutes, path, out, seed, sublane, log_format, gui, fcd,
                   warmup=WARMUP_S if warmup is None else warmup, progress=not quiet,
                   position_noise=position_noise, parameters=parameters, decision=decision)
    rec, lm, wish, _ = run_as_recording(Path(out))
    samples = recording_samples(rec, seed=seed)
    metrics = score([rec], [lm], samples, rule=decision)
    sumo_lm = np.log(np.where(np.eye(3, dtype=bool)[wish], 1.0, 1e-6)).astype(np.float32)
    metrics.sumo_own_wish = score([rec], [np.repeat(sumo_lm[:, None], lm.shape[1], axis=1)], samples,
                                   decision=False)
    metrics.model = {"file": str(path), "variant": loaded.variant, "sha256": info.get("file_sha256")}
    metrics.run = summary
    write_json(Path(out) / "metrics.json", metrics.to_dict())
    _report(Path(out), metrics, path)
    if not quiet:
        print(format_report(f"DNC-IMM, free traffic {demand:g} veh/h (this run)", metrics))
        h = metrics.sumo_own_wish.horizons
        say("SUMO's own lane-change wish as a predictor: macro F1 " +
            " / ".join(f"{h[k].macro_f1:.3f}" for k in h) + " (1/2/3 s)")
        _where(Path(out), None, summary)
    return metrics
