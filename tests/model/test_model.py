"""The DNC-IMM model, its file, the bank, samples, metrics, and training end to end."""
from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from sumo_dncimm import settings
from sumo_dncimm.cli import main
from sumo_dncimm.common.errors import InputError
from sumo_dncimm.common.provenance import data_digest
from sumo_dncimm.evaluation.metrics import f1_scores, false_alarms_per_hour, robust_prediction_time
from sumo_dncimm.features import N_FEATURES, RowFeatures, horizon_onehot
from sumo_dncimm.model.bank import IntentionBank
from sumo_dncimm.model.dncimm import DNCIMM
from sumo_dncimm.model.modelfile import load_model, save_model
from sumo_dncimm.sources.recording import open_recordings
from sumo_dncimm.training.samples import lk_candidates, recording_samples
from sumo_dncimm.training.split import split_recordings


def _random_model(variant="full", seed=0):
    torch.manual_seed(seed)
    m = DNCIMM(variant=variant)
    for p in m.net.parameters():  # the heads start at 0: make them matter
        torch.nn.init.normal_(p, std=0.2)
    m.set_normalisation(torch.randn(N_FEATURES), torch.rand(N_FEATURES) + 0.5)
    return m.eval()


def _windows(B=6, T=10, seed=1):
    g = torch.Generator().manual_seed(seed)
    t = torch.arange(T, dtype=torch.float32) * settings.DT
    z = torch.stack([30 * t.expand(B, T), 1.875 + 0.3 * t.expand(B, T) * torch.rand(B, 1, generator=g),
                     torch.full((B, T), 30.0), 0.3 * torch.ones(B, T)], dim=2)
    targets = torch.tensor([1.875, 5.625, -1.875]).expand(B, T, 3)
    feats = torch.randn(B, T, N_FEATURES, generator=g)
    return z, feats, targets


def test_model_file_loads_with_weights_only_and_gives_the_same_posteriors(tmp_path):
    m = _random_model()
    path = save_model(tmp_path / "m.pt", m, {"note": "test"})
    raw = torch.load(path, weights_only=True)  # no arbitrary unpickling
    assert raw["feature_schema_version"] == 2 and raw["format"] == "sumo-dncimm-model"
    loaded, info = load_model(path)
    assert info["note"] == "test" and len(info["file_sha256"]) == 64
    z, g, targets = _windows()
    with torch.no_grad():
        a, _ = m.unroll(z, g, targets)
        b, _ = loaded.unroll(z, g, targets)
    torch.testing.assert_close(a, b, rtol=0, atol=0)


@pytest.mark.parametrize("dtype,tol", [(torch.float64, 1e-12), (torch.float32, 2e-5)])
def test_training_unrolls_the_lateral_half_and_gets_the_six_state_posterior_and_gradients(dtype, tol):
    """The training unroll runs the lateral half of the IMM (the longitudinal likelihood is
    common to the modes and cancels); posterior, path and gradients equal the six-state
    filter's, and the lateral noise does matter (a wrong half would not agree)."""
    z, g, targets = _windows(B=8, T=26)
    z = z.to(dtype)
    z[:, :, 1] += 0.05 * torch.randn(z.shape[:2], generator=torch.Generator().manual_seed(3), dtype=dtype)
    out = {}
    for name in ("lateral", "six-state"):
        m = _random_model().to(dtype)
        m.set_models(m.models.to(dtype=dtype))
        if name == "six-state":
            m.posterior_models = lambda dt, m=m: (m.models_as(dt), None)
        else:
            assert m.posterior_models(dtype)[1] == [1, 3]
        log_mu, delta, steps = m.unroll(z, g.to(dtype), targets.to(dtype), path=True)
        (log_mu[:, 1].sum() + steps[:, :, 0].mean()).backward()
        out[name] = (log_mu.detach(), steps.detach(), torch.cat([p.grad.flatten() for p in m.net.parameters()]))
    for a, b in zip(out["lateral"], out["six-state"]):
        torch.testing.assert_close(a, b, rtol=tol, atol=tol)
    assert float(out["lateral"][0].exp()[:, 0].std()) > 1e-3  # the windows tell the modes apart


