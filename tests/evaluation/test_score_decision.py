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
