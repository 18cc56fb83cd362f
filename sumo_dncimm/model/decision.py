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
argmax and this rule. :func:`decision_row` (numba, inlined into each caller) is the one code path: online per
step (:func:`decide_slots`, in place on the state rows of the vehicles' slots, called by
:class:`~sumo_dncimm.predictor.OnlinePredictor`), offline in one pass over a recording's
rows (:func:`decide_rows`), and :func:`decision_step` for a batch of states.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numba import njit

from .. import settings
from ..common.config import DEFAULT, DecisionConfig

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


def decision_rule(p_on: float | None = None, confirm: int | None = None, p_off: float | None = None,
                  warmup_s: float | None = None) -> DecisionConfig:
    """The rule with these parameters (None: the default's), checked: ``0 <= p_off < p_on <= 1``,
    ``confirm`` a whole number of frames >= 1, ``warmup_s >= 0``. ValueError names what is wrong."""
    d = DEFAULT.decision
    return check_rule(replace(d, p_on=d.p_on if p_on is None else p_on,
                              confirm_frames=d.confirm_frames if confirm is None else confirm,
                              p_off=d.p_off if p_off is None else p_off,
                              warmup_s=d.warmup_s if warmup_s is None else warmup_s))


def check_rule(rule: DecisionConfig) -> DecisionConfig:
    """``rule`` if its parameters are in range (see :func:`decision_rule`), else ValueError."""
    if isinstance(rule.confirm_frames, bool) or not isinstance(rule.confirm_frames, (int, np.integer)) \
            or rule.confirm_frames < 1:
        raise ValueError(f"confirm must be a whole number of frames >= 1, got {rule.confirm_frames!r}")
    for name in ("p_on", "p_off", "warmup_s"):
        v = getattr(rule, name)
        if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) or not np.isfinite(v):
            raise ValueError(f"{name} must be a number, got {v!r}")
    if not 0.0 <= rule.p_off < rule.p_on <= 1.0:
        raise ValueError(f"the rule needs 0 <= p_off < p_on <= 1, got p_on {rule.p_on}, p_off {rule.p_off}")
    if rule.warmup_s < 0:
        raise ValueError(f"warmup_s must be >= 0, got {rule.warmup_s}")
    return rule


def rule_args(rule: DecisionConfig | None) -> dict:
    """The keyword arguments of :func:`decide_rows` / :func:`decide_slots` for ``rule``
    (None: the default rule)."""
    if rule is None:
        return {}
    return {"confirm": int(rule.confirm_frames), "p_on": float(rule.p_on), "p_off": float(rule.p_off),
            "warmup": int(round(rule.warmup_s * settings.FRAME_RATE))}


def _defaults(confirm, p_on, p_off, warmup):
    return (settings.DECISION_CONFIRM_FRAMES if confirm is None else confirm,
            settings.DECISION_P_ON if p_on is None else p_on,
            settings.DECISION_P_OFF if p_off is None else p_off,
            int(round(settings.DECISION_WARMUP_S * settings.FRAME_RATE)) if warmup is None else warmup)


@njit(inline="always")
def decision_row(declared, pending, count, age, p0, p1, p2, first, confirm, p_on, p_off, warmup):
    """One frame of the rule for one vehicle and horizon: its state (``declared``,
    ``pending``, ``count``, ``age``), its posterior now ``(p0, p1, p2)``, whether this is its
    first frame. Returns the new state. The argmax is numpy's (the first of equals; a NaN
    wins, as np.argmax's does); every comparison with NaN is False."""
    if first:
        declared, pending, count, age = 0, 0, 0, 0
    else:
        age = age + 1
    cand, best = 0, p0
    if best == best:  # numpy's argmax: the first NaN, else the first maximum
        if p1 != p1:
            cand, best = 1, p1
        elif p1 > best:
            cand, best = 1, p1
        if best == best:
            if p2 != p2:
                cand, best = 2, p2
            elif p2 > best:
                cand, best = 2, p2
    waiting = cand != LK and cand != declared and best >= p_on and age >= warmup
    if waiting:
        count = count + 1 if pending == cand else 1
        pending = cand
    else:
        count, pending = 0, LK
    confirmed = waiting and count >= confirm
    p_declared = p0 if declared == 0 else (p1 if declared == 1 else p2)
    holds = declared != LK and p_declared >= p_off
    if confirmed:
        declared, count, pending = cand, 0, LK
    elif not holds:
        declared = LK
    return declared, pending, count, age


@njit(cache=True)
def _decide(declared, pending, count, age, rows, probs, first, confirm, p_on, p_off, warmup, out):
    """The rule for the B state rows ``rows`` [B] with posteriors ``probs [B, 3]``, in place
    (``first`` [B]); the declared classes into ``out`` [B]."""
    for b in range(rows.shape[0]):
        r = rows[b]
        dc, pd, ct, ag = decision_row(declared[r], pending[r], count[r], age[r], probs[b, 0], probs[b, 1],
                                      probs[b, 2], first[b], confirm, p_on, p_off, warmup)
        declared[r], pending[r], count[r], age[r] = dc, pd, ct, ag
        out[b] = dc


