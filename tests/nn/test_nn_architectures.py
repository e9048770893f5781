"""Architecture registry: options, artefacts (build, cache, save, load), configs, every network end to end."""
from __future__ import annotations

import json

import numpy as np
import pytest
import torch
import trimesh

import nn_reference as ref
from spectralmesh.errors import SpectralMeshError
from spectralmesh.nn import architectures as archs
from spectralmesh.nn.architectures import (Architecture, GraphArtifacts, available_architectures, get_architecture,
                                           parameter_count, register_architecture)
from spectralmesh.nn.hierarchy import Hierarchy, build_hierarchy
from spectralmesh.nn.model import NetworkBand, ModelConfig, SpectralMeshVAE
from spectralmesh.nn.resample import Resample, down_sampling, up_sampling

ALL = ["feastnet", "neural3dmm", "spiralnet", "vcconv"]
BANDS = [NetworkBand("high", "dr_norm", 9, 4), NetworkBand("low", "euclidean_std", 3, 4)]
SMALL = dict(hidden=[4, 8, 8, 8])


@pytest.fixture(scope="module")
def mesh():
    """Two icospheres side by side (two components, 2 x 162 vertices): hierarchy 324 -> 84 -> 24 -> 8 -> 8 -> 8."""
    s = trimesh.creation.icosphere(2)
    n = len(s.vertices)
    V = np.concatenate([s.vertices, s.vertices + [3.0, 0.0, 0.0]])
    F = np.concatenate([s.faces, s.faces + n])
    return V, F


def _config(arch, n, **kw):
    return ModelConfig(bands=BANDS, n_vertices=n, architecture=arch, **{**SMALL, **kw})


@pytest.fixture(scope="module")
def built(mesh, tmp_path_factory):
    """Artefacts of every architecture (cached in a test folder)."""
    V, F = mesh
    cache = tmp_path_factory.mktemp("cache")
    out = {}
    for a in ALL:
        cfg = _config(a, len(V))
        out[a] = get_architecture(a).build_artifacts(F, len(V), cfg, cache_dir=cache, vertices=V)
    return out, cache


def _arrays(art) -> dict[str, np.ndarray]:
    """Every array of a set of artefacts, by name (for equality checks)."""
    h = art if isinstance(art, Hierarchy) else art.hierarchy
    out = {}
    for l, lv in enumerate(h.levels):
        for name in ("centres", "pool_idx", "pool_mask", "pool_dist", "unpool_idx", "unpool_slot", "unpool_mask",
                     "parent", "coarse_edges"):
            out[f"h{l}/{name}"] = getattr(lv, name)
    if isinstance(art, GraphArtifacts):
        for l in range(art.n_levels):
            out[f"edges{l}"] = art.edges[l]
            for kind in ("down", "up"):
                S = getattr(art, kind)[l]
                out[f"{kind}{l}"] = np.stack([S.rows, S.cols]).astype(np.float64)
                out[f"{kind}{l}/w"] = S.weights
                out[f"{kind}{l}/shape"] = np.array([S.n_out, S.n_in])
            if art.spirals is not None:
                out[f"spirals{l}"] = art.spirals[l]
    return out


def _same(a, b):
    A, B = _arrays(a), _arrays(b)
    assert A.keys() == B.keys()
    for k in A:
        np.testing.assert_array_equal(A[k], B[k], err_msg=k)
    assert a.key == b.key and list(a.sizes) == list(b.sizes)


# ----------------------------------------------------------------------------- registry and options

def test_registry():
    assert available_architectures() == sorted(ALL + ["linear"])  # linear: the PCA path alone (nn.linear_path)
    for a in ALL:
        assert isinstance(get_architecture(a), Architecture) and get_architecture(a).name == a
    with pytest.raises(SpectralMeshError, match="unknown architecture"):
        get_architecture("nope")
    with pytest.raises(SpectralMeshError, match="twice"):
        register_architecture("spiralnet")(type("Other", (archs.spiralnet.SpiralNetArchitecture,), {}))
    assert get_architecture("spiralnet").__class__ is archs.spiralnet.SpiralNetArchitecture


def test_options_defaults_and_validation():
    assert get_architecture("vcconv").options() == {"n_basis": 35, "stride": 2, "radius": 2}
    assert get_architecture("spiralnet").options({"length": [9, 7]})["length"] == [9, 7]
    assert get_architecture("feastnet").options()["heads"] == 9
    n3 = get_architecture("neural3dmm").options({"reference": 5})
    assert n3["reference"] == [5] and n3["hops"] == [2, 2, 1] and n3["length"] is None
    json.dumps(n3)
    for a, bad in [("vcconv", {"n_basis": 0}), ("spiralnet", {"n_basis": 35}), ("spiralnet", {"length": 0}),
                   ("spiralnet", {"down": "max"}), ("feastnet", {"heads": 0}), ("neural3dmm", {"hops": [1, "2"]}),
                   ("neural3dmm", {"reference": [-1]}), ("feastnet", {"stride": 1.5})]:
        with pytest.raises(SpectralMeshError):
            get_architecture(a).options(bad)


