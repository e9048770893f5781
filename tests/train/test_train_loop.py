"""Training on ICT heads: the tiny preset learns, resume is bit-exact, CSV / checkpoint / artefact."""
from __future__ import annotations

import csv
import json

import pytest
import torch
from safetensors.torch import load_file

from spectralmesh.errors import SpectralMeshError
from spectralmesh.train import load_model, read_prepared, train
from spectralmesh.train.loop import band_losses


def _eval_train_loss(run, prepared) -> float:
    """Sum over bands of eq. 7/8 on the train split, mean code, eval mode (same for every model)."""
    m = load_model(run)
    data = read_prepared(prepared)
    feats = data.features["train"]
    with torch.no_grad():
        res = m.module(feats, sample=False)
        losses = band_losses(res, feats, data.scale, kl_weight=1e-6)
    return sum(float(d["loss"]) for d in losses.values())


def test_tiny_preset_lowers_loss_tenfold(prepared8, tmp_path, hierarchy_cache):
    init_run, run = tmp_path / "init", tmp_path / "run"
    train(prepared8, init_run, preset="tiny", epochs=0, seed=0, progress=False, cache_dir=hierarchy_cache)
    res = train(prepared8, run, preset="tiny", seed=0, progress=False, cache_dir=hierarchy_cache)
    before, after = _eval_train_loss(init_run, prepared8), _eval_train_loss(run, prepared8)
    print(f"tiny preset: train loss {before:.4g} -> {after:.4g} ({before / after:.1f}x) in {res.seconds:.1f} s, "
          f"{len(res.history)} epochs")
    assert before / after >= 10
    # the CSV: one row per epoch, losses per band in physical units
    rows = list(csv.DictReader(open(run / "losses.csv")))
    assert len(rows) == res.epochs_done == len(res.history)
    for col in ("epoch", "lr", "train_loss_high", "train_l1_low", "train_kl_high", "val_l1_high", "val_l1_low",
                "meshes_per_s"):
        assert col in rows[0]
    assert float(rows[-1]["train_loss"]) < float(rows[0]["train_loss"])


def _weights(run):
    return load_file(str(run / "weights.safetensors"))


def test_resume_gives_the_uninterrupted_weights(prepared8, tmp_path, hierarchy_cache):
    kw = dict(preset="tiny", seed=7, gamma=0.4, progress=False, cache_dir=hierarchy_cache)
    full = train(prepared8, tmp_path / "full", epochs=3, **kw)
    train(prepared8, tmp_path / "part", epochs=1, **kw)  # "stopped" after epoch 1
    resumed = train(None, tmp_path / "part", epochs=3, resume=True, progress=False, cache_dir=hierarchy_cache)
    a, b = _weights(tmp_path / "full"), _weights(tmp_path / "part")
    assert a.keys() == b.keys()
    for k in a:
        assert torch.equal(a[k], b[k]), k
    for ra, rb in zip(full.history, resumed.history):
        for k in ra:
            if k not in ("seconds", "meshes_per_s"):
                assert ra[k] == rb[k], k
    # the checkpoint is one tensor file + JSON; stale ones are removed
    assert sorted(p.name for p in (tmp_path / "part").glob("checkpoint*")) == ["checkpoint-0003.safetensors", "checkpoint.json"]
    doc = json.loads((tmp_path / "part" / "checkpoint.json").read_text())
    assert doc["epoch"] == 3 and doc["scheduler"]["last_epoch"] == 3
    # resuming with conflicting settings is refused; a fresh run into a used directory too
    with pytest.raises(SpectralMeshError, match="gamma"):
        train(None, tmp_path / "part", epochs=4, resume=True, gamma=1.0, progress=False, cache_dir=hierarchy_cache)
    with pytest.raises(SpectralMeshError, match="resume"):
        train(prepared8, tmp_path / "part", preset="tiny", epochs=1, progress=False, cache_dir=hierarchy_cache)


def test_model_directory(prepared8, tmp_path, hierarchy_cache):
    run = tmp_path / "run"
    train(prepared8, run, preset="tiny", epochs=1, gamma=0.4, progress=False, cache_dir=hierarchy_cache)
    # everything of the prepared dir but the features is carried along
    assert sorted(p.name for p in (run / "prepared").iterdir()) == ["prepared.json", "stats.json", "template.safetensors"]
    m = load_model(run)
    assert m.bands == ["high", "low"]
    assert m.latent_slices == {"high": slice(0, 4), "low": slice(4, 8)} and m.latent_shape == (8, 8)
    assert m.config["training"]["gamma"] == 0.4 and m.module.gamma == 0.4
    data = read_prepared(prepared8)
    test = data.features["test"]
    stats = m.encode(test)
    assert stats["high"][0].shape == (1, 8, 4) and stats["low"][1].shape == (1, 8, 4)
    z = m.code(test)
    assert z.shape == (1, 8, 8)
    out = m.decode(z)
    assert out["high"].shape == (1, 11248, 9) and out["low"].shape == (1, 11248, 3)
    torch.testing.assert_close(m.decode(z)["low"], out["low"], rtol=0, atol=0)  # eval mode: deterministic
    phys = m.denormalise("low", out["low"])
    torch.testing.assert_close(m.normalise("low", phys), out["low"], rtol=1e-5, atol=1e-5)