def test_a_model_of_another_schema_is_refused(tmp_path, capsys):
    path = save_model(tmp_path / "m.pt", _random_model(), {})
    raw = torch.load(path, weights_only=True)
    raw["feature_schema_version"] = 99
    torch.save(raw, tmp_path / "old.pt")
    with pytest.raises(InputError, match="feature schema 99"):
        load_model(tmp_path / "old.pt")
    (tmp_path / "junk.pt").write_bytes(b"not a model")
    with pytest.raises(InputError, match="not a sumo-dncimm model file"):
        load_model(tmp_path / "junk.pt")
    rc = main(["evaluate", str(tmp_path), "--model", str(tmp_path / "old.pt")])
    assert rc == 2 and "feature schema 99" in capsys.readouterr().err


def test_untrained_network_is_the_base_imm_and_variants_switch_corrections_off():
    z, g, targets = _windows()
    base = DNCIMM(variant="no-neural")
    fresh = DNCIMM(variant="full")  # zero heads: Delta = 0, r = 0
    with torch.no_grad():
        a, _ = base.unroll(z, g, targets)
        b, _ = fresh.unroll(z, g, targets)
    torch.testing.assert_close(a, b)
    lik, tr = _random_model("likelihood-only"), _random_model("transition-only")
    gn = lik.normalise(g[:, 0])
    assert torch.all(lik.calibrate(gn).delta == 0) and lik.calibrate(gn).correction is not None
    assert torch.all(tr.calibrate(gn).r_centred == 0) and tr.calibrate(gn).correction is None
    full = _random_model("full")
    cal = full.calibrate(full.normalise(g[:, 0]))
    torch.testing.assert_close(cal.log_Pi.exp().sum(-1), torch.ones(g.shape[0], 3))
    assert cal.correction.abs().max() <= settings.LIKELIHOOD_CLIP + 1e-6
    with torch.no_grad():
        post, _ = full.unroll(z, g, targets)
    torch.testing.assert_close(post.exp().sum(-1), torch.ones(g.shape[0]))


def test_bank_equals_the_training_unroll_and_handles_vehicles_coming_and_going():
    """The per-vehicle bank (co-simulation, evaluation) and the window unroll (training)
    are two drivers of the same model: they must agree."""
    m = _random_model()
    z, g, targets = _windows(B=4, T=12)
    H = len(settings.HORIZONS_S)
    bank = IntentionBank(m, settings.HORIZONS_S, dtype=torch.float32)
    keys = np.arange(10, 14)
    for t in range(12):
        present = keys if t < 8 else keys[:3]  # vehicle 13 leaves after step 7
        k = len(present)
        feats = RowFeatures(g[:k, t, :-3].numpy(), z[:k, t].numpy().astype(np.float64),
                            targets[:k, t].numpy(), np.ones((k, 3), bool))
        out = bank.step(present, feats)
        if t == 0:
            np.testing.assert_allclose(np.exp(out.log_mu[0, 0]), settings.MU_INITIAL, rtol=1e-5)
    assert len(bank) == 3
    for hi in range(H):
        gh = g.clone()
        gh[:, :, -3:] = torch.from_numpy(horizon_onehot(np.full(1, hi)))
        with torch.no_grad():
            expect, _ = m.unroll(z[:3], gh[:3], targets[:3])
        np.testing.assert_allclose(out.log_mu[:, hi], expect.numpy(), atol=2e-4)
    # a vehicle coming back under a known key after leaving starts afresh
    feats = RowFeatures(g[:1, 0, :-3].numpy(), z[:1, 0].numpy().astype(np.float64),
                        targets[:1, 0].numpy(), np.ones((1, 3), bool))
    out = bank.step(np.array([13]), feats)
    np.testing.assert_allclose(np.exp(out.log_mu[0]), np.tile(settings.MU_INITIAL, (H, 1)), rtol=1e-5)


# --- samples, splits, metrics ---------------------------------------------------------
def test_split_is_the_papers_on_60_recordings():
    ids = [f"{i:02d}" for i in range(1, 61)]
    tr, va, te = split_recordings(ids)
    assert (len(tr), len(va), len(te)) == (43, 5, 12)
    assert not set(tr) & set(va) and not set(tr) & set(te) and sorted(tr + va + te) == ids
    assert split_recordings(ids, seed=3) != split_recordings(ids, seed=4)


