"""The ``mobil`` drivers' lane-change logic: IDM and MOBIL by hand, the choice, and a run."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from sumo_dncimm.generator import mobil as M

CAR = dict(v0=30.0, a_max=1.5, b=2.0, T=1.2, s0=2.0)


def test_idm_acceleration_golden_values():
    """By hand: v 20, v0 30, a 1.5, b 2, T 1.2, s0 2 behind a leader 30 m ahead and 2 m/s
    slower: s* = 2 + 24 + 20 * 2 / (2 sqrt 3) = 37.547, a = 1.5 (1 - (2/3)^4 - (37.547/30)^2)
    = -1.1459; on a free road 1.5 (1 - (2/3)^4) = 1.2037; a leader pulling away does not
    shrink s* below s0 + v T."""
    a = M.idm_acceleration(np.array([20.0, 20.0, 20.0]), np.array([30.0, np.inf, 30.0]),
                           np.array([2.0, 2.0, -50.0]), **CAR)
    assert a[0] == pytest.approx(-1.14594, abs=1e-4)
    assert a[1] == pytest.approx(1.20370, abs=1e-4)
    assert a[2] == pytest.approx(1.5 * (1 - (2 / 3) ** 4 - (2.0 / 30.0) ** 2), abs=1e-9)


def _veh(n, **kw):
    d = {k: np.full(n, float(v)) for k, v in {**CAR, "v": 25.0, "length": 4.5, "gap": np.inf}.items()}
    d.update({k: np.asarray(v, float) for k, v in kw.items()})
    return d


def test_mobil_gain_of_a_driver_stuck_behind_a_slow_leader():
    """Case 0: behind a leader 20 m ahead at 20 m/s, the lane beside empty: the gain is the
    free road's acceleration minus the stuck one (no follower to count). Case 1: the same
    with a car closing at 35 m/s 5 m behind in the target lane: it would have to brake
    harder than B_SAFE. Case 2: a follower in the old lane gains when c leaves (politeness
    adds it)."""
    c = _veh(3, politeness=[0.5, 0.5, 0.5])
    lead_old = _veh(3, v=[20.0, 20.0, 20.0], gap=[20.0, 20.0, 20.0])
    lead_new = _veh(3)  # none
    foll_old = _veh(3, v=[25.0, 25.0, 25.0], gap=[np.inf, np.inf, 10.0])
    foll_new = _veh(3, v=[25.0, 35.0, 25.0], gap=[np.inf, 5.0, np.inf])
    incentive, a_n_new = M.mobil_gain(c, lead_old, lead_new, foll_old, foll_new, c["politeness"])
    free = M.idm_acceleration(25.0, np.inf, 0.0, **CAR)
    stuck = M.idm_acceleration(25.0, 20.0, 5.0, **CAR)
    assert incentive[0] == pytest.approx(free - stuck) and incentive[0] > M.A_THRESHOLD + M.A_BIAS
    assert a_n_new[0] == 0.0  # no new follower
    assert a_n_new[1] < -M.B_SAFE  # unsafe for the car closing in
    o_now = M.idm_acceleration(25.0, 10.0, 0.0, **CAR)
    o_after = M.idm_acceleration(25.0, 10.0 + 4.5 + 20.0, 5.0, **CAR)
    assert incentive[2] == pytest.approx(free - stuck + 0.5 * (o_after - o_now))


def test_choose_takes_the_better_safe_possible_change_against_the_keep_right_bias():
    """Left needs a gain above A_THRESHOLD + A_BIAS, right above A_THRESHOLD - A_BIAS."""
    lo, hi = M.A_THRESHOLD - M.A_BIAS, M.A_THRESHOLD + M.A_BIAS
    inc_l = np.array([hi + 0.1, hi - 0.05, hi + 0.1, hi + 0.5, hi + 0.1, hi + 0.1, hi - 0.5])
    inc_r = np.array([lo - 0.1, lo - 0.1, lo + 0.05, lo + 0.1, lo + 1.0, lo + 1.0, lo + 0.05])
    yes = np.ones(7, bool)
    safe_l = np.array([1, 1, 1, 1, 1, 0, 1], bool)
    possible_r = np.array([1, 1, 1, 1, 0, 1, 1], bool)
    got = M.choose(inc_l, safe_l, yes, inc_r, yes, possible_r)
    # left only | neither | both, left's margin larger | left's larger | right impossible | left unsafe |
    # right only, just above its (lower) threshold
    assert got.tolist() == [1, 0, 1, 1, 1, -1, -1]


@pytest.mark.slow
def test_mobil_drivers_change_lanes_only_when_the_controller_asks(tmp_path):
    """A short run of the ``mobil`` drivers: lane changes happen, every one is exact in the
    file (the importer finds exactly SUMO's), the controller asked for at least as many
    as SUMO made (its own speed-gain and keep-right decisions are off), and the run is
    deterministic."""
    from highd_import import read_recording
    from highd_import.events import find_lane_changes
    from sumo_dncimm.generator import generate

    gen = dict(recordings=1, minutes=1.0, lanes="3", demand=2500.0, seed=7, position_noise=0.0, lateral="mobil")
    st = generate(tmp_path / "a", **gen)[0]
    assert st.lane_changes > 3 and st.overlap_rows == 0
    assert st.mobil_asked >= st.lane_changes
    rec = read_recording(tmp_path / "a", "01")
    events = find_lane_changes(rec.tracks, rec.tracks_meta)
    truth = pd.read_csv(tmp_path / "a" / "sumo_truth" / "01_laneChanges.csv")
    assert set(zip(events["id"], events["crossFrame"])) == set(zip(truth["id"], truth["frame"]))
    again = generate(tmp_path / "b", **gen)[0]
    assert (tmp_path / "b" / "01_tracks.csv").read_bytes() == (tmp_path / "a" / "01_tracks.csv").read_bytes()
    assert again.mobil_asked == st.mobil_asked


_PROBE = r"""
import json, sys
from sumo_dncimm.generator.core import _recording_seeds
from sumo_dncimm.generator.drivers import LateralOptions
from sumo_dncimm.generator.networks import load_layout
from sumo_dncimm.generator.simulate import run_simulation
rng, sumo_seed = _recording_seeds(11, 1)
run = run_simulation(load_layout("highway3x3"), 1.0, 2500.0, rng, sumo_seed, workdir=sys.argv[1],
                     lateral=LateralOptions("mobil"), lateral_seed=[11, 1, 3])
print(json.dumps({"changes": run.lane_changes.tolist(), "commands": run.mobil_commands.tolist()}))
"""


@pytest.mark.slow
def test_every_lane_change_of_the_mobil_drivers_follows_a_request_of_the_controller(tmp_path):
    """SUMO's own speed-gain and keep-right decisions are off: each change SUMO logs (the
    lane switch, half-way through the continuous manoeuvre) follows, within 10 s, a request
    of the controller for that vehicle and that lane (the 3+3 highway: no strategic ones)."""
    root = Path(__file__).resolve().parents[2]
    proc = subprocess.run([sys.executable, "-c", _PROBE, str(tmp_path)], capture_output=True, text=True,
                          cwd=root, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    changes, commands = np.array(got["changes"]).reshape(-1, 4), np.array(got["commands"]).reshape(-1, 3)
    assert len(changes) >= 5 and len(commands) >= len(changes)
    for vid, frame, _frm, to in changes:  # lanes of the carriageway = SUMO's index on this layout
        asked = commands[(commands[:, 1] == vid) & (commands[:, 2] == to) & (commands[:, 0] <= frame)
                         & (commands[:, 0] >= frame - 250)]
        assert len(asked), (vid, frame, to)
