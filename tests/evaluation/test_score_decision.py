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
