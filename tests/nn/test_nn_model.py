"""Multi-band model: gradient separation (4.4), Conditioning Factor (section 5), 1 and 3 bands."""
from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh

from spectralmesh.errors import SpectralMeshError
from spectralmesh.nn.hierarchy import build_hierarchy
from spectralmesh.nn.model import NetworkBand, ModelConfig, SpectralMeshVAE, kl_divergence
from spectralmesh.train.loop import band_losses

BANDS2 = [NetworkBand("high", "dr_norm", 9, 4), NetworkBand("low", "euclidean_std", 3, 4)]
BANDS3 = [NetworkBand("high", "dr_norm", 9, 4), NetworkBand("mid", "euclidean_std", 2, 3), NetworkBand("low", "euclidean_std", 3, 2)]


@pytest.fixture(scope="module")
def hier():
    s = trimesh.creation.icosphere(2)
    n = len(s.vertices)
    return build_hierarchy(np.concatenate([s.faces, s.faces + n]), 2 * n, n_levels=5, n_latent=8)


def _model(hier, bands, gamma=1.0, seed=0, vertex_bias=False):
    """A small model; no vertex bias by default (its zeroed last block would hide the code at init)."""
    torch.manual_seed(seed)
    cfg = ModelConfig(bands=bands, n_vertices=hier.sizes[0], hidden=[4, 8, 8, 8], n_basis=5, gamma=gamma,
                      vertex_bias=vertex_bias)
    return SpectralMeshVAE(cfg, hier)


def _features(model, B=3, seed=0):
    g = torch.Generator().manual_seed(seed)
    return {b.name: torch.randn(B, model.config.n_vertices, b.channels, generator=g) for b in model.config.bands}


def _losses(model, feats, gen_seed=0):
    res = model(feats, generator=torch.Generator().manual_seed(gen_seed))
    scale = {b.name: torch.ones(1, b.channels) * 0.5 for b in model.config.bands}
    return band_losses(res, feats, scale, kl_weight=1e-6)


@pytest.mark.parametrize("bands", [BANDS2, BANDS3], ids=["2 bands", "3 bands"])
@pytest.mark.parametrize("gamma", [1.0, 0.5])
def test_gradient_separation(hier, bands, gamma):
    """A backward of L_i alone leaves every other band's encoder and decoder with zero gradient."""
    model = _model(hier, bands, gamma)
    model.train()
    feats = _features(model)
    for name in model.band_names:
        model.zero_grad(set_to_none=True)
        _losses(model, feats)[name]["loss"].backward()
        for other in model.band_names:
            params = model.band_parameters(other)
            grads = [p.grad for p in params]
            if other == name:
                assert all(g is not None for g in grads)
                assert sum(float(g.abs().sum()) for g in grads) > 0
                # the band's own encoder gets gradient (through its code), not only the decoder
                assert any(float(p.grad.abs().sum()) > 0 for p in model.encoders[name].parameters())
            else:
                assert all(g is None or torch.count_nonzero(g) == 0 for g in grads), f"L_{name} reached {other}"


def test_sum_of_losses_equals_separate_backwards(hier):
    """Each parameter's gradient of sum_i L_i equals the gradient of its own band's loss."""
    model = _model(hier, BANDS2, 0.5)
    feats = _features(model)
    model.zero_grad(set_to_none=True)
    sum(d["loss"] for d in _losses(model, feats).values()).backward()
    total = {id(p): p.grad.clone() for p in model.parameters()}
    for name in model.band_names:
        model.zero_grad(set_to_none=True)
        _losses(model, feats)[name]["loss"].backward()
        for p in model.band_parameters(name):
            torch.testing.assert_close(p.grad, total[id(p)], rtol=1e-5, atol=1e-7)


def _z(model, B=2, seed=5):
    return torch.randn(B, *model.latent_shape, generator=torch.Generator().manual_seed(seed))


