"""The PCA-started linear path (spectralmesh.nn.linear_path) against numpy's SVD and least squares."""
import numpy as np
import pytest
import torch

from spectralmesh.nn.linear_path import LinearBandPath, pca_start


def _data(n=12, N=7, C=2, seed=0):
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(n, N, C)) * rng.uniform(0.5, 2, size=(1, N, C))
    scale = rng.uniform(0.2, 3.0, size=(N, C))
    return torch.tensor(X, dtype=torch.float32), torch.tensor(scale, dtype=torch.float32)


@torch.no_grad()
def _roundtrip(path, X):
    z = path.encode(X, torch.zeros(len(X), *path.code_shape), torch.zeros(len(X), *path.code_shape))[0]
    return z, path.decode(z)


def test_features_basis_is_numpy_pca_in_physical_units():
    X, s = _data()
    path = LinearBandPath(7, 2, 2, 2)  # 4 components
    info = pca_start(path, X, s, mean_in_decoder=True)
    z, R = _roundtrip(path, X)
    Y = (X.numpy() * s.numpy()).reshape(len(X), -1).astype(np.float64)
    mu = Y.mean(0)
    _, sv, Vt = np.linalg.svd(Y - mu, full_matrices=False)
    ref = mu + (Y - mu) @ Vt[:4].T @ Vt[:4]
    got = (R.numpy() * s.numpy()).reshape(len(X), -1)
    assert np.allclose(got, ref, atol=1e-4)
    zf = z.reshape(len(X), -1).detach().numpy().astype(np.float64)
    assert np.allclose(np.cov(zf.T), np.eye(4), atol=1e-4)  # whitened, uncorrelated
    assert info["components"] == 4
    assert np.isclose(info["explained"], (sv[:4] ** 2).sum() / (sv ** 2).sum(), atol=1e-6)


def test_euclidean_basis_reduces_to_features_basis_when_they_agree():
    X, s = _data(seed=1)
    a, b = LinearBandPath(7, 2, 2, 2), LinearBandPath(7, 2, 2, 2)
    pca_start(a, X, s, mean_in_decoder=True)
    pca_start(b, X, s, mean_in_decoder=True, directions=X * s)  # the features themselves, in physical units
    assert torch.allclose(_roundtrip(a, X)[1], _roundtrip(b, X)[1], atol=1e-4)


def test_euclidean_basis_is_least_squares_on_the_given_codes():
    X, s = _data(seed=2)
    rng = np.random.default_rng(5)
    E = torch.tensor(rng.normal(size=(12, 7, 3)))
    path = LinearBandPath(7, 2, 2, 2)
    pca_start(path, X, s, mean_in_decoder=True, directions=E)
    Ef = E.reshape(12, -1).numpy()
    Ec = Ef - Ef.mean(0)
    U, sv, _ = np.linalg.svd(Ec, full_matrices=False)
    Z = U[:, :4] * np.sqrt(11)  # whitened principal coefficients of E
    Y = (X.numpy() * s.numpy()).reshape(12, -1).astype(np.float64)
    Yc = Y - Y.mean(0)
    D, *_ = np.linalg.lstsq(Z, Yc, rcond=None)  # decoder: least squares from Z to the features
    z, R = _roundtrip(path, X)
    zf = z.reshape(12, -1).detach().numpy()
    # the encoder is the least-squares inverse of the decoder: z = argmin |Yc - z D|
    zref, *_ = np.linalg.lstsq(D.T, Yc.T, rcond=None)
    assert np.allclose(np.abs(zf), np.abs(zref.T), atol=1e-3)  # up to the sign of each direction
    got = (R.numpy() * s.numpy()).reshape(12, -1) - Y.mean(0)
    assert np.allclose(got, zref.T @ D, atol=1e-3)


def test_fewer_meshes_than_components_and_no_mean_bias():
    X, s = _data(n=3, seed=3)
    path = LinearBandPath(7, 2, 2, 2)
    info = pca_start(path, X, s, mean_in_decoder=False)
    assert info["components"] == 2  # n - 1
    _, R = _roundtrip(path, X)
    # 2 components span 3 centred meshes: exact; the mean is left to the decoder's vertex bias
    assert torch.allclose(R + X.mean(0), X, atol=1e-4)


def test_pca_preset_model_is_exact_on_few_training_meshes(tmp_path, ict_root):
    """The closed-form `pca` preset: a model that reconstructs its (few) training meshes exactly."""
    from spectralmesh.apps.model import MeshModel
    from spectralmesh.data.ict_multi import build_ict_multi_dataset
    from spectralmesh.prepare import prepare
    from spectralmesh.prepared import load_aligned
    from spectralmesh.train import train

    data = build_ict_multi_dataset(tmp_path / "d", n=12, seed=1, src=ict_root, progress=False)
    prep = prepare(data, tmp_path / "p", k=30, cache_dir=tmp_path / "c", progress=False)
    train(prep, tmp_path / "m", preset="pca", device="cpu", progress=False, cache_dir=tmp_path / "c",
          log=lambda s: None)
    m = MeshModel.load(tmp_path / "m")
    A = load_aligned(prep, "train")
    assert len(A) - 1 <= 32
    err = np.abs(m.reconstruct(A) - A).max()
    assert err < 2e-3 * np.abs(A).max()  # exact up to the DR inverse and float32
    test = load_aligned(prep, "test")
    assert np.abs(m.reconstruct(test) - test).mean() > 10 * np.abs(m.reconstruct(A) - A).mean()
