"""Broken model files: `evaluate`, `cosim` and the hook refuse each with exit code 2 and one
line naming the file and what is wrong, before SUMO starts or any output is made; the
shipped files keep loading."""
from __future__ import annotations

import copy
import os
import pickle
from pathlib import Path

import pytest
import torch

from sumo_dncimm.common.errors import InputError
from sumo_dncimm.cli import main
from sumo_dncimm.features import N_FEATURES
from sumo_dncimm.model.calibration import DirectClassifier
from sumo_dncimm.model.modelfile import load_model, save_model
from sumo_dncimm.pretrained import pretrained_path

from highd_rows import write_recording

PRETRAINED = sorted(pretrained_path().parent.glob("*.pt"))


def _dncimm() -> dict:
    return torch.load(pretrained_path(), map_location="cpu", weights_only=True)


_DIRECT: dict = {}


def _direct(folder: Path) -> dict:
    if not _DIRECT:
        torch.manual_seed(0)
        m = DirectClassifier()
        m.set_normalisation(torch.randn(N_FEATURES), torch.rand(N_FEATURES) + 0.5)
        _DIRECT.update(torch.load(save_model(folder / "direct.pt", m, {"variant": "direct"}),
                                  weights_only=True))
    return copy.deepcopy(_DIRECT)


class _RunsCode:
    def __reduce__(self):
        return (os.system, ("echo this should never run",))


def _set(path: str, value):
    """Set payload[a][b] = value for path 'a/b' (value None deletes)."""
    def edit(p):
        keys = path.split("/")
        d = p
        for k in keys[:-1]:
            d = d[k]
        if value is None:
            del d[keys[-1]]
        else:
            d[keys[-1]] = value(d[keys[-1]]) if callable(value) else value
        return p
    return edit


W1 = "weights/encoder.fc1.weight"
NAN = float("nan")

# name -> (base kind, edit of the payload (or a writer of the raw file), fragment of the message)
CASES = {
    "weights missing": ("dncimm", _set("weights", None), "'weights' is missing"),
    "weights of the wrong shape": ("dncimm", _set(W1, torch.zeros(64, 186)), "has shape [64, 186]"),
    "weights NaN": ("dncimm", _set("weights/fc_like.weight", lambda t: torch.full_like(t, NAN)), "not finite"),
    "weights inf": ("dncimm", _set("weights/fc_tr.bias", lambda t: t.clone().index_fill_(0, torch.tensor([2]), float("inf"))),
                    "1 of 9 values not finite"),
    "weights 1e30": ("dncimm", _set(W1, lambda t: t * 0 + 1e30), "|values| <="),
    "a tensor missing": ("dncimm", _set("weights/fc_tr.bias", None), "weights['fc_tr.bias'] is missing"),
    "an extra tensor": ("dncimm", _set("weights/fc_extra.weight", torch.zeros(3)), "not part of"),
    "integer weights": ("dncimm", _set(W1, lambda t: t.to(torch.int64)), "dtype torch.int64"),
    "weights not a dict": ("dncimm", _set("weights", torch.zeros(3)), "'weights' is a Tensor"),
    "norm_std zero": ("dncimm", _set("norm_std", lambda t: t.clone().index_fill_(0, torch.tensor([7]), 0.0)),
                      "norm_std holds 0"),
    "norm_mean of 185 features": ("dncimm", _set("norm_mean", torch.zeros(185)), "shape [185]"),
    "norm_mean NaN": ("dncimm", _set("norm_mean", lambda t: t.clone().index_fill_(0, torch.tensor([0]), NAN)),
                      "not finite"),
    "imm without F": ("dncimm", _set("imm/F", None), "imm['F'] is missing"),
    "imm transition not stochastic": ("dncimm", _set("imm/pi_base", lambda t: t * 2), "not a probability matrix"),
    "imm for another frame rate": ("dncimm", _set("imm/dt", torch.tensor(0.1)), "imm['dt'] is 0.1 s"),
    "imm R not positive definite": ("dncimm", _set("imm/R", lambda t: -t), "not positive definite"),
    "imm Q not symmetric": ("dncimm", _set("imm/Q", lambda t: t + torch.triu(torch.ones_like(t), 1)), "not symmetric"),
    "imm of two modes": ("dncimm", _set("imm/mu0", torch.tensor([0.5, 0.5])), "imm: "),
    "alpha NaN": ("dncimm", _set("alpha", NAN), "'alpha' is nan"),
    "beta a string": ("dncimm", _set("beta", "1.5"), "'beta' is a str"),
    "unknown variant": ("dncimm", _set("variant", "turbo"), "unknown variant 'turbo'"),
    "unknown kind": ("dncimm", _set("kind", "lstm"), "unknown model kind 'lstm'"),
    "info not JSON": ("dncimm", _set("info", "{not json"), "'info' is not JSON"),
    "info a JSON list": ("dncimm", _set("info", "[1, 2]"), "'info' is not a JSON object"),
    "format version 2": ("dncimm", _set("format_version", 2), "format version 2"),
    "another feature schema": ("dncimm", _set("feature_schema_version", 99), "feature schema 99"),
    "185 features": ("dncimm", _set("n_features", 185), "n_features is 185"),
    "direct classifier with NaN weights": ("direct", _set("weights/fc_out.bias", lambda t: t * NAN), "not finite"),
    "direct classifier with norm_std 0": ("direct", _set("weights/norm_std", lambda t: t * 0),
                                          "weights['norm_std'] holds 0"),
    "direct classifier of another variant": ("direct", _set("variant", "full"), "variant 'full' of a direct"),
    "a list, not a dict": ("raw", lambda f: torch.save([1, 2, 3], f), "not a sumo-dncimm model file"),
    "a pickle that would run code": ("raw", lambda f: f.write_bytes(pickle.dumps(_RunsCode())), "run code"),
    "a truncated file": ("raw", lambda f: f.write_bytes(pretrained_path().read_bytes()[:40_000]),
                         "not a sumo-dncimm model file"),
    "an empty file": ("raw", lambda f: f.write_bytes(b""), "not a sumo-dncimm model file"),
    "a folder": ("raw", lambda f: f.mkdir(), "is not a file"),
    "no such file": ("raw", lambda f: None, "model file not found"),
}


