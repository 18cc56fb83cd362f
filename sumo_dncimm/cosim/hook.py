"""The step hook: DNC-IMM inside SUMO, every simulation step.

Three lines in a researcher's own script::

    import libsumo
    from sumo_dncimm import DNCIMMListener
    libsumo.start(["sumo", "-c", "my.sumocfg"])
    hook = DNCIMMListener("model.pt", out="run")   # or the shipped model: DNCIMMListener()
    libsumo.addStepListener(hook)
    ...  # libsumo.simulationStep() as usual
    hook.close()

Every step it reads all vehicles (:class:`~sumo_dncimm.sources.sumo.SumoWorld`), runs the
online predictor on them (:class:`~sumo_dncimm.predictor.OnlinePredictor`: feature history
and the bank of calibrated IMMs, one per vehicle and horizon), writes the posteriors back
onto each vehicle (:mod:`.vehicles`), notes SUMO's faults and, with ``out``, appends to the
prediction log (:mod:`.log`) and keeps the run record (``run.json``, ``faults.csv``:
:mod:`.record`). This module is the SUMO adapter that joins them.
"""
from __future__ import annotations

import atexit
import time
from pathlib import Path

import numpy as np
from traci import StepListener
from traci.constants import LCA_LEFT, LCA_RIGHT

from .. import settings
from ..common.config import DEFAULT, Config
from ..model.bank import BankOutput
from ..model.dncimm import DNCIMM
from ..model.modelfile import load_model
from ..predictor import OnlinePredictor
from ..pretrained import pretrained_path
from ..sources.sumo import SumoWorld
from .log import PredictionLog
from .record import FaultLog, RunRecord
from .vehicles import VehicleWriter


def _import_libsumo():
    """libsumo, imported only when the hook is not given a connection: it loads SUMO."""
    import libsumo

    return libsumo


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
        threads: torch threads for the bank (see :class:`~sumo_dncimm.predictor.OnlinePredictor`;
            ``"auto"`` by default: SUMO is single-threaded and waits for the hook meanwhile).
    """

    def __init__(self, model=None, out: str | Path | None = None, conn=None,
                 headline: int = settings.HEADLINE_HORIZON_S, neighbours: str = "geometry",
                 log_format: str = "parquet", parameters: bool = True, colour: bool = False,
                 sumo_intention: bool = False, meta: dict | None = None, threads: int | str | None = "auto"):
        super().__init__()
        info: dict = {}
        if model is None:
            model = pretrained_path()
        if isinstance(model, (str, Path)):
            model, info = load_model(model, kind="dncimm")
        if not isinstance(model, DNCIMM):
            raise TypeError("the hook needs a DNC-IMM model (not a direct classifier)")
        self.model, self.model_info = model, info
        self.conn = conn or _import_libsumo()
        self.horizons = settings.HORIZONS_S
        if headline not in self.horizons:
            raise ValueError(f"headline horizon must be one of {self.horizons}")
        self.headline = self.horizons.index(headline)
        self.world = SumoWorld(self.conn, neighbours)
        self.predictor = OnlinePredictor(model, self.horizons, threads)
        self.writer = VehicleWriter(self.conn, self.horizons, self.headline, parameters, colour)
        self.sumo_intention = sumo_intention
        self.latest: tuple[list[str], BankOutput] | None = None
        self.out = Path(out) if out is not None else None
        self.log = PredictionLog(self.out, log_format) if self.out else None
        self.record = RunRecord(
            self.out, {"file_sha256": info.get("file_sha256"), "variant": model.variant, "split": info.get("split"),
                       "settings": Config.of_model(info).to_dict()},
            {"headline_horizon_s": headline, "horizons_s": list(self.horizons), "neighbours": neighbours,
             "step_length_s": settings.DT, "log_format": log_format if self.out else None},
            DEFAULT.to_dict(), meta)
        self._closed = False
        if self.out:
            self._write_record(finished=False)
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
        now = self.conn.simulation.getTime()
        ids, snap, nb = self.world.read()
        res = self.predictor.step(snap, nb)
        out = res.output
        self._check_faults(now)
        self.writer.write(ids, res.slots, res.entering, out)
        if self.log is not None:
            extra = {"sumo_intention": self._sumo_wish(ids)} if self.sumo_intention else None
            self.log.append(now, int(round(now / settings.DT)), ids, out.probs, snap.lane, snap.d, out.delta,
                            out.r_centred, self.horizons, extra, keys=snap.key)
        self.latest = (ids, out)
        self.record.count(len(ids), time.perf_counter() - t0)
        return out

    def _sumo_wish(self, ids: list[str]) -> np.ndarray:
        """SUMO's own lane-change wish per vehicle: LCL / LCR / LK (from getLaneChangeState)."""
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

    # --- the run record ---------------------------------------------------------------------
    @property
    def faults(self) -> FaultLog:
        return self.record.faults

    @property
    def steps(self) -> int:
        return self.record.steps

    @property
    def vehicle_steps(self) -> int:
        return self.record.vehicle_steps

    @property
    def seconds(self) -> float:
        return self.record.seconds

    def summary(self) -> dict:
        return self.record.summary()

    def add_meta(self, **entries) -> None:
        self.record.meta.update(entries)

    def _write_record(self, finished: bool) -> None:
        try:
            sumo_version = self.conn.getVersion()[1]
        except Exception:  # before start or after close
            sumo_version = None
        interface = "libsumo" if "libsumo" in getattr(self.conn, "__name__", "") else "traci"
        self.record.write(finished, sumo_version, interface)

    # --- the end ------------------------------------------------------------------------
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
            self._write_record(finished=True)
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
