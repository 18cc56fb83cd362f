"""The prediction log's background writer: the same parts as writing inline, errors not lost,
and a log left open at interpreter exit still complete."""
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

import sumo_dncimm.cosim.log as log_module
from sumo_dncimm.cosim.log import PredictionLog, read_log


def _fill(log: PredictionLog, steps: int = 30, n: int = 7, seed: int = 0) -> None:
    rng = np.random.default_rng(seed)
    for k in range(steps):
        p = rng.dirichlet(np.ones(3), size=(n, 3))
        log.append(k * 0.04, k, [f"v{i}" for i in range(n)], p, np.zeros(n, np.int64), rng.normal(size=n),
                   rng.normal(size=(n, 3, 3, 3)), rng.normal(size=(n, 3, 3)), keys=np.arange(1, n + 1))


def test_the_background_writer_writes_the_same_parts_as_inline(tmp_path):
    logs = {}
    for name, background in (("inline", False), ("thread", True)):
        log = PredictionLog(tmp_path / name, chunk_rows=100, background=background)
        assert (log._writer is not None) == background
        _fill(log)
        log.close()
        log.close()  # twice is safe
        parts = sorted(p.name for p in (tmp_path / name / "predictions").iterdir())
        assert parts == [f"part-{k:05d}.parquet" for k in range(len(parts))] and len(parts) > 3
        logs[name] = read_log(tmp_path / name)
    assert len(logs["thread"]) == 30 * 7 * 3
    pd.testing.assert_frame_equal(logs["inline"], logs["thread"])


def test_a_failed_background_write_is_raised_not_lost(tmp_path, monkeypatch):
    def broken(table, name):
        raise OSError(f"disk full writing {name}")

    monkeypatch.setattr(log_module, "_write_part", broken)
    log = PredictionLog(tmp_path / "run", chunk_rows=100, background=True)
    with pytest.raises(OSError, match="disk full"):
        _fill(log)  # the second flush waits for the first part: its error comes out there
        log.close()


def test_a_log_left_open_is_completed_at_interpreter_exit(tmp_path):
    # atexit handlers run after concurrent.futures stops taking work: the last part is written inline
    code = (f"import atexit, numpy as np\nfrom sumo_dncimm.cosim.log import PredictionLog\n"
            f"log = PredictionLog({str(tmp_path / 'run')!r}, chunk_rows=100, background=True)\n"
            f"atexit.register(log.close)\n"
            f"for k in range(10):\n"
            f"    log.append(k * 0.04, k, ['a', 'b'], np.full((2, 3, 3), 1 / 3), np.zeros(2, np.int64), np.zeros(2),\n"
            f"               np.zeros((2, 3, 3, 3)), np.zeros((2, 3, 3)), keys=np.array([1, 2]))\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0 and "Traceback" not in res.stderr, res.stderr
    assert len(read_log(tmp_path / "run")) == 10 * 2 * 3
