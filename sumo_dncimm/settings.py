"""Every default of the tool, in one place, with units.

Modules read their defaults from here; the command line and the model file can
override them. Physical constants carry their unit in a trailing comment.
"""
from __future__ import annotations

# --- time -----------------------------------------------------------------------
FRAME_RATE = 25  # [Hz] highD's and the simulation's rate
DT = 1.0 / FRAME_RATE  # [s] one simulation step / one highD frame
HORIZONS_S = (1, 2, 3)  # [s] prediction horizons before the lane crossing
HEADLINE_HORIZON_S = 2  # [s] horizon whose posterior drives dncimm.intention
MODES = ("LK", "LCL", "LCR")  # IMM modes, in this order everywhere

# --- context features -----------------------------------------------------------
HISTORY_S = 1.0  # [s] history window of the per-vehicle statistics
FEATURE_CLIP = 5.0  # [-] normalised features are clipped to +-this
NEIGHBOUR_RANGE = 150.0  # [m] gap reported when a neighbour is absent / farther
TTC_MAX = 20.0  # [s] TTC reported when not closing or no neighbour

# --- kinematics derived from positions (features/kinematics.py) ------------------
KIN_SIGMA_POSITION = 0.03  # [m] position noise per frame the lateral filter assumes (a tracker's; highD < 0.1)
KIN_SIGMA_JERK = 0.45  # [m/s^3] white lateral jerk of the filter's constant-acceleration model
KIN_SIGMA_VD0 = 0.3  # [m/s] spread of a vehicle's lateral speed when it is first seen
KIN_SIGMA_AD0 = 0.3  # [m/s^2] spread of its lateral acceleration then

# --- IMM motion models (state [s, d, v_s, v_d, a_s, a_d], d positive to the left) -
TAU_LONGITUDINAL = 2.0  # [s] decay time of the longitudinal acceleration (Singer)
SIGMA_JERK_LONGITUDINAL = 1.0  # [m/s^3] longitudinal process noise, all modes
TAU_LATERAL = 0.4  # [s] lag of the lateral acceleration behind its command
OMEGA_LK = 0.3  # [rad/s] lateral natural frequency pulling to the own lane centre
OMEGA_LC = 0.7  # [rad/s] lateral natural frequency pulling to the target lane centre
DAMPING_LATERAL = 1.0  # [-] damping ratio of the lateral command (critical)
SIGMA_JERK_LATERAL_LK = 0.3  # [m/s^3] lateral process noise in lane keeping
SIGMA_JERK_LATERAL_LC = 1.0  # [m/s^3] lateral process noise in the lane-change modes
SIGMA_S = 0.10  # [m] observation noise of s
SIGMA_D = 0.05  # [m] observation noise of d
SIGMA_VS = 0.10  # [m/s] observation noise of v_s
SIGMA_VD = 0.2  # [m/s] observation noise of v_d: ~3x the filtered v_d's error in lane keeping (0.06 at 3 cm), whose frame-to-frame correlation (0.78) the IMM does not model
PI_BASE_LK_TO_LC = 0.01  # [-] base probability per step of LK -> LCL (and of LK -> LCR)
PI_BASE_LC_TO_LK = 0.02  # [-] base probability per step of LCx -> LK
PI_BASE_LC_TO_LC = 0.002  # [-] base probability per step of LCL <-> LCR
MU_INITIAL = (0.98, 0.01, 0.01)  # [-] mode probabilities of a vehicle entering

# --- decision rule of dncimm.intention (model/decision.py) ------------------------
DECISION_CONFIRM_FRAMES = 5  # [frames] a lane change is declared after this many frames as argmax (0.2 s)
DECISION_P_ON = 0.5  # [-] ... each with at least this posterior

# --- neural calibration (the paper's values) --------------------------------------
HIDDEN = 64  # [-] width of h_t
ENCODER_HIDDEN = 128  # [-] width of the encoder's first layer
ALPHA_LIKE = 1.0  # [-] strength of the likelihood correction
BETA_TRANS = 1.5  # [-] strength of the transition correction
LIKELIHOOD_CLIP = 2.0  # [nat] clip of alpha * r'

# --- training (the paper's values unless said) ------------------------------------
LEARNING_RATE = 1e-3
WEIGHT_DECAY = 1e-4
BATCH_SIZE = 1024
EPOCHS = 20
LAMBDA_DELTA = 1e-4
LAMBDA_INVALID = 0.5
TRAIN_WINDOW_S = 1.0  # [s] the calibrated IMM is unrolled over this window ending at the sample
LK_RATIO = 0.5  # [-] LK samples per LC sample per recording and horizon: LK = (LCL + LCR) / 2
LK_MARGIN_S = 5.0  # [s] LK samples never lie within this time before a crossing
SETTLE_AFTER_S = 3.0  # [s] after a crossing the manoeuvre is still ending: not lane keeping
TRAIN_LK_RATIO = 3.0  # [-] LK training samples per LC sample, drawn across all lane-keeping frames
LK_LOSS_SHARE = 1.0  # [-] total loss weight of the LK samples relative to that of the LC samples
LAMBDA_LK_PATH = 1.0  # [-] weight of -log mu[LK] on every step of the LK samples' windows
SPLIT = (43, 5, 12)  # train / validation / test recordings, as proportions
SEED = 0
TRAIN_THREADS = None  # [-] torch threads for training (None: every core)
