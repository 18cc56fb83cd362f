"""The online step: every present vehicle's intention, one frame at a time, with or without SUMO.

Per step it gives each vehicle (by its key) a slot, moves the slot's 1 s feature history
on (:class:`~sumo_dncimm.features.history.FeatureHistory`) and advances the bank of
calibrated IMMs, one per vehicle and horizon (:class:`~sumo_dncimm.model.bank.IntentionBank`).
The SUMO hook drives it from libsumo's snapshots; :func:`~sumo_dncimm.evaluation.offline.run_frames`
from a recording's, frame by frame, without SUMO.
"""
from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
import torch

from . import settings
from .features import FeatureHistory, RowFeatures
from .model.bank import BankOutput, IntentionBank
from .model.dncimm import DNCIMM
from .snapshot import Neighbours, Snapshot

THREADS_MIN_VEHICLES = 200  # [vehicles] from here on a second torch thread pays (2-core Xeon)


def threads_allowed() -> int:
    """Threads this process may use: OMP_NUM_THREADS where set (batch runs set it), else
    the CPUs it may run on."""
    env = os.environ.get("OMP_NUM_THREADS", "")
    if env.isdigit() and int(env) > 0:
        return int(env)
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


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
    """One step's result, rows in the snapshot's order: each vehicle's ``slot``, whether it
    is ``entering`` (its first step), and the bank's ``output`` (posteriors per horizon)."""

    slots: np.ndarray
    entering: np.ndarray
    output: BankOutput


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
        self._threads_big = None  # "auto": threads for big batches
        if threads == "auto":
            self._threads_big = min(2, threads_allowed())
            torch.set_num_threads(1)
        elif threads is not None:
            torch.set_num_threads(int(threads))

    def step(self, snap: Snapshot, neighbours: Neighbours | None = None) -> PredictorStep:
        """Advance every vehicle of ``snap`` (one frame; keys unique) by one step. Vehicles
        not in it are forgotten; new keys start afresh. ``neighbours``: the source's own
        (None: by geometry)."""
        slots, entering, released = self.slots.assign(snap.key)
        if released:
            self.history.reset(np.asarray(released))
        if entering.any():
            self.history.reset(slots[entering])
        feats = self.history.step(snap, slots, neighbours)
        return PredictorStep(slots, entering, self.advance(snap.key, feats))

    def advance(self, keys: np.ndarray, feats: RowFeatures) -> BankOutput:
        """The bank's step for vehicles whose features are already known (offline runs
        compute a recording's features at once)."""
        if self._threads_big is not None:
            want = self._threads_big if len(keys) >= THREADS_MIN_VEHICLES else 1
            if want != torch.get_num_threads():
                torch.set_num_threads(want)
        return self.bank.step(keys, feats)
