"""The common Representation interface: registry, encode/decode, physical affine map, persistence."""
from __future__ import annotations

import numpy as np
import pytest

from spectralmesh.errors import SpectralMeshError
from spectralmesh.representations import (DRSolver, Representation, available_representations, get_representation,
                                          load_representation, register)

NAMES = ["euclidean", "euclidean_std", "dr", "dr_norm"]


@pytest.fixture(scope="module")
def data(icosphere, random_affine):
    """An ellipsoid template and 12 training meshes: affine maps plus a smooth bump each."""
    V, F = icosphere(3)
    rng = np.random.default_rng(0)
    P = []
    for k in range(12):
        G, t = random_affine(k, scale=0.15)
        bump = 0.03 * rng.standard_normal(3) * np.exp(-((V - V[k * 20]) ** 2).sum(1) / 0.2)[:, None]
        P.append(V @ G.T + 0.1 * t + bump)
    return V, F, np.stack(P)


def test_registry():
    assert set(NAMES) <= set(available_representations())
    for name in NAMES:
        rep = get_representation(name)
        assert isinstance(rep, Representation) and rep.name == name and not rep.fitted
    assert get_representation("dr").channels == 9 and get_representation("euclidean").channels == 3
    with pytest.raises(SpectralMeshError):
        get_representation("nope")


def test_register_new_representation(data):
    V, F, P = data

    @register("test_double")
    class Double(Representation):
        channels = 3

        def _encode(self, P):
            return 2 * P

        def _decode(self, F):
            return F / 2

        def physical_affine(self):
            return np.full((1, 3), 0.5), np.zeros((1, 3))

    try:
        rep = get_representation("test_double").fit(P, V, F)
        np.testing.assert_array_equal(rep.decode(rep.encode(P)), P)
        assert "test_double" in available_representations()
    finally:  # a registry is process-wide: later tests list the representations
        from spectralmesh.representations.base import REPRESENTATIONS

        REPRESENTATIONS.unregister("test_double")
    assert "test_double" not in available_representations()


@pytest.mark.parametrize("name", NAMES)
def test_encode_decode_shapes_and_roundtrip(data, name):
    V, F, P = data
    rep = get_representation(name).fit(P[:10], V, F)
    Fe = rep.encode(P)
    assert Fe.shape == (12, len(V), rep.channels)
    assert rep.encode(P[0]).shape == (len(V), rep.channels)
    np.testing.assert_allclose(rep.encode(P[0]), Fe[0], atol=1e-14)
    Pr = rep.decode(Fe)
    assert Pr.shape == P.shape
    if name.startswith("euclidean"):
        np.testing.assert_allclose(Pr, P, rtol=0, atol=1e-14)
    else:
        # LS inverse; the translation rule fixes the centroid at the template's
        s = rep.solver
        c = s.centroid_of(P)
        Pr = rep.decode(Fe, centroid=c)
        assert np.abs(Pr - P).max() < 0.05 * np.abs(P - V).max()


def test_dr_norm_training_range(data):
    V, F, P = data
    for per_vertex in (True, False):
        rep = get_representation("dr_norm", per_vertex=per_vertex).fit(P, V, F)
        Z = rep.encode(P)
        assert Z.min() >= -1 - 1e-12 and Z.max() <= 1 + 1e-12


@pytest.mark.parametrize("name", NAMES)
def test_physical_affine(data, name):
    """encode(P) * scale + offset (denorm / destd of eq. 7-8) is the raw physical feature: absolute
    positions or raw DR features."""
    V, F, P = data
    rep = get_representation(name).fit(P, V, F)
    scale, offset = rep.physical_affine()
    n = len(V)
    assert np.broadcast_shapes(np.shape(scale), (n, rep.channels)) == (n, rep.channels)
    assert np.broadcast_shapes(np.shape(offset), (n, rep.channels)) == (n, rep.channels)
    Fe = rep.encode(P)
    phys = Fe * scale + offset
    if name.startswith("euclidean"):
        np.testing.assert_allclose(phys, P, atol=1e-14)
    else:
        np.testing.assert_allclose(phys, DRSolver(V, F).features(P), atol=1e-14)


def test_euclidean_relative(data):
    V, F, P = data
    rep = get_representation("euclidean", relative=True).fit(P, V, F)
    np.testing.assert_allclose(rep.encode(P), P - V)
    scale, offset = rep.physical_affine()
    np.testing.assert_allclose(rep.encode(P) * scale + offset, P, atol=1e-15)


def test_euclidean_std_statistics(data):
    V, F, P = data
    rep = get_representation("euclidean_std").fit(P, V, F)
    Z = rep.encode(P)
    np.testing.assert_allclose(Z.mean(0), 0.0, atol=1e-12)
    np.testing.assert_allclose(Z.std(0), 1.0, rtol=1e-10)


@pytest.mark.parametrize("name", NAMES)
def test_save_load(tmp_path, data, name):
    V, F, P = data
    rep = get_representation(name).fit(P, V, F)
    path = tmp_path / f"{name}.safetensors"
    rep.save(path)
    rep2 = load_representation(path)
    assert type(rep2) is type(rep) and rep2.config == rep.config
    np.testing.assert_array_equal(rep2.encode(P), rep.encode(P))
    np.testing.assert_array_equal(rep2.decode(rep.encode(P)), rep.decode(rep.encode(P)))
    arrays, config = rep.state_dict()
    assert config["name"] == name
    import json

    json.dumps(config)
    again = Representation.from_state(arrays, config)
    np.testing.assert_array_equal(again.encode(P[:2]), rep.encode(P[:2]))


def test_errors(data, tmp_path):
    V, F, P = data
    rep = get_representation("dr")
    with pytest.raises(SpectralMeshError):
        rep.encode(P)  # not fitted
    rep.fit(P, V, F)
    with pytest.raises(SpectralMeshError):
        rep.encode(P[:, :10])
    with pytest.raises(SpectralMeshError):
        get_representation("euclidean").fit(P, V[:, :2], F)
    with pytest.raises(SpectralMeshError):
        load_representation(tmp_path / "none.safetensors")


@pytest.mark.parametrize("name", NAMES)
def test_fit_encode(data, name):
    V, F, P = data
    a = get_representation(name).fit_encode(P, V, F)
    b = get_representation(name).fit(P, V, F).encode(P)
    np.testing.assert_array_equal(a, b)
