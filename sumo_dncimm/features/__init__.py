"""The 186 context features g_t of the calibration network, batched; one code path for
both sources.

- :mod:`.schema`: the names, units and bounds of the 186 features, in order.
- :mod:`.kinematics`: lateral speed and accelerations derived from positions.
- :mod:`.instant`: the 72 instant features of a snapshot's vehicles (WHERE A FEATURE IS COMPUTED).
- :mod:`.windows`: the window statistics (mean, std, slope) every history feature goes through.
- :mod:`.history`: the 1 s history per vehicle, offline over a recording's rows
  (:class:`RecordingContext`) and online step by step (:class:`FeatureHistory`).
"""
from .history import FeatureHistory, RecordingContext, RowFeatures
from .instant import instant_features
from .kinematics import KIN_FRAMES, Kinematics, derive_kinematics_rows
from .schema import (
    CHANNEL_INDEX,
    FEATURE_SCHEMA_VERSION,
    FEATURES,
    HISTORY,
    HISTORY_FRAMES,
    HORIZON,
    INSTANT,
    N_BASE,
    N_FEATURES,
    Feature,
    feature_table_markdown,
    horizon_onehot,
)
from .windows import stats_from_sums, window_slope, window_stats

__all__ = ["CHANNEL_INDEX", "FEATURE_SCHEMA_VERSION", "FEATURES", "HISTORY", "HISTORY_FRAMES", "HORIZON",
           "INSTANT", "KIN_FRAMES", "N_BASE", "N_FEATURES", "Feature", "FeatureHistory", "Kinematics",
           "RecordingContext", "RowFeatures", "derive_kinematics_rows", "feature_table_markdown",
           "horizon_onehot", "instant_features", "stats_from_sums", "window_slope", "window_stats"]
