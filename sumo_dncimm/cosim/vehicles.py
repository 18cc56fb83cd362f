"""What the hook writes onto SUMO's vehicles: the posteriors as parameters, the intention as colour.

With ``parameters="all"`` (the default) each vehicle gets ``dncimm.h<H>.pLK`` ...
``dncimm.h<H>.intention`` for every horizon H and ``dncimm.pLK``, ``dncimm.pLCL``,
``dncimm.pLCR``, ``dncimm.intention`` for the headline one, as texts with three decimals;
``"headline"`` writes only the headline's four, ``"none"`` nothing (the log and
``hook.latest`` still have every horizon). A value is only sent when its text changes.
Each ``setParameter`` costs about 1 us in libsumo: writing the headline's four instead of
all sixteen cut the hook's time at 300 plain vehicles by 30% (``bench``, README Performance).

A vehicle left out of a step (its state is not sane, see :mod:`sumo_dncimm.predictor`)
gets ``"nan"`` as every probability and ``"unknown"`` as every intention (``float()``
reads "nan"), and, with colours, UNKNOWN_COLOUR; once, when it is left out.
"""
from __future__ import annotations

import time
from collections import deque

import numpy as np
from numba import njit

from .. import settings
from ..common.native import native
from ..model.bank import BankOutput

PARAM_PREFIX = "dncimm"
PROB_DECIMALS = 3  # parameters are written with this many decimals
_PROB_TEXT = [f"{i / 10 ** PROB_DECIMALS:.{PROB_DECIMALS}f}" for i in range(10 ** PROB_DECIMALS + 1)]
_VALUE_TEXT = np.array(_PROB_TEXT + list(settings.MODES), object)  # code -> parameter text
INTENTION_COLOURS = {0: (200, 200, 200, 255), 1: (40, 120, 255, 255), 2: (255, 140, 0, 255)}
UNKNOWN_PROBABILITY, UNKNOWN_INTENTION = "nan", "unknown"  # the parameters of a vehicle left out
UNKNOWN_COLOUR = (160, 0, 160, 255)


PARAMETER_CHOICES = ("all", "headline", "none")  # what parameters= may say


def parameter_choice(parameters) -> str:
    """``all`` / ``headline`` / ``none`` from the hook's ``parameters=`` (True and False,
    as before, mean ``all`` and ``none``)."""
    if parameters is True:
        return "all"
    if parameters is False or parameters is None:
        return "none"
    if parameters not in PARAMETER_CHOICES:
        raise ValueError(f"parameters must be one of {', '.join(PARAMETER_CHOICES)} (got {parameters!r})")
    return parameters


def parameter_keys(horizons, which: str = "all") -> list[str]:
    """The parameter names written for ``which`` (see :func:`parameter_choice`); for
    ``all`` in the order of the codes of :meth:`VehicleWriter.codes`: per horizon pLK,
    pLCL, pLCR, intention; then the headline's four."""
    headline = [f"{PARAM_PREFIX}.{k}" for k in ("pLK", "pLCL", "pLCR", "intention")]
    which = parameter_choice(which)
    if which == "none":
        return []
    if which == "headline":
        return headline
    return [f"{PARAM_PREFIX}.h{h}.{k}" for h in horizons for k in ("pLK", "pLCL", "pLCR", "intention")] + headline