@njit(cache=True)
def _decide_slots(declared, pending, count, age, slots, probs, entering, confirm, p_on, p_off, warmup, out):
    """Online: every vehicle i and horizon h in its state row ``slots[i] H + h``, in place;
    ``probs [N, H, 3]``; declared classes into ``out [N, H]``."""
    N, H = probs.shape[0], probs.shape[1]
    for i in range(N):
        for h in range(H):
            r = slots[i] * H + h
            dc, pd, ct, ag = decision_row(declared[r], pending[r], count[r], age[r], probs[i, h, 0],
                                          probs[i, h, 1], probs[i, h, 2], entering[i], confirm, p_on, p_off, warmup)
            declared[r], pending[r], count[r], age[r] = dc, pd, ct, ag
            out[i, h] = dc


@njit(cache=True)
def _decide_track_rows(probs, track_start, confirm, p_on, p_off, warmup, out):
    """Offline: rows sorted by track then frame, the state carried from each row to the next
    of its track."""
    n, H = probs.shape[0], probs.shape[1]
    declared = np.zeros(H, np.int8)
    pending = np.zeros(H, np.int8)
    count = np.zeros(H, np.int32)
    age = np.zeros(H, np.int32)
    for i in range(n):
        first = track_start[i] == i
        for h in range(H):
            dc, pd, ct, ag = decision_row(declared[h], pending[h], count[h], age[h], probs[i, h, 0],
                                          probs[i, h, 1], probs[i, h, 2], first, confirm, p_on, p_off, warmup)
            declared[h], pending[h], count[h], age[h] = dc, pd, ct, ag
            out[i, h] = dc


def _thresholds(probs: np.ndarray, confirm, p_on, p_off, warmup):
    """The rule's parameters (defaults filled in); the thresholds in the posterior's float
    type, so that they compare as numpy compares a float32 array with a Python float."""
    confirm, p_on, p_off, warmup = _defaults(confirm, p_on, p_off, warmup)
    t = probs.dtype.type if probs.dtype.kind == "f" else np.float64
    return int(confirm), t(p_on), t(p_off), int(warmup)


def decision_step(state: DecisionState, probs: np.ndarray, first: np.ndarray,
                  confirm: int | None = None, p_on: float | None = None,
                  p_off: float | None = None, warmup: int | None = None) -> DecisionState:
    """One frame of the rule for N vehicles (through :func:`decision_row`).

    probs [N, 3] the posterior now; first [N] bool: the vehicle's first frame (its state
    starts from LK, nothing pending, age 0). ``confirm`` [frames], ``p_on``, ``p_off`` and
    ``warmup`` [frames] default to the settings' DECISION_*. Returns the new state
    (``declared`` is the decision now); ``state`` is left as it was.
    """
    probs = np.ascontiguousarray(probs)
    new = DecisionState(state.declared.astype(np.int8), state.pending.astype(np.int8),
                        state.count.astype(np.int32), state.age.astype(np.int32))
    n = len(probs)
    _decide(new.declared, new.pending, new.count, new.age, np.arange(n, dtype=np.int64), probs,
            np.ascontiguousarray(first, np.bool_), *_thresholds(probs, confirm, p_on, p_off, warmup),
            np.empty(n, np.int8))
    return new


def decide_slots(state: DecisionState, slots: np.ndarray, entering: np.ndarray, probs: np.ndarray,
                 confirm: int | None = None, p_on: float | None = None, p_off: float | None = None,
                 warmup: int | None = None) -> np.ndarray:
    """Online, in place: one frame of the rule for the vehicles in ``slots`` [N] (state rows
    ``slot H + h``; ``entering`` [N]: their first frame), probs [N, H, 3]. Returns the
    declared classes [N, H]."""
    probs = np.ascontiguousarray(probs)
    out = np.empty(probs.shape[:2], np.int8)
    _decide_slots(state.declared, state.pending, state.count, state.age, np.ascontiguousarray(slots, np.int64),
                  probs, np.ascontiguousarray(entering, np.bool_),
                  *_thresholds(probs, confirm, p_on, p_off, warmup), out)
    return out


def decide_rows(probs: np.ndarray, track_start: np.ndarray, confirm: int | None = None,
                p_on: float | None = None, p_off: float | None = None,
                warmup: int | None = None) -> np.ndarray:
    """Offline: the declared class [N, H] of every row of a recording (rows sorted by track
    then frame, ``track_start`` [N] each row's first row) from its posteriors
    probs [N, H, 3], in one compiled pass through :func:`decision_row`."""
    probs = np.ascontiguousarray(probs)
    out = np.zeros(probs.shape[:2], np.int8)
    _decide_track_rows(probs, np.ascontiguousarray(track_start, np.int64),
                       *_thresholds(probs, confirm, p_on, p_off, warmup), out)
    return out