def test_samples_follow_the_labelling_rules(imported):
    rec = open_recordings(imported)[0]
    s = recording_samples(rec)
    t = rec.table
    assert set(s["label"]) == {0, 1, 2}
    ids, frames, lane = t["id"].to_numpy(), t["frame"].to_numpy(), t["laneId"].to_numpy()
    lc = s[s["label"] > 0]
    for row in lc.itertuples():
        lead = settings.HORIZONS_S[row.horizon] * 25
        assert row.frame == row.crossFrame - lead and frames[row.row] == row.frame and ids[row.row] == row.id
        window = np.arange(row.row - 25, row.row + lead)  # 1 s history to the frame before the crossing
        assert (ids[window] == row.id).all() and (lane[window] == lane[row.row]).all()
    # LK samples: never within 5 s before a crossing, 1 s of history, and about (LCL+LCR)/2
    first_cross = rec.events.groupby("id")["crossFrame"].min()
    for row in s[s["label"] == 0].itertuples():
        if row.id in first_cross.index:
            assert row.frame <= first_cross[row.id] - 125
        assert frames[row.row - 25] == row.frame - 25 and ids[row.row - 25] == row.id
    for h in range(3):
        n_lc = ((s["horizon"] == h) & (s["label"] > 0)).sum()
        assert (s[(s["horizon"] == h)]["label"] == 0).sum() == round(0.5 * n_lc)
    assert lk_candidates(rec).sum() > 0


def test_metrics_on_known_cases():
    y = np.array([0, 0, 1, 1, 2, 2])
    m = f1_scores(y, np.array([0, 0, 1, 0, 2, 2]))
    assert m["confusion"] == [[2, 0, 0], [1, 1, 0], [0, 0, 2]]
    np.testing.assert_allclose(m["f1"]["LK"], 0.8)
    np.testing.assert_allclose(m["f1"]["LCL"], 2 / 3)
    np.testing.assert_allclose(m["macro_f1"], (0.8 + 2 / 3 + 1) / 3)
    pred = np.array([[1, 1, 1, 0, 1], [2, 1, 2, 2, 2]])  # nearest the crossing first
    rpt = robust_prediction_time(pred, np.ones_like(pred, bool), np.array([1, 2]), dt=0.04)
    np.testing.assert_allclose(rpt, [0.12, 0.04])
    fa, n, hours = false_alarms_per_hour(np.array([0, 1, 1, 0, 1, 0]), np.ones(6, bool),
                                         np.array([1, 1, 1, 1, 2, 2]), dt=600.0)
    assert n == 2 and hours == 1.0 and fa == 2.0


# --- end to end ---------------------------------------------------------------------
def test_train_then_evaluate_end_to_end(imported, trained, tmp_path, capsys):
    model, info = load_model(trained)
    assert info["split"] == {"train": ["01", "02"], "val": ["03"], "test": ["04"]}
    assert len(info["history"]) == 2 and info["config"]["epochs"] == 2
    metrics_path = tmp_path / "metrics.json"
    assert main(["evaluate", str(imported), "--model", str(trained), "--out", str(metrics_path)]) == 0
    printed = capsys.readouterr().out
    assert "| DNC-IMM (this run) |" in printed and "(paper, real highD)" in printed
    m = json.loads(metrics_path.read_text())
    assert m["recordings"] == ["04"]
    # which copy of the data was scored: its fingerprints and their digest, printed too
    from sumo_dncimm.common.provenance import file_sha256
    from sumo_dncimm.sources.recording import fingerprint
    assert m["data"]["fingerprints"] == {"04": fingerprint(imported, "04")}
    assert m["data"]["tracks_sha256"] == {"04": file_sha256(imported / "04" / "tracks.parquet")}
    assert m["data"]["digest"] == data_digest(m["data"]["tracks_sha256"]) and m["data"]["digest"] in printed
    for h in ("1", "2", "3"):
        hm = m["horizons"][h]
        assert set(hm["f1"]) == {"LK", "LCL", "LCR"} and 0 <= hm["macro_f1"] <= 1
        assert np.array(hm["confusion"]).shape == (3, 3)
        assert sum(hm["support"].values()) == np.array(hm["confusion"]).sum() > 0
    np.testing.assert_allclose(m["mean_macro_f1"], np.mean([m["horizons"][h]["macro_f1"] for h in "123"]))
    np.testing.assert_allclose(m["macro_f1_2_3s"], (m["horizons"]["2"]["macro_f1"] + m["horizons"]["3"]["macro_f1"]) / 2)


