"""Component ablation for one lane change (the paper's qualitative ablation figure):
the posterior of the true class under DNC-IMM, Likelihood-only, Transition-only and No
Neural IMM, (a) at the scored sample of each horizon (h s before the crossing, that
horizon's IMM) and (b-d) over the time before the crossing, one panel per horizon."""
from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.lines import Line2D

from .. import settings
from ..common.errors import InputError
from ..commands.evaluate import VARIANT_NAMES
from ..model.dncimm import VARIANTS
from .cases import Case, choose_lane_change, ensure_lane_change_posteriors
from .common import VARIANT_COLOURS, VARIANT_STYLES, FigureFile, new_figure, save, short_hash, threshold_and_crossing
from .sources import Posteriors, Source, from_data, load_model_file, run_tracks

BEFORE_S = 6.0  # [s] shown before the crossing
AFTER_S = 1.0  # [s] shown after it


def variant_models(paths) -> dict[str, tuple[Path, object, dict]]:
    """``{variant: (path, model, info)}`` from model files or folders of them (e.g. the
    output of ``sumo-dncimm ablate`` or the shipped ``pretrained/`` folder); the variant
    is read from each file, so names and order do not matter."""
    from ..model.modelfile import read_payload

    files: list[Path] = []
    for p in paths:
        p = Path(p)
        if p.is_dir():
            files += sorted(p.glob("*.pt"))
        elif p.exists():
            files.append(p)
        else:
            raise InputError("not found", file=p, expected="a model file or a folder of model files")
    found: dict[str, tuple[Path, object, dict]] = {}
    for f in files:
        payload = read_payload(f)
        variant = payload.get("variant")
        if payload.get("kind") != "dncimm" or variant not in VARIANTS:
            continue  # e.g. the direct classifier of an ablation folder
        if variant in found:
            raise InputError(f"two models of variant {variant!r}: {found[variant][0]} and {f}", file=f,
                             expected="one model file per variant")
        model, info = load_model_file(f)
        found[variant] = (f, model, info)
    if "full" not in found:
        raise InputError("no full DNC-IMM among the models", file=", ".join(map(str, paths)) or "--models",
                         expected="model files of the variants, including 'full' (e.g. an 'ablate' output folder)")
    return found


def default_variant_paths() -> list[Path]:
    """The shipped model and variant files, those present."""
    from ..pretrained import MODEL_FILE

    folder = MODEL_FILE.parent
    names = [MODEL_FILE.name] + [f"variant-{v}.pt" for v in VARIANTS if v != "full"]
    return [folder / n for n in names if (folder / n).exists()]


def _true_class_posterior(item: Posteriors, rows: np.ndarray, hi: int, cls: str) -> np.ndarray:
    return np.exp(item.log_mu[rows, hi, settings.MODES.index(cls)].astype(np.float64))


def plot_ablation(data: Path, models: dict, out: Path, cls: str = "LCR",
                  recordings: str | None = None, h: int = settings.HEADLINE_HORIZON_S,
                  name: str | None = None, source: Source | None = None) -> FigureFile:
    """Draw the ablation figure for one ``cls`` lane change of ``data`` (default: the full
    model's test split). ``models``: from :func:`variant_models`. The case is chosen with
    the full model by the rule of :mod:`.cases` at horizon ``h``, among lane changes
    scored at all three horizons."""
    full_path, full, info = models["full"]
    if source is None:
        source = from_data(Path(data), full_path, recordings, full, info)
    ensure_lane_change_posteriors(source)
    case = choose_lane_change(source, cls, h, scored_at=settings.HORIZONS_S)
    asked = cls
    if case is None:  # e.g. no LCR in a small test set: the other direction, said in the caption
        cls = "LCL" if cls == "LCR" else "LCR"
        case = choose_lane_change(source, cls, h, scored_at=settings.HORIZONS_S)
    if case is None:
        raise InputError("no lane change scored at all three horizons", file=data,
                         expected="recordings with lane changes that have 4 s in the lane being left")
    item = source.items[case.item]
    runs: dict[str, Posteriors] = {"full": item}
    for variant in VARIANTS:
        if variant != "full" and variant in models:
            post = Posteriors(item.rec, np.full_like(item.log_mu, np.nan), _ctx=item.context())
            run_tracks(models[variant][1], post, [case.vehicle], keep_signals=False)
            runs[variant] = post
    fig = _draw(runs, case, cls, source.label)
    missing = [VARIANT_NAMES[v] for v in VARIANTS if v not in runs]
    caption = (f"Component ablation for one {cls} lane change ({case.describe()}; {source.label}). "
               f"(a) posterior of the true class {cls} at the scored sample of each horizon (h s before "
               "the crossing, that horizon's IMM) with the predicted class above each bar; (b-d) the same "
               "posterior over time for the 3, 2 and 1 s horizon IMMs; dotted: 0.5 threshold, dashed: the "
               f"crossing. Case chosen with the full DNC-IMM by rule: {case.rule}, among lane changes "
               "scored at all three horizons."
               + (f" No {asked} lane change qualified, so an {cls} is shown." if asked != cls else "")
               + (f" Not available: {', '.join(missing)}." if missing else ""))
    selection = {"case": case.to_dict(), "asked_class": asked, "horizon_s": h,
                 "models": {v: {"file": str(models[v][0]), "sha256": models[v][2].get("file_sha256")}
                            for v in runs}}
    return save(fig, out, name or f"ablation-{cls}", "ablation", caption, selection)