@pytest.fixture(scope="module")
def untrained_run(prepared8, tmp_path_factory, hierarchy_cache):
    """One epochs=0 tiny model directory for the loading tests (read only: a test that damages it
    works on a copy)."""
    run = tmp_path_factory.mktemp("untrained") / "run"
    train(prepared8, run, preset="tiny", epochs=0, progress=False, cache_dir=hierarchy_cache)
    return run


def test_load_model_never_unpickles(untrained_run, monkeypatch):
    import pickle

    run = untrained_run

    def forbidden(*a, **k):
        raise AssertionError("unpickling is not allowed")

    monkeypatch.setattr(torch, "load", forbidden)
    monkeypatch.setattr(pickle, "load", forbidden)
    monkeypatch.setattr(pickle, "loads", forbidden)
    monkeypatch.setattr(pickle, "Unpickler", forbidden)
    m = load_model(run)
    assert m.bands == ["high", "low"]


@pytest.mark.parametrize("name", ["config.json", "weights.safetensors", "hierarchy.safetensors",
                                  "normalisation.safetensors", "prepared/prepared.json"])
def test_missing_model_file_is_named(untrained_run, tmp_path, name):
    import shutil

    run = shutil.copytree(untrained_run, tmp_path / "run")
    load_model(run)  # whole, it loads
    (run / name).unlink()
    with pytest.raises(SpectralMeshError, match=name.replace(".", r"\.")):
        load_model(run)


def test_bf16_autocast_trains(prepared8, tmp_path, hierarchy_cache):
    """The bf16 path (CPU autocast, bf16 activations) trains and its losses stay near fp32's."""
    kw = dict(preset="tiny", epochs=2, seed=1, progress=False, cache_dir=hierarchy_cache)
    a = train(prepared8, tmp_path / "fp32", precision="fp32", **kw)
    b = train(prepared8, tmp_path / "bf16", precision="bf16", **kw)
    assert load_model(tmp_path / "bf16").config["training"]["precision"] == "bf16"
    for ra, rb in zip(a.history, b.history):
        for band in ("high", "low"):
            assert abs(rb[f"train_l1_{band}"] - ra[f"train_l1_{band}"]) <= 0.05 * ra[f"train_l1_{band}"]


def test_precision_auto(monkeypatch):
    from spectralmesh.train import loop

    cpu = torch.device("cpu")
    monkeypatch.setattr(loop, "cpu_has_bf16", lambda: True)
    assert loop.resolve_precision("auto", cpu) == "bf16"
    monkeypatch.setattr(loop, "cpu_has_bf16", lambda: False)
    assert loop.resolve_precision("auto", cpu) == "fp32"
    assert loop.resolve_precision("fp32", cpu) == "fp32"
    with pytest.raises(SpectralMeshError, match="precision"):
        loop.resolve_precision("fp8", cpu)


@pytest.mark.parametrize("bands,code", [(("low",), 8), (("high", "mid", "low"), 12)], ids=["1 band", "3 bands"])
def test_other_band_counts_train(tmp_path, ict_heads10, hierarchy_cache, bands, code):
    """One band is the plain VAE (Z = 8 x 8 = 64); three bands share a code of 8 x 12."""
    from prepared_helper import make_prepared

    verts, faces = ict_heads10
    prep = make_prepared(tmp_path / "prep", verts, faces, n_train=4, bands=bands)
    res = train(prep, tmp_path / "run", preset="tiny", epochs=1, gamma=0.5, progress=False, cache_dir=hierarchy_cache)
    assert all(f"train_l1_{b}" in res.history[0] for b in bands)
    m = load_model(tmp_path / "run")
    assert m.bands == list(bands) and m.latent_shape == (8, code)
    out = m.decode(torch.zeros(2, 8, code))
    assert set(out) == set(bands)


def _first_steps(prepared, n_steps, **overrides) -> list[float]:
    from spectralmesh.train.loop import build_run, resolve_settings, train_step

    st = resolve_settings(prepared, prepared / "unused", "tiny", 1.0, 20, 0, "cpu", False, None, None, **overrides)
    run = build_run(st)
    feats, g, out = run.data.features["train"], torch.Generator().manual_seed(0), []
    for _ in range(n_steps):
        idx = torch.randperm(run.data.n("train"), generator=g)[:8]
        losses = train_step(run, {b: t[idx] for b, t in feats.items()})
        out.append(sum(float(d["l1"].detach()) for d in losses.values()))
    return out


def test_warm_up_guards_the_first_steps(prepared8, hierarchy_cache):
    """The early loss spike of a high learning rate (issue 12.5) comes from Adam's first steps,
    which move every weight by about lr whatever its gradient; a linear warm-up removes it."""
    kw = dict(lr=3e-2, batch_size=8)
    plain = _first_steps(prepared8, 6, warmup=0.0, **kw)
    guarded = _first_steps(prepared8, 6, warmup=0.3, clip_grad=1.0, **kw)
    assert plain[0] == guarded[0]
    print("plain", plain, "guarded", guarded)
    assert max(plain) > 2 * plain[0]  # the spike, reproduced
    assert max(guarded) <= 1.5 * guarded[0]  # ... and gone
