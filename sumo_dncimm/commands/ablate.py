"""``sumo-dncimm ablate``: the four DNC-IMM configurations and a direct classifier,
trained on one split and scored on its test recordings, beside the paper's rows."""
from __future__ import annotations

from pathlib import Path

from .. import settings
from ..common.files import write_json, write_text
from ..model.dncimm import VARIANT_NAMES, VARIANTS
from ..plots.common import FigureFile
from ..plots.confusion import plot_confusion
from ..progress import say
from ..reports.builders import FIGURES, ablation_report
from ..reports.tables import PAPER_HIGHD, TABLE_HEADER, paper_rows, table_rows
from ..training.split import choose_split
from .evaluate import evaluate_model
from .figures import ablation_figure, attempt, variant_models
from .train import prepare, train_model

ABLATION = VARIANTS + ("direct",)


def ablation_markdown(results: dict, split: dict, data_label: str) -> str:
    lines = [f"# Ablation on {data_label}", "",
             f"Test recordings: {', '.join(split['test'])} (train {len(split['train'])}, "
             f"validation {len(split['val'])}).", "", TABLE_HEADER]
    for variant in ABLATION:
        if variant in results:
            lines += table_rows(f"{VARIANT_NAMES[variant]} (ours)", results[variant]["metrics"])
    lines += paper_rows()
    lines += ["", "Rows marked *paper, real highD* are Byun & Kong's figures on the real highD "
              "dataset, shown for reference only; ours are measured on the data named above.", "",
              "| Method | train time [s] | best epoch | robust pred. time @2 s (median) [s] | false alarms/h @2 s |",
              "|---|---|---|---|---|"]
    for variant in ABLATION:
        if variant in results:
            r = results[variant]
            m2 = r["metrics"].horizons.get(2)
            lead = m2.robust_prediction_time_s.median if m2 else float("nan")
            alarms = m2.false_alarms_per_hour if m2 else float("nan")
            lines.append(f"| {VARIANT_NAMES[variant]} | {r['train_seconds']:.0f} | {r['best_epoch']} | "
                         f"{lead:.2f} | {alarms:.1f} |")
    return "\n".join(lines) + "\n"


def ablate(data: Path, out: Path, epochs: int = settings.EPOCHS, seed: int = settings.SEED,
           recordings: str | None = None, val: str | None = None, lk_ratio: float = settings.TRAIN_LK_RATIO,
           data_label: str | None = None) -> dict:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    split = choose_split(data, recordings, val, seed)
    sets = prepare(data, split, lk_ratio, seed)
    results = {}
    for variant in ABLATION:
        say(f"--- {VARIANT_NAMES[variant]} ---")
        path, res, info = train_model(data, out / f"{variant}.pt", variant, epochs, seed,
                                      split=split, sets=sets, lk_ratio=lk_ratio)
        metrics = evaluate_model(data, path, out / f"{variant}.metrics.json",
                                 ",".join(split["test"]), quiet=True, report=False)
        results[variant] = {"metrics": metrics, "train_seconds": res.seconds,
                            "best_epoch": res.best_epoch, "model": str(path)}
    label = data_label or f"the recordings in {Path(data).resolve()}"
    paper = {k: dict(zip(("1", "2", "3"), v)) for k, v in PAPER_HIGHD.items()}
    write_json(out / "ablation.json", {"split": split, "data": str(Path(data).resolve()),
                                       "results": {v: {**r, "metrics": r["metrics"].to_dict()}
                                                   for v, r in results.items()},
                                       "paper_real_highd": paper})
    md = ablation_markdown(results, split, label)
    write_text(out / "ablation.md", md)
    print(md)
    write_ablation_report(out, results, split, data, label, epochs, seed, lk_ratio)
    return results


def write_ablation_report(out: Path, results: dict, split: dict, data: Path, label: str, epochs: int, seed: int,
                          lk_ratio: float) -> Path:
    """The figures (one lane change under every variant; the full model's confusion
    matrices) and ``report.md`` / ``.html`` in the ablate output folder."""
    figs = Path(out) / FIGURES
    figures: list[FigureFile | str] = []
    try:
        models = variant_models([Path(r["model"]) for v, r in results.items() if v != "direct"])
    except Exception as exc:
        figures.append(f"ablation figure not drawn: {exc}")
        models = None
    if models:
        figures.append(attempt("ablation", ablation_figure, data, models, figs, "LCR", ",".join(split["test"])))
    if "full" in results:
        figures.append(attempt("confusion", plot_confusion, results["full"]["metrics"], figs, "confusion-full",
                               f"DNC-IMM (full), recordings {', '.join(split['test'])}"))
    return ablation_report(out, results, split, data, label, epochs, seed, lk_ratio, figures)
