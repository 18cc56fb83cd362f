"""Training samples: lane keeping drawn across every lane-keeping frame (no SUMO: the
hand-written recording of tests/highd_rows.py)."""
import numpy as np
import pytest

from highd_rows import write_recording
from sumo_dncimm import settings
from sumo_dncimm.sources.recording import open_recordings
from sumo_dncimm.training.samples import (LABELS, lane_keeping_rows, recording_samples,
                                          stratified_rows, training_samples)
from sumo_dncimm.training.train import sample_weights


@pytest.fixture()
def rec(tmp_path):
    return open_recordings(write_recording(tmp_path / "data"))[0]


def test_stratified_rows_take_one_from_each_stratum():
    cand = np.arange(100, 200)
    picked = stratified_rows(cand, 10, np.random.default_rng(0))
    assert len(picked) == 10 and len(np.unique(picked)) == 10
    assert np.array_equal(np.sort((picked - 100) // 10), np.arange(10))  # one per tenth
    assert np.array_equal(stratified_rows(cand, 500, np.random.default_rng(0)), cand)


def test_lane_keeping_samples_cover_every_track_from_start_to_end(rec):
    s = training_samples(rec, lk_ratio=30.0, seed=1)
    lk = s[s["label"] == LABELS["LK"]]
    frames = rec.table["frame"].to_numpy()
    hist = int(round(settings.HISTORY_S * rec.frame_rate))
    ok = lane_keeping_rows(rec, settings.TRAIN_SETTLE_AFTER_S) & (frames - hist >= frames[rec.track_start()])
    rows = lk["row"].to_numpy()
    assert ok[rows].all()  # never near a crossing, always with 1 s of history
    for hi in range(len(settings.HORIZONS_S)):
        picked = np.sort(lk.loc[lk["horizon"] == hi, "row"].to_numpy())
        n_lc = int(((s["horizon"] == hi) & (s["label"] != 0)).sum())
        assert len(picked) == min(30 * n_lc, ok.sum())
        cand = np.flatnonzero(ok)
        pos = np.searchsorted(cand, picked)
        assert np.diff(np.r_[-1, pos, len(cand)]).max() <= 2 * len(cand) / len(picked) + 1
        width = len(cand) / len(picked)  # candidates per stratum
        for tid in np.unique(rec.table["id"].to_numpy()[cand]):
            mine = np.flatnonzero(rec.table["id"].to_numpy()[cand] == tid)  # positions in cand
            got = pos[np.isin(pos, mine)]
            assert len(got) >= int(len(mine) / width) - 1, tid  # in proportion to its length
            # a stratum that straddles the track's first (last) candidate may pick the
            # neighbouring track's row: the first pick lies within two strata of the start
            assert got.min() - mine[0] <= 2 * width + 1 and mine[-1] - got.max() <= 2 * width + 1, tid
    # settling into the new lane (from one training window after the crossing) is lane
    # keeping too, and no LK window reaches back over a crossing
    assert settings.TRAIN_SETTLE_AFTER_S >= settings.TRAIN_WINDOW_S
    ids = rec.table["id"].to_numpy()
    for _, ev in rec.events.iterrows():
        since = frames[rows] - ev["crossFrame"]
        mine = ids[rows] == ev["id"]
        assert not (mine & (since >= 0) & (since < settings.TRAIN_WINDOW_S * rec.frame_rate)).any()
    ev = rec.events.iloc[0]
    since = frames[rows] - ev["crossFrame"]
    settling = (ids[rows] == ev["id"]) & (since >= 0) & (since < settings.SETTLE_AFTER_S * rec.frame_rate)
    assert settling.any()


def test_scoring_keeps_the_published_protocol(rec):
    """The samples that are scored stay LK = (LCL + LCR) / 2 per horizon."""
    s = recording_samples(rec)
    for hi in range(len(settings.HORIZONS_S)):
        h = s[s["horizon"] == hi]
        assert (h["label"] == 0).sum() == round(settings.LK_RATIO * (h["label"] != 0).sum())


def test_lk_weights_sum_to_the_share_of_the_lc_weight():
    label = np.array([0] * 30 + [1] * 6 + [2] * 4)
    w = sample_weights(label, 0.5)
    assert w[label != 0].tolist() == [1.0] * 10
    assert w[label == 0].sum() == pytest.approx(0.5 * 10)


def test_the_recorded_settings_name_the_training_lk_ratio_not_the_scoring_one():
    from sumo_dncimm.commands.train import training_settings
    from sumo_dncimm.training.train import TrainConfig

    cfg = training_settings(TrainConfig(variant="full", epochs=3, lk_loss_share=0.7, lambda_lk_path=0.2), 2.0)
    assert cfg.training.train_lk_ratio == 2.0 and cfg.training.lk_ratio == 0.5  # scoring: LK = (LCL + LCR) / 2
    assert cfg.training.lk_loss_share == 0.7 and cfg.training.lambda_lk_path == 0.2 and cfg.training.epochs == 3


def test_training_threads_from_the_environment_else_one(monkeypatch):
    import pytest

    from sumo_dncimm import settings
    from sumo_dncimm.common.errors import InputError
    from sumo_dncimm.training.train import train_threads

    monkeypatch.setattr(settings, "TRAIN_THREADS", None)
    monkeypatch.delenv("SUMO_DNCIMM_TRAIN_THREADS", raising=False)
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    assert train_threads() == 1  # one thread unless asked (see its docstring: two ran slower here)
    monkeypatch.setenv("SUMO_DNCIMM_TRAIN_THREADS", "2")
    assert train_threads() == 2
    for bad in ("0", "two", "-3"):
        monkeypatch.setenv("SUMO_DNCIMM_TRAIN_THREADS", bad)
        with pytest.raises(InputError, match="SUMO_DNCIMM_TRAIN_THREADS"):
            train_threads()
    monkeypatch.setattr(settings, "TRAIN_THREADS", 3)  # the configuration wins
    assert train_threads() == 3