def _draw(runs: dict[str, Posteriors], case: Case, cls: str, label: str):
    item = runs["full"]
    rows = item.track_rows(case.vehicle)
    frames = item.rec.table["frame"].to_numpy()[rows]
    fps = item.rec.frame_rate
    t = (frames - case.cross_frame) / fps
    window = (t >= -BEFORE_S) & (t <= AFTER_S)
    cross_row = rows[np.searchsorted(frames, case.cross_frame)]
    horizons = sorted(settings.HORIZONS_S, reverse=True)  # 3, 2, 1 s: earliest first, as time runs
    fig = new_figure(12.5, 7.2)
    grid = fig.add_gridspec(2, 3, height_ratios=[1, 1])
    ax_bar = fig.add_subplot(grid[0, :])
    time_axes = [fig.add_subplot(grid[1, k]) for k in range(3)]
    for ax in time_axes[1:]:
        ax.sharey(time_axes[0])
        ax.tick_params(labelleft=False)
    variants = list(runs)
    width = 0.8 / len(variants)
    for k, v in enumerate(variants):
        post = runs[v]
        xs, ys, preds = [], [], []
        for j, h in enumerate(horizons):
            hi = settings.HORIZONS_S.index(h)
            row = cross_row - int(round(h * fps))
            xs.append(j + (k - (len(variants) - 1) / 2) * width)
            ys.append(float(_true_class_posterior(post, np.array([row]), hi, cls)[0]))
            preds.append(settings.MODES[int(np.argmax(post.log_mu[row, hi]))])
        bars = ax_bar.bar(xs, ys, width * 0.92, color=VARIANT_COLOURS[v], label=VARIANT_NAMES[v],
                          alpha=0.9 if v == "full" else 0.75)
        for b, p in zip(bars, preds):
            ax_bar.text(b.get_x() + b.get_width() / 2, b.get_height() + 0.015, p, ha="center",
                        va="bottom", fontsize=7.5, color="0.1" if p == cls else "#c0392b",
                        fontweight="bold" if p == cls else "normal")
        for ax, h in zip(time_axes, horizons):
            hi = settings.HORIZONS_S.index(h)
            ax.plot(t[window], _true_class_posterior(post, rows[window], hi, cls), color=VARIANT_COLOURS[v],
                    ls=VARIANT_STYLES[v], lw=1.9 if v == "full" else 1.4)
    ax_bar.set_xticks(range(len(horizons)), [f"{h} s before the crossing\n({h} s IMM)" for h in horizons])
    ax_bar.set_ylim(0, 1.1)
    ax_bar.set_ylabel(f"P({cls}) at the sample [-]")
    ax_bar.axhline(0.5, color="0.35", lw=0.9, ls=":")
    ax_bar.set_title("(a) posterior of the true class at each horizon's scored sample "
                     "(text: predicted class, red = wrong)", fontsize=10)
    # No legend here: it would hide the class labels of bars near 1; the figure legend maps colours.
    ax_bar.grid(axis="y", alpha=0.25)
    for k, (ax, h) in enumerate(zip(time_axes, horizons)):
        threshold_and_crossing(ax)
        ax.axvline(-h, color="0.55", lw=0.9, ls="-.", zorder=1)
        ax.set_title(f"({'bcd'[k]}) {h} s horizon IMM", fontsize=10)
        ax.set_xlabel("time relative to the lane crossing [s]")
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.25)
    time_axes[0].set_ylabel(f"P({cls}) [-]")
    handles = [Line2D([], [], color=VARIANT_COLOURS[v], ls=VARIANT_STYLES[v], lw=1.6, label=VARIANT_NAMES[v])
               for v in variants]
    handles += [Line2D([], [], color="0.55", ls="-.", lw=0.9, label="scored sample (h s before)"),
                Line2D([], [], color="0.15", ls="--", lw=1.1, label="lane crossing")]
    fig.legend(handles=handles, loc="outside lower center", ncol=len(handles), fontsize=8.5, frameon=False)
    fig.suptitle(f"Component ablation: {cls} of recording {case.rid}, vehicle {case.vehicle_label} "
                 f"(crossing at frame {case.cross_frame}); {label}", fontsize=11)
    return fig


def models_caption(models: dict) -> str:
    return ", ".join(f"{VARIANT_NAMES[v]} {short_hash(models[v][2].get('file_sha256'))}" for v in models)
