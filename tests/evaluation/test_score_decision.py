"""Scores of the argmax and of the decision rule (no SUMO: the hand-written recording)."""
import numpy as np
import pytest

from highd_rows import write_recording
from sumo_dncimm import settings
from sumo_dncimm.evaluation.score import score
from sumo_dncimm.sources.recording import open_recordings
from sumo_dncimm.training.samples import lane_keeping_rows


@pytest.fixture()
def rec(tmp_path):
    return open_recordings(write_recording(tmp_path / "data"))[0]


def _log_mu(n, H=3):
    p = np.tile(np.array([0.9, 0.05, 0.05]), (n, H, 1))
    return np.log(p)


def test_a_wavering_posterior_is_many_false_alarms_of_the_argmax_and_one_of_the_rule(rec):
    """On a lane keeper (after the warm-up) LCL wavers around 0.5 for 10 frames: five
    onsets of the argmax, one alarm of the rule (declared at 0.65, held above P_OFF);
    a weak blip below P_ON raises an alarm of the argmax only."""
    lm = _log_mu(len(rec.table))
    lk = np.flatnonzero(lane_keeping_rows(rec) & (rec.table["id"].to_numpy() == 3))
    waver = lk[60:70]
    lm[waver[0::2]] = np.log([0.3, 0.65, 0.05])
    lm[waver[1::2]] = np.log([0.55, 0.4, 0.05])
    lm[lk[120]] = np.log([0.43, 0.52, 0.05])
    m = score([rec], [lm])
    for h in settings.HORIZONS_S:
        assert m.horizons[h].false_alarms == 6
        assert m.decision.horizons[h].false_alarms == 1
    d = m.to_dict()
    assert d["decision"]["horizons"]["2"]["false_alarms"] == 1


def test_reversed_after_crossing_counts_the_opposite_direction_in_the_settle_window(rec):
    """Both events are LCL; an LCR prediction 0.4 s after the first crossing is a reversal
    (1 of 2), an LCR 3.2 s after (past SETTLE_AFTER_S) or an LCL after it is not."""
    from sumo_dncimm.evaluation.metrics import reversed_after_crossing

    # golden values, by hand: rows c, c+1, ...; label 1 (LCL) reversed by a 2 (LCR) only
    pred = np.array([[1, 1, 2, 0], [1, 1, 1, 1], [0, 2, 2, 2], [1, 0, 0, 0]])
    valid = np.array([[1, 1, 1, 1], [1, 1, 1, 1], [1, 0, 0, 0], [1, 1, 1, 1]], bool)
    assert reversed_after_crossing(pred, valid, np.array([1, 1, 1, 2])).tolist() == [True, False, False, True]

    lm = _log_mu(len(rec.table))
    ev = rec.events
    rows, _ = rec.tracks.row_of(ev["id"].to_numpy(), ev["crossFrame"].to_numpy())
    lm[rows[0] + 10] = np.log([0.1, 0.1, 0.8])  # LCR 0.4 s after an LCL crossing
    lm[rows[1] + 80] = np.log([0.1, 0.1, 0.8])  # 3.2 s after: settled, not counted
    lm[rows[1] + 5] = np.log([0.1, 0.8, 0.1])  # the same direction again: not a reversal
    m = score([rec], [lm])
    for h in settings.HORIZONS_S:
        assert m.horizons[h].reversed_after_crossing == 0.5
    assert m.to_dict()["horizons"]["1"]["reversed_after_crossing"] == 0.5


def test_recall_by_lateral_speed_bins_the_lane_change_samples_by_their_motion_toward_the_target():
    """Golden values by hand: LK samples are left out; 0.1 and 0.3 open the next bin; a
    lane change moving away from its target falls in the first bin."""
    from sumo_dncimm.evaluation.metrics import recall_by_lateral_speed, speed_bins_text

    y_true = np.array([0, 1, 1, 2, 2, 1, 2, 1])
    y_pred = np.array([1, 1, 0, 2, 2, 0, 2, 1])
    v = np.array([0.5, 0.05, -0.2, 0.1, 0.29, 0.3, 0.9, 0.4])
    bins = recall_by_lateral_speed(y_true, y_pred, v)
    assert [(b["from"], b["to"], b["samples"]) for b in bins] == [(None, 0.1, 2), (0.1, 0.3, 2), (0.3, None, 3)]
    assert [b["recall"] for b in bins] == [0.5, 1.0, pytest.approx(2 / 3)]
    assert speed_bins_text() == "< 0.1 / 0.1-0.3 / >= 0.3"
    assert recall_by_lateral_speed(y_true, y_pred, v, edges=(5.0,))[1] == {"from": 5.0, "to": None, "samples": 0,
                                                                           "recall": None}


def test_score_bins_each_lane_change_sample_by_the_recordings_lateral_velocity_toward_its_target(rec):
    """The bins hold every LC sample once, a miss counted in its bin. Both lane changes of
    the recording move left (v_d > 0); relabelled LCR, vehicle 2's samples move away from
    their target and fall in the first bin whatever their speed."""
    from sumo_dncimm.training.samples import recording_samples

    s = recording_samples(rec)
    lc = s["label"] != 0
    s.loc[lc & (s["id"] == 2), "label"] = 2
    lm = _log_mu(len(rec.table))
    lm[s.loc[lc, "row"].to_numpy(), s.loc[lc, "horizon"].to_numpy()] = np.log([0.1, 0.6, 0.3])  # LCL predicted
    m = score([rec], [lm], samples=s)
    v = rec.table["v_d"].to_numpy()
    for hi, h in enumerate(settings.HORIZONS_S):
        x = s[lc & (s["horizon"] == hi)]
        bins = m.horizons[h].recall_by_lateral_speed
        assert sum(b["samples"] for b in bins) == len(x) == 2
        toward = np.where(x["label"] == 2, -v[x["row"]], v[x["row"]])
        assert [b["samples"] for b in bins] == [int((toward < 0.1).sum()),
                                                int(((toward >= 0.1) & (toward < 0.3)).sum()),
                                                int((toward >= 0.3).sum())]
    # 1 s: vehicle 1 moves left at 0.96 m/s (an LCL, recalled), vehicle 2 away from its LCR (missed)
    assert [b["samples"] for b in m.horizons[1].recall_by_lateral_speed] == [1, 0, 1]
    assert [b["recall"] for b in m.horizons[1].recall_by_lateral_speed][::2] == [0.0, 1.0]
    assert m.to_dict()["horizons"]["2"]["recall_by_lateral_speed"][0]["to"] == 0.1
