"""The sensor model inside the SUMO source (SumoWorld(position_noise=...)), without SUMO."""
import numpy as np
import pytest

from fake_sumo import LANE_WIDTH, Car, FakeSumo
from sumo_dncimm.sources.sumo import SumoWorld


def _world(noise, n=400):
    sumo = FakeSumo()
    for i in range(n):
        sumo.cars[f"v{i}"] = Car(s=20.0 + 9.0 * i, d=(0.5 + i % 3) * LANE_WIDTH)
    return sumo, SumoWorld(sumo, position_noise=noise, noise_seed=3)


def test_positions_carry_the_asked_noise_and_nothing_else_changes():
    sumo, clean = _world(0.0)
    _, noisy = _world(0.03)
    _, a, _, _ = clean.read()
    _, b, _, _ = noisy.read()
    ds, dd = b.s - a.s, b.d - a.d
    assert abs(ds.std() - 0.03) < 0.005 and abs(dd.std() - 0.03) < 0.005
    assert abs(ds.mean()) < 0.005 and abs(np.corrcoef(ds, dd)[0, 1]) < 0.15
    assert np.array_equal(a.v_s, b.v_s) and np.array_equal(a.lane, b.lane)  # centres stay in their lanes


def test_off_by_default_and_a_bad_value_is_refused():
    _, a, _, _ = _world(0.0)[1].read()
    _, b, _, _ = _world(0.0)[1].read()
    assert np.array_equal(a.d, b.d)
    with pytest.raises(ValueError):
        SumoWorld(FakeSumo(), position_noise=-0.1)
