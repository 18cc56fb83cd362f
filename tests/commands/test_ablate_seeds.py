"""ablate --seeds: the summary over seeds (mean, range, where the paper's order holds) and
the seed chosen on validation, on hand-made scores (training five variants per seed here
would cost minutes)."""
from __future__ import annotations

import json
from types import SimpleNamespace

import pytest

from sumo_dncimm.cli import main
from sumo_dncimm.commands import ablate as ab

# mean macro F1 per (variant, seed); per-horizon F1 = mean + (-0.01, 0, +0.01)
MEANS = {"full": {0: 0.93, 1: 0.95}, "likelihood-only": {0: 0.94, 1: 0.92},
         "transition-only": {0: 0.90, 1: 0.91}, "no-neural": {0: 0.46, 1: 0.46}, "direct": {0: 0.92, 1: 0.97}}


def _metrics(mean: float, fa: float, rule: bool = True):
    h = {k: SimpleNamespace(macro_f1=mean + d, false_alarms_per_hour=fa * k) for k, d in ((1, -0.01), (2, 0.0), (3, 0.01))}
    return SimpleNamespace(horizons=h, mean_macro_f1=mean,
                           decision=_metrics(mean - 0.005, fa / 2, rule=False) if rule else None)


def _runs():
    return {s: {v: {"metrics": _metrics(m[s], 10.0 * (s + 1))} for v, m in MEANS.items()} for s in (0, 1)}


def test_summary_means_ranges_order_and_validation_choice():
    summary = ab.seeds_summary(_runs(), {0: 0.91, 1: 0.93})
    full = summary["variants"]["full"]
    assert full["argmax"]["mean"] == pytest.approx(0.94)
    assert full["argmax"]["mean_range"] == pytest.approx([0.93, 0.95])
    assert full["argmax"]["f1"] == pytest.approx([0.93, 0.94, 0.95])
    assert full["argmax"]["fa"] == pytest.approx([15.0, 30.0, 45.0])  # (10 + 20) / 2 at 1 s, x2, x3
    assert full["rule"]["mean"] == pytest.approx(0.935) and full["rule"]["fa"][0] == pytest.approx(7.5)
    # seed 0: Likelihood-only (0.94) above DNC-IMM (0.93); seed 1 holds; the mean 0.94 vs 0.93 holds
    assert summary["order_holds_in_seeds"] == [1] and summary["order_holds_in_mean"] is True
    assert summary["best_seed_by_validation"] == 1
    md = ab.seeds_markdown(summary, "hand-made scores")
    assert "holds in 1 of 2 seeds, and holds in the mean" in md
    assert "| DNC-IMM (ours) | 0.9300 | 0.9400 | 0.9500 | 0.9450 | 0.9400 (0.9300-0.9500) | 15 / 30 / 45 |" in md
    header = next(line for line in md.splitlines() if line.startswith("| Method"))
    for line in md.splitlines():  # our rows and the paper's have the header's columns
        if "(ours)" in line or "(paper, real highD)" in line:
            assert line.count("|") == header.count("|"), line
    assert "| 0 | 0.9300 | 0.9400 | 0.9000 | 0.4600 | 0.9200 | 0.9100 | no |" in md
    assert "(paper, real highD)" in md


def test_order_fails_in_the_mean_when_a_single_correction_leads():
    runs = _runs()
    runs[1]["transition-only"]["metrics"] = _metrics(0.99, 5.0)
    summary = ab.seeds_summary(runs, {0: 0.95, 1: 0.93})
    assert summary["order_holds_in_seeds"] == [] and summary["order_holds_in_mean"] is False
    assert summary["best_seed_by_validation"] == 0
    assert "holds in 0 of 2 seeds, and does not hold in the mean" in ab.seeds_markdown(summary, "x")


def test_ablate_seeds_runs_each_seed_in_its_folder(monkeypatch, tmp_path):
    calls = []

    def fake_ablate(data, out, epochs, seed, recordings, val, lk_ratio, average_last):
        calls.append((out.name, seed, epochs, recordings, val, average_last))
        return _runs()[seed]

    monkeypatch.setattr(ab, "ablate", fake_ablate)
    monkeypatch.setattr(ab, "_validation_f1", lambda path: {"seed-0": 0.9, "seed-1": 0.8}[path.parent.name])
    ab.ablate_seeds(tmp_path / "data", tmp_path / "out", [0, 1], 3, "01-04", "05", average_last=2)
    assert calls == [("seed-0", 0, 3, "01-04", "05", 2), ("seed-1", 1, 3, "01-04", "05", 2)]
    written = json.loads((tmp_path / "out" / "ablation.json").read_text())
    assert written["seeds"] == [0, 1] and written["best_seed_by_validation"] == 0
    assert "Ablation over 2 seeds (0, 1)" in (tmp_path / "out" / "ablation.md").read_text()


@pytest.mark.parametrize("text", ["0,x", "2-1", "-1", "0,0", "0-25", ""])
def test_bad_seed_lists_are_refused_with_the_option_named(text, tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["ablate", str(tmp_path), "--out", str(tmp_path / "o"), "--seeds", text])
    assert exc.value.code == 2 and "--seeds" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_seed_lists_parse():
    from sumo_dncimm.cli import _seed_list
    assert _seed_list("0-2") == [0, 1, 2] and _seed_list("0,1,5") == [0, 1, 5] and _seed_list("3, 1-2") == [3, 1, 2]
