"""What the hook writes onto SUMO's vehicles: the posteriors as parameters, the intention as colour.

Each vehicle gets ``dncimm.h<H>.pLK`` ... ``dncimm.h<H>.intention`` for every horizon H and
``dncimm.pLK``, ``dncimm.pLCL``, ``dncimm.pLCR``, ``dncimm.intention`` for the headline one,
as texts with three decimals. A value is only sent when its text changes.

A vehicle left out of a step (its state is not sane, see :mod:`sumo_dncimm.predictor`)
gets ``"nan"`` as every probability and ``"unknown"`` as every intention (``float()``
reads "nan"), and, with colours, UNKNOWN_COLOUR; once, when it is left out.
"""
from __future__ import annotations

from collections import deque

import numpy as np

from .. import settings
from ..model.bank import BankOutput

PARAM_PREFIX = "dncimm"
PROB_DECIMALS = 3  # parameters are written with this many decimals
_PROB_TEXT = [f"{i / 10 ** PROB_DECIMALS:.{PROB_DECIMALS}f}" for i in range(10 ** PROB_DECIMALS + 1)]
_VALUE_TEXT = np.array(_PROB_TEXT + list(settings.MODES), object)  # code -> parameter text
INTENTION_COLOURS = {0: (200, 200, 200, 255), 1: (40, 120, 255, 255), 2: (255, 140, 0, 255)}
UNKNOWN_PROBABILITY, UNKNOWN_INTENTION = "nan", "unknown"  # the parameters of a vehicle left out
UNKNOWN_COLOUR = (160, 0, 160, 255)


def parameter_keys(horizons) -> list[str]:
    """The parameter names, in the order of the codes :class:`VehicleWriter` keeps: per
    horizon pLK, pLCL, pLCR, intention; then the headline's four."""
    return [f"{PARAM_PREFIX}.h{h}.{k}" for h in horizons for k in ("pLK", "pLCL", "pLCR", "intention")] + \
        [f"{PARAM_PREFIX}.{k}" for k in ("pLK", "pLCL", "pLCR", "intention")]


class VehicleWriter:
    """Writes the bank's output onto the vehicles through ``conn.vehicle`` (libsumo or traci)."""

    def __init__(self, conn, horizons, headline: int, parameters: bool = True, colour: bool = False):
        self.conn = conn
        self.headline = headline  # index into horizons
        self.parameters, self.colour = parameters, colour
        self.keys = parameter_keys(horizons)
        self._keys_obj = np.array(self.keys, object)
        self._last_codes = np.zeros((0, len(self.keys)), np.int32)  # per slot: what SUMO has
        self._unknown_text = [UNKNOWN_INTENTION if k.endswith(".intention") else UNKNOWN_PROBABILITY
                              for k in self.keys]
        self._shown_unknown: set[str] = set()  # vehicles that carry the unknown values now

    def codes(self, out: BankOutput) -> np.ndarray:
        """[N, 4H + 4] the value of every parameter as a code: probability x 1000, or the
        intention's class index."""
        n, H = out.log_mu.shape[:2]
        codes = np.empty((n, len(self.keys)), np.int32)
        probs, intent = out.probs, out.intention
        scale = 10 ** PROB_DECIMALS
        for h in range(H):
            codes[:, 4 * h:4 * h + 3] = np.rint(probs[:, h] * scale)
            codes[:, 4 * h + 3] = intent[:, h]
        codes[:, 4 * H:] = codes[:, 4 * self.headline:4 * self.headline + 4]
        return codes

    def write(self, ids: list[str], slots: np.ndarray, entering: np.ndarray, out: BankOutput,
              fault: np.ndarray | None = None) -> None:
        """Send what changed since each vehicle's (slot's) last step; everything for
        entering ones; the unknown values to vehicles left out (``fault`` != 0)."""
        if len(ids) == 0 or not (self.parameters or self.colour):
            return
        if fault is not None and fault.any():
            keep = np.flatnonzero(fault == 0)
            self._write_unknown([ids[i] for i in np.flatnonzero(fault).tolist()])
            if len(keep) == 0:
                return
            ids, slots, entering = [ids[i] for i in keep.tolist()], slots[keep], entering[keep]
            out = BankOutput(out.keys[keep], out.log_mu[keep], out.delta[keep], out.r_centred[keep])
        elif self._shown_unknown:
            self._shown_unknown = set()  # all back (they enter afresh: everything is sent) or gone
        codes = self.codes(out)
        cap = int(slots.max()) + 1
        if cap > len(self._last_codes):
            grown = np.full((max(cap, 2 * len(self._last_codes)), codes.shape[1]), -1, np.int32)
            grown[:len(self._last_codes)] = self._last_codes
            self._last_codes = grown
        last = self._last_codes[slots]
        last[entering] = -1
        changed = codes != last
        self._last_codes[slots] = codes
        v = self.conn.vehicle
        if self.parameters:
            rows, cols = np.nonzero(changed)
            # Texts by table lookup: probability codes index _VALUE_TEXT directly, intention
            # codes after them; then one C-level map over the calls, no Python loop body.
            value = codes[rows, cols] + np.where(cols % 4 == 3, len(_PROB_TEXT), 0)
            deque(map(v.setParameter, np.asarray(ids, object)[rows], self._keys_obj[cols],
                      _VALUE_TEXT[value]), maxlen=0)
        if self.colour:
            col = len(self.keys) - 1  # the headline intention
            for i in np.flatnonzero(changed[:, col]).tolist():
                v.setColor(ids[i], INTENTION_COLOURS[int(codes[i, col])])

    def _write_unknown(self, ids: list[str]) -> None:
        """The unknown values onto the vehicles left out this step that do not carry them yet."""
        v = self.conn.vehicle
        for vid in ids:
            if vid in self._shown_unknown:
                continue
            if self.parameters:
                for key, text in zip(self.keys, self._unknown_text):
                    v.setParameter(vid, key, text)
            if self.colour:
                v.setColor(vid, UNKNOWN_COLOUR)
        self._shown_unknown = set(ids)
