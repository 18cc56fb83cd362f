"""The decision rule behind ``dncimm.intention``: the posterior with hysteresis.

The IMM's decision (the paper's Eq. 12) is the argmax of the mode posterior, frame by
frame. Near mu = 0.5 it flickers, and every flicker on a lane keeper is a false alarm. A
live simulation wants a decision that does not: a lane change LCx is *declared* once it
is the argmax with at least ``P_ON`` of the posterior on ``CONFIRM`` consecutive frames
and the vehicle has ``WARMUP`` of history (the features' window: before it the features
are incomplete, and no scored sample lies there); it then *holds* while mu[LCx] stays at
least ``P_OFF`` < ``P_ON`` (hysteresis: a posterior wavering around 0.5 gives one alarm,
not many)::

    candidate_t = argmax_j mu_t[j]
    LK  -> LCx   when candidate = LCx, mu_t[LCx] >= P_ON on each of the last CONFIRM frames,
                 and age_t >= WARMUP
    LCx -> LK    when mu_t[LCx] < P_OFF
    LCx -> LCy   like LK -> LCy

Defaults (``DecisionConfig``): CONFIRM 1 frame, P_ON 0.55, P_OFF 0.2, WARMUP 1 s, chosen on
the validation recordings of the training mix. Every metric is reported for both the raw
argmax and this rule. :func:`decision_step` is the one code path: online per step
(:class:`~sumo_dncimm.predictor.OnlinePredictor`), offline for all rows of one age at a
time (:func:`decide_rows`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import settings

LK = 0


@dataclass
class DecisionState:
    """Per vehicle [N]: the declared class, the class waiting for confirmation, for how
    many consecutive frames it has waited, and the vehicle's age [frames]."""

    declared: np.ndarray  # int8
    pending: np.ndarray  # int8
    count: np.ndarray  # int32
    age: np.ndarray  # int32

    @classmethod
    def empty(cls, n: int) -> "DecisionState":
        return cls(np.zeros(n, np.int8), np.zeros(n, np.int8), np.zeros(n, np.int32), np.zeros(n, np.int32))

    def take(self, rows: np.ndarray) -> "DecisionState":
        return DecisionState(self.declared[rows], self.pending[rows], self.count[rows], self.age[rows])

    def put(self, rows: np.ndarray, other: "DecisionState") -> None:
        self.declared[rows], self.pending[rows] = other.declared, other.pending
        self.count[rows], self.age[rows] = other.count, other.age


def _defaults(confirm, p_on, p_off, warmup):
    return (settings.DECISION_CONFIRM_FRAMES if confirm is None else confirm,
            settings.DECISION_P_ON if p_on is None else p_on,
            settings.DECISION_P_OFF if p_off is None else p_off,
            int(round(settings.DECISION_WARMUP_S * settings.FRAME_RATE)) if warmup is None else warmup)


def decision_step(state: DecisionState, probs: np.ndarray, first: np.ndarray,
                  confirm: int | None = None, p_on: float | None = None,
                  p_off: float | None = None, warmup: int | None = None) -> DecisionState:
    """One frame of the rule for N vehicles.

    probs [N, 3] the posterior now; first [N] bool: the vehicle's first frame (its state
    starts from LK, nothing pending, age 0). ``confirm`` [frames], ``p_on``, ``p_off`` and
    ``warmup`` [frames] default to the settings' DECISION_*. Returns the new state
    (``declared`` is the decision now).
    """
    confirm, p_on, p_off, warmup = _defaults(confirm, p_on, p_off, warmup)
    declared = np.where(first, LK, state.declared).astype(np.int8)
    pending = np.where(first, LK, state.pending).astype(np.int8)
    count = np.where(first, 0, state.count).astype(np.int32)
    age = np.where(first, 0, state.age + 1).astype(np.int32)
    cand = probs.argmax(axis=1).astype(np.int8)
    p_cand = np.take_along_axis(probs, cand[:, None].astype(np.int64), axis=1)[:, 0]
    waiting = (cand != LK) & (cand != declared) & (p_cand >= p_on) & (age >= warmup)
    count = np.where(waiting, np.where(pending == cand, count + 1, 1), 0).astype(np.int32)
    pending = np.where(waiting, cand, LK).astype(np.int8)
    confirmed = waiting & (count >= confirm)
    p_declared = np.take_along_axis(probs, declared[:, None].astype(np.int64), axis=1)[:, 0]
    holds = (declared != LK) & (p_declared >= p_off)
    declared = np.where(confirmed, cand, np.where(holds, declared, LK)).astype(np.int8)
    count = np.where(confirmed, 0, count).astype(np.int32)
    pending = np.where(confirmed, LK, pending).astype(np.int8)
    return DecisionState(declared, pending, count, age)


def decide_rows(probs: np.ndarray, track_start: np.ndarray, confirm: int | None = None,
                p_on: float | None = None, p_off: float | None = None,
                warmup: int | None = None) -> np.ndarray:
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
        s = decision_step(state.take(prev), flat[idx], np.full(len(idx), k == 0), confirm, p_on, p_off, warmup)
        state.put(idx, s)
        out[rows] = s.declared.reshape(len(rows), H)
    return out
