"""spectralmesh.linalg, the one PCA: against numpy's SVD and eigh (independent), and its rank rule."""
import numpy as np
import torch

from spectralmesh.linalg import covariance_axes, principal_components, rank_of


def test_principal_components_match_numpy_svd():
    rng = np.random.default_rng(0)
    Y = rng.standard_normal((12, 300)) @ np.diag(np.linspace(3, 0.1, 300))
    Y -= Y.mean(axis=0)
    V, sigma, U = principal_components(Y, 8)
    _, s, Vt = np.linalg.svd(Y, full_matrices=False)
    np.testing.assert_allclose(sigma, s[:8] / np.sqrt(len(Y) - 1), rtol=1e-10)
    np.testing.assert_allclose(np.abs(np.einsum("ij,ij->i", V, Vt[:8])), 1.0, atol=1e-9)  # same directions up to sign
    np.testing.assert_allclose(V @ V.T, np.eye(8), atol=1e-10)
    np.testing.assert_allclose(U @ np.diag(sigma * np.sqrt(len(Y) - 1)) @ V, Y @ Vt[:8].T @ Vt[:8], atol=1e-9)
    Vt_, st_, _ = principal_components(torch.as_tensor(Y), 8)  # a tensor gives the same numbers
    np.testing.assert_allclose(Vt_.numpy(), V, rtol=0, atol=0)
    np.testing.assert_allclose(st_.numpy(), sigma, rtol=0, atol=0)


def test_rank_rule_drops_what_centring_and_rounding_leave():
    rng = np.random.default_rng(1)
    Y = rng.standard_normal((10, 3)) @ rng.standard_normal((3, 50))  # rank 3
    Y -= Y.mean(axis=0)
    V, sigma, _ = principal_components(Y, 10)
    assert len(sigma) == 3 and len(V) == 3
    assert rank_of(np.array([1.0, 1e-11, 1e-13])) == 2 and rank_of(np.array([0.0, 0.0])) == 0
    assert rank_of(np.array([4.0, 2.0, 1.0]), k=2) == 2


def test_covariance_axes_against_eigh_and_the_diagonal_case():
    rng = np.random.default_rng(2)
    B = rng.standard_normal((6, 6))
    C = B @ B.T
    A, sigma = covariance_axes(C)
    np.testing.assert_allclose(A @ A.T, np.eye(6), atol=1e-12)
    np.testing.assert_allclose(A.T @ np.diag(sigma ** 2) @ A, C, atol=1e-10)  # the same covariance
    np.testing.assert_allclose(sigma ** 2, np.sort(np.linalg.eigvalsh(C))[::-1], rtol=1e-10)
    D = np.diag([1.0, 1.0, 1.0, 0.0])  # whitened codes: identity on the used elements, 0 elsewhere
    A, sigma = covariance_axes(D)
    np.testing.assert_allclose(np.abs(A), np.eye(4), atol=1e-12)  # the code axes themselves
    np.testing.assert_allclose(sigma, [1, 1, 1, 0], atol=1e-12)
