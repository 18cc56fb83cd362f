"""The drivers' lateral behaviour (generator/drivers.py, generator/synthetic.py).

Fast tests build runs by hand (no SUMO): the synthetic model's lane changes cross at
SUMO's frame with no step in lateral speed, its wander keeps the body in its lane, its
excursions return without crossing and avoid vehicles alongside; the abandonment
controller commands the right drivers the right way. Slow tests run SUMO briefly.
"""
from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from highd_import.columns import TRACKS_FILE
from sumo_dncimm.generator import drivers as D
from sumo_dncimm.generator.demand import Fleet
from sumo_dncimm.generator.networks import load_layout
from sumo_dncimm.generator.simulate import STEP_LENGTH, RawRun
from sumo_dncimm.generator.synthetic import synthesise

LAYOUT = load_layout("highway3x3")  # 3.75 m lanes
W = 3.75  # [m]
ROOT = Path(__file__).resolve().parents[1]


# --- the min-jerk pieces ----------------------------------------------------------
def test_min_jerk_and_warp_are_smooth_steps():
    u = np.linspace(0.0, 1.0, 100_001)
    h = u[1] - u[0]
    for k in (-0.3, 0.0, 0.3):
        m = D.min_jerk(D.warp(u, k))
        v, a = np.gradient(m, h), np.gradient(np.gradient(m, h), h)
        assert m[0] == 0.0 and m[-1] == 1.0 and np.all(np.diff(m) >= 0)
        assert abs(v[0]) < 1e-3 and abs(v[-1]) < 1e-3 and abs(a[1]) < 1e-2 and abs(a[-2]) < 1e-2
    # golden values: s(1/2) = 1/2, s'(1/2) = 30/16, s(1/4) = 0.103515625
    assert D.min_jerk(np.array([0.5, 0.25]))[0] == 0.5
    assert D.min_jerk(np.array([0.25]))[0] == pytest.approx(0.103515625, abs=1e-15)


def test_crossing_share_solves_for_the_marking():
    k = np.array([-0.3, -0.1, 0.0, 0.2, 0.3])
    for q in (0.3, 0.5, 0.6):
        u = D.crossing_share(k, q)
        np.testing.assert_allclose(D.min_jerk(D.warp(u, k)), q, atol=1e-12)
    assert D.crossing_share(np.array([0.0]), 0.5)[0] == pytest.approx(0.5, abs=1e-12)
    # front-loaded motion (k > 0) reaches the marking earlier
    assert D.crossing_share(np.array([0.3]))[0] < 0.5 < D.crossing_share(np.array([-0.3]))[0]


# --- vType attributes ----------------------------------------------------------------
def test_sumo_model_writes_the_old_attributes_and_draws_nothing():
    rng = np.random.default_rng(3)
    state = rng.bit_generator.state
    drawn = D.draw_lateral(D.LateralOptions("sumo"), rng, np.array([False, True]),
                           np.array([0.95, 0.7]), np.array([0.42, 0.3]), W)
    assert drawn.attributes == ['maxSpeedLat="0.950" lcAccelLat="0.420"', 'maxSpeedLat="0.700" lcAccelLat="0.300"']
    assert rng.bit_generator.state == state


def test_sublane_drivers_last_their_drawn_duration():
    n = 2000
    truck = np.arange(n) % 5 == 0
    d = D.draw_lateral(D.LateralOptions("sublane", 0.15, 5.0), np.random.default_rng(0), truck,
                       np.zeros(n), np.zeros(n), W).params
    # trapezoid over one lane width: d / v (cruise + half the ramps) + v / a (the ramps)
    np.testing.assert_allclose(W / d["speed_lat"] + d["speed_lat"] / d["accel_lat"], d["duration"], rtol=1e-12)
    assert 4.0 <= d["duration"].min() and d["duration"].max() <= 12.0
    assert 6.5 < np.median(d["duration"][~truck]) < 8.5 and np.median(d["duration"][truck]) > np.median(d["duration"][~truck])
    assert np.all(d["sigma"] <= D.SIGMA_MAX) and 0.12 < np.median(d["sigma"]) < 0.18


