"""The paper-style tables: macro F1 per horizon of this run, the paper's real-highD rows
beside (labelled as such), and the per-horizon detail printed in the terminal."""
from __future__ import annotations

from ..evaluation.metrics import Metrics, speed_bin_label

PAPER_HIGHD = {  # the paper's figures on REAL highD (Byun & Kong), to set beside ours
    "DNC-IMM": (0.9726, 0.9567, 0.8804),
    "Likelihood-only": (0.9600, 0.9500, 0.8767),
    "Transition-only": (0.9578, 0.9395, 0.8426),
    "No Neural IMM": (0.5335, 0.5430, 0.4487),
}


def false_alarms_cell(metrics: Metrics) -> str:
    """False alarms per hour of lane keeping of the 1 / 2 / 3 s IMMs, in one cell."""
    h = metrics.horizons
    return " / ".join(f"{h[k].false_alarms_per_hour:.0f}" if k in h else "-" for k in (1, 2, 3))


def table_row(name: str, metrics: Metrics) -> str:
    h = metrics.horizons
    cells = [f"{h[k].macro_f1:.4f}" if k in h else "-" for k in (1, 2, 3)]
    cells.append(f"{_nan(metrics.macro_f1_2_3s):.4f}")
    cells.append(f"{metrics.mean_macro_f1:.4f}")
    cells.append(false_alarms_cell(metrics))
    return f"| {name} | " + " | ".join(cells) + " |"


def table_rows(name: str, metrics: Metrics) -> list[str]:
    """The run's row (argmax of the posterior) and, when scored, the decision rule's."""
    rows = [table_row(name, metrics)]
    if metrics.decision is not None:
        rows.append(table_row(f"{name}, decision rule", metrics.decision))
    return rows


TABLE_HEADER = ("| Method | F1@1s | F1@2s | F1@3s | 2-3 s | Mean | false alarms / h (1 / 2 / 3 s) |\n"
                "|---|---|---|---|---|---|---|")


def paper_rows() -> list[str]:
    rows = []
    for name, (a, b, c) in PAPER_HIGHD.items():
        rows.append(f"| {name} (paper, real highD) | {a:.4f} | {b:.4f} | {c:.4f} | "
                    f"{(b + c) / 2:.4f} | {(a + b + c) / 3:.4f} | not reported |")
    return rows


def _nan(value: float | None) -> float:
    return float("nan") if value is None else value


def format_report(name: str, metrics: Metrics) -> str:
    """The paper-like table plus per-horizon detail, for the terminal."""
    lines = [TABLE_HEADER, *table_rows(name, metrics), *paper_rows(), ""]
    lines.append("| horizon | F1 LK | F1 LCL | F1 LCR | support LK/LCL/LCR | robust pred. time (median) | false alarms / h | "
                 "reversed after crossing | ECE |")
    lines.append("|---|---|---|---|---|---|---|---|---|")
    for h, m in metrics.horizons.items():
        sup = m.support
        lines.append(f"| {h} s | {m.f1['LK']:.3f} | {m.f1['LCL']:.3f} | {m.f1['LCR']:.3f} | "
                     f"{sup['LK']}/{sup['LCL']}/{sup['LCR']} | "
                     f"{m.robust_prediction_time_s.median:.2f} s | "
                     f"{m.false_alarms_per_hour:.1f} | {m.reversed_after_crossing:.0%} | {m.ece:.3f} |")
    speed = speed_recall_lines(metrics)
    if speed:
        lines += ["", *speed]
    if metrics.data:  # which copy of the data: compare digests before comparing scores
        lines.append(f"\ndata: {len(metrics.data['fingerprints'])} recordings of {metrics.data['path']}, "
                     f"digest {metrics.data['digest']}")
    return "\n".join(lines)


def speed_recall_cell(bins: list[dict]) -> str:
    """``0.79 (100) / 0.88 (65) / 1.00 (54)``: recall (samples) per lateral-speed bin."""
    return " / ".join(f"{b['recall']:.2f} ({b['samples']})" if b["samples"] else "- (0)" for b in bins)


def speed_recall_lines(metrics: Metrics) -> list[str]:
    """Lane-change recall by lateral speed toward the target at the sample, per horizon
    (none for metrics files written before it was scored)."""
    bins = {h: m.recall_by_lateral_speed for h, m in metrics.horizons.items() if m.recall_by_lateral_speed}
    if not bins:
        return []
    first = next(iter(bins.values()))  # labels as the file binned them
    labels = " / ".join(speed_bin_label(b["from"], b["to"]) for b in first)
    lines = [f"| horizon | lane-change recall (samples) at lateral speed toward the target {labels} m/s |",
             "|---|---|"]
    lines += [f"| {h} s | {speed_recall_cell(b)} |" for h, b in bins.items()]
    lines.append("(the recording's own lateral velocity at the sample; below 0.1 m/s the vehicle does not "
                 "move sideways yet: what is recalled there came from its context)")
    return lines


def horizon_columns(metrics: Metrics) -> dict:
    """The per-horizon columns of a run's row in ``sweep.csv`` and ``batch.csv``: macro F1,
    false alarms per hour of lane keeping beside it, the median robust prediction time and,
    when scored, SUMO's own wish."""
    row = {}
    for h, m in metrics.horizons.items():
        row[f"macro_f1_{h}s"] = m.macro_f1
        row[f"false_alarms_per_h_{h}s"] = m.false_alarms_per_hour
        row[f"robust_time_{h}s"] = m.robust_prediction_time_s.median
    if metrics.decision is not None:
        for h, m in metrics.decision.horizons.items():
            row[f"decision_macro_f1_{h}s"] = m.macro_f1
            row[f"decision_false_alarms_per_h_{h}s"] = m.false_alarms_per_hour
    if metrics.sumo_own_wish is not None:
        for h, m in metrics.sumo_own_wish.horizons.items():
            row[f"sumo_wish_macro_f1_{h}s"] = m.macro_f1
    return row


def lane_changes_scored(metrics: Metrics) -> int:
    """Lane changes with a sample at the first horizon."""
    support = next(iter(metrics.horizons.values())).support
    return int(support["LCL"] + support["LCR"])
