"""The online step: every present vehicle's intention, one frame at a time, with or without SUMO.

Per step it gives each vehicle (by its key) a slot, moves the slot's 1 s feature history
on (:class:`~sumo_dncimm.features.history.FeatureHistory`) and advances the bank of
calibrated IMMs, one per vehicle and horizon (:class:`~sumo_dncimm.model.bank.IntentionBank`).
The SUMO hook drives it from libsumo's snapshots; :func:`~sumo_dncimm.evaluation.offline.run_frames`
from a recording's, frame by frame, without SUMO.

A vehicle whose state is not sane (:func:`~sumo_dncimm.snapshot.vehicle_faults`: non-finite
or implausible values, or what the source reports: no lane, an unknown edge) is left out
of the step: out of the bank, the feature history and every other vehicle's neighbour
search, so nothing it carries reaches anyone's features. Its slot is released (history
and bank state dropped, the lateral filter's included) and it comes back as a new vehicle
when it is sane again; its row of the output is NaN.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from . import settings
from .common.config import DecisionConfig
from .features import FeatureHistory, RowFeatures
from .model.bank import BankOutput, IntentionBank, same_keys
from .model.decision import DecisionState, check_rule, decide_slots, decision_rule, rule_args
from .model.dncimm import DNCIMM
from .snapshot import FAULT_OK, Neighbours, Snapshot, vehicle_faults
from .torch_threads import cores_allowed

THREADS_MIN_VEHICLES = 200  # [vehicles] from here on a second torch thread pays (2-core Xeon)


class Slots:
    """Small integers for vehicle keys (rows of the feature history and of the decision
    rule's state), reused after leaving, by array operations: a step with the same keys in
    the same order as the last one costs one comparison; otherwise the continuing keys find
    their slots by a binary search in the sorted keys of the last step and new keys take
    the lowest free slots."""

    def __init__(self):
        self._keys = np.empty(0, np.int64)  # the last step's keys, in its order
        self._slots = np.empty(0, np.int64)  # and their slots
        self._sorted_keys = np.empty(0, np.int64)
        self._sorted_slots = np.empty(0, np.int64)
        self._used = np.zeros(0, bool)  # per slot: held by a present vehicle
        self._none = np.zeros(0, bool)

    def __len__(self) -> int:
        """Vehicles holding a slot."""
        return len(self._keys)

    def assign(self, keys: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(slots [N], entering [N] bool, released slots) for this step's keys (unique)."""
        keys = np.asarray(keys, np.int64)
        n = len(keys)
        if same_keys(keys, self._keys):
            if len(self._none) != n:
                self._none = np.zeros(n, bool)
            return self._slots, self._none, self._slots[:0]
        sk, ss = self._sorted_keys, self._sorted_slots
        slots = np.full(n, -1, np.int64)
        if len(sk):
            pos = np.minimum(np.searchsorted(sk, keys), len(sk) - 1)
            hit = sk[pos] == keys
            slots[hit] = ss[pos[hit]]
            kept = np.zeros(len(sk), bool)
            kept[pos[hit]] = True
            released = ss[~kept]
        else:
            hit = np.zeros(n, bool)
            released = ss
        self._used[released] = False
        entering = ~hit
        m = int(np.count_nonzero(entering))
        if m:
            free = np.flatnonzero(~self._used)[:m]
            if len(free) < m:  # more slots
                grown = np.zeros(max(len(self._used) + m - len(free), 2 * len(self._used)), bool)
                grown[:len(self._used)] = self._used
                self._used = grown
                free = np.flatnonzero(~self._used)[:m]
            slots[entering] = free
            self._used[free] = True
        order = np.argsort(keys, kind="stable")
        self._keys, self._slots = keys.copy(), slots
        self._sorted_keys, self._sorted_slots = keys[order], slots[order]
        return slots, entering, released


@dataclass
class PredictorStep:
    """One step's result, rows in the snapshot's order: each vehicle's ``slot`` (-1 when
    left out), whether it is ``entering`` (its first step), the bank's ``output``
    (posteriors per horizon; NaN rows for vehicles left out) and each vehicle's ``fault``
    code (0 = sane and predicted; else the reason it was left out, FAULT_NAMES)."""

    slots: np.ndarray
    entering: np.ndarray
    output: BankOutput
    fault: np.ndarray

    @property
    def ok(self) -> np.ndarray:
        """[N] bool: the vehicles predicted this step."""
        return self.fault == FAULT_OK


class OnlinePredictor:
    """Slots, feature history and bank for a changing set of vehicles.

    Args:
        model: a DNC-IMM (not the direct classifier: it has no IMM to run).
        horizons: the horizons [s] of the bank (default all of settings.HORIZONS_S).
        threads: torch threads for the bank. ``"auto"``: one while fewer than
            THREADS_MIN_VEHICLES vehicles are present (small tensors, where more threads
            only wait on each other), else two if torch may use two; a number fixes it;
            None leaves torch as it is.
    """

    def __init__(self, model: DNCIMM, horizons=None, threads: int | str | None = None,
                 decision: DecisionConfig | None = None):
        if not isinstance(model, DNCIMM):
            raise TypeError("the online predictor needs a DNC-IMM model (not a direct classifier)")
        self.model = model
        self.horizons = tuple(horizons or settings.HORIZONS_S)
        self.history = FeatureHistory()
        self.bank = IntentionBank(model, self.horizons)
        self.slots = Slots()
        self.decision = DecisionState.empty(0)  # rows slot * H + h: the rule behind dncimm.intention
        self.rule = decision_rule() if decision is None else check_rule(decision)  # its parameters
        self._rule_args = rule_args(self.rule)
        self._threads_big = None  # "auto": threads for big batches
        if threads == "auto":
            self._threads_big = min(2, cores_allowed())
            torch.set_num_threads(1)
        elif threads is not None:
            torch.set_num_threads(int(threads))

    def step(self, snap: Snapshot, neighbours: Neighbours | None = None,
             faults: np.ndarray | None = None) -> PredictorStep:
        """Advance every sane vehicle of ``snap`` (one frame; keys unique) by one step.
        Vehicles not in it, or not sane, are forgotten; new keys start afresh.
        ``neighbours``: the source's own (None: by geometry); ``faults`` [N]: the source's
        fault codes (0 where it has none), see :func:`~sumo_dncimm.snapshot.vehicle_faults`."""
        fault = vehicle_faults(snap, faults)
        if not fault.any():
            slots, entering, out = self._advance_sane(snap, neighbours)
            return PredictorStep(slots, entering, out, fault)
        keep = np.flatnonzero(fault == FAULT_OK)
        slots_k, entering_k, out_k = self._advance_sane(snap.take(keep), _restrict(neighbours, keep, len(snap)))
        n = len(snap)
        slots = np.full(n, -1, np.int64)
        slots[keep] = slots_k
        entering = np.zeros(n, bool)
        entering[keep] = entering_k
        return PredictorStep(slots, entering, _expand(out_k, snap.key, keep), fault)

    def _advance_sane(self, snap: Snapshot, neighbours: Neighbours | None):
        slots, entering, _ = self.slots.assign(snap.key)
        if len(snap) == 0:  # nobody sane: the bank forgets everyone
            return slots, entering, self.advance(snap.key, None)
        # a slot taken over is forgotten inside the step (fresh): no value of the vehicle
        # that held it survives
        feats = self.history.step(snap, slots, neighbours, fresh=entering)
        out = self.advance(snap.key, feats)
        out.declared = self._decide(slots, entering, out.probs)
        return slots, entering, out

    def _decide(self, slots: np.ndarray, entering: np.ndarray, probs: np.ndarray) -> np.ndarray:
        """One frame of the decision rule for the vehicles in ``slots`` [N] (``entering``:
        their first frame); probs [N, H, 3]. Returns the declared classes [N, H]."""
        H = probs.shape[1]
        need = (int(slots.max()) + 1) * H
        if need > len(self.decision.declared):
            grown = DecisionState.empty(max(need, 2 * len(self.decision.declared)))
            grown.put(np.arange(len(self.decision.declared)), self.decision)
            self.decision = grown
        return decide_slots(self.decision, slots, entering, probs, **self._rule_args)

    def advance(self, keys: np.ndarray, feats: RowFeatures) -> BankOutput:
        """The bank's step for vehicles whose features are already known (offline runs
        compute a recording's features at once)."""
        if self._threads_big is not None:
            want = self._threads_big if len(keys) >= THREADS_MIN_VEHICLES else 1
            if want != torch.get_num_threads():
                torch.set_num_threads(want)
        return self.bank.step(keys, feats)


def _restrict(nb: Neighbours | None, keep: np.ndarray, n: int) -> Neighbours | None:
    """The source's neighbours of the vehicles ``keep`` (indices into the n-vehicle
    snapshot), as indices into ``keep``; neighbours not kept become absent."""
    if nb is None:
        return None
    new = np.full(n + 1, -1, np.int64)  # index n: "absent" (-1) maps to absent
    new[keep] = np.arange(len(keep))
    index = new[nb.index[keep]]
    gap = np.where(index >= 0, nb.gap[keep], np.nan)
    return Neighbours(index, gap, new[nb.alongside[keep]])


def _expand(out: BankOutput, keys: np.ndarray, keep: np.ndarray) -> BankOutput:
    """The bank's output for the kept rows, back in all N rows (NaN where left out)."""
    n, H = len(keys), out.log_mu.shape[1]

    def full(a, shape):
        b = np.full((n,) + shape, np.nan, a.dtype if a.dtype.kind == "f" else np.float32)
        b[keep] = a
        return b

    declared = None
    if out.declared is not None:
        declared = np.zeros((len(keys), H), out.declared.dtype)
        declared[keep] = out.declared
    return BankOutput(keys, full(out.log_mu, (H, 3)), full(out.delta, (H, 3, 3)), full(out.r_centred, (H, 3)),
                      declared)