def test_synthetic_drivers_sumo_window_encloses_ours():
    n = 500
    d = D.draw_lateral(D.LateralOptions("synthetic"), np.random.default_rng(0), np.zeros(n, bool),
                       np.zeros(n), np.zeros(n), W).params
    sumo_window = W / d["speed_lat"]
    u = D.crossing_share(np.array([D.SYN_ASYMMETRY]))[0]
    assert np.all(sumo_window >= 2 * max(u, 1 - u) * d["duration"] * 0.999)


# --- the synthetic model on hand-made runs --------------------------------------------
def _run(lanes_of: list[np.ndarray], x0: list[float], changes: list[tuple[int, int, int, int]],
         frames: int, width: float = 1.85, wander: float = 0.15, duration: float = 7.5,
         speed: float = 30.0) -> RawRun:
    """Vehicles on the lower carriageway (direction 2, +x), lane per frame given, SUMO's
    lane-change log ``changes`` (vehicle, first frame in the new lane, from, to)."""
    n = len(lanes_of)
    fleet = Fleet(depart=np.zeros(n), direction=np.full(n, 2), truck=np.zeros(n, bool),
                  length=np.full(n, 4.6), width=np.full(n, width))
    u = D.crossing_share(np.array([D.SYN_ASYMMETRY]))[0]
    fleet.lateral = {"duration": np.full(n, duration),
                     "speed_lat": np.round(np.full(n, W / (2 * max(u, 1 - u) * D.SYN_SUMO_WINDOW_MARGIN
                                                          * duration)), 3),
                     "wander": np.full(n, wander), "wander_time": np.full(n, 2.0)}
    f = np.arange(frames)
    veh = np.repeat(np.arange(n), frames)
    frame = np.tile(f, n)
    x_front = np.concatenate([x + speed * STEP_LENGTH * f + 2.3 for x in x0])
    lane = np.concatenate(lanes_of)
    zeros = np.zeros(n * frames)
    return RawRun(fleet, frame, veh, x_front, lane, zeros.copy(), np.full(n * frames, speed), zeros.copy(),
                  zeros.copy(), np.array(changes, dtype=np.int64).reshape(-1, 4), frames)


def _absolute(run: RawRun) -> np.ndarray:
    """Lateral position [m] from the right edge of the carriageway (left positive)."""
    return (run.lane + 0.5) * W + run.pos_lat


def test_synthetic_lane_changes_cross_at_sumos_frame_without_a_step():
    frames = 900
    lane0 = np.where(np.arange(frames) >= 300, 1, 0)  # right lane -> middle at frame 300
    lane1 = np.where(np.arange(frames) >= 200, 1, 2)  # left lane -> middle at frame 200 ...
    lane1 = np.where(np.arange(frames) >= 600, 0, lane1)  # ... -> right at frame 600
    run = _run([lane0, lane1], [0.0, 400.0], [(0, 300, 0, 1), (1, 200, 2, 1), (1, 600, 1, 0)], frames)
    info = synthesise(run, LAYOUT, np.random.default_rng(5), 0.0)
    assert info.lane_changes == 3 and info.clipped == 0
    # the centre is inside SUMO's lane in every frame: it crosses exactly where the lane changes
    assert np.all(np.abs(run.pos_lat) < W / 2)
    for vid, c in ((0, 300), (1, 200), (1, 600)):
        rows = run.vehicle == vid
        y = _absolute(run)[rows]
        marking = max(run.lane[rows][c - 1], run.lane[rows][c]) * W
        assert (y[c - 1] - marking) * (y[c] - marking) < 0  # opposite sides of that marking
        assert abs(y[c - 1] - marking) < 0.05 and abs(y[c] - marking) < 0.05
    for vid in (0, 1):
        rows = run.vehicle == vid
        y, v = _absolute(run)[rows], run.speed_lat[rows]
        np.testing.assert_allclose(v[1:], np.diff(y) / STEP_LENGTH, atol=1e-9)  # speed = position change
        assert np.max(np.abs(np.diff(v))) < 0.04  # [m/s per frame]: no step (min-jerk: ~0.02)
        moving = np.abs(v) > 0.1
        assert 4.0 < moving.sum() * STEP_LENGTH / (1 + vid) < 7.5  # ~0.8 of the drawn 7.5 s per change
        assert 0.8 < np.max(np.abs(v)) < 1.3


