"""The decision rule behind dncimm.intention (model/decision.py), on hand-made posteriors."""
import numpy as np

from sumo_dncimm.model.decision import DecisionState, decide_rows, decision_step

LK, LCL, LCR = (0.8, 0.1, 0.1), (0.2, 0.7, 0.1), (0.2, 0.1, 0.7)
WEAK_LCL = (0.35, 0.45, 0.2)  # LCL is the argmax but below P_ON


def _run(seq, confirm=3, p_on=0.5):
    state, out = DecisionState.empty(1), []
    for k, p in enumerate(seq):
        state = decision_step(state, np.array([p]), np.array([k == 0]), confirm, p_on)
        out.append(int(state.declared[0]))
    return out


def test_a_short_alarm_is_never_declared():
    assert _run([LK, LCL, LCL, LK, LCL, LK]) == [0] * 6


def test_a_lasting_lane_change_is_declared_after_confirmation_and_ended_at_once():
    assert _run([LK, LCL, LCL, LCL, LCL, LK, LK]) == [0, 0, 0, 1, 1, 0, 0]


def test_below_p_on_nothing_is_declared():
    assert _run([LK] + [WEAK_LCL] * 6) == [0] * 7


def test_a_change_of_direction_is_confirmed_too():
    assert _run([LCL] * 4 + [LCR] * 4) == [0, 0, 1, 1, 1, 1, 2, 2]


def test_confirm_1_is_the_argmax_where_it_is_strong():
    seq = [LK, LCL, LK, LCR, LCR, LK]
    assert _run(seq, confirm=1) == [int(np.argmax(p)) for p in seq]


def test_offline_equals_online_per_vehicle():
    rng = np.random.default_rng(0)
    lengths = [1, 4, 30, 9]
    H = 3
    probs = rng.dirichlet([1.0, 0.6, 0.6], size=(sum(lengths), H))
    start = np.repeat(np.r_[0, np.cumsum(lengths)[:-1]], lengths)
    offline = decide_rows(probs, start, confirm=3, p_on=0.5)
    row = 0
    for n in lengths:
        for h in range(H):
            assert offline[row:row + n, h].tolist() == _run(list(probs[row:row + n, h]), 3, 0.5)
        row += n
