"""Time and memory per stage, from the jobs' records and the runs' stage entries."""
from __future__ import annotations

import json

from ...common.files import write_json, write_text
from .plan import STAGE_TITLES, Layout, job_names


def stage_timings(layout: Layout, plan: dict) -> list[dict]:
    """Per stage: jobs, elapsed wall time (summed over the runs that did its jobs), the jobs'
    wall and CPU time, and the largest peak resident memory of any of its processes."""
    phases = []
    if (layout.out / "phases.jsonl").exists():
        phases = [json.loads(ln) for ln in (layout.out / "phases.jsonl").read_text().splitlines() if ln.strip()]
    rows = []
    for stage, names in job_names(plan).items():
        recs = [json.loads(layout.done_file(n).read_text()) for n in names if layout.is_done(n)]
        if not recs:
            continue
        peak = max(recs, key=lambda r: r["peak_rss_mb"])
        rows.append({"stage": stage, "jobs": len(names), "finished": len(recs),
                     "elapsed_s": sum(p["elapsed_s"] for p in phases if p["stage"] == stage),
                     "job_wall_s": sum(r["wall_s"] for r in recs), "job_cpu_s": sum(r["cpu_s"] for r in recs),
                     "max_job_wall_s": max(r["wall_s"] for r in recs),
                     "peak_rss_mb": peak["peak_rss_mb"], "peak_rss_job": peak["job"]})
    return rows


def timings_markdown(rows: list[dict], note: str = "") -> str:
    lines = ["| stage | jobs | elapsed [min] | jobs' wall [min] | jobs' CPU [min] | longest job [min] | "
             "peak resident memory [MB] (job) |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {STAGE_TITLES[r['stage']]} | {r['finished']}/{r['jobs']} | {r['elapsed_s'] / 60:.1f} | "
                     f"{r['job_wall_s'] / 60:.1f} | {r['job_cpu_s'] / 60:.1f} | {r['max_job_wall_s'] / 60:.1f} | "
                     f"{r['peak_rss_mb']:.0f} ({r['peak_rss_job']}) |")
    if rows:
        lines.append(f"| **all** | | **{sum(r['elapsed_s'] for r in rows) / 60:.1f}** | "
                     f"{sum(r['job_wall_s'] for r in rows) / 60:.1f} | {sum(r['job_cpu_s'] for r in rows) / 60:.1f} | "
                     f"| {max(r['peak_rss_mb'] for r in rows):.0f} |")
    return "\n".join(lines) + ("\n\n" + note if note else "") + "\n"


def write_timings(layout: Layout, plan: dict, orchestrator_rss: float | None = None) -> None:
    rows = stage_timings(layout, plan)
    note = ("Elapsed: wall time of the stage as `reproduce` ran it (summed over resumed runs); jobs' wall and "
            "CPU: summed over the stage's processes; peak resident memory: the largest of any one job process "
            "(ru_maxrss).")
    if orchestrator_rss is not None:
        note += f" The `reproduce` process itself: peak {orchestrator_rss:.0f} MB (this run)."
    write_json(layout.out / "timings.json", {"stages": rows, "reproduce_peak_rss_mb": orchestrator_rss})
    write_text(layout.out / "timings.md", "# Time and memory per stage\n\n" + timings_markdown(rows, note))