def _make(case: str, folder: Path) -> Path:
    kind, edit, _ = CASES[case]
    path = folder / "bad.pt"
    if kind == "raw":
        edit(path)
    else:
        torch.save(edit(_dncimm() if kind == "dncimm" else _direct(folder)), path)
    return path


@pytest.fixture(scope="module")
def data(tmp_path_factory) -> Path:
    return write_recording(tmp_path_factory.mktemp("model-files") / "data")


@pytest.fixture()
def no_sumo(monkeypatch):
    """Fails the test if anything tries to start SUMO."""
    import libsumo
    import traci

    def start(*args, **kwargs):
        raise AssertionError("SUMO was started")
    monkeypatch.setattr(libsumo, "start", start)
    monkeypatch.setattr(traci, "start", start)


def _one_line(err: str, path: Path, fragment: str) -> None:
    assert err.startswith("sumo-dncimm: error: ") and err.count("\n") == 1, err
    assert f"{path}: " in err and fragment in err, (fragment, err)


def test_there_are_a_dozen_broken_files_and_more():
    assert len(CASES) >= 12


@pytest.mark.parametrize("name", PRETRAINED, ids=lambda p: p.name)
def test_the_shipped_models_load(name):
    model, info = load_model(name, kind="dncimm")
    assert model.variant in name.name or name.name == "dncimm-generated.pt"


def test_a_valid_direct_classifier_loads_for_evaluate(tmp_path):
    model, _ = load_model(_make_direct(tmp_path))
    assert isinstance(model, DirectClassifier)


def _make_direct(folder: Path) -> Path:
    path = folder / "direct.pt"
    torch.save(_direct(folder), path)
    return path


@pytest.mark.parametrize("case", list(CASES))
def test_evaluate_refuses_a_broken_model_file_before_writing(case, data, tmp_path, capsys):
    bad = _make(case, tmp_path)
    out = tmp_path / "out"
    rc = main(["evaluate", str(data), "--model", str(bad), "--out", str(out / "metrics.json")])
    err = capsys.readouterr().err
    assert rc == 2, err
    _one_line(err, bad, CASES[case][2])
    assert not out.exists()


COSIM = ["weights missing", "weights of the wrong shape", "weights NaN", "imm for another frame rate",
         "a pickle that would run code"]


@pytest.mark.parametrize("case", COSIM)
def test_cosim_free_refuses_before_sumo_starts_and_makes_no_run_folder(case, tmp_path, capsys, no_sumo):
    bad = _make(case, tmp_path)
    run = tmp_path / "run"
    rc = main(["cosim", "--free", "--network", "highway2x2", "--minutes", "0.1", "--model", str(bad),
               "--out", str(run)])
    err = capsys.readouterr().err
    assert rc == 2, err
    _one_line(err, bad, CASES[case][2])
    assert not run.exists()


def test_a_direct_classifier_is_refused_by_cosim_replay_and_free_before_sumo_starts(data, tmp_path, capsys, no_sumo):
    from highd_import.importer import import_recordings

    direct = _make_direct(tmp_path)
    work = tmp_path / "work"
    import_recordings(data, work)
    for args in (["cosim", str(work / "01")], ["cosim", "--free", "--minutes", "0.1"]):
        run = tmp_path / "run"
        rc = main(args + ["--model", str(direct), "--out", str(run)])
        err = capsys.readouterr().err
        assert rc == 2, err
        _one_line(err, direct, "is a direct classifier (kind 'direct')")
        assert "a DNC-IMM model" in err
        assert not run.exists()


@pytest.mark.parametrize("case", ["weights NaN", "a tensor missing"])
def test_the_hook_refuses_a_broken_file_with_an_input_error(case, tmp_path):
    from sumo_dncimm import DNCIMMListener

    bad = _make(case, tmp_path)
    with pytest.raises(InputError, match=r"bad\.pt: "):
        DNCIMMListener(model=bad, out=tmp_path / "run", conn=object())
    with pytest.raises(InputError, match="is a direct classifier"):
        DNCIMMListener(model=_make_direct(tmp_path), out=tmp_path / "run", conn=object())
    assert not (tmp_path / "run").exists()


def test_the_command_line_prints_one_line_for_a_pickle_that_would_run_code(data, tmp_path):
    """As a user sees it: a process of its own, where torch's warning about the foreign
    pickle would reach stderr too, and nothing is run."""
    import subprocess
    import sys

    bad = _make("a pickle that would run code", tmp_path)
    proc = subprocess.run([sys.executable, "-m", "sumo_dncimm.cli", "evaluate", str(data), "--model", str(bad)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and "would run code" in proc.stderr, proc.stderr
    assert "this should never run" not in proc.stdout


def test_evaluate_out_that_is_a_folder_is_refused_before_the_run(data, tmp_path, capsys):
    (tmp_path / "out").mkdir()
    rc = main(["evaluate", str(data), "--model", str(pretrained_path()), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert rc == 2 and "out, column '--out': is a folder" in err and err.count("\n") == 1, err
    assert list((tmp_path / "out").iterdir()) == []