def test_synthetic_wander_keeps_the_body_in_its_lane():
    frames, n = 1500, 40
    lanes = [np.full(frames, i % 3) for i in range(n)]
    run = _run(lanes, [60.0 * i for i in range(n)], [], frames, width=2.5, wander=0.3)  # trucks, strong wander
    synthesise(run, LAYOUT, np.random.default_rng(1), 0.0)
    room = 0.5 * (W - 2.5)
    assert np.max(np.abs(run.pos_lat)) <= min(D.WANDER_BOUND, D.WANDER_ROOM_SHARE * room) + 1e-12
    assert np.max(np.abs(np.diff(run.speed_lat.reshape(n, frames), axis=1))) < 0.02  # smooth: < 0.5 m/s^2
    cars = _run(lanes, [60.0 * i for i in range(n)], [], frames, wander=0.15)
    synthesise(cars, LAYOUT, np.random.default_rng(1), 0.0)
    assert 0.10 < cars.pos_lat.std() < 0.17  # the driver's sd, a little less for the bound
    series = cars.pos_lat.reshape(n, frames)
    lag = int(2.0 / STEP_LENGTH)
    corr = np.corrcoef(series[:, lag:].ravel(), series[:, :-lag].ravel())[0, 1]
    assert 0.6 < corr < 0.95  # a time scale of seconds


def test_synthetic_excursions_return_without_crossing():
    frames, n = 1500, 12
    lanes = [np.full(frames, 1) for _ in range(n)]  # middle lane: both sides open
    run = _run(lanes, [80.0 * i for i in range(n)], [], frames, wander=0.15)
    info = synthesise(run, LAYOUT, np.random.default_rng(2), 600.0)  # ~10 per driver-minute
    assert info.excursions >= 10
    off = run.pos_lat.reshape(n, frames)
    assert np.max(np.abs(off)) < W / 2 - D.SYN_EXCURSION_MARGIN + 1e-9  # never on the marking
    assert np.sum(np.max(np.abs(off), axis=1) > 0.9) >= n // 2  # well towards a marking ...
    assert np.max(np.abs(np.diff(run.speed_lat.reshape(n, frames), axis=1))) < 0.08  # ... smoothly (< 2 m/s^2)
    assert (off > 0.9).any() and (off < -0.9).any()  # both sides


def test_synthetic_excursions_avoid_vehicles_alongside():
    frames = 1500
    ego = np.full(frames, 1)
    # a vehicle alongside on the ego's left (lane 2) the whole time
    run = _run([ego, np.full(frames, 2)], [0.0, 0.0], [], frames, wander=0.0)
    info = synthesise(run, LAYOUT, np.random.default_rng(4), 900.0)
    off = run.pos_lat[run.vehicle == 0]
    assert info.excursions > 0 and info.excursions_refused > 0
    assert off.max() < 0.05 and off.min() < -0.9  # to the right only
    other = run.pos_lat[run.vehicle == 1]
    assert other.min() > -0.05  # the left vehicle has the ego alongside on its right


def test_synthetic_is_deterministic():
    frames = 600
    lane = np.where(np.arange(frames) >= 300, 1, 0)

    def once():
        run = _run([lane, np.full(frames, 2)], [0.0, 300.0], [(0, 300, 0, 1)], frames)
        synthesise(run, LAYOUT, np.random.default_rng(9), 50.0)
        return run.pos_lat, run.speed_lat

    a, b = once(), once()
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])


# --- the abandonment controller -----------------------------------------------------
class _Vehicle:
    def __init__(self, table):
        self.t = table  # id -> dict(speed, vlat, lat, lane, lanes)
        self.commands = []

    def getIDList(self):
        return list(self.t)

    def getIDCount(self):
        return len(self.t)

    def getSpeed(self, v):
        return self.t[v]["speed"]

    def getLateralSpeed(self, v):
        return self.t[v]["vlat"]

    def getLateralLanePosition(self, v):
        return self.t[v]["lat"]

    def getLaneID(self, v):
        return f"d1_{self.t[v]['lane']}"

    def getLaneIndex(self, v):
        return self.t[v]["lane"]

    def getRoadID(self, v):
        return "d1"

    def changeSublane(self, v, lat_dist):
        self.commands.append((v, lat_dist))


