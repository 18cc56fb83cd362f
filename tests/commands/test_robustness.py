"""``sumo-dncimm robustness`` on the hand-written recording (no SUMO)."""
import json

import pytest

from highd_rows import write_recording
from sumo_dncimm.cli import main


@pytest.mark.parametrize("noise", ["-0.01", "abc", "0,,0.03", "0.01,nan", "inf", ""])
def test_bad_noise_is_one_line_naming_the_option(noise, tmp_path, capsys):
    data = write_recording(tmp_path / "data")
    out = tmp_path / "rob"
    assert main(["robustness", str(data), "--noise", noise, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--noise" in err[0]
    assert not out.exists()


def test_writes_table_json_and_figure_per_level(tmp_path, capsys):
    data = write_recording(tmp_path / "data")
    out = tmp_path / "rob"
    assert main(["robustness", str(data), "--noise", "0,0.03", "--out", str(out), "--recordings", "01"]) == 0
    res = json.loads((out / "robustness.json").read_text())
    assert [r["noise_m"] for r in res["results"]] == [0.0, 0.03]
    for r in res["results"]:
        assert set(r["metrics"]["horizons"]) == {"1", "2", "3"} and "decision" in r["metrics"]
    assert "| 0.03 |" in (out / "robustness.md").read_text()
    assert (out / "robustness-noise.png").stat().st_size > 0 and (out / "robustness-noise.svg").exists()