def test_model_config_reads_old_dicts():
    """An old config.json "model" entry: no architecture, n_basis/stride/radius at the top level."""
    old = {"bands": [{"name": "high", "representation": "dr_norm", "channels": 9, "latent_channels": 4}],
           "n_vertices": 100, "hidden": [8, 16, 16, 16], "n_latent": 8, "n_basis": 8, "stride": 2, "radius": 3,
           "gamma": 0.5, "vertex_bias": False}
    cfg = ModelConfig.from_dict(old)
    assert cfg.architecture == "vcconv"
    assert cfg.arch_options == {"n_basis": 8, "stride": 2, "radius": 3}
    assert (cfg.n_basis, cfg.stride, cfg.radius, cfg.n_levels) == (8, 2, 3, 5)
    assert cfg.gamma == 0.5 and cfg.hidden == [8, 16, 16, 16]
    assert ModelConfig.from_dict(cfg.to_dict()) == cfg
    d = cfg.to_dict()
    assert d["architecture"] == "vcconv" and "n_basis" not in d and d["arch_options"]["n_basis"] == 8
    # the keywords of the old constructor still work and land in arch_options
    assert ModelConfig(bands=old["bands"], n_vertices=100, n_basis=8, radius=3, hidden=[8, 16, 16, 16],
                       gamma=0.5, vertex_bias=False) == cfg
    with pytest.raises(SpectralMeshError, match="disagree"):
        ModelConfig(bands=old["bands"], n_vertices=100, n_basis=8, arch_options={"n_basis": 9})
    with pytest.raises(SpectralMeshError, match="unknown options"):
        ModelConfig(bands=old["bands"], n_vertices=100, n_basis=8, architecture="feastnet")


@pytest.mark.parametrize("arch", ALL)
def test_model_config_round_trip(arch):
    cfg = _config(arch, 50)
    d = json.loads(json.dumps(cfg.to_dict()))
    assert ModelConfig.from_dict(d) == cfg
    assert cfg.stride == 2 and cfg.radius == 2
    assert (cfg.n_basis is None) == (arch != "vcconv")


# ----------------------------------------------------------------------------- sampling

def test_sampling_matrices(mesh):
    V, F = mesh
    lv = build_hierarchy(F, len(V), n_levels=2, n_latent=8).levels[0]
    D, Dc = down_sampling(lv, "mean").dense(), down_sampling(lv, "centre").dense()
    U, Um = up_sampling(lv, "nearest").dense(), up_sampling(lv, "mean").dense()
    for S in (D, Dc, U, Um):
        np.testing.assert_allclose(S.sum(1), 1.0)
        assert (S >= 0).all()
    assert D.shape == (lv.n_out, lv.n_in) and U.shape == (lv.n_in, lv.n_out)
    np.testing.assert_array_equal(np.argmax(Dc, 1), lv.centres)
    np.testing.assert_array_equal(np.count_nonzero(D, 1), lv.pool_mask.sum(1))
    # a centre copies itself when up-sampled; every vertex only reads its nearest centres
    np.testing.assert_array_equal(U[lv.centres], np.eye(lv.n_out))
    np.testing.assert_array_equal(U[np.arange(lv.n_in), lv.parent] > 0, True)
    with pytest.raises(ValueError):
        down_sampling(lv, "max")


@pytest.mark.parametrize("kind", ["down", "up", "centre"])
def test_resample_matches_reference(mesh, kind):
    V, F = mesh
    lv = build_hierarchy(F, len(V), n_levels=2, n_latent=8).levels[0]
    S = down_sampling(lv, "centre") if kind == "centre" else (down_sampling(lv) if kind == "down" else up_sampling(lv))
    layer = Resample(S).double()
    assert layer._is_gather == (kind == "centre")
    x = torch.randn(S.n_in, 2, 3, dtype=torch.float64, requires_grad=True)
    ref.compare(lambda x: layer(x).transpose(0, 1), lambda x: ref.resample(x.transpose(0, 1), S.dense()), [], x)
    assert layer.flops(3) == 2 * S.nnz * 3 and "nnz" in repr(layer)


# ----------------------------------------------------------------------------- artefacts