class _Conn:
    def __init__(self, table):
        self.vehicle = _Vehicle(table)
        self.edge = type("E", (), {"getLaneNumber": staticmethod(lambda e: 3)})()
        self.lane = type("L", (), {"getWidth": staticmethod(lambda l: W)})()


def test_abandon_controller_sends_drivers_in_lane_keeping_towards_a_marking():
    table = {"right": dict(speed=30.0, vlat=0.0, lat=0.1, lane=0), "left": dict(speed=30.0, vlat=0.0, lat=-0.1, lane=2),
             "middle": dict(speed=30.0, vlat=0.0, lat=0.0, lane=1),
             "changing": dict(speed=30.0, vlat=0.6, lat=0.1, lane=1), "queued": dict(speed=3.0, vlat=0.0, lat=0.0, lane=1),
             "off": dict(speed=30.0, vlat=0.0, lat=0.5, lane=1)}
    conn = _Conn(table)
    ctl = D.AbandonController(3600.0, np.random.default_rng(0), STEP_LENGTH)  # p = 0.04 per vehicle-step
    for _ in range(3000):
        ctl.step(conn)
    sent = conn.vehicle.commands
    who = {v for v, _ in sent}
    assert who == {"right", "left", "middle"} and ctl.sent == len(sent) == len(ctl.commands)
    n_lk = 3 * 3000 * 0.04
    assert 0.8 * n_lk < len(sent) < 1.2 * n_lk  # rate x eligible vehicle-steps
    lo, hi = (r * W / 2 for r in D.ABANDON_REACH)
    for v, dist in sent:
        target = dist + table[v]["lat"]
        assert lo - 1e-9 <= abs(target) <= hi + 1e-9
        if v == "right":
            assert target > 0  # only a lane on its left
        if v == "left":
            assert target < 0
    middle = np.array([d for v, d in sent if v == "middle"])
    assert 0.5 < np.mean(middle > 0) < 0.8  # ABANDON_LEFT_SHARE = 0.65 to the left
    none = _Conn(table)
    D.AbandonController(0.0, np.random.default_rng(0), STEP_LENGTH).step(none)
    assert none.vehicle.commands == []


# --- options ----------------------------------------------------------------------------
@pytest.mark.parametrize("option, bad", [("--lateral", "plain"), ("--wander", "-0.1"), ("--wander", "x"),
                                         ("--abandon-rate", "-1"), ("--abandon-rate", "inf")])
