"""The decision rule behind dncimm.intention (model/decision.py), on hand-made posteriors."""
import re

import numpy as np
import pytest

from sumo_dncimm import settings
from sumo_dncimm.model.decision import DecisionState, decide_rows, decision_step

LK, LCL, LCR = (0.8, 0.1, 0.1), (0.2, 0.7, 0.1), (0.2, 0.1, 0.7)
WEAK_LCL = (0.35, 0.45, 0.2)  # LCL is the argmax but below P_ON
FADING_LCL = (0.55, 0.4, 0.05)  # LK is the argmax, LCL still above P_OFF
GONE_LCL = (0.75, 0.2, 0.05)  # LCL below P_OFF


def _run(seq, confirm=3, p_on=0.5, p_off=0.5, warmup=0):
    state, out = DecisionState.empty(1), []
    for k, p in enumerate(seq):
        state = decision_step(state, np.array([p]), np.array([k == 0]), confirm, p_on, p_off, warmup)
        out.append(int(state.declared[0]))
    return out


def test_a_short_alarm_is_never_declared():
    assert _run([LK, LCL, LCL, LK, LCL, LK]) == [0] * 6


def test_a_lasting_lane_change_is_declared_after_confirmation_and_ended_when_it_fades():
    assert _run([LK, LCL, LCL, LCL, LCL, LK, LK]) == [0, 0, 0, 1, 1, 0, 0]


def test_below_p_on_nothing_is_declared():
    assert _run([LK] + [WEAK_LCL] * 6) == [0] * 7


def test_a_change_of_direction_is_confirmed_too():
    # LCL ends when it fades below P_OFF; LCR waits for its own confirmation
    assert _run([LCL] * 4 + [LCR] * 4) == [0, 0, 1, 1, 0, 0, 2, 2]


def test_confirm_1_without_hysteresis_is_the_argmax_where_it_is_strong():
    seq = [LK, LCL, LK, LCR, LCR, LK]
    assert _run(seq, confirm=1) == [int(np.argmax(p)) for p in seq]


def test_hysteresis_holds_a_declared_change_until_it_falls_below_p_off():
    seq = [LK, LCL, FADING_LCL, LCL, FADING_LCL, FADING_LCL, GONE_LCL, FADING_LCL]
    # the argmax wavers (three onsets); the rule declares once and holds down to P_OFF = 0.3
    assert [int(np.argmax(p)) for p in seq] == [0, 1, 0, 1, 0, 0, 0, 0]
    assert _run(seq, confirm=1, p_on=0.6, p_off=0.3) == [0, 1, 1, 1, 1, 1, 0, 0]


def test_nothing_is_declared_before_the_warm_up():
    assert _run([LCL] * 6, confirm=1, warmup=3) == [0, 0, 0, 1, 1, 1]
    # a vehicle that enters again (first frame) starts its warm-up again
    state = DecisionState.empty(1)
    for k in range(5):
        state = decision_step(state, np.array([LCL]), np.array([k == 0]), 1, 0.5, 0.5, 3)
    state = decision_step(state, np.array([LCL]), np.array([True]), 1, 0.5, 0.5, 3)
    assert int(state.declared[0]) == 0 and int(state.age[0]) == 0


def test_defaults_are_the_documented_ones():
    assert (settings.DECISION_CONFIRM_FRAMES, settings.DECISION_P_ON, settings.DECISION_P_OFF,
            settings.DECISION_WARMUP_S) == (1, 0.55, 0.2, 1.0)
    # with them: a one-frame LCL of 0.7 at 1 s of age is declared, at 0.96 s it is not
    seq = [LK] * 24 + [LCL]
    assert _run(seq, confirm=None, p_on=None, p_off=None, warmup=None)[-1] == 0
    assert _run(seq + [LCL], confirm=None, p_on=None, p_off=None, warmup=None)[-1] == 1


def test_offline_equals_online_per_vehicle():
    rng = np.random.default_rng(0)
    lengths = [1, 4, 30, 9]
    H = 3
    probs = rng.dirichlet([1.0, 0.6, 0.6], size=(sum(lengths), H))
    start = np.repeat(np.r_[0, np.cumsum(lengths)[:-1]], lengths)
    offline = decide_rows(probs, start, confirm=2, p_on=0.5, p_off=0.3, warmup=3)
    row = 0
    for n in lengths:
        for h in range(H):
            assert offline[row:row + n, h].tolist() == _run(list(probs[row:row + n, h]), 2, 0.5, 0.3, 3)
        row += n


@pytest.mark.parametrize("kwargs,says", [
    (dict(p_on=0.1), "p_off < p_on"), (dict(p_on=1.5), "p_on <= 1"), (dict(p_on=float("nan")), "p_on must be a number"),
    (dict(confirm=0), "confirm must be a whole number"), (dict(confirm=2.5), "confirm must be a whole number"),
    (dict(p_off=-0.1), "0 <= p_off"), (dict(warmup_s=-1.0), "warmup_s must be >= 0")])
def test_a_decision_rule_out_of_its_range_is_refused_with_what_is_wrong(kwargs, says):
    from sumo_dncimm.model.decision import decision_rule

    with pytest.raises(ValueError, match=re.escape(says)):
        decision_rule(**kwargs)


def test_the_default_rule_and_its_arguments_are_the_settings():
    from sumo_dncimm import settings
    from sumo_dncimm.model.decision import decision_rule, rule_args

    rule = decision_rule()
    assert (rule.p_on, rule.confirm_frames, rule.p_off) == (settings.DECISION_P_ON, settings.DECISION_CONFIRM_FRAMES,
                                                            settings.DECISION_P_OFF)
    assert rule_args(decision_rule(p_on=0.9, confirm=3)) == {
        "confirm": 3, "p_on": 0.9, "p_off": settings.DECISION_P_OFF,
        "warmup": int(round(settings.DECISION_WARMUP_S * settings.FRAME_RATE))}


def test_a_rule_made_by_hand_is_checked_where_the_predictor_takes_it():
    from sumo_dncimm.common.config import DecisionConfig
    from sumo_dncimm.model.decision import check_rule

    assert check_rule(DecisionConfig(p_on=0.9)).p_on == 0.9
    with pytest.raises(ValueError, match=re.escape("p_off < p_on")):
        check_rule(DecisionConfig(p_on=0.1))
