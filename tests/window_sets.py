"""Random training window sets of the trainer's shapes, for tests that need no recording."""
from __future__ import annotations

import numpy as np
import pandas as pd

from sumo_dncimm.training.dataset import WindowSet


def random_window_set(rng, rows: int, samples: int, rid: str) -> WindowSet:
    T = 26
    start = rng.integers(0, rows - T, samples)
    windows = start[:, None] + np.arange(T)[None, :]
    table = pd.DataFrame({"recording": rid, "id": rng.integers(1, 50, samples), "frame": start + T,
                          "row": start + T - 1, "horizon": rng.integers(0, 3, samples),
                          "label": rng.integers(0, 3, samples), "crossFrame": -1})
    return WindowSet(base=(rng.normal(size=(rows, 183)) * rng.uniform(0.1, 50, 183) + rng.normal(0, 30, 183)
                           ).astype(np.float32),
                     z=rng.normal(size=(rows, 4)).astype(np.float32), targets=rng.normal(size=(rows, 3)).astype(np.float32),
                     lanes_valid=rng.random((rows, 3)) < 0.8, windows=windows, horizon=table["horizon"].to_numpy(),
                     label=table["label"].to_numpy(), samples=table)