def test_cli_refuses_bad_lateral_options(option, bad, tmp_path, capsys):
    from sumo_dncimm.cli import main

    assert main(["generate", str(tmp_path / "out"), option, bad]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and option in err and bad in err
    assert not (tmp_path / "out").exists()


# --- with SUMO (small) ---------------------------------------------------------------
GEN = dict(recordings=1, minutes=1.0, lanes="3", demand=2500.0, seed=7, position_noise=0.0)


@pytest.fixture(scope="module")
def synthetic_set(tmp_path_factory):
    from sumo_dncimm.generator import generate

    out = tmp_path_factory.mktemp("synthetic")
    return out, generate(out, **GEN, lateral="synthetic")


@pytest.mark.slow
def test_synthetic_recording_is_exact_smooth_and_deterministic(synthetic_set, tmp_path):
    from sumo_dncimm.generator import generate
    from sumo_dncimm.generator.stats import box_overlaps

    out, stats = synthetic_set
    t = pd.read_csv(out / TRACKS_FILE.format(rid="01"))
    st = stats[0]
    assert st.lane_changes > 3 and st.nudged_rows == 0 and st.overlap_rows == 0
    assert box_overlaps(t) == 0 and st.lateral["lane_disagreements"] == 0  # laneId = lane of the centre
    same = (t["id"].diff() == 0).to_numpy()
    dv = np.abs(np.diff(t["yVelocity"].to_numpy()))[same[1:]]
    assert dv.max() < 0.06  # no step in lateral speed anywhere (rounded to mm/s)
    np.testing.assert_allclose(t["y"].diff()[same], (t["yVelocity"] / 25)[same], atol=2e-3)
    # the importer reads it (every plausibility check) and finds exactly SUMO's lane changes
    from highd_import import read_recording
    from highd_import.events import find_lane_changes

    rec = read_recording(out, "01")
    events = find_lane_changes(rec.tracks, rec.tracks_meta)
    truth = pd.read_csv(out / "sumo_truth" / "01_laneChanges.csv")
    assert set(zip(events["id"], events["crossFrame"])) == set(zip(truth["id"], truth["frame"]))
    again = generate(tmp_path / "again", **GEN, lateral="synthetic")
    assert (tmp_path / "again" / TRACKS_FILE.format(rid="01")).read_bytes() == \
        (out / TRACKS_FILE.format(rid="01")).read_bytes()
    assert again[0].lane_changes == st.lane_changes


@pytest.mark.slow
def test_sumo_model_reproduces_the_earlier_generator():
    """``--lateral sumo --position-noise 0`` writes the files of the generator before the
    lateral models: sha256 of recording 01 of tests/test_generator.py's set, as written by
    commit f4cd28b on this project's machine (SUMO 1.28.0)."""
    import tempfile

    from sumo_dncimm.generator import generate

    with tempfile.TemporaryDirectory() as tmp:
        generate(tmp, recordings=1, minutes=1.0, lanes="mixed", demand={"2": 2000.0, "3": 2500.0}, seed=7,
                 position_noise=0.0, lateral="sumo")
        digest = hashlib.sha256((Path(tmp) / TRACKS_FILE.format(rid="01")).read_bytes()).hexdigest()
    assert digest == "88e610aa7b61d5890784cd9814d546d5ed775143ddd25910c57d0398d11997f6"


_ABANDON_PROBE = r"""
import json, sys
import numpy as np
from sumo_dncimm.generator.core import _recording_seeds
from sumo_dncimm.generator.drivers import LateralOptions
from sumo_dncimm.generator.networks import load_layout
from sumo_dncimm.generator.simulate import run_simulation
rng, sumo_seed = _recording_seeds(11, 1)
run = run_simulation(load_layout("highway3x3"), 1.0, 2500.0, rng, sumo_seed, workdir=sys.argv[1],
                     lateral=LateralOptions("sublane", 0.0, 600.0), lateral_seed=[11, 1, 3])
out = []
for frame, vid, target in run.abandon_commands:
    rows = (run.vehicle == int(vid)) & (run.frame >= frame) & (run.frame <= frame + 250)
    if frame < 0 or rows.sum() < 250:
        continue  # not seen for 10 s after the command
    lat, lane = run.pos_lat[rows], run.lane[rows]
    toward = np.sign(target) * lat
    top = int(np.argmax(toward))
    out.append(dict(target=abs(float(target)), reached=float(toward.max()), lane_changed=bool(np.any(lane != lane[0])),
                    back=float(np.abs(lat[top:]).min())))  # nearest to the centre after the peak
print(json.dumps(out))
"""


@pytest.mark.slow
def test_sublane_abandoned_manoeuvres_return_without_crossing(tmp_path):
    proc = subprocess.run([sys.executable, "-c", _ABANDON_PROBE, str(tmp_path)], capture_output=True, text=True,
                          cwd=ROOT, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    seen = json.loads(proc.stdout.strip().splitlines()[-1])
    assert len(seen) >= 10
    kept = [s for s in seen if not s["lane_changed"]]
    assert len(kept) >= 0.8 * len(seen)  # SUMO may still decide to change lanes now and then
    went = [s for s in kept if s["reached"] >= 0.7 * s["target"]]
    assert len(went) >= 0.8 * len(kept)  # they went towards the marking ...
    assert all(s["reached"] < W / 2 for s in kept)  # ... without their centre reaching it ...
    # ... and came back to the lane centre within the 10 s (SUMO now and then holds an offset)
    assert np.mean([s["back"] < 0.3 for s in went]) >= 0.8
