"""The one configuration object: every default of the tool, with its unit, in one place.

``Config()`` is the tool as shipped, in sections (time, features, IMM, calibration,
training). :mod:`sumo_dncimm.settings` exposes these values as the named constants the
modules read; a model file stores the configuration it was trained with (its training
record's ``settings``) and every co-simulation run records the whole configuration in
``run.json``, so that what produced a result is written beside it.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields


@dataclass(frozen=True)
class TimeConfig:
    frame_rate: int = 25  # [Hz] highD's and the simulation's rate
    horizons_s: tuple[int, ...] = (1, 2, 3)  # [s] prediction horizons before the lane crossing
    headline_horizon_s: int = 2  # [s] horizon whose posterior drives dncimm.intention
    modes: tuple[str, ...] = ("LK", "LCL", "LCR")  # IMM modes, in this order everywhere

    @property
    def dt(self) -> float:
        """[s] one simulation step / one highD frame."""
        return 1.0 / self.frame_rate


@dataclass(frozen=True)
class FeatureConfig:
    history_s: float = 1.0  # [s] history window of the per-vehicle statistics
    feature_clip: float = 5.0  # [-] normalised features are clipped to +-this
    neighbour_range: float = 150.0  # [m] gap reported when a neighbour is absent / farther
    ttc_max: float = 20.0  # [s] TTC reported when not closing or no neighbour
    # the kinematics derived from positions (features/kinematics.py)
    kin_sigma_position: float = 0.03  # [m] position noise per frame the lateral filter assumes (a tracker's; highD < 0.1)
    kin_sigma_jerk: float = 0.45  # [m/s^3] white lateral jerk of the filter's constant-acceleration model
    kin_sigma_vd0: float = 0.3  # [m/s] spread of a vehicle's lateral speed when it is first seen
    kin_sigma_ad0: float = 0.3  # [m/s^2] spread of its lateral acceleration then


@dataclass(frozen=True)
class IMMConfig:
    """Motion models of the state [s, d, v_s, v_d, a_s, a_d], d positive to the left."""

    tau_longitudinal: float = 2.0  # [s] decay time of the longitudinal acceleration (Singer)
    sigma_jerk_longitudinal: float = 1.0  # [m/s^3] longitudinal process noise, all modes
    tau_lateral: float = 0.4  # [s] lag of the lateral acceleration behind its command
    omega_lk: float = 0.3  # [rad/s] lateral natural frequency pulling to the own lane centre
    omega_lc: float = 0.7  # [rad/s] lateral natural frequency pulling to the target lane centre
    damping_lateral: float = 1.0  # [-] damping ratio of the lateral command (critical)
    sigma_jerk_lateral_lk: float = 0.3  # [m/s^3] lateral process noise in lane keeping
    sigma_jerk_lateral_lc: float = 1.0  # [m/s^3] lateral process noise in the lane-change modes
    sigma_s: float = 0.10  # [m] observation noise of s
    sigma_d: float = 0.05  # [m] observation noise of d
    sigma_vs: float = 0.10  # [m/s] observation noise of v_s
    # v_d is the filtered lateral speed: ~3x its lane-keeping error (0.06 m/s at 3 cm noise),
    # whose frame-to-frame correlation (0.78) the IMM's independent-noise model would overcount
    sigma_vd: float = 0.2  # [m/s] observation noise of v_d
    pi_base_lk_to_lc: float = 0.01  # [-] base probability per step of LK -> LCL (and of LK -> LCR)
    pi_base_lc_to_lk: float = 0.02  # [-] base probability per step of LCx -> LK
    pi_base_lc_to_lc: float = 0.002  # [-] base probability per step of LCL <-> LCR
    mu_initial: tuple[float, ...] = (0.98, 0.01, 0.01)  # [-] mode probabilities of a vehicle entering


@dataclass(frozen=True)
class DecisionConfig:
    """The rule behind dncimm.intention (model/decision.py) on top of the posterior."""

    confirm_frames: int = 1  # [frames] a lane change is declared after this many frames as argmax ...
    p_on: float = 0.55  # [-] ... each with at least this posterior ...
    warmup_s: float = 1.0  # [s] ... once the vehicle has this much history (the features' window)
    p_off: float = 0.2  # [-] a declared lane change holds while its posterior stays at least this


@dataclass(frozen=True)
class CalibrationConfig:
    """The neural calibration (the paper's values)."""

    hidden: int = 64  # [-] width of h_t
    encoder_hidden: int = 128  # [-] width of the encoder's first layer
    alpha_like: float = 1.0  # [-] strength of the likelihood correction
    beta_trans: float = 1.5  # [-] strength of the transition correction
    likelihood_clip: float = 2.0  # [nat] clip of alpha * r'


@dataclass(frozen=True)
class TrainingConfig:
    """Training (the paper's values unless said)."""

    learning_rate: float = 1e-3
    weight_decay: float = 1e-4
    batch_size: int = 1024
    epochs: int = 20
    lambda_delta: float = 1e-4
    lambda_invalid: float = 0.5
    train_window_s: float = 1.0  # [s] the calibrated IMM is unrolled over this window ending at the sample
    lk_ratio: float = 0.5  # [-] scored LK samples per LC sample per recording and horizon: LK = (LCL + LCR) / 2
    lk_margin_s: float = 5.0  # [s] LK samples never lie within this time before a crossing
    settle_after_s: float = 3.0  # [s] after a crossing the manoeuvre is still ending: not lane keeping (scoring)
    # [s] training LK samples from this soon after a crossing: settling into the new lane is
    # keeping it (else the IMM's LC mode that brakes the lateral motion wins there: a
    # reversed alarm); one training window, so that no window reaches back over the crossing
    train_settle_after_s: float = 1.0
    train_lk_ratio: float = 3.0  # [-] LK training samples per LC sample, drawn across all lane-keeping frames
    lk_loss_share: float = 1.0  # [-] total loss weight of the LK samples relative to that of the LC samples
    lambda_lk_path: float = 1.0  # [-] weight of -log mu[LK] on every step of the LK samples' windows
    split: tuple[int, ...] = (43, 5, 12)  # train / validation / test recordings, as proportions
    seed: int = 0
    # [epochs] 0: keep the epoch best on validation; N: the mean of the weights after each of
    # the last N epochs (stochastic weight averaging: less spread between seeds than a pick
    # by a small validation set)
    average_last_epochs: int = 10
    train_threads: int | None = None  # [-] torch threads for training (None: SUMO_DNCIMM_TRAIN_THREADS, else 1)


_SECTIONS = {"time": TimeConfig, "features": FeatureConfig, "imm": IMMConfig, "decision": DecisionConfig,
             "calibration": CalibrationConfig, "training": TrainingConfig}


@dataclass(frozen=True)
class Config:
    """Every default of the tool, by section."""

    time: TimeConfig = field(default_factory=TimeConfig)
    features: FeatureConfig = field(default_factory=FeatureConfig)
    imm: IMMConfig = field(default_factory=IMMConfig)
    decision: DecisionConfig = field(default_factory=DecisionConfig)
    calibration: CalibrationConfig = field(default_factory=CalibrationConfig)
    training: TrainingConfig = field(default_factory=TrainingConfig)

    def to_dict(self) -> dict:
        """Plain JSON: ``{section: {name: value}}`` (tuples as lists)."""
        return {name: {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(getattr(self, name)).items()}
                for name in _SECTIONS}

    @classmethod
    def from_dict(cls, data: dict) -> "Config":
        """The configuration :meth:`to_dict` wrote; sections or names it lacks keep their
        defaults (a file of an older version), names it does not know are refused."""
        sections = {}
        for name, kind in _SECTIONS.items():
            given = dict(data.get(name, {}))
            known = {f.name: f for f in fields(kind)}
            unknown = sorted(set(given) - set(known))
            if unknown:
                raise ValueError(f"unknown setting {name}.{unknown[0]}")
            defaults = kind()
            sections[name] = kind(**{k: type(getattr(defaults, k))(v) if isinstance(getattr(defaults, k), tuple)
                                     else v for k, v in given.items()})
        unknown = sorted(set(data) - set(_SECTIONS))
        if unknown:
            raise ValueError(f"unknown settings section {unknown[0]!r}")
        return cls(**sections)

    @classmethod
    def of_model(cls, info: dict) -> "Config":
        """The configuration a model file's training record ``info`` stores under
        ``settings``; a file written before it did (the shipped models of 0.1.0 among them)
        stored only its training options (``config``, ``lk_ratio``): those, with this
        version's defaults for the rest."""
        if isinstance(info.get("settings"), dict):
            return cls.from_dict(info["settings"])
        old = info.get("config") or {}
        names = {"epochs": "epochs", "batch_size": "batch_size", "lr": "learning_rate",
                 "weight_decay": "weight_decay", "lambda_delta": "lambda_delta", "lambda_invalid": "lambda_invalid",
                 "seed": "seed"}
        training = {new: old[k] for k, new in names.items() if k in old}
        if "lk_ratio" in info:
            training["lk_ratio"] = info["lk_ratio"]
        if "train_window_s" in info:
            training["train_window_s"] = info["train_window_s"]
        return cls.from_dict({"training": training})


DEFAULT = Config()
