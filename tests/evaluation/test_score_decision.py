"""Scores of the argmax and of the confirmed decision (no SUMO: the hand-written recording)."""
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


def test_a_flicker_is_a_false_alarm_of_the_argmax_only(rec):
    """Two frames of LCL on a lane keeper: one false alarm of the argmax, none of the rule;
    a lasting one counts for both."""
    lm = _log_mu(len(rec.table))
    lk = np.flatnonzero(lane_keeping_rows(rec) & (rec.table["id"].to_numpy() == 3))
    flicker = lk[30:32]
    lasting = lk[100:100 + 3 * settings.DECISION_CONFIRM_FRAMES]
    lm[flicker] = np.log([0.2, 0.7, 0.1])
    lm[lasting] = np.log([0.2, 0.7, 0.1])
    m = score([rec], [lm])
    for h in settings.HORIZONS_S:
        assert m.horizons[h].false_alarms == 2
        assert m.decision.horizons[h].false_alarms == 1
    d = m.to_dict()
    assert d["decision"]["horizons"]["2"]["false_alarms"] == 1
