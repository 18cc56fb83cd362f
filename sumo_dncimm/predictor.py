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
from .features import FeatureHistory, RowFeatures
from .model.bank import BankOutput, IntentionBank
from .model.decision import DecisionState, decision_step
from .model.dncimm import DNCIMM
from .snapshot import FAULT_OK, Neighbours, Snapshot, vehicle_faults
from .torch_threads import cores_allowed

THREADS_MIN_VEHICLES = 200  # [vehicles] from here on a second torch thread pays (2-core Xeon)


class Slots:
    """Small integers for vehicle keys (rows of the feature history), reused after leaving."""

    def __init__(self):
        self._slot: dict[int, int] = {}
        self._free: list[int] = []
        self._next = 0

    def assign(self, keys: np.ndarray) -> tuple[np.ndarray, np.ndarray, list[int]]:
        """(slots [N], entering [N] bool, released slots) for this step's keys."""
        present = set(keys.tolist())
        released = [k for k in self._slot if k not in present]
        freed = [self._slot.pop(k) for k in released]
        self._free.extend(freed)
        slots = np.empty(len(keys), np.int64)
        entering = np.zeros(len(keys), bool)
        for i, k in enumerate(keys.tolist()):
            s = self._slot.get(k)
            if s is None:
                s = self._free.pop() if self._free else self._next
                if s == self._next:
                    self._next += 1
                self._slot[k] = s
                entering[i] = True
            slots[i] = s
        return slots, entering, freed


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

    def __init__(self, model: DNCIMM, horizons=None, threads: int | str | None = None):
        if not isinstance(model, DNCIMM):
            raise TypeError("the online predictor needs a DNC-IMM model (not a direct classifier)")
        self.model = model
        self.horizons = tuple(horizons or settings.HORIZONS_S)
        self.history = FeatureHistory()
        self.bank = IntentionBank(model, self.horizons)
        self.slots = Slots()
        self.decision = DecisionState.empty(0)  # rows slot * H + h: the rule behind dncimm.intention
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
        slots, entering, released = self.slots.assign(snap.key)
        if released:
            self.history.reset(np.asarray(released))
        if entering.any():
            self.history.reset(slots[entering])
        if len(snap) == 0:  # nobody sane: the bank forgets everyone
            return slots, entering, self.advance(snap.key, None)
        feats = self.history.step(snap, slots, neighbours)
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
        rows = (slots[:, None] * H + np.arange(H)).ravel()
        d = self.decision
        new = decision_step(d.take(rows), probs.reshape(-1, 3), np.repeat(entering, H))
        d.put(rows, new)
        return new.declared.reshape(len(slots), H)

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
