"""The decision rule behind ``dncimm.intention``: the posterior's argmax, confirmed.

The IMM's decision (the paper's Eq. 12) is the argmax of the mode posterior, frame by
frame. A live simulation also wants a decision that does not flicker: a lane change is
*declared* only once its mode has been the argmax, with at least ``DECISION_P_ON`` of the
posterior, for ``DECISION_CONFIRM_FRAMES`` consecutive frames; lane keeping is declared
as soon as LK is the argmax again (a false alarm is ended at once, an alarm is raised
only when it persists)::

    candidate_t = argmax_j mu_t[j]
    LK -> LCx      when candidate = LCx and mu_t[LCx] >= P_ON on each of the last C frames
    LCx -> LK      when candidate = LK
    LCx -> LCy     like LK -> LCy

Every metric is reported for both the raw argmax and this rule. :func:`decision_step`
is the one code path: online per step (:class:`~sumo_dncimm.predictor.OnlinePredictor`),
offline for all rows of one age at a time (:func:`decide_rows`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import settings

LK = 0


@dataclass
class DecisionState:
    """Per vehicle [N]: the declared class, the class waiting for confirmation and for how
    many consecutive frames it has waited."""

    declared: np.ndarray  # int8
    pending: np.ndarray  # int8
    count: np.ndarray  # int32

    @classmethod
    def empty(cls, n: int) -> "DecisionState":
        return cls(np.zeros(n, np.int8), np.zeros(n, np.int8), np.zeros(n, np.int32))


def decision_step(state: DecisionState, probs: np.ndarray, first: np.ndarray,
                  confirm: int | None = None, p_on: float | None = None) -> DecisionState:
    """One frame of the rule for N vehicles.

    probs [N, 3] the posterior now; first [N] bool: the vehicle's first frame (its state
    starts from LK, nothing pending). ``confirm`` [frames] and ``p_on`` default to
    DECISION_CONFIRM_FRAMES and DECISION_P_ON. Returns the new state (``declared`` is the
    decision now).
    """
    confirm = settings.DECISION_CONFIRM_FRAMES if confirm is None else confirm
    p_on = settings.DECISION_P_ON if p_on is None else p_on
    declared = np.where(first, LK, state.declared).astype(np.int8)
    pending = np.where(first, LK, state.pending).astype(np.int8)
    count = np.where(first, 0, state.count).astype(np.int32)
    cand = probs.argmax(axis=1).astype(np.int8)
    strong = np.take_along_axis(probs, cand[:, None].astype(np.int64), axis=1)[:, 0] >= p_on
    to_lk = cand == LK
    waiting = ~to_lk & (cand != declared) & strong
    count = np.where(waiting, np.where(pending == cand, count + 1, 1), 0).astype(np.int32)
    pending = np.where(waiting, cand, LK).astype(np.int8)
    confirmed = waiting & (count >= confirm)
    declared = np.where(to_lk, LK, np.where(confirmed, cand, declared)).astype(np.int8)
    count = np.where(confirmed, 0, count).astype(np.int32)
    pending = np.where(confirmed, LK, pending).astype(np.int8)
    return DecisionState(declared, pending, count)


def decide_rows(probs: np.ndarray, track_start: np.ndarray, confirm: int | None = None,
                p_on: float | None = None) -> np.ndarray:
    """Offline: the declared class [N, H] of every row of a recording (rows sorted by track
    then frame, ``track_start`` [N] each row's first row) from its posteriors
    probs [N, H, 3], through :func:`decision_step` for all rows of one age together."""
    n, H = probs.shape[:2]
    out = np.zeros((n, H), np.int8)
    if n == 0:
        return out
    age = np.arange(n) - track_start
    order = np.argsort(age, kind="stable")
    bounds = np.searchsorted(age[order], np.arange(int(age.max()) + 2))
    state = DecisionState.empty(n * H)
    flat = probs.reshape(n * H, 3)
    for k in range(int(age.max()) + 1):
        rows = order[bounds[k]:bounds[k + 1]]
        idx = (rows[:, None] * H + np.arange(H)[None, :]).ravel()  # vehicle-major, as online
        prev = idx - H if k > 0 else idx
        s = DecisionState(state.declared[prev], state.pending[prev], state.count[prev])
        s = decision_step(s, flat[idx], np.full(len(idx), k == 0), confirm, p_on)
        state.declared[idx], state.pending[idx], state.count[idx] = s.declared, s.pending, s.count
        out[rows] = s.declared.reshape(len(rows), H)
    return out