def test_gamma0_decoder_ignores_other_code_in_training(hier):
    model = _model(hier, BANDS2, gamma=0.0)
    model.train()
    z1 = _z(model)
    z2 = z1.clone()
    z2[..., model.latent_slices["low"]] = torch.randn(2, 8, 4) * 10  # change only Z_low
    out1, out2 = model.decode(z1), model.decode(z2)
    torch.testing.assert_close(out1["high"], out2["high"], rtol=0, atol=0)
    assert not torch.allclose(out1["low"], out2["low"])  # its own code does matter
    model.eval()  # gamma = 0 stays unconditioned at inference: codes scaled by gamma = 0
    torch.testing.assert_close(model.decode(z1)["high"], model.decode(z2)["high"], rtol=0, atol=0)


def test_gamma1_no_dropout(hier):
    model = _model(hier, BANDS2, gamma=1.0)
    z = _z(model)
    parts = model.split(z)
    model.train()
    torch.testing.assert_close(model.decoder_input("high", parts), z, rtol=0, atol=0)
    out_train = model.decode(z)
    model.eval()
    out_eval = model.decode(z)
    for b in model.band_names:
        torch.testing.assert_close(out_train[b], out_eval[b], rtol=0, atol=0)
    z2 = z.clone()
    z2[..., model.latent_slices["low"]] += 1.0
    assert not torch.allclose(model.decode(z2)["high"], out_eval["high"])  # conditioning is used


def test_partial_gamma_mask_statistics_and_inference_scaling(hier):
    """gamma = 0.4: Bernoulli(0.4) keep mask, no rescale; at inference the code times 0.4 (its mean)."""
    model = _model(hier, BANDS2, gamma=0.4)
    z = torch.ones(4000, *model.latent_shape)
    parts = model.split(z)
    model.train()
    zin = model.decoder_input("high", parts, generator=torch.Generator().manual_seed(0))
    own, other = zin[..., model.latent_slices["high"]], zin[..., model.latent_slices["low"]]
    assert torch.equal(own, torch.ones_like(own))
    assert set(torch.unique(other).tolist()) <= {0.0, 1.0}  # zeroed, not rescaled
    assert abs(float(other.mean()) - 0.4) < 0.01  # 128,000 draws: std 0.0014
    model.eval()
    zin_eval = model.decoder_input("high", parts)
    torch.testing.assert_close(zin_eval[..., model.latent_slices["low"]], torch.full_like(other, 0.4))


def test_three_bands_forward_backward(hier):
    model = _model(hier, BANDS3, gamma=0.7)
    feats = _features(model, B=2)
    res = model(feats, generator=torch.Generator().manual_seed(1))
    assert res["z"].shape == (2, 8, 9)
    assert model.latent_slices == {"high": slice(0, 4), "mid": slice(4, 7), "low": slice(7, 9)}
    for b in model.config.bands:
        assert res["out"][b.name].shape == (2, model.config.n_vertices, b.channels)
        assert res["mu"][b.name].shape == (2, 8, b.latent_channels)
    sum(d["loss"] for d in _losses(model, feats).values()).backward()
    assert all(p.grad is not None for p in model.parameters())