def test_train_keeps_averaged_weights_unless_asked_for_the_best_epoch(imported, trained, tmp_path, capsys):
    _, info = load_model(trained)  # the default: the mean of the last epochs (both, in a 2-epoch run)
    assert info["averaged"]["from_epoch"] == 1 and info["averaged"]["to_epoch"] == 2
    assert info["settings"]["training"]["average_last_epochs"] == settings.AVERAGE_LAST_EPOCHS
    best = tmp_path / "best.pt"
    assert main(["train", str(imported), "--out", str(best), "--epochs", "2", "--recordings", "01,02",
                 "--val", "03", "--seed", "5", "--average-last", "0"]) == 0
    b, info_b = load_model(best)
    a, _ = load_model(trained)
    assert info_b["averaged"] is None and info_b["settings"]["training"]["average_last_epochs"] == 0
    assert not all(torch.equal(x, y) for x, y in zip(a.net.state_dict().values(), b.net.state_dict().values()))
    with pytest.raises(SystemExit) as exc:
        main(["train", str(imported), "--out", str(tmp_path / "x.pt"), "--average-last", "-1"])
    assert exc.value.code == 2 and "--average-last" in capsys.readouterr().err
    assert not (tmp_path / "x.pt").exists()


def test_training_is_reproducible_for_a_seed(imported, trained, tmp_path):
    again = tmp_path / "again.pt"
    assert main(["train", str(imported), "--out", str(again), "--epochs", "2", "--recordings", "01,02",
                 "--val", "03", "--seed", "5"]) == 0
    a, _ = load_model(trained)
    b, _ = load_model(again)
    for (ka, va), (kb, vb) in zip(a.net.state_dict().items(), b.net.state_dict().items()):
        assert ka == kb and torch.equal(va, vb), ka


def test_training_beats_the_base_imm(imported, trained):
    """Two epochs already move the posterior toward the truth at the samples."""
    from sumo_dncimm.evaluation.score import score
    from sumo_dncimm.evaluation.offline import run_recording

    recs = open_recordings(imported, "01,02")
    model, _ = load_model(trained)
    base = DNCIMM(variant="no-neural")
    m_trained = score(recs, [run_recording(model, r).log_mu for r in recs])
    m_base = score(recs, [run_recording(base, r).log_mu for r in recs])
    assert m_trained.mean_macro_f1 > m_base.mean_macro_f1 + 0.1


def test_evaluation_by_default_skips_only_recordings_the_model_has_seen(imported, trained, tmp_path):
    """Another data set that reuses the ids 01, 02, ... is not 'seen' (fingerprints differ)."""
    import shutil

    from sumo_dncimm.training.split import test_recordings

    _, info = load_model(trained)
    assert test_recordings(imported, info, None) == "04"
    other = tmp_path / "other"
    shutil.copytree(imported, other)
    meta_file = other / "01" / "recording.json"
    meta = json.loads(meta_file.read_text())
    meta["meta"]["startTime"] = "23:59"
    meta_file.write_text(json.dumps(meta))
    assert test_recordings(other, info, None) == "01,04"
    assert test_recordings(other, info, "02") == "02"


def test_the_lateral_half_gives_the_six_state_posterior():
    """The bank's reduction: with the longitudinal model shared by all modes, the lateral
    3-state IMM has exactly the mode posterior of the 6-state one."""
    from sumo_dncimm.imm import MotionModels, imm_init, imm_step

    full = MotionModels.from_settings(dtype=torch.float64)
    assert full.longitudinal_shared()
    lat = full.lateral()
    rng = np.random.default_rng(3)
    B, T = 5, 300
    t = np.arange(T) * settings.DT
    d = 1.875 + 3.75 / (1 + np.exp(-(t - 6.0) * 1.5))  # a left lane change
    z = np.stack([30 * t, d, np.full(T, 30.0), np.gradient(d, settings.DT)], axis=1)
    z = torch.tensor(z[None] + rng.normal(0, [0.1, 0.05, 0.1, 0.05], (B, T, 4)))
    targets = torch.tensor([1.875, 5.625, -1.875], dtype=torch.float64).expand(B, 3)
    delta = torch.tensor(rng.normal(0, 1, (B, 3, 3)))
    log_Pi = torch.log_softmax(full.log_pi_base() + 1.5 * delta, dim=-1)
    corr = torch.tensor(rng.normal(0, 0.5, (B, 3)))
    s6 = imm_init(z[:, 0], full.log_mu_initial(), full.P0_diag)
    s3 = imm_init(z[:, 0, [1, 3]], lat.log_mu_initial(), lat.P0_diag)
    worst = 0.0
    for k in range(1, T):
        r6 = imm_step(s6, z[:, k], None, targets, full, log_Pi, corr)
        r3 = imm_step(s3, z[:, k, [1, 3]], None, targets, lat, log_Pi, corr)
        s6, s3 = r6.state, r3.state
        worst = max(worst, float((r6.log_mu.exp() - r3.log_mu.exp()).abs().max()))
    assert worst < 1e-9
    # and a model whose modes move differently along the road is not reduced
    F = full.F.clone()
    F[1, 0, 2] *= 1.01
    other = MotionModels(F=F, Q=full.Q, g=full.g, H=full.H, R=full.R, pi_base=full.pi_base,
                         mu0=full.mu0, P0_diag=full.P0_diag, dt=full.dt)
    assert not other.longitudinal_shared()


