"""Shared, session-scoped data: a small generated recording set, imported once.

Tests that run a SUMO simulation or read recordings made by one carry the ``sumo``
marker: those using the fixtures below and the ``slow`` end-to-end runs get it here;
files that start SUMO themselves set it. ``pytest -m "not sumo"`` runs the fast unit tests alone (see the README).
"""
from __future__ import annotations

from pathlib import Path

import pytest

# Exact positions (no sensor noise): several tests cross-check geometry computed from the
# written positions against the generator's own columns (neighbours, dhw).
SMALL_SET = dict(recordings=4, minutes=2.0, lanes="mixed", demand={"3": 3000.0, "2": 2000.0}, seed=7,
                 position_noise=0.0)


@pytest.fixture(scope="session")
def generated(tmp_path_factory) -> Path:
    """Four 2-minute highD-format recordings (3+3 and 2+2) from SUMO."""
    from sumo_dncimm.generator import generate

    out = tmp_path_factory.mktemp("generated")
    generate(out, **SMALL_SET)
    return out


@pytest.fixture(scope="session")
def imported(generated, tmp_path_factory) -> Path:
    from highd_import.importer import import_recordings

    work = tmp_path_factory.mktemp("work")
    import_recordings(generated, work)
    return work


@pytest.fixture(scope="session")
def trained(imported, tmp_path_factory) -> Path:
    """A DNC-IMM trained for 2 epochs on recordings 01-02 (validation 03, test 04)."""
    from sumo_dncimm.cli import main

    out = tmp_path_factory.mktemp("model") / "model.pt"
    assert main(["train", str(imported), "--out", str(out), "--epochs", "2", "--recordings", "01,02",
                 "--val", "03", "--seed", "5"]) == 0
    return out


SUMO_FIXTURES = {"generated", "imported", "trained", "location6"}  # fixtures that run SUMO


def pytest_collection_modifyitems(items):
    for item in items:
        # slow: the end-to-end runs, which start SUMO too
        if SUMO_FIXTURES & set(getattr(item, "fixturenames", ())) or item.get_closest_marker("slow"):
            item.add_marker(pytest.mark.sumo)