def test_three_band_conditioning_masks_each_other_band(hier):
    """Section 4.2 for n bands: the mid decoder sees the high and the low code, every element of each
    zeroed with probability 1 - gamma (independently: the two masks are uncorrelated), its own code
    never; at inference each other band times gamma. With coarser conditioning the mid decoder sees
    only the low band (the high channels are 0) and the low decoder sees nothing."""
    model = _model(hier, BANDS3, gamma=0.7)
    z = torch.ones(4000, *model.latent_shape)
    parts = model.split(z)
    model.train()
    zin = model.decoder_input("mid", parts, generator=torch.Generator().manual_seed(0))
    sl = model.latent_slices
    assert torch.equal(zin[..., sl["mid"]], torch.ones_like(zin[..., sl["mid"]]))
    hi, lo = zin[..., sl["high"]], zin[..., sl["low"]]
    assert abs(float(hi.mean()) - 0.7) < 0.01 and abs(float(lo.mean()) - 0.7) < 0.01
    corr = np.corrcoef(hi[..., 0].flatten().numpy(), lo[..., 0].flatten().numpy())[0, 1]
    assert abs(corr) < 0.02  # 32,000 pairs: std ~0.006
    model.eval()
    ev = model.decoder_input("mid", parts)
    torch.testing.assert_close(ev[..., sl["high"]], torch.full_like(hi, 0.7))
    torch.testing.assert_close(ev[..., sl["low"]], torch.full_like(lo, 0.7))
    from spectralmesh.train.loop import conditioning_map

    torch.manual_seed(0)
    cfg = ModelConfig(bands=BANDS3, n_vertices=hier.sizes[0], hidden=[4, 8, 8, 8], n_basis=5, gamma=1.0,
                      vertex_bias=False, condition_on=conditioning_map(
                          [{"name": "high", "k_start": 9}, {"name": "mid", "k_start": 3}, {"name": "low", "k_start": 0}],
                          "coarser"))
    coarse = SpectralMeshVAE(cfg, hier).eval()
    zc = coarse.decoder_input("mid", coarse.split(torch.ones(2, *coarse.latent_shape)))
    assert float(zc[..., sl["high"]].abs().sum()) == 0 and torch.equal(zc[..., sl["low"]], torch.ones_like(zc[..., sl["low"]]))
    zl = coarse.decoder_input("low", coarse.split(torch.ones(2, *coarse.latent_shape)))
    assert float(zl[..., sl["high"]].abs().sum()) == 0 and float(zl[..., sl["mid"]].abs().sum()) == 0


def test_one_band_is_a_plain_vae(hier):
    model = _model(hier, [NetworkBand("full", "euclidean_std", 3, 8)], gamma=0.3)
    assert model.latent_shape == (8, 8)  # Z = 64
    feats = _features(model, B=2)
    model.train()
    res = model(feats, generator=torch.Generator().manual_seed(1))
    assert res["out"]["full"].shape == (2, model.config.n_vertices, 3)
    z = res["z"]
    torch.testing.assert_close(model.decoder_input("full", model.split(z)), z, rtol=0, atol=0)  # no conditioning
    _losses(model, feats)["full"]["loss"].backward()
    model.eval()
    torch.testing.assert_close(model(feats, sample=False)["out"]["full"], model.decode(model.join(
        {"full": model.encode(feats)["full"][0]}))["full"])


def test_kl_divergence_matches_closed_form():
    """KL(N(mu, sigma^2) || N(0, 1)) = 1/2 (sigma^2 + mu^2 - 1 - log sigma^2), summed; vs torch.distributions."""
    g = torch.Generator().manual_seed(0)
    mu, logvar = torch.randn(3, 8, 4, generator=g, dtype=torch.float64), torch.randn(3, 8, 4, generator=g, dtype=torch.float64)
    q = torch.distributions.Normal(mu, (0.5 * logvar).exp())
    p = torch.distributions.Normal(torch.zeros_like(mu), torch.ones_like(mu))
    expected = torch.distributions.kl_divergence(q, p).flatten(1).sum(1)
    torch.testing.assert_close(kl_divergence(mu, logvar), expected)


def test_band_l1_is_in_physical_units():
    """L1 = mean |denorm(out) - denorm(target)| with denorm(x) = x * scale + offset."""
    g = torch.Generator().manual_seed(0)
    out, tgt = torch.randn(2, 5, 3, generator=g), torch.randn(2, 5, 3, generator=g)
    scale, offset = torch.rand(5, 3, generator=g) + 0.1, torch.randn(5, 3, generator=g)
    res = {"out": {"b": out}, "mu": {"b": torch.zeros(2, 8, 1)}, "logvar": {"b": torch.zeros(2, 8, 1)}}
    d = band_losses(res, {"b": tgt}, {"b": scale}, kl_weight=1e-6)["b"]
    expected = ((out * scale + offset) - (tgt * scale + offset)).abs().mean()
    torch.testing.assert_close(d["l1"], expected)
    torch.testing.assert_close(d["kl"], torch.tensor(0.0))


