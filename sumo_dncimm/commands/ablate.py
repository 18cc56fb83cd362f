"""``sumo-dncimm ablate``: the four DNC-IMM configurations and a direct classifier,
trained on one split and scored on its test recordings, beside the paper's rows.

With ``--seeds`` the whole ablation runs once per seed (``seed-K/``) and ``ablation.md`` /
``ablation.json`` give the mean and range over the seeds and in how many of them the paper's
order holds: two seeds of one recipe differ by more than the variants do on our data, so an
order seen in one seed is not evidence."""
from __future__ import annotations

from pathlib import Path

from .. import settings
from ..common.files import write_json, write_text
from ..model.dncimm import VARIANT_NAMES, VARIANTS
from ..model.modelfile import load_model
from ..plots.common import FigureFile
from ..plots.confusion import plot_confusion
from ..progress import say
from ..reports.builders import FIGURES, ablation_report
from ..reports.tables import PAPER_HIGHD, TABLE_HEADER, paper_rows, table_rows
from ..training.split import choose_split
from ..training.train import kept_epochs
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
              "| Method | train time [s] | weights kept (epochs) | robust pred. time @2 s (median) [s] | "
              "false alarms/h @2 s |",
              "|---|---|---|---|---|"]
    for variant in ABLATION:
        if variant in results:
            r = results[variant]
            m2 = r["metrics"].horizons.get(2)
            lead = m2.robust_prediction_time_s.median if m2 else float("nan")
            alarms = m2.false_alarms_per_hour if m2 else float("nan")
            lines.append(f"| {VARIANT_NAMES[variant]} | {r['train_seconds']:.0f} | {r['kept']} | "
                         f"{lead:.2f} | {alarms:.1f} |")
    return "\n".join(lines) + "\n"


def ablate(data: Path, out: Path, epochs: int = settings.EPOCHS, seed: int = settings.SEED,
           recordings: str | None = None, val: str | None = None, lk_ratio: float = settings.TRAIN_LK_RATIO,
           data_label: str | None = None, average_last: int = settings.AVERAGE_LAST_EPOCHS) -> dict:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    split = choose_split(data, recordings, val, seed)
    sets = prepare(data, split, lk_ratio, seed)
    results = {}
    for variant in ABLATION:
        say(f"--- {VARIANT_NAMES[variant]} ---")
        path, res, info = train_model(data, out / f"{variant}.pt", variant, epochs, seed,
                                      split=split, sets=sets, lk_ratio=lk_ratio, average_last=average_last)
        metrics = evaluate_model(data, path, out / f"{variant}.metrics.json",
                                 ",".join(split["test"]), quiet=True, report=False)
        results[variant] = {"metrics": metrics, "train_seconds": res.seconds,
                            "best_epoch": res.best_epoch, "kept": kept_epochs(res), "model": str(path)}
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


# The paper's claim checked per seed: DNC-IMM above each of these in mean macro F1.
ORDER_BELOW_FULL = ("likelihood-only", "transition-only", "no-neural")


def ablate_seeds(data: Path, out: Path, seeds: list[int], epochs: int = settings.EPOCHS,
                 recordings: str | None = None, val: str | None = None,
                 lk_ratio: float = settings.TRAIN_LK_RATIO, average_last: int = settings.AVERAGE_LAST_EPOCHS) -> dict:
    """:func:`ablate` once per seed into ``out/seed-K``, then the summary over seeds in
    ``out/ablation.md`` / ``ablation.json`` (:func:`seeds_summary`)."""
    out = Path(out)
    runs = {}
    for seed in seeds:
        say(f"=== seed {seed} ({len(runs) + 1} of {len(seeds)}) ===")
        runs[seed] = ablate(data, out / f"seed-{seed}", epochs, seed, recordings, val, lk_ratio,
                            average_last=average_last)
    summary = seeds_summary(runs, {seed: _validation_f1(out / f"seed-{seed}" / "full.pt") for seed in seeds})
    label = f"the recordings in {Path(data).resolve()}"
    write_json(out / "ablation.json", {"data": str(Path(data).resolve()), "seeds": list(seeds), **summary})
    md = seeds_markdown(summary, label)
    write_text(out / "ablation.md", md)
    print(md)
    return summary


def _validation_f1(model_path: Path) -> float:
    """The full model's mean macro F1 on its validation recordings (of the weights it kept)."""
    _, info = load_model(model_path)
    if info.get("averaged"):
        return float(info["averaged"]["val_mean_macro_f1"])
    return float(info["history"][info["best_epoch"] - 1]["val_mean_macro_f1"])


def _scores(metrics) -> dict:
    h = metrics.horizons
    return {"f1": [h[k].macro_f1 for k in settings.HORIZONS_S], "mean": metrics.mean_macro_f1,
            "fa": [h[k].false_alarms_per_hour for k in settings.HORIZONS_S]}


