"""Weight averaging (training.average_last_epochs): the model kept is the mean of the weights
after each of the last N epochs, validated; N = 0 keeps the best epoch, as before."""
from __future__ import annotations

import numpy as np
import torch

from sumo_dncimm.training import train as T
from window_sets import random_window_set


def _sets():
    rng = np.random.default_rng(11)
    return random_window_set(rng, 400, 120, "01"), random_window_set(rng, 300, 60, "02")


def test_accumulate_sums_in_float64():
    a = {"w": torch.tensor([1.0, 2.0], dtype=torch.float32)}
    acc = T._accumulate(None, a)
    acc = T._accumulate(acc, {"w": torch.tensor([0.5, -1.0])})
    assert acc["w"].dtype == torch.float64 and acc["w"].tolist() == [1.5, 1.0]
    assert a["w"].tolist() == [1.0, 2.0]  # the model's own tensors are not touched


def _spy_on_averaging(monkeypatch) -> list[dict]:
    """The weights of every epoch that goes into the average, as the trainer hands them over."""
    seen = []
    real = T._accumulate

    def spy(acc, state):
        seen.append({k: v.detach().clone() for k, v in state.items()})
        return real(acc, state)

    monkeypatch.setattr(T, "_accumulate", spy)
    return seen


def test_the_model_kept_is_the_mean_of_the_last_epochs(monkeypatch):
    seen = _spy_on_averaging(monkeypatch)
    train, val = _sets()
    cfg = T.TrainConfig(variant="full", epochs=3, seed=2, batch_size=32, average_last=2)
    res = T._train(train, val, cfg)
    assert len(seen) == 2 and res.averaged["from_epoch"] == 2 and res.averaged["to_epoch"] == 3
    assert seen[0]["net.fc_like.weight"].abs().sum() > 0  # trained away from the zero init
    assert not torch.equal(seen[0]["net.fc_like.weight"], seen[1]["net.fc_like.weight"])
    for k, v in res.model.state_dict().items():
        want = ((seen[0][k].double() + seen[1][k].double()) / 2).to(v.dtype)
        torch.testing.assert_close(v, want, rtol=0, atol=0, msg=k)
    assert 0 <= res.averaged["val_mean_macro_f1"] <= 1


def test_without_averaging_the_best_epoch_is_kept(monkeypatch):
    train, val = _sets()
    res = T._train(train, val, T.TrainConfig(variant="full", epochs=2, seed=2, batch_size=32, average_last=0))
    assert res.averaged is None and res.best_epoch in (1, 2)


def test_a_run_shorter_than_the_average_averages_every_epoch(monkeypatch):
    seen = _spy_on_averaging(monkeypatch)
    train, val = _sets()
    res = T._train(train, val, T.TrainConfig(variant="full", epochs=2, seed=2, batch_size=32, average_last=10))
    assert len(seen) == 2 and res.averaged["from_epoch"] == 1 and T.kept_epochs(res) == "mean 1-2"
    for k, v in res.model.state_dict().items():  # the mean of the two, not their sum over 10
        torch.testing.assert_close(v, ((seen[0][k].double() + seen[1][k].double()) / 2).to(v.dtype),
                                   rtol=0, atol=0, msg=k)