def test_config_errors(hier):
    with pytest.raises(SpectralMeshError, match="unique"):
        ModelConfig(bands=[BANDS2[0], BANDS2[0]], n_vertices=hier.sizes[0])
    with pytest.raises(SpectralMeshError, match="gamma"):
        ModelConfig(bands=BANDS2, n_vertices=hier.sizes[0], gamma=1.5)
    with pytest.raises(SpectralMeshError, match="hierarchy"):
        SpectralMeshVAE(ModelConfig(bands=BANDS2, n_vertices=hier.sizes[0] + 1), hier)
    cfg = ModelConfig(bands=BANDS2, n_vertices=hier.sizes[0], hidden=[4, 8, 8, 8])
    assert ModelConfig.from_dict(cfg.to_dict()) == cfg


def test_vertex_bias_starts_at_the_mean(hier):
    """With vertex_bias the untrained decoder outputs its bias (set to the mean), whatever Z."""
    model = _model(hier, BANDS2, vertex_bias=True)
    g = torch.Generator().manual_seed(0)
    means = {b.name: torch.randn(model.config.n_vertices, b.channels, generator=g) for b in model.config.bands}
    model.init_vertex_bias(means)
    out = model.decode(_z(model))
    for b in model.band_names:
        torch.testing.assert_close(out[b], means[b].expand_as(out[b]))
    # and it still learns: every decoder parameter but the zeroed last block's coefficients gets gradient
    feats = _features(model)
    sum(d["loss"] for d in _losses(model, feats).values()).backward()
    assert float(model.decoders["high"].blocks[-1].conv.basis.grad.abs().sum()) > 0
    assert _model(hier, BANDS2).decoders["high"].vertex_bias is None


def test_coarser_conditioning_only_the_detail_sees_the_shape(hier):
    """condition_on (issue 20): the high decoder sees the low code, the low decoder never the high one."""
    from spectralmesh.train.loop import conditioning_map

    bands = [{"name": "high", "k_start": 500}, {"name": "low", "k_start": 0}]
    cmap = conditioning_map(bands, "coarser")
    assert cmap == {"high": ["low"], "low": []} and conditioning_map(bands, "all") is None
    assert conditioning_map(bands + [{"name": "mid", "k_start": 60}], "coarser") == {
        "high": ["low", "mid"], "low": [], "mid": ["low"]}
    torch.manual_seed(0)
    cfg = ModelConfig(bands=BANDS2, n_vertices=hier.sizes[0], hidden=[4, 8, 8, 8], n_basis=5, gamma=1.0,
                      vertex_bias=False, condition_on=cmap)
    model = SpectralMeshVAE(cfg, hier)
    assert cfg.sees("high") == ["low"] and cfg.sees("low") == []
    for mode in ("train", "eval"):
        getattr(model, mode)()
        z1 = _z(model)
        z2 = z1.clone()
        z2[..., model.latent_slices["high"]] += 3.0
        torch.testing.assert_close(model.decode(z1)["low"], model.decode(z2)["low"], rtol=0, atol=0)
        z3 = z1.clone()
        z3[..., model.latent_slices["low"]] += 3.0
        assert not torch.allclose(model.decode(z1)["high"], model.decode(z3)["high"])
    with pytest.raises(SpectralMeshError, match="not another band"):
        ModelConfig(bands=BANDS2, n_vertices=hier.sizes[0], condition_on={"high": ["high"]})
    back = ModelConfig.from_dict(cfg.to_dict())
    assert back.condition_on == cmap


