"""train / ablate build their windows one recording at a time: the same set as all
recordings at once (memory then holds one recording besides the windows)."""
from __future__ import annotations

import numpy as np
import pandas as pd

from sumo_dncimm.commands.train import windows_of
from sumo_dncimm.training.samples import samples_of
from sumo_dncimm.sources.recording import open_recordings
from sumo_dncimm.training.dataset import build_windows


def test_windows_built_recording_by_recording_equal_all_at_once(imported):
    rids = ["01", "02", "03"]
    recs = open_recordings(imported, ",".join(rids))
    whole = build_windows(recs, samples_of(recs, 3.0, 7))
    parts = windows_of(imported, rids, 3.0, 7)
    assert len(parts) == len(whole) > 100 and parts.windows.max() == len(parts.base) - 1
    for k in ("base", "z", "targets", "lanes_valid", "horizon", "label"):
        np.testing.assert_array_equal(getattr(parts, k), getattr(whole, k), err_msg=k)
    # what each window reads is the same (the index arrays may not differ either)
    np.testing.assert_array_equal(parts.windows, whole.windows)
    pd.testing.assert_frame_equal(parts.samples, whole.samples)
    assert set(parts.samples["recording"]) == set(rids)