@pytest.mark.parametrize("arch", ALL)
def test_artifacts_round_trip(built, mesh, arch, tmp_path):
    """build -> save -> load: identical artefacts and identical network outputs; the cache gives them back."""
    arts, cache = built
    V, F = mesh
    A = get_architecture(arch)
    art = arts[arch]
    A.save_artifacts(art, tmp_path)
    files = sorted(p.name for p in tmp_path.iterdir())
    assert files == (["hierarchy.safetensors"] if arch == "vcconv" else ["architecture.safetensors", "hierarchy.safetensors"])
    loaded = A.load_artifacts(tmp_path)
    _same(art, loaded)
    cfg = _config(arch, len(V))
    again = A.build_artifacts(F, len(V), cfg, cache_dir=cache, vertices=V)  # from the cache
    _same(art, again)
    fresh = A.build_artifacts(F, len(V), cfg, cache_dir=tmp_path / "other", vertices=V, use_cache=False)
    _same(art, fresh)  # deterministic
    assert not (tmp_path / "other").exists()
    torch.manual_seed(0)
    m1 = SpectralMeshVAE(cfg, art)
    m2 = SpectralMeshVAE(cfg, loaded)
    m2.load_state_dict(m1.state_dict())
    g = torch.Generator().manual_seed(0)
    feats = {b.name: torch.randn(2, len(V), b.channels, generator=g) for b in BANDS}
    m1.eval(), m2.eval()
    o1, o2 = m1(feats, sample=False), m2(feats, sample=False)
    for b in m1.band_names:
        torch.testing.assert_close(o1["out"][b], o2["out"][b], rtol=0, atol=0)
    s = A.summary(art)
    assert s["sizes"] == art.sizes and s["key"] == art.key
    json.dumps(s)


def test_artifact_key_depends_on_options_and_positions(built, mesh):
    arts, cache = built
    V, F = mesh
    A = get_architecture("spiralnet")
    other = A.build_artifacts(F, len(V), _config("spiralnet", len(V), arch_options={"length": 7}), cache_dir=cache,
                              vertices=V)
    assert other.key != arts["spiralnet"].key and other.spirals[0].shape[1] == 7
    moved = A.build_artifacts(F, len(V), _config("spiralnet", len(V)), cache_dir=cache, vertices=V * 2.0 + 1.0)
    assert moved.key != arts["spiralnet"].key
    np.testing.assert_array_equal(moved.spirals[0], arts["spiralnet"].spirals[0])  # level 0 follows the faces only
    assert arts["feastnet"].spirals is None
    assert arts["feastnet"].hierarchy.key == arts["vcconv"].key
    with pytest.raises(SpectralMeshError, match="vertex positions"):
        A.build_artifacts(F, len(V), _config("spiralnet", len(V)), cache_dir=cache)
    with pytest.raises(SpectralMeshError, match="tables of"):
        A.save_artifacts(arts["spiralnet"], cache / "x")
        get_architecture("neural3dmm").load_artifacts(cache / "x")


def test_artifacts_must_fit_the_model(built, mesh):
    arts, _ = built
    V, _ = mesh
    with pytest.raises(SpectralMeshError, match="own artefacts"):
        SpectralMeshVAE(_config("spiralnet", len(V)), arts["vcconv"])  # a bare Hierarchy
    with pytest.raises(SpectralMeshError, match="own artefacts"):
        SpectralMeshVAE(_config("feastnet", len(V)), arts["spiralnet"])
    with pytest.raises(SpectralMeshError, match="Hierarchy"):
        SpectralMeshVAE(_config("vcconv", len(V)), arts["spiralnet"])
    with pytest.raises(SpectralMeshError, match="length"):
        SpectralMeshVAE(_config("spiralnet", len(V), arch_options={"length": 5}), arts["spiralnet"])
    with pytest.raises(SpectralMeshError, match="hierarchy sizes"):
        SpectralMeshVAE(_config("feastnet", len(V) + 1), arts["feastnet"])
    with pytest.raises(SpectralMeshError, match="hierarchy sizes"):
        SpectralMeshVAE(_config("feastnet", len(V), hidden=[4, 8, 8]), arts["feastnet"])


# ----------------------------------------------------------------------------- networks

@pytest.mark.parametrize("arch", ALL)
def test_every_architecture_end_to_end(built, mesh, arch):
    """Forward/backward of the two-band model; Z = 8 x 8; gradient separation holds whatever the layers."""
    arts, _ = built
    V, _ = mesh
    torch.manual_seed(0)
    cfg = _config(arch, len(V), gamma=0.5, vertex_bias=False)
    model = SpectralMeshVAE(cfg, arts[arch])
    g = torch.Generator().manual_seed(0)
    feats = {b.name: torch.randn(3, len(V), b.channels, generator=g) for b in BANDS}
    model.train()
    res = model(feats, generator=torch.Generator().manual_seed(1))
    assert res["z"].shape == (3, 8, 8)
    for b in BANDS:
        assert res["out"][b.name].shape == (3, len(V), b.channels)
        assert res["mu"][b.name].shape == (3, 8, 4) and res["logvar"][b.name].shape == (3, 8, 4)
    res["out"]["high"].square().mean().backward()
    assert all(p.grad is not None and torch.count_nonzero(p.grad) > 0 for p in model.band_parameters("high"))
    assert all(p.grad is None or torch.count_nonzero(p.grad) == 0 for p in model.band_parameters("low"))
    pc = model.parameter_count()
    assert pc["total"] == pc["high"] + pc["low"] == parameter_count(model)
    assert all(f > 0 for f in model.flops_per_mesh().values())
    # bf16 autocast runs forward and backward (activations travel in bf16)
    model.zero_grad(set_to_none=True)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        out = model(feats, generator=torch.Generator().manual_seed(1))["out"]
        assert all(o.dtype == torch.bfloat16 for o in out.values())
        loss = sum(o.float().square().mean() for o in out.values())
    loss.backward()
    assert all(p.grad is not None and torch.isfinite(p.grad).all() for p in model.parameters())