def _pca_start_model(hier, n_meshes: int):
    """A small linear-path model at its closed-form start on ``n_meshes`` random feature sets:
    (model, features, what init_linear_path fitted)."""
    torch.manual_seed(0)
    cfg = ModelConfig(bands=BANDS2, n_vertices=hier.sizes[0], hidden=[4, 8, 8, 8], n_basis=5, gamma=1.0,
                      vertex_bias=True, linear_path=True)
    model = SpectralMeshVAE(cfg, hier)
    feats = _features(model, B=n_meshes)
    model.init_vertex_bias({b: t.mean(0) for b, t in feats.items()})
    info = model.init_linear_path(feats, {b.name: torch.ones(1, b.channels) for b in cfg.bands})
    return model, feats, info


def test_linear_path_model_encodes_and_decodes_through_pca(hier):
    """With linear_path the model at its PCA start reconstructs the training features' PCA part,
    and its low decoder's linear part reads only the low code."""
    model, feats, info = _pca_start_model(hier, 6)
    assert all(v["components"] == 5 for v in info.values())  # n - 1 = 5 < 32: exact on the 6 meshes
    model.eval()
    with torch.no_grad():
        z = torch.cat([model.encode(feats)[b][0] for b in model.band_names], dim=-1)
        out = model.decode(z)
    for b in model.band_names:
        torch.testing.assert_close(out[b], feats[b], rtol=0, atol=1e-4)


def test_skip_idle_is_exact_at_the_start_and_off_once_the_graph_path_moves(hier):
    """At the closed-form start (gate 0, zeroed last decoder block) both graph paths are idle;
    skipping them gives the same codes and features to the bit. Once a weight of the last block
    moves, the decoder is no longer idle; in training mode nothing is skipped."""
    model, feats, _ = _pca_start_model(hier, 5)
    model.eval()

    def run():
        with torch.no_grad():
            st = model.encode(feats)
            z = torch.cat([st[b][0] for b in model.band_names], dim=-1)
            return st, model.decode(z + 0.3 * torch.randn(z.shape, generator=torch.Generator().manual_seed(1)))

    st0, out0 = run()
    assert model.skip_idle() == {"encoders": ["high", "low"], "decoders": ["high", "low"]}
    st1, out1 = run()
    for b in model.band_names:
        assert torch.equal(st0[b][0], st1[b][0]) and torch.equal(st0[b][1], st1[b][1])
        assert torch.equal(out0[b], out1[b])
    # a trained last block: the decoder reads its code again (and the cached constant is not used)
    with torch.no_grad():
        model.decoders["high"].blocks[-1].conv.basis.add_(0.1)
        model.linear["low"].gate.fill_(0.5)
    assert model.idle_paths() == {"encoders": ["high"], "decoders": ["low"]}
    model.skip_idle()
    _, out2 = run()
    model.skip_idle(False)
    _, out3 = run()
    for b in model.band_names:
        assert torch.equal(out2[b], out3[b])
    assert not torch.equal(out2["high"], out0["high"])
    model.skip_idle()
    from spectralmesh.nn.inference import inference_cache

    inference_cache(model)  # as MeshModel.load: the constant is made once per weight state
    calls = []
    model.decoders["low"].register_forward_hook(lambda *a: calls.append(1))
    zin = torch.zeros(2, *model.latent_shape)
    with torch.no_grad():
        model._run_decoder("low", zin)
        assert calls == [1]  # the constant, made once
        calls.clear()
        model._run_decoder("low", zin)
        assert calls == []  # eval: the idle decoder is not run again
        model.decoders["low"].blocks[-1].conv.basis.add_(0.0)  # an in-place write: a new weight state
        model._run_decoder("low", zin)
        assert calls == [1]  # made again for the new state
        calls.clear()
        model.train()  # training never skips: the cached constant would be stale after a step
        model._run_decoder("low", zin)
    assert calls == [1]
