"""SumoWorld.read's compiled assembly of the per-vehicle fields (sources/sumo.py:
_vehicle_fields) against the array code it replaced (tests/numpy_reference.py), on the
fake SUMO: cars entering, leaving, off the road, on an unknown edge, trucks."""
from __future__ import annotations

import numpy as np

import numpy_reference as ref
from fake_sumo import EDGE_LENGTH, LANE_WIDTH, Car, FakeSumo
from sumo_dncimm.sources.sumo import SumoWorld


class _NoHook:
    def update(self):
        pass


def test_the_read_equals_the_array_code():
    rng = np.random.default_rng(3)
    sumo = FakeSumo()
    new, old = SumoWorld(sumo), SumoWorld(sumo)
    k = 0
    for t in range(120):
        for _ in range(rng.integers(0, 3)):  # new cars, some odd
            lane = rng.choice([None, None, None, None, "", "nowhere_0"])
            sumo.cars[f"c{k}"] = Car(s=float(rng.uniform(0, EDGE_LENGTH - 50)), d=float(rng.uniform(0.3, 3 * LANE_WIDTH)),
                                     speed=float(rng.uniform(20, 40)), length=float(rng.choice([4.5, 16.0])),
                                     vclass=str(rng.choice(["passenger", "truck"])), lane=lane)
            k += 1
        for vid in [v for v in sumo.cars if rng.random() < 0.02]:
            sumo.remove(vid)
        sumo.step(_NoHook(), dt=0.4)  # long steps: cars drive off the end (arrivals)
        ids_n, snap_n, nb_n, f_n = new.read(sumo.time)
        ids_o, snap_o, nb_o, f_o = ref.sumo_read(old, sumo.time)
        assert ids_n == ids_o and nb_n is None and nb_o is None
        np.testing.assert_array_equal(f_n, f_o)
        assert f_n.dtype == f_o.dtype
        for name in snap_o.__dataclass_fields__:
            a, b = getattr(snap_n, name), getattr(snap_o, name)
            assert a.dtype == b.dtype, name
            np.testing.assert_array_equal(a, b, err_msg=name)
        assert new.departures == old.departures or all(
            str(x) == str(y) for x, y in zip(new.departures, old.departures))  # NaN != NaN
        assert len(new.departures) == len(old.departures) and new.lane_ids == old.lane_ids
    assert k > 100 and (f_n != 0).any() and snap_n.truck.any()
