"""Figures and reports from a quick demo run: every figure renders (PNG and SVG), the
case-choosing rules pick what they say, and reports label the paper's rows."""
from __future__ import annotations

import json
import re
import struct
from pathlib import Path

import numpy as np
import pytest

from sumo_dncimm import settings
from sumo_dncimm.cli import main

pytestmark = [pytest.mark.slow, pytest.mark.sumo]


@pytest.fixture(scope="module")
def demo(tmp_path_factory) -> Path:
    """``sumo-dncimm demo --quick`` output: data/, work/, offline-metrics.json (+ report), run/."""
    from sumo_dncimm.torch_threads import one_thread

    out = tmp_path_factory.mktemp("demo")
    with one_thread():  # a few vehicles per step: torch's thread pool only costs time here
        assert main(["demo", "--out", str(out), "--quick"]) == 0
    return out


@pytest.fixture(scope="module")
def figures(demo) -> Path:
    out = demo / "figs"
    assert main(["plot", "all", str(demo), "--out", str(out)]) == 0
    return out


def png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()[:24]
    assert data[:8] == b"\x89PNG\r\n\x1a\n", path
    return struct.unpack(">II", data[16:24])


def check_figure(folder: Path, name: str, min_w: int = 700, min_h: int = 300) -> dict:
    png, svg, side = folder / f"{name}.png", folder / f"{name}.svg", folder / f"{name}.json"
    w, h = png_size(png)
    assert w >= min_w and h >= min_h, (name, w, h)
    assert png.stat().st_size > 20_000, name  # drawn, not an empty canvas
    text = svg.read_text()
    assert "<svg" in text and text.count("<path") > 20, name
    meta = json.loads(side.read_text())
    assert meta["caption"], name
    return meta


def test_plot_all_renders_every_figure_of_a_demo_run(figures):
    for name in ("modes-h2", "calibration-LCR-h2", "ablation-LCR", "confusion-offline", "confusion-run"):
        meta = check_figure(figures, name)
        if name.startswith(("modes", "calibration", "ablation")):
            assert "Chosen by rule" in meta["caption"] or "by rule" in meta["caption"]
    index = (figures / "index.md").read_text()
    assert index.count("![") == 5 and (figures / "index.html").exists()


def _lead_time_walk(pred: np.ndarray, lane: np.ndarray, frames: np.ndarray, cross: int, from_lane: int,
                    label: int, fps: int) -> float:
    """Robust prediction time by walking back from the crossing (independent of the scorer)."""
    k = int(np.searchsorted(frames, cross)) - 1
    n = 0
    while k >= 0 and lane[k] == from_lane and pred[k] == label and n < 10 * fps:
        n += 1
        k -= 1
    return n / fps