def test_bank_rows_follow_the_vehicles_when_they_enter_ahead_leave_and_reorder():
    """Each vehicle's posterior depends on its own measurements only: in a bank whose
    vehicles enter ahead of others (keys earlier in the caller's order), leave and come in
    another order, every vehicle gets exactly what a bank of its own gives it."""
    m = _random_model(seed=3)
    z, g, targets = _windows(B=5, T=14, seed=4)
    keys = np.array([50, 40, 30, 20, 10])
    # present vehicles per step, in the caller's order; new ones enter ahead of the others
    schedule = [[30], [30], [20, 30], [10, 20, 30], [10, 20, 30], [40, 10, 20, 30], [30, 20, 40, 10],
                [50, 30, 20, 40, 10], [50, 30, 20, 40, 10], [10, 40, 50], [40, 10, 50], [40, 10, 50],
                [50, 40, 10], [10, 50, 40]]
    first = {k: next(t for t, s in enumerate(schedule) if k in s) for k in keys.tolist()}

    def feats(rows, t):
        rows = np.asarray(rows)
        return RowFeatures(g[rows, t, :-3].numpy(), z[rows, t].numpy().astype(np.float64),
                           targets[rows, t].numpy(), np.ones((len(rows), 3), bool))

    together = IntentionBank(m)
    alone = {k: IntentionBank(m) for k in keys.tolist()}
    for t, present in enumerate(schedule):
        rows = [int(np.flatnonzero(keys == k)[0]) for k in present]
        out = together.step(np.array(present), feats(rows, t))
        assert out.keys.tolist() == present
        for i, (k, r) in enumerate(zip(present, rows)):
            solo = alone[k].step(np.array([k]), feats([r], t))
            np.testing.assert_allclose(out.log_mu[i], solo.log_mu[0], atol=2e-4, err_msg=f"step {t}, vehicle {k}")
            np.testing.assert_allclose(out.delta[i], solo.delta[0], atol=2e-4)
            if t == first[k]:
                np.testing.assert_allclose(np.exp(out.log_mu[i]), np.tile(settings.MU_INITIAL, (3, 1)), rtol=1e-5)


def test_the_online_predictor_frame_by_frame_equals_the_offline_run(tmp_path):
    """Without SUMO: the recording stepped frame by frame through the online predictor (as
    the hook does) gives the posteriors of the offline run (tracks side by side)."""
    from highd_rows import write_recording

    from sumo_dncimm.evaluation.offline import run_frames, run_recording

    rec = open_recordings(write_recording(tmp_path / "data"))[0]
    model = _random_model(seed=2)
    offline = run_recording(model, rec, keep_signals=True)
    online = run_frames(model, rec)
    np.testing.assert_allclose(online.log_mu, offline.log_mu, atol=2e-4)
    np.testing.assert_allclose(online.delta, offline.delta, atol=2e-4)
    assert (offline.pred != 0).any()  # the random model does predict lane changes here
    # dncimm.intention online is the decision rule, the same as offline scoring applies
    from sumo_dncimm.model.decision import decide_rows

    declared = decide_rows(np.exp(online.log_mu), rec.track_start())
    np.testing.assert_array_equal(online.declared, declared)
    assert (declared != 0).any() and (declared != online.pred).any()  # not vacuous: the rule differs from argmax
    # another operating point: online and offline apply the same one
    from sumo_dncimm.model.decision import decision_rule, rule_args

    rule = decision_rule(p_on=0.8, confirm=4)
    strict = run_frames(model, rec, decision=rule)
    np.testing.assert_array_equal(strict.log_mu, online.log_mu)  # the rule does not touch the posterior
    np.testing.assert_array_equal(strict.declared, decide_rows(np.exp(online.log_mu), rec.track_start(),
                                                               **rule_args(rule)))
    assert 0 < (strict.declared != 0).sum() < (declared != 0).sum()  # stricter: fewer lane-change frames


