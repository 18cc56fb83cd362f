"""SUMO's programs are found however the environment was left (CI runs the venv's python
without activating it, and ``import libsumo`` points SUMO_HOME at the data-only package)."""
from pathlib import Path

from sumo_dncimm.common.sumo_home import sumo_binary, sumo_home


def test_data_only_sumo_home_from_libsumo_gives_way_to_the_wheel(monkeypatch, tmp_path):
    data_only = tmp_path / "sumo_data"
    (data_only / "data").mkdir(parents=True)
    monkeypatch.setenv("SUMO_HOME", str(data_only))
    monkeypatch.setenv("PATH", "/nonexistent")
    sumo = Path(sumo_binary("sumo"))
    assert sumo.is_file() and sumo.parent.name == "bin"
    assert (sumo_home() / "bin").is_dir() and sumo_home() != data_only


def test_a_full_sumo_home_is_respected(monkeypatch):
    import sumo

    monkeypatch.setenv("SUMO_HOME", sumo.SUMO_HOME)
    assert sumo_home() == Path(sumo.SUMO_HOME)