def test_mode_figure_cases_follow_the_written_rule(demo, figures):
    from sumo_dncimm.commands.figures import run_source
    from sumo_dncimm.training.samples import lc_samples

    sel = json.loads((figures / "modes-h2.json").read_text())["selection"]
    h = sel["horizon_s"]
    assert h == settings.HEADLINE_HORIZON_S
    hi = settings.HORIZONS_S.index(h)
    item = run_source(demo / "run").items[0]
    rec, t = item.rec, item.rec.table
    pred = np.nan_to_num(item.log_mu[:, hi], nan=-np.inf).argmax(axis=1)
    samples = lc_samples(rec)
    scored = set(zip(samples.loc[samples["horizon"] == hi, "id"], samples.loc[samples["horizon"] == hi, "crossFrame"]))
    for cls, label in (("LCL", 1), ("LCR", 2)):
        cands = []
        for ev in rec.events.itertuples():
            if ev.cls != cls or (ev.id, ev.crossFrame) not in scored:
                continue
            rows = np.flatnonzero(t["id"].to_numpy() == ev.id)
            lead = _lead_time_walk(pred[rows], t["laneId"].to_numpy()[rows], t["frame"].to_numpy()[rows],
                                   ev.crossFrame, ev.fromLane, label, rec.frame_rate)
            cands.append((lead, ev.id, ev.crossFrame))
        correct = sorted(c for c in cands if c[0] > 0)
        chosen = sel["cases"][cls]
        if not correct:
            assert chosen is None or "no scored" in chosen["rule"]
            continue
        lead, vid, cross = correct[(len(correct) - 1) // 2]  # the lower median
        assert chosen["candidates"] == len(correct)
        assert (int(chosen["vehicle"]), chosen["cross_frame"]) == (vid, cross)
        assert chosen["lead_time_s"] == pytest.approx(lead)
    # LK: median mean P(LK) among lane keepers tracked >= 8 s
    changing = set(rec.events["id"])
    means = []
    for vid, g in t.groupby("id"):
        if vid not in changing and len(g) >= 8 * rec.frame_rate:
            means.append((float(np.exp(item.log_mu[g.index.to_numpy(), hi, 0].astype(np.float64)).mean()), vid))
    means.sort()
    assert int(sel["cases"]["LK"]["vehicle"]) == means[(len(means) - 1) // 2][1]


def test_ablation_and_calibration_show_the_same_rule_case(figures):
    abl = json.loads((figures / "ablation-LCR.json").read_text())["selection"]
    cal = json.loads((figures / "calibration-LCR-h2.json").read_text())["selection"]
    assert set(abl["models"]) == {"full", "likelihood-only", "transition-only", "no-neural"}
    assert abl["case"]["class"] == cal["case"]["class"]
    assert abl["case"]["lead_time_s"] > 0 and cal["case"]["lead_time_s"] > 0


def test_subset_runs_equal_the_offline_evaluation(demo):
    from sumo_dncimm.evaluation.offline import run_recording
    from sumo_dncimm.model.modelfile import load_model
    from sumo_dncimm.commands.figures import compute_tracks
    from sumo_dncimm.plots.sources import Posteriors
    from sumo_dncimm.pretrained import pretrained_path
    from sumo_dncimm.sources.recording import load_imported
    from sumo_dncimm.torch_threads import one_thread

    model, _ = load_model(pretrained_path())
    rec = load_imported(next(p for p in (demo / "work").iterdir() if (p / "road.json").exists()))
    with one_thread():
        full = run_recording(model, rec, keep_signals=True)
    item = Posteriors.empty(rec)
    tracks = rec.events["id"].unique()[:3]
    compute_tracks(model, item, tracks)
    rows = np.isin(rec.table["id"].to_numpy(), tracks)
    # float32, other batch sizes (and one torch thread): equal up to summation order
    np.testing.assert_allclose(item.log_mu[rows], full.log_mu[rows], atol=1e-4)
    np.testing.assert_allclose(item.delta[rows], full.delta[rows], atol=1e-4)
    assert np.isnan(item.log_mu[~rows]).all()


def _linked_files_exist(md_path: Path) -> int:
    links = re.findall(r"\]\(([^)]+)\)", md_path.read_text())
    local = [l for l in links if not l.startswith("http")]
    for link in local:
        assert (md_path.parent / link).exists(), (md_path, link)
    return len(local)


@pytest.mark.parametrize("where", ["", "run"])
def test_reports_label_the_papers_rows_and_link_existing_figures(demo, where):
    folder = demo / where if where else demo
    md = (folder / "report.md").read_text()
    html = (folder / "report.html").read_text()
    ours, _, rest = md.partition("Reference only: the paper's results on real highD")
    assert "paper" not in ours.split("## Macro F1")[1], "paper rows mixed into this run's table"
    assert "(this run)" in ours
    paper_table = rest.split("\n\n")[1]
    assert all("(paper, real highD)" in line for line in paper_table.splitlines()[2:])
    assert "model sha256" in md and "version torch" in md
    assert _linked_files_exist(folder / "report.md") >= 4  # PNG + SVG of at least two figures
    assert html.startswith("<!DOCTYPE html>") and "<img src=" in html and 'class="paper"' in html


def test_sweep_figure_from_a_sweep_folder(tmp_path):
    from sumo_dncimm.torch_threads import one_thread

    out = tmp_path / "sweep"
    with one_thread():
        assert main(["sweep", "--network", "highway2x2", "--demands", "1200,1800", "--minutes", "0.1",
                     "--out", str(out)]) == 0
    assert main(["plot", "sweep", str(out), "--out", str(tmp_path / "f")]) == 0
    check_figure(tmp_path / "f", "sweep-density")
    assert (out / "report.md").exists() and (out / "report-figures" / "sweep-density.png").exists()


def test_bad_plot_input_is_one_line_and_exit_2(demo, tmp_path, capsys):
    assert main(["plot", "nonsense", str(demo)]) == 2
    assert "unknown figure kind 'nonsense'" in capsys.readouterr().err
    assert main(["plot", "confusion", str(tmp_path / "missing.json")]) == 2
    assert "missing.json: not found" in capsys.readouterr().err
    assert main(["plot", "modes", str(demo / "work")]) == 2
    assert "--model" in capsys.readouterr().err
    (tmp_path / "bad.json").write_text('{"horizons": {"1": {"confusion": [[1, 2]]}}}')
    assert main(["plot", "confusion", str(tmp_path / "bad.json")]) == 2
    err = capsys.readouterr().err.strip()
    assert "horizons.1.confusion" in err and len(err.splitlines()) == 1


def test_ablation_report_from_variant_models(demo, tmp_path):
    """The ablate command's report, fed with the shipped variants scored on the demo data
    (training them here would cost minutes; ablate's own run is tested elsewhere)."""
    from sumo_dncimm.commands.evaluate import evaluate_model
    from sumo_dncimm.commands.ablate import write_ablation_report
    from sumo_dncimm.commands.figures import default_variant_paths, variant_models
    from sumo_dncimm.torch_threads import one_thread

    work = demo / "work"
    rid = next(p.name for p in work.iterdir() if (p / "road.json").exists())
    results = {}
    with one_thread():
        for variant, (path, _, _) in variant_models(default_variant_paths()).items():
            m = evaluate_model(work, path, tmp_path / f"{variant}.metrics.json", rid, quiet=True, report=False)
            results[variant] = {"metrics": m, "train_seconds": 0.0, "best_epoch": 0, "model": str(path)}
    assert not (tmp_path / "report.md").exists()  # report=False: ablate writes its own
    md = write_ablation_report(tmp_path, results, {"train": ["-"], "val": ["-"], "test": [rid]}, work, "the demo data",
                         1, 0, 0.5).read_text()
    ours, _, paper = md.partition("Reference only: the paper's results on real highD")
    assert ours.count("(this run) |") == 4 and "paper" not in ours.split("## Macro F1")[1]
    assert paper.count("(paper, real highD)") == 4
    check_figure(tmp_path / "report-figures", "ablation-LCR")
    assert _linked_files_exist(tmp_path / "report.md") >= 4