def test_the_offline_run_does_not_depend_on_its_chunks(tmp_path, monkeypatch):
    """Tracks stepped in chunks of a few rows (many chunks) give the posteriors of one chunk,
    up to the float32 network's rounding in other batch sizes (as online vs offline)."""
    from highd_rows import write_recording

    from sumo_dncimm.evaluation import offline
    from sumo_dncimm.features import history

    rec = open_recordings(write_recording(tmp_path / "data"))[0]
    model = _random_model(seed=2)
    monkeypatch.setattr(history, "CUMSUM_BLOCK", 30)  # the same small blocks for both runs
    ctx = history.RecordingContext(*rec.snapshot())
    one = offline.run_recording(model, rec, keep_signals=True, context=ctx)
    monkeypatch.setattr(offline, "ROW_CHUNK", 60)
    assert len(ctx.block_chunks(offline.ROW_CHUNK)) > 2
    many = offline.run_recording(model, rec, keep_signals=True, context=ctx)
    np.testing.assert_allclose(many.log_mu, one.log_mu, atol=2e-4)
    np.testing.assert_allclose(many.delta, one.delta, atol=2e-4)
    assert np.isfinite(many.log_mu).all() and (many.log_mu != 0).any()


def test_metrics_are_typed_and_their_json_keeps_its_layout(tmp_path):
    """score() gives Metrics (horizons by int, each a HorizonMetrics); its JSON is the
    metrics file's layout (horizons keyed "1", "2", "3") and reads back equal."""
    from highd_rows import write_recording

    from sumo_dncimm.evaluation.metrics import HorizonMetrics, Metrics
    from sumo_dncimm.evaluation.offline import run_recording
    from sumo_dncimm.evaluation.score import score

    rec = open_recordings(write_recording(tmp_path / "data"))[0]
    m = score([rec], [run_recording(_random_model(seed=2), rec).log_mu])
    assert set(m.horizons) == set(settings.HORIZONS_S) and all(isinstance(h, HorizonMetrics) for h in m.horizons.values())
    assert m.mean_macro_f1 == pytest.approx(np.mean([h.macro_f1 for h in m.horizons.values()]))
    as_json = json.loads(json.dumps(m.to_dict()))
    assert list(as_json["horizons"]) == ["1", "2", "3"] and as_json["recordings"] == ["01"]
    assert set(as_json["horizons"]["2"]) >= {"macro_f1", "f1", "support", "confusion", "ece",
                                             "robust_prediction_time_s", "false_alarms_per_hour"}
    assert Metrics.from_dict(as_json) == m


def test_the_model_file_stores_the_whole_configuration(tmp_path):
    """A model file written now keeps every setting it was made with; from_dict refuses
    names it does not know, and keeps defaults for those an older file lacks."""
    from dataclasses import replace

    from sumo_dncimm.common.config import DEFAULT, Config

    made = replace(DEFAULT, training=replace(DEFAULT.training, epochs=3, seed=9))
    path = save_model(tmp_path / "m.pt", _random_model(), {"settings": made.to_dict()})
    _, info = load_model(path)
    assert Config.of_model(info) == made and Config.of_model(info).training.epochs == 3
    assert Config.from_dict({"training": {"epochs": 4}}).imm == DEFAULT.imm
    with pytest.raises(ValueError, match="training.epoch"):
        Config.from_dict({"training": {"epoch": 4}})
    old = Config.of_model({"config": {"epochs": 2, "seed": 5, "lr": 0.01}, "lk_ratio": 0.7})
    assert (old.training.epochs, old.training.seed, old.training.learning_rate, old.training.lk_ratio) == (2, 5, 0.01, 0.7)