def seeds_summary(runs: dict[int, dict], validation: dict[int, float]) -> dict:
    """Per variant and seed the test scores (argmax and decision rule: macro F1 per horizon,
    mean macro F1, false alarms per hour), their mean and range over seeds, the seeds in
    which the paper's order holds (DNC-IMM's mean macro F1 above each of
    ``ORDER_BELOW_FULL``), and the seed whose full model scored best on its validation
    recordings (a choice that does not look at the test recordings)."""
    seeds = list(runs)
    per = {v: {s: {"argmax": _scores(runs[s][v]["metrics"]),
                   "rule": _scores(runs[s][v]["metrics"].decision) if runs[s][v]["metrics"].decision else None}
               for s in seeds} for v in ABLATION if all(v in runs[s] for s in seeds)}

    def spread(rows: list[dict]) -> dict:
        return {"f1": [sum(r["f1"][k] for r in rows) / len(rows) for k in range(len(settings.HORIZONS_S))],
                "mean": sum(r["mean"] for r in rows) / len(rows),
                "mean_range": [min(r["mean"] for r in rows), max(r["mean"] for r in rows)],
                "fa": [sum(r["fa"][k] for r in rows) / len(rows) for k in range(len(settings.HORIZONS_S))]}

    summary = {}
    for v, by_seed in per.items():
        summary[v] = {"per_seed": {str(s): r for s, r in by_seed.items()},
                      "argmax": spread([r["argmax"] for r in by_seed.values()])}
        if all(r["rule"] for r in by_seed.values()):
            summary[v]["rule"] = spread([r["rule"] for r in by_seed.values()])
    holds = [s for s in seeds if "full" in per and all(
        per["full"][s]["argmax"]["mean"] > per[v][s]["argmax"]["mean"] for v in ORDER_BELOW_FULL if v in per)]
    in_mean = "full" in summary and all(summary["full"]["argmax"]["mean"] > summary[v]["argmax"]["mean"]
                                        for v in ORDER_BELOW_FULL if v in summary)
    best = max(seeds, key=lambda s: validation[s])
    return {"variants": summary, "order_holds_in_seeds": holds, "order_holds_in_mean": bool(in_mean),
            "validation_mean_macro_f1": {str(s): validation[s] for s in seeds}, "best_seed_by_validation": best}


def seeds_markdown(summary: dict, data_label: str) -> str:
    seeds = [int(s) for s in summary["validation_mean_macro_f1"]]
    variants = summary["variants"]
    lines = [f"# Ablation over {len(seeds)} seeds ({', '.join(map(str, seeds))}) on {data_label}", "",
             "Mean over the seeds; the range of mean macro F1 over the seeds in brackets. Each seed's own "
             "table: seed-K/ablation.md.", "",
             "| Method | F1@1s | F1@2s | F1@3s | 2-3 s | Mean (range) | false alarms / h (1 / 2 / 3 s) |",
             "|---|---|---|---|---|---|---|"]
    for v in ABLATION:
        for kind, suffix in (("argmax", ""), ("rule", ", decision rule")):
            r = variants.get(v, {}).get(kind)
            if r:
                lo, hi = r["mean_range"]
                lines.append(f"| {VARIANT_NAMES[v]} (ours){suffix} | " + " | ".join(f"{x:.4f}" for x in r["f1"])
                             + f" | {(r['f1'][1] + r['f1'][2]) / 2:.4f} | {r['mean']:.4f} ({lo:.4f}-{hi:.4f}) | "
                             + " / ".join(f"{x:.0f}" for x in r["fa"]) + " |")
    lines += paper_rows()
    names = [v for v in ABLATION if v in variants]
    lines += ["", "Mean macro F1 per seed (argmax):", "",
              "| seed | " + " | ".join(VARIANT_NAMES[v] for v in names) + " | validation (DNC-IMM) | order holds |",
              "|---" * (len(names) + 3) + "|"]
    for s in seeds:
        cells = [f"{variants[v]['per_seed'][str(s)]['argmax']['mean']:.4f}" for v in names]
        lines.append(f"| {s} | " + " | ".join(cells) + f" | {summary['validation_mean_macro_f1'][str(s)]:.4f} | "
                     + ("yes" if s in summary["order_holds_in_seeds"] else "no") + " |")
    n_hold = len(summary["order_holds_in_seeds"])
    lines += ["", f"The paper's order (DNC-IMM above Likelihood-only, Transition-only and No Neural IMM in mean "
              f"macro F1) holds in {n_hold} of {len(seeds)} seeds, and "
              + ("holds" if summary["order_holds_in_mean"] else "does not hold") + " in the mean over them. "
              f"Best on the validation recordings: seed {summary['best_seed_by_validation']} "
              f"(seed-{summary['best_seed_by_validation']}/full.pt).", "",
              "Rows marked *paper, real highD* are Byun & Kong's figures on the real highD dataset, shown for "
              "reference only; ours are measured on the data named above."]
    return "\n".join(lines) + "\n"
