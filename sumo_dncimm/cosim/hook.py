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

Faults never end the run (README, Reliability): a vehicle that is not sane this step (no
lane, an unknown edge, a non-finite or implausible state) is left out of it, shown as
``dncimm.intention = "unknown"``, not logged, and written once per spell into faults.csv;
tracks that end other than by arriving at the route's end, teleports and collisions are
written there too (:meth:`DNCIMMListener._check_faults`).
"""
from __future__ import annotations

import atexit
import sys
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch
from traci import StepListener
from traci.constants import LCA_LEFT, LCA_RIGHT

from .. import settings
from ..common.config import DEFAULT, Config, DecisionConfig
from ..model.bank import BankOutput
from ..model.dncimm import DNCIMM
from ..model.modelfile import load_model
from ..predictor import OnlinePredictor
from ..pretrained import pretrained_path
from ..snapshot import FAULT_NAMES, FAULT_NO_LANE, FAULT_UNKNOWN_EDGE, fault_detail
from ..sources.sumo import SumoWorld
from ..torch_threads import cores_allowed
from . import signals
from .log import PredictionLog
from .record import LIBSUMO_CALLS, FaultLog, RunRecord
from .vehicles import VehicleWriter, parameter_choice
from .warmup import warm_up


ARRIVAL_SLACK = 1.0  # [m] a vehicle last seen within its step's travel + this of its route's end arrived there
AUTO_THREADS = 1  # torch threads of threads="auto" (measured: README, Performance, threads under contention)


def hook_threads(threads: int | str | None) -> int:
    """Torch threads the hook runs with: ``"auto"`` -> AUTO_THREADS; a number, or None
    (torch's own count), capped at :func:`cores_allowed`, so the hook never runs more
    threads than it has cores (threads that wait for each other at every operation)."""
    if threads == "auto":
        want = AUTO_THREADS
    elif threads is None:
        want = torch.get_num_threads()
    else:
        try:
            want = int(threads)
        except (TypeError, ValueError):
            raise ValueError(f"threads must be 'auto', None or a whole number >= 1 (got {threads!r})") from None
        if want < 1:
            raise ValueError(f"threads must be 'auto', None or a whole number >= 1 (got {threads!r})")
    return max(1, min(want, cores_allowed()))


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
        parameters: which posteriors are written onto the vehicles (``vehicle.setParameter``):
            ``"all"`` (every horizon and the headline, the default), ``"headline"`` (the
            headline's four: a quarter of the calls), ``"none"``; True / False as ``all`` / ``none``.
        colour: colour vehicles by intention (for sumo-gui).
        sumo_intention: log SUMO's own lane-change wish beside the model's (free traffic).
        meta: extra entries for ``run.json``.
        threads: torch threads for the bank: ``"auto"`` (the default: AUTO_THREADS), a number,
            or None (torch's own); never more than the cores this process may use
            (:func:`hook_threads`).
        position_noise: sd [m] of the sensor model applied to the positions read (0: off,
            the default; :mod:`sumo_dncimm.sensor`), ``noise_seed`` its seed.
        decision: the decision rule behind ``dncimm.intention`` and the log's intention
            (:func:`~sumo_dncimm.model.decision.decision_rule`; None: the default, P_ON 0.55,
            CONFIRM 1); run.json records the one applied.
    """

    def __init__(self, model=None, out: str | Path | None = None, conn=None,
                 headline: int = settings.HEADLINE_HORIZON_S, neighbours: str = "geometry",
                 log_format: str = "parquet", parameters: bool | str = "all", colour: bool = False,
                 sumo_intention: bool = False, meta: dict | None = None, threads: int | str | None = "auto",
                 position_noise: float = 0.0, noise_seed: int = 0, decision: DecisionConfig | None = None):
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
        self.world = SumoWorld(self.conn, neighbours, position_noise, noise_seed)
        parameters = parameter_choice(parameters)
        self.threads = hook_threads(threads)
        self.predictor = OnlinePredictor(model, self.horizons, self.threads, decision)
        self.writer = VehicleWriter(self.conn, self.horizons, self.headline, parameters, colour)
        # the compiled kernels loaded now, not in SUMO's first step (0.6-0.9 s there)
        warm_up(model, self.horizons, self.headline, parameters, colour, self.threads)
        self.sumo_intention = sumo_intention
        self.latest: tuple[list[str], BankOutput] | None = None
        self.out = Path(out) if out is not None else None
        self.log = PredictionLog(self.out, log_format) if self.out else None
        self.record = RunRecord(
            self.out, {"file_sha256": info.get("file_sha256"), "variant": model.variant, "split": info.get("split"),
                       # the model's settings, with the decision rule this run applies (not a training setting)
                       "settings": {**Config.of_model(info).to_dict(), "decision": asdict(self.predictor.rule)}},
            {"headline_horizon_s": headline, "horizons_s": list(self.horizons), "neighbours": neighbours,
             "step_length_s": settings.DT, "log_format": log_format if self.out else None,
             "position_noise_m": position_noise, "noise_seed": noise_seed, "parameters": parameters,
             "threads": self.threads},
            DEFAULT.to_dict(), meta)
        self._closed = False
        self._excluded: set[str] = set()  # vehicles left out of the last step
        self._collisions: set[tuple[str, str]] = set()  # (collider, victim) pairs of the last step
        self._expected: set[str] = set()  # vehicles the driving script removes on purpose
        self._ended_by: str | None = None  # what ended the run, when an exception passed through a step
        self._signals_mark = signals.mark()  # a signal caught later stops this run
        if self.out:
            self._write_record(finished=False)
            atexit.register(self._close_at_exit)

    # --- the step -----------------------------------------------------------------------
    def step(self, t=0) -> bool:
        """Called by SUMO after every simulation step; must return True to stay registered
        (a closed hook returns False, and SUMO drops it)."""
        if self._closed:
            return False
        self.update()
        return True

    def update(self) -> BankOutput:
        """One step: read, predict, write back, note faults, log. A signal caught by
        :func:`~.signals.stop_on_signals` meanwhile stops the run at the end of the step."""
        try:
            with signals.step_guard:
                return self._update()
        except BaseException as exc:
            self._ended_by = signals.ended_by(exc)
            if signals.ctrl_c_behind(exc):  # Ctrl-C inside a compiled call: say it as Ctrl-C
                raise KeyboardInterrupt from exc
            raise

    def _update(self) -> BankOutput:
        clock = time.perf_counter
        t0 = clock()
        now = self.conn.simulation.getTime()
        ids, snap, nb, source_faults = self.world.read(now)
        t1 = clock()
        res = self.predictor.step(snap, nb, source_faults)
        out = res.output
        t2 = clock()
        self._check_faults(now, ids, snap, res.fault)
        t3 = clock()
        self.writer.write(ids, res.slots, res.entering, out, res.fault)
        t4 = clock()
        excluded = int(np.count_nonzero(res.fault))
        if self.log is not None:
            log_ids, rows = ids, slice(None)
            if excluded:  # the log holds predictions: those left out are in faults.csv
                rows = np.flatnonzero(res.ok)
                log_ids = [ids[i] for i in rows.tolist()]
            extra = {"sumo_intention": self._sumo_wish(log_ids)} if self.sumo_intention else None
            self.log.append(now, int(round(now / settings.DT)), log_ids, out.probs[rows], snap.lane[rows],
                            snap.d[rows], out.delta[rows], out.r_centred[rows], self.horizons, extra,
                            keys=snap.key[rows], intention=out.intention[rows])
        self.latest = (ids, out)
        t5 = clock()
        self.record.count(len(ids) - excluded, t5 - t0, now, excluded,
                          {"read": t1 - t0, "predict": t2 - t1, "faults": t3 - t2, "write": t4 - t3, "log": t5 - t4})
        # the source and the writer time their own libsumo calls (from the hook's start on)
        self.record.parts[LIBSUMO_CALLS] = self.world.call_seconds + self.writer.call_seconds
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

    def _check_faults(self, now: float, ids: list[str], snap, fault: np.ndarray) -> None:
        """faults.csv: vehicles left out (once per spell), teleports, collisions (once per
        pair and spell), and tracks that ended other than by arriving at the route's end."""
        sim = self.conn.simulation
        teleported = sim.getStartingTeleportIDList()
        for vid in teleported:
            self.faults.add(now, vid, "teleport", "SUMO teleports it; it comes back as a new track")
        collided: set[str] = set()
        if sim.getCollidingVehiclesNumber():
            pairs = set()
            for col in sim.getCollisions():
                pair = (col.collider, col.victim)
                pairs.add(pair)
                collided.update(pair)
                if pair not in self._collisions:
                    self.faults.add(now, col.collider, "collision", f"with {col.victim} ({col.type})")
            self._collisions = pairs
        elif self._collisions:
            self._collisions = set()
        if fault.any() or self._excluded:
            self._note_excluded(now, ids, snap, fault)
        if self.world.departures:
            self._note_departures(now, set(teleported) | collided)
        if self._expected:  # announced, not present and not seen to leave (never there): forget
            self._expected.intersection_update(ids)

    def _note_excluded(self, now: float, ids: list[str], snap, fault: np.ndarray) -> None:
        """A row for every vehicle left out that was not left out the step before."""
        bad = np.flatnonzero(fault).tolist()
        lanes = self.world.lane_ids
        for i in bad:
            if ids[i] in self._excluded:
                continue
            code = int(fault[i])
            if code == FAULT_NO_LANE:
                detail = f"lane {lanes[i]!r}: off the road network (e.g. moveToXY, keepRoute 2, far off)"
            elif code == FAULT_UNKNOWN_EDGE:
                detail = f"lane {lanes[i]!r}: its edge's lanes cannot be read"
            else:
                detail = fault_detail(snap, i, code)
            self.faults.add(now, ids[i], FAULT_NAMES[code], detail + "; left out until sane, then a new track")
        self._excluded = {ids[i] for i in bad}

    def _note_departures(self, now: float, known: set[str]) -> None:
        """Vehicles gone since the last step, other than arrivals at their route's end and
        vehicles already logged (teleport, collision) or removed on purpose (replay)."""
        arrived = set(self.conn.simulation.getArrivedIDList())
        for dep in self.world.departures:
            vid = dep.vehicle
            if vid in known:
                continue
            if vid in self._expected:
                self._expected.discard(vid)
                continue
            if dep.lane == "":
                where = "last seen off the road"
            elif np.isnan(dep.remaining) or np.isinf(dep.remaining):
                where = f"last seen at {dep.position:.1f} m on lane {dep.lane!r}, not its route's last edge"
            else:
                where = (f"last seen {dep.remaining:.1f} m before the end of its route "
                         f"({dep.position:.1f} m on lane {dep.lane!r})")
            if vid in arrived:
                reach = dep.speed * (dep.dt if np.isfinite(dep.dt) else settings.DT) + ARRIVAL_SLACK
                if np.isfinite(dep.remaining) and dep.remaining <= reach:
                    continue  # arrived at its route's end
                self.faults.add(now, vid, "ended early", f"SUMO let it arrive; {where}")
            else:
                self.faults.add(now, vid, "removed", f"gone between steps (vehicle.remove); {where}")

    def expect_removal(self, vids) -> None:
        """Vehicles the driving script removes on purpose now (a replay's track ends): their
        departure is not a fault."""
        self._expected.update(vids)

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

    def _write_record(self, finished: bool, interrupted: str | None = None, closing: bool = False) -> None:
        try:
            sumo_version = self.conn.getVersion()[1]
        except Exception:  # before start or after close
            sumo_version = None
        interface = "libsumo" if "libsumo" in getattr(self.conn, "__name__", "") else "traci"
        self.record.write(finished, sumo_version, interface, interrupted, closing)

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

    def close(self, interrupted: str | None = None) -> dict:
        """Flush the log and write ``faults.csv`` and ``run.json``. Safe to call twice.

        ``interrupted``: what stopped the run early (a signal's name, an exception's type),
        if the caller knows; else a signal caught by :func:`~.signals.stop_on_signals` while
        the hook lived, or an exception that went through a step, says so. run.json then has ``finished:
        false`` and ``interrupted``; its summary says how far the run got."""
        if self._closed:
            return self.summary()
        self._closed = True
        interrupted = interrupted or signals.received_since(self._signals_mark) or self._ended_by
        # Unregister: libsumo keeps listeners across close() and start().
        listener_id = getattr(self, "_ID", None)
        if listener_id is not None and not getattr(self, "_unregistered", False) \
                and listener_id in self._registered():
            self.conn.removeStepListener(listener_id)
        if self.out:
            self.log.close()
            self._write_record(finished=interrupted is None, interrupted=interrupted, closing=True)
            atexit.unregister(self._close_at_exit)
        return self.summary()

    def _close_at_exit(self) -> None:
        """A script that never called close(): at interpreter exit, with what ended it when
        that was an uncaught exception (Ctrl-C included)."""
        last = getattr(sys, "last_type", None)
        self.close(interrupted=None if last is None else
                   ("SIGINT" if issubclass(last, KeyboardInterrupt) else last.__name__))

    def cleanUp(self) -> None:
        """Called by TraCI when it drops the listener (e.g. on traci.close()): close too
        (TraCI is unregistering it already)."""
        self._unregistered = True
        self.close()

    def __enter__(self) -> "DNCIMMListener":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
