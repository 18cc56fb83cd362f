"""The step hook: DNC-IMM inside SUMO, every simulation step.

Three lines in a researcher's own script::

    import libsumo
    from sumo_dncimm import DNCIMMListener
    libsumo.start(["sumo", "-c", "my.sumocfg"])
    hook = DNCIMMListener("model.pt", out="run")   # or the shipped model: DNCIMMListener()
    libsumo.addStepListener(hook)
    ...  # libsumo.simulationStep() as usual
    hook.close()

Every step it reads all vehicles (:class:`~sumo_dncimm.sources.sumo.SumoWorld`), updates
their 1 s feature history, advances the bank of calibrated IMMs (one per vehicle and
horizon) and writes the posterior back onto each vehicle with ``vehicle.setParameter``:
``dncimm.pLK``, ``dncimm.pLCL``, ``dncimm.pLCR``, ``dncimm.intention`` for the headline
horizon and ``dncimm.h<H>.pLK`` ... ``dncimm.h<H>.intention`` for every horizon H. A
value is only sent when its 3-decimal text changes. With ``out`` it also writes the
prediction log, ``run.json`` and ``faults.csv``.
"""
from __future__ import annotations

import atexit
import os
import platform
import time
from collections import deque
from pathlib import Path

import numpy as np
import torch
from traci import StepListener

from .. import __version__, settings
from ..common.files import atomic_write, write_json
from ..features import FeatureHistory
from ..model.bank import BankOutput, IntentionBank
from ..model.dncimm import DNCIMM
from ..sources.sumo import SumoWorld
from .log import PredictionLog

PARAM_PREFIX = "dncimm"
PROB_DECIMALS = 3  # parameters are written with this many decimals
_PROB_TEXT = [f"{i / 10 ** PROB_DECIMALS:.{PROB_DECIMALS}f}" for i in range(10 ** PROB_DECIMALS + 1)]
_VALUE_TEXT = np.array(_PROB_TEXT + list(settings.MODES), object)  # code -> parameter text
THREADS_MIN_VEHICLES = 200  # [vehicles] from here on a second torch thread pays (2-core Xeon)
INTENTION_COLOURS = {0: (200, 200, 200, 255), 1: (40, 120, 255, 255), 2: (255, 140, 0, 255)}


def _threads_allowed() -> int:
    """Threads this process may use: OMP_NUM_THREADS where set (batch runs set it), else
    the CPUs it may run on."""
    env = os.environ.get("OMP_NUM_THREADS", "")
    if env.isdigit() and int(env) > 0:
        return int(env)
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def _import_libsumo():
    import libsumo

    return libsumo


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


class FaultLog:
    """Trouble during a run (teleport, collision, removal, refused move): logged, not fatal."""

    def __init__(self):
        self.rows: list[tuple[float, str, str, str]] = []
        self.counts: dict[str, int] = {}

    def add(self, time_s: float, vehicle: str, kind: str, detail: str = "") -> None:
        self.rows.append((time_s, vehicle, kind, detail))
        self.counts[kind] = self.counts.get(kind, 0) + 1

    def write(self, path: Path) -> None:
        import pandas as pd

        with atomic_write(path) as tmp:
            pd.DataFrame(self.rows, columns=["time", "vehicle", "kind", "detail"]).to_csv(tmp, index=False)