class VehicleWriter:
    """Writes the bank's output onto the vehicles through ``conn.vehicle`` (libsumo or traci)."""

    def __init__(self, conn, horizons, headline: int, parameters: bool | str = "all", colour: bool = False):
        self.conn = conn
        self._set_parameter = native(conn.vehicle, "setParameter")  # libsumo's C function where it is its own
        self.headline = headline  # index into horizons
        self.which = parameter_choice(parameters)
        self.parameters, self.colour = self.which != "none", colour
        self.keys = parameter_keys(horizons, self.which)  # the names written
        n_all = 4 * len(horizons) + 4
        # Columns of codes() kept per slot: those written, and the headline intention for colours.
        cols = list(range(n_all - len(self.keys), n_all))
        if colour and n_all - 1 not in cols:
            cols.append(n_all - 1)
        self._cols = np.array(cols, np.int64)
        self._colour_col = len(cols) - 1  # the headline intention (the last kept column)
        self._keys_obj = np.array(self.keys + [""] * (len(cols) - len(self.keys)), object)
        self._intention_col = self._cols % 4 == 3
        self._last_codes = np.zeros((0, len(cols)), np.int32)  # per slot: what SUMO has
        self._unknown_text = [UNKNOWN_INTENTION if k.endswith(".intention") else UNKNOWN_PROBABILITY
                              for k in self.keys]
        self._shown_unknown: set[str] = set()  # vehicles that carry the unknown values now
        self.call_seconds = 0.0  # [s] spent in setParameter / setColor of every step, summed

    def codes(self, out: BankOutput) -> np.ndarray:
        """[N, 4H + 4] the value of every parameter as a code: probability x 1000, or the
        intention's class index."""
        n, H = out.log_mu.shape[:2]
        codes = np.empty((n, 4 * H + 4), np.int32)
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
            out = BankOutput(out.keys[keep], out.log_mu[keep], out.delta[keep], out.r_centred[keep],
                             None if out.declared is None else out.declared[keep])
        elif self._shown_unknown:
            self._shown_unknown = set()  # all back (they enter afresh: everything is sent) or gone
        cap = int(slots.max()) + 1
        if cap > len(self._last_codes):
            grown = np.full((max(cap, 2 * len(self._last_codes)), len(self._cols)), -1, np.int32)
            grown[:len(self._last_codes)] = self._last_codes
            self._last_codes = grown
        # one compiled pass: each kept value's code, compared with what SUMO has, updated
        rows, cols, value, n_sent, colour_rows, n_colour = _changes(
            np.ascontiguousarray(out.probs), np.ascontiguousarray(out.intention), self.headline, self._cols,
            self._intention_col, len(self.keys), self._colour_col if self.colour else -1, self._last_codes,
            np.ascontiguousarray(slots, np.int64), np.ascontiguousarray(entering, np.bool_),
            out.probs.dtype.type(10 ** PROB_DECIMALS), len(_PROB_TEXT))
        v = self.conn.vehicle
        t0 = time.perf_counter()
        if n_sent:
            # texts by table lookup, then one C-level map over the calls, no Python loop body
            deque(map(self._set_parameter, np.asarray(ids, object)[rows[:n_sent]], self._keys_obj[cols[:n_sent]],
                      _VALUE_TEXT[value[:n_sent]]), maxlen=0)
        if n_colour:
            codes = self._last_codes[slots[colour_rows[:n_colour]], self._colour_col]
            for i, c in zip(colour_rows[:n_colour].tolist(), codes.tolist()):  # only those that changed
                v.setColor(ids[i], INTENTION_COLOURS[int(c)])
        self.call_seconds += time.perf_counter() - t0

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


@njit(cache=True)
def _changes(probs, intention, headline, cols, is_intention, n_params, colour_col, last, slots, entering, scale,
             n_prob_text):
    """The kept columns ``cols`` of :meth:`VehicleWriter.codes` of every vehicle (the
    probability's code ``rint(p x scale)`` in the posterior's float type (``scale`` is of
    it), as numpy rounds the array, or
    the intention's class), compared with ``last[slot]`` (what SUMO has; -1 for entering
    vehicles), which is updated. Returns the changed parameters (rows, columns, index into
    _VALUE_TEXT; the first ``n_sent``) and the rows whose colour column changed."""
    N, K = slots.shape[0], cols.shape[0]
    H = probs.shape[1]
    rows = np.empty(N * n_params, np.int64)
    pcols = np.empty(N * n_params, np.int64)
    value = np.empty(N * n_params, np.int64)
    colour_rows = np.empty(N, np.int64)
    n_sent = n_colour = 0
    for i in range(N):
        sl = slots[i]
        for k in range(K):
            col = cols[k]
            h = col // 4 if col < 4 * H else headline
            j = col % 4
            code = np.int32(intention[i, h]) if j == 3 else np.int32(np.rint(probs[i, h, j] * scale))
            changed = entering[i] or code != last[sl, k]
            last[sl, k] = code
            if changed:
                if k < n_params:
                    rows[n_sent] = i
                    pcols[n_sent] = k
                    value[n_sent] = code + (n_prob_text if is_intention[k] else 0)
                    n_sent += 1
                if k == colour_col:
                    colour_rows[n_colour] = i
                    n_colour += 1
    return rows, pcols, value, n_sent, colour_rows, n_colour
