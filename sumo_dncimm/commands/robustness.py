"""``sumo-dncimm robustness``: macro F1 and false alarms per hour against position noise.

Runs the model on the test recordings (those it has not seen, or ``--recordings``) once
per noise level, with that noise added to the positions before the features, and writes
``robustness.json``, ``robustness.md`` and the figure ``robustness-noise.png`` / ``.svg``.
"""
from __future__ import annotations

from pathlib import Path

from ..common.errors import InputError
from ..common.files import write_json, write_text
from ..evaluation.robustness import NOISE_SEED, NoiseResult, noise_sweep
from ..model.modelfile import load_model
from ..plots.robustness import plot_robustness
from ..pretrained import pretrained_path
from ..progress import Progress
from ..sensor import check_noise_sd
from ..sources.recording import data_record, open_recordings
from ..training.split import test_recordings

DEFAULT_NOISE = "0,0.01,0.03,0.05"  # [m] the levels of the table


def parse_noise(text: str, option: str = "--noise") -> list[float]:
    """Comma-separated noise levels [m], each a number >= 0 (one line naming the option else)."""
    parts = [p.strip() for p in str(text).split(",")]
    if not parts or any(p == "" for p in parts):
        raise InputError(f"'{text}' is not a comma-separated list of numbers", column=option,
                         expected="noise levels in metres >= 0, e.g. 0,0.01,0.03,0.05")
    levels = []
    for p in parts:
        try:
            levels.append(check_noise_sd(p))
        except ValueError:
            raise InputError(f"'{p}' is not a noise level", column=option,
                             expected="noise levels in metres >= 0, e.g. 0,0.01,0.03,0.05") from None
    return levels


def robustness_markdown(results: list[NoiseResult], label: str) -> str:
    lines = [f"# Robustness to position noise: {label}", "",
             "Gaussian noise of the given sd per axis and frame added to every vehicle's position "
             "before the features; labels from the recordings. Argmax of the posterior, and the "
             "decision rule behind dncimm.intention.", "",
             "| noise [m] | F1@1s | F1@2s | F1@3s | Mean | false alarms / h (1 / 2 / 3 s) | "
             "decision F1@1/2/3 s | decision false alarms / h (1 / 2 / 3 s) |",
             "|---|---|---|---|---|---|---|---|"]
    for r in results:
        m, d = r.metrics, r.metrics.decision
        f1 = [f"{m.horizons[h].macro_f1:.4f}" for h in sorted(m.horizons)]
        fa = " / ".join(f"{m.horizons[h].false_alarms_per_hour:.0f}" for h in sorted(m.horizons))
        df1 = " / ".join(f"{d.horizons[h].macro_f1:.4f}" for h in sorted(d.horizons)) if d else "-"
        dfa = " / ".join(f"{d.horizons[h].false_alarms_per_hour:.0f}" for h in sorted(d.horizons)) if d else "-"
        lines.append(f"| {r.noise_m:g} | " + " | ".join(f1) + f" | {m.mean_macro_f1:.4f} | {fa} | {df1} | {dfa} |")
    return "\n".join(lines) + "\n"


def robustness(data: Path, model_path: Path, noise: str | list[float], out: Path,
               recordings: str | None = None, seed: int = NOISE_SEED) -> list[NoiseResult]:
    levels = parse_noise(noise) if isinstance(noise, str) else [check_noise_sd(v) for v in noise]
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError("is a file", file=out, column="--out", expected="a folder for the results")
    model_path = Path(model_path) if model_path else pretrained_path()
    model, info = load_model(model_path, kind="dncimm")
    recs = open_recordings(data, test_recordings(data, info, recordings))
    tracks = sum(r.table["id"].nunique() for r in recs) * len(levels)
    with Progress(tracks, "robustness", "tracks") as bar:
        results = noise_sweep(model, recs, levels, seed, progress=bar.update)
    label = f"recordings {', '.join(r.rid for r in recs)} of {Path(data).resolve().name}, model {Path(model_path).name}"
    out.mkdir(parents=True, exist_ok=True)
    scored = data_record(Path(data).resolve(), [r.rid for r in recs])
    write_json(out / "robustness.json", {"data": scored["path"], "model": str(model_path),
                                         "model_sha256": info.get("file_sha256"),
                                         "recordings": [r.rid for r in recs], "seed": seed,
                                         "fingerprints": scored["fingerprints"],
                                         "tracks_sha256": scored["tracks_sha256"], "data_digest": scored["digest"],
                                         "results": [r.to_dict() for r in results]})
    md = robustness_markdown(results, label)
    write_text(out / "robustness.md", md)
    plot_robustness(results, out, label)
    print(md)
    return results