@pytest.mark.parametrize("arch", ALL)
def test_vertex_bias_starts_at_the_mean(built, mesh, arch):
    """With vertex_bias the untrained decoder outputs its bias whatever Z, and the last layer still learns."""
    arts, _ = built
    V, _ = mesh
    model = SpectralMeshVAE(_config(arch, len(V), vertex_bias=True), arts[arch])
    g = torch.Generator().manual_seed(0)
    means = {b.name: torch.randn(len(V), b.channels, generator=g) for b in BANDS}
    model.init_vertex_bias(means)
    z = torch.randn(2, 8, 8, generator=g)
    out = model.decode(z)
    for b in model.band_names:
        torch.testing.assert_close(out[b], means[b].expand_as(out[b]))
    sum(o.square().sum() for o in model.decode(z + 1.0).values()).backward()
    dec = model.decoders["high"]
    last = dec.blocks[-1].conv if arch == "vcconv" else dec.convs[-1]
    weight = last.basis if arch == "vcconv" else last.weight
    assert last.zero_init and float(weight.grad.abs().sum()) > 0
    first = dec.blocks[0].conv if arch == "vcconv" else dec.convs[0]
    assert not first.zero_init


@pytest.mark.parametrize("arch", ALL)
def test_layers_reset_and_describe_themselves(built, mesh, arch):
    """Every layer with parameters has reset_parameters() and a non-empty extra_repr(); a reset redraws."""
    arts, _ = built
    V, _ = mesh
    model = SpectralMeshVAE(_config(arch, len(V), vertex_bias=True), arts[arch])
    layers = [m for m in model.modules() if any(True for _ in m.parameters(recurse=False))]
    assert layers
    for m in layers:  # (the decoders own the vertex bias)
        assert callable(getattr(m, "reset_parameters", None)), type(m).__name__
    for m in model.modules():
        if type(m).__module__.startswith("spectralmesh.nn.") and not isinstance(m, SpectralMeshVAE):
            assert callable(getattr(m, "reset_parameters", None)), type(m).__name__
            assert m.extra_repr(), type(m).__name__
    model.init_vertex_bias({b.name: torch.ones(len(V), b.channels) for b in BANDS})
    before = {k: v.clone() for k, v in model.state_dict().items()}
    torch.manual_seed(123)
    for part in (*model.encoders.values(), *model.decoders.values()):
        part.reset_parameters()
    changed = [k for k, v in model.state_dict().items() if not torch.equal(v, before[k])]
    assert changed  # random tensors were redrawn
    assert all(torch.count_nonzero(d.vertex_bias) == 0 for d in model.decoders.values())
    # the zero-initialised last decoder layer is zero again after its own reset
    model.init_vertex_bias({b.name: torch.zeros(len(V), b.channels) for b in BANDS})
    out = model.decode(torch.randn(1, 8, 8))
    assert all(torch.count_nonzero(o) == 0 for o in out.values())


def test_vcconv_state_dict_layout_is_unchanged(built, mesh):
    """The keys an existing model directory's weights.safetensors holds (old directories keep loading)."""
    arts, _ = built
    V, _ = mesh
    model = SpectralMeshVAE(_config("vcconv", len(V), vertex_bias=True, n_basis=5), arts["vcconv"])
    keys = set(model.state_dict())
    expected = set()
    for b in ("high", "low"):
        for i in range(5):
            for side, conv in (("encoders", "conv"), ("decoders", "conv")):
                expected |= {f"{side}.{b}.blocks.{i}.{conv}.{p}" for p in ("basis", "coeff", "bias")}
                expected.add(f"{side}.{b}.blocks.{i}.res.rho")
        expected.add(f"decoders.{b}.vertex_bias")
    mix = {k for k in keys if k.endswith("res.mix")}
    assert keys - mix == expected
    assert model.config.n_basis == 5 and model.encoders["high"].blocks[0].conv.n_basis == 5