class DNCIMMListener(StepListener):
    """A ``traci.StepListener`` running DNC-IMM on every vehicle every step.

    Args:
        model: a model file, a loaded :class:`DNCIMM`, or None for the shipped model.
        out: run folder for the prediction log, ``run.json`` and ``faults.csv`` (None: no files).
        conn: the ``libsumo`` (default) or ``traci`` module the simulation runs in.
        headline: horizon [s] whose posterior drives ``dncimm.intention``.
        neighbours: ``geometry`` (straight highways: exact and fast) or ``sumo`` (any network).
        log_format: ``parquet`` or ``csv``.
        parameters: write the posteriors onto the vehicles (``vehicle.setParameter``).
        colour: colour vehicles by intention (for sumo-gui).
        sumo_intention: log SUMO's own lane-change wish beside the model's (free traffic).
        meta: extra entries for ``run.json``.
        threads: torch threads for the bank. ``"auto"`` (default): one while fewer than
            THREADS_MIN_VEHICLES vehicles are present (small tensors, where more threads only
            wait on each other), else two if torch may use two (``OMP_NUM_THREADS``; SUMO is
            single-threaded and waits for the hook meanwhile); a number fixes it; None leaves
            torch as is.
    """

    def __init__(self, model=None, out: str | Path | None = None, conn=None,
                 headline: int = settings.HEADLINE_HORIZON_S, neighbours: str = "geometry",
                 log_format: str = "parquet", parameters: bool = True, colour: bool = False,
                 sumo_intention: bool = False, meta: dict | None = None, threads: int | str | None = "auto"):
        super().__init__()
        self._threads_big = None  # "auto": threads for big batches
        if threads == "auto":
            self._threads_big = min(2, _threads_allowed())
            torch.set_num_threads(1)
        elif threads is not None:
            torch.set_num_threads(int(threads))
        from ..model.modelfile import load_model
        from ..pretrained import pretrained_path

        info: dict = {}
        if model is None:
            model = pretrained_path()
        if isinstance(model, (str, Path)):
            model, info = load_model(model)
        if not isinstance(model, DNCIMM):
            raise TypeError("the hook needs a DNC-IMM model (not a direct classifier)")
        self.model, self.model_info = model, info
        self.conn = conn or _import_libsumo()
        self.horizons = settings.HORIZONS_S
        if headline not in self.horizons:
            raise ValueError(f"headline horizon must be one of {self.horizons}")
        self.headline = self.horizons.index(headline)
        self.world = SumoWorld(self.conn, neighbours)
        self.history = FeatureHistory()
        self.bank = IntentionBank(model, self.horizons)
        self.slots = Slots()
        self.parameters, self.colour, self.sumo_intention = parameters, colour, sumo_intention
        self._keys_param = [f"{PARAM_PREFIX}.h{h}.{k}" for h in self.horizons
                            for k in ("pLK", "pLCL", "pLCR", "intention")] + \
                           [f"{PARAM_PREFIX}.{k}" for k in ("pLK", "pLCL", "pLCR", "intention")]
        self._keys_obj = np.array(self._keys_param, object)
        self._last_codes = np.zeros((0, len(self._keys_param)), np.int32)
        self.faults = FaultLog()
        self.steps = 0
        self.vehicle_steps = 0
        self.seconds = 0.0
        self.latest: tuple[list[str], BankOutput] | None = None
        self.out = Path(out) if out is not None else None
        self.log = PredictionLog(self.out, log_format) if self.out else None
        self._meta = {"created": time.strftime("%Y-%m-%dT%H:%M:%S"), **(meta or {})}
        self._closed = False
        if self.out:
            self._write_run_json(finished=False)
            atexit.register(self.close)

    # --- the step -----------------------------------------------------------------------
    def step(self, t=0) -> bool:
        """Called by SUMO after every simulation step; must return True to stay registered
        (a closed hook returns False, and SUMO drops it)."""
        if self._closed:
            return False
        self.update()
        return True

    def update(self) -> BankOutput:
        t0 = time.perf_counter()
        c = self.conn
        now = c.simulation.getTime()
        frame = int(round(now / settings.DT))
        ids, snap, nb = self.world.read()
        slots, entering, released = self.slots.assign(snap.key)
        if released:
            self.history.reset(np.asarray(released))
        if entering.any():
            self.history.reset(slots[entering])
        feats = self.history.step(snap, slots, nb)
        if self._threads_big is not None:
            want = self._threads_big if len(ids) >= THREADS_MIN_VEHICLES else 1
            if want != torch.get_num_threads():
                torch.set_num_threads(want)
        out = self.bank.step(snap.key, feats)
        self._check_faults(now)
        if self.parameters or self.colour:
            self._write_back(ids, slots, entering, out)
        if self.log is not None:
            extra = {"sumo_intention": self._sumo_wish(ids)} if self.sumo_intention else None
            self.log.append(now, frame, ids, out.probs, snap.lane, snap.d, out.delta,
                            out.r_centred, self.horizons, extra, keys=snap.key)
        self.latest = (ids, out)
        self.steps += 1
        self.vehicle_steps += len(ids)
        self.seconds += time.perf_counter() - t0
        return out

    def _write_back(self, ids: list[str], slots: np.ndarray, entering: np.ndarray, out: BankOutput) -> None:
        n, H = out.log_mu.shape[:2]
        if n == 0:
            return
        scale = 10 ** PROB_DECIMALS
        probs = out.probs
        intent = out.intention
        codes = np.empty((n, len(self._keys_param)), np.int32)
        for h in range(H):
            codes[:, 4 * h:4 * h + 3] = np.rint(probs[:, h] * scale)
            codes[:, 4 * h + 3] = intent[:, h]
        codes[:, 4 * H:] = codes[:, 4 * self.headline:4 * self.headline + 4]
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
            set_parameter = v.setParameter
            deque(map(set_parameter, np.asarray(ids, object)[rows], self._keys_obj[cols],
                      _VALUE_TEXT[value]), maxlen=0)
        if self.colour:
            col = 4 * H + 3
            for i in np.flatnonzero(changed[:, col]).tolist():
                v.setColor(ids[i], INTENTION_COLOURS[int(codes[i, col])])

    def _sumo_wish(self, ids: list[str]) -> np.ndarray:
        """SUMO's own lane-change wish per vehicle: LCL / LCR / LK (from getLaneChangeState)."""
        from traci.constants import LCA_LEFT, LCA_RIGHT

        v = self.conn.vehicle
        out = np.empty(len(ids), object)
        for i, vid in enumerate(ids):
            left = v.getLaneChangeState(vid, 1)[0] & LCA_LEFT
            right = v.getLaneChangeState(vid, -1)[0] & LCA_RIGHT
            out[i] = "LCL" if left else ("LCR" if right else "LK")
        return out

    def _check_faults(self, now: float) -> None:
        sim = self.conn.simulation
        for vid in sim.getStartingTeleportIDList():
            self.faults.add(now, vid, "teleport")
        if sim.getCollidingVehiclesNumber():
            for col in sim.getCollisions():
                self.faults.add(now, col.collider, "collision", f"with {col.victim} ({col.type})")

    # --- the end ------------------------------------------------------------------------
    def summary(self) -> dict:
        per = self.seconds / self.vehicle_steps * 1e6 if self.vehicle_steps else float("nan")
        return {"steps": self.steps, "vehicle_steps": self.vehicle_steps,
                "hook_seconds": self.seconds, "hook_us_per_vehicle_step": per,
                "faults": dict(self.faults.counts)}

    def _write_run_json(self, finished: bool) -> None:
        try:
            sumo_version = self.conn.getVersion()[1]
        except Exception:  # before start or after close
            sumo_version = self._meta.get("sumo_version", "unknown")
        self._meta["sumo_version"] = sumo_version
        data = {
            **self._meta, "finished": finished,
            "model": {"file_sha256": self.model_info.get("file_sha256"),
                      "variant": self.model.variant, "split": self.model_info.get("split")},
            "settings": {"headline_horizon_s": self.horizons[self.headline],
                         "horizons_s": list(self.horizons), "neighbours": self.world.neighbour_mode,
                         "step_length_s": settings.DT, "log_format": self.log.fmt if self.log else None},
            "versions": {"sumo_dncimm": __version__, "torch": torch.__version__,
                         "python": platform.python_version(),
                         "interface": "libsumo" if "libsumo" in getattr(self.conn, "__name__", "") else "traci"},
            "summary": self.summary(),
        }
        write_json(self.out / "run.json", data, default=str)

    def _registered(self) -> dict:
        """The listeners registered where this hook lives (libsumo's manager, or the
        current TraCI connection, which is a step manager itself)."""
        manager = getattr(self.conn, "_stepManager", None)  # libsumo
        if manager is None:
            try:
                manager = self.conn.getConnection()
            except Exception:  # no connection (closed)
                return {}
        return getattr(manager, "_stepListeners", {})

    def add_meta(self, **entries) -> None:
        self._meta.update(entries)

    def close(self) -> dict:
        """Flush the log and write ``run.json`` / ``faults.csv``. Safe to call twice."""
        if self._closed:
            return self.summary()
        self._closed = True
        # Unregister: libsumo keeps listeners across close() and start().
        listener_id = getattr(self, "_ID", None)
        if listener_id is not None and not getattr(self, "_unregistered", False) \
                and listener_id in self._registered():
            self.conn.removeStepListener(listener_id)
        if self.out:
            self.log.close()
            self.faults.write(self.out / "faults.csv")
            self._write_run_json(finished=True)
            atexit.unregister(self.close)
        return self.summary()

    def cleanUp(self) -> None:
        """Called by TraCI when it drops the listener (e.g. on traci.close()): close too
        (TraCI is unregistering it already)."""
        self._unregistered = True
        self.close()

    def __enter__(self) -> "DNCIMMListener":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
