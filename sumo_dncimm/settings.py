"""Every default of the tool as a named constant: the values of the one configuration
object, :class:`~sumo_dncimm.common.config.Config`, where each is defined with its unit.

Modules read their defaults from here; the command line and the model file can
override them.
"""
from __future__ import annotations

from .common.config import DEFAULT

_T, _F, _I, _D, _C, _TR = (DEFAULT.time, DEFAULT.features, DEFAULT.imm, DEFAULT.decision, DEFAULT.calibration,
                           DEFAULT.training)

# --- time -----------------------------------------------------------------------
FRAME_RATE = _T.frame_rate  # [Hz]
DT = _T.dt  # [s] one simulation step / one highD frame
HORIZONS_S = _T.horizons_s  # [s]
HEADLINE_HORIZON_S = _T.headline_horizon_s  # [s]
MODES = _T.modes

# --- context features -----------------------------------------------------------
HISTORY_S = _F.history_s  # [s]
FEATURE_CLIP = _F.feature_clip  # [-]
NEIGHBOUR_RANGE = _F.neighbour_range  # [m]
TTC_MAX = _F.ttc_max  # [s]
KIN_SIGMA_POSITION = _F.kin_sigma_position  # [m]
KIN_SIGMA_JERK = _F.kin_sigma_jerk  # [m/s^3]
KIN_SIGMA_VD0 = _F.kin_sigma_vd0  # [m/s]
KIN_SIGMA_AD0 = _F.kin_sigma_ad0  # [m/s^2]

# --- IMM motion models (state [s, d, v_s, v_d, a_s, a_d], d positive to the left) -
TAU_LONGITUDINAL = _I.tau_longitudinal  # [s]
SIGMA_JERK_LONGITUDINAL = _I.sigma_jerk_longitudinal  # [m/s^3]
TAU_LATERAL = _I.tau_lateral  # [s]
OMEGA_LK = _I.omega_lk  # [rad/s]
OMEGA_LC = _I.omega_lc  # [rad/s]
DAMPING_LATERAL = _I.damping_lateral  # [-]
SIGMA_JERK_LATERAL_LK = _I.sigma_jerk_lateral_lk  # [m/s^3]
SIGMA_JERK_LATERAL_LC = _I.sigma_jerk_lateral_lc  # [m/s^3]
SIGMA_S = _I.sigma_s  # [m]
SIGMA_D = _I.sigma_d  # [m]
SIGMA_VS = _I.sigma_vs  # [m/s]
SIGMA_VD = _I.sigma_vd  # [m/s]
PI_BASE_LK_TO_LC = _I.pi_base_lk_to_lc  # [-]
PI_BASE_LC_TO_LK = _I.pi_base_lc_to_lk  # [-]
PI_BASE_LC_TO_LC = _I.pi_base_lc_to_lc  # [-]
MU_INITIAL = _I.mu_initial  # [-]

# --- decision rule of dncimm.intention ------------------------------------------
DECISION_CONFIRM_FRAMES = _D.confirm_frames  # [frames]
DECISION_P_ON = _D.p_on  # [-]
DECISION_P_OFF = _D.p_off  # [-]
DECISION_WARMUP_S = _D.warmup_s  # [s]

# --- neural calibration (the paper's values) --------------------------------------
HIDDEN = _C.hidden
ENCODER_HIDDEN = _C.encoder_hidden
ALPHA_LIKE = _C.alpha_like
BETA_TRANS = _C.beta_trans
LIKELIHOOD_CLIP = _C.likelihood_clip  # [nat]

# --- training (the paper's values unless said) ------------------------------------
LEARNING_RATE = _TR.learning_rate
WEIGHT_DECAY = _TR.weight_decay
BATCH_SIZE = _TR.batch_size
EPOCHS = _TR.epochs
LAMBDA_DELTA = _TR.lambda_delta
LAMBDA_INVALID = _TR.lambda_invalid
TRAIN_WINDOW_S = _TR.train_window_s  # [s]
LK_RATIO = _TR.lk_ratio  # [-]
LK_MARGIN_S = _TR.lk_margin_s  # [s]
SETTLE_AFTER_S = _TR.settle_after_s  # [s]
TRAIN_SETTLE_AFTER_S = _TR.train_settle_after_s  # [s]
TRAIN_LK_RATIO = _TR.train_lk_ratio  # [-]
LK_LOSS_SHARE = _TR.lk_loss_share  # [-]
LAMBDA_LK_PATH = _TR.lambda_lk_path  # [-]
AVERAGE_LAST_EPOCHS = _TR.average_last_epochs  # [epochs] 0: best epoch; N: weights averaged over the last N
SPLIT = _TR.split
SEED = _TR.seed
TRAIN_THREADS = _TR.train_threads
