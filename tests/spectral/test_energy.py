"""Energy below k (Parseval in the M inner product) and the deformations it is measured on
(:mod:`spectralmesh.spectral.energy`); the `spectrum` command's tests: tests/workflows/test_spectrum.py."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as la

from spectralmesh.errors import SpectralMeshError
from spectralmesh.spectral import SpectralBasis, energy_below_k, laplace_operators
from spectralmesh.spectral.energy import deformations_from_mean

from .conftest import icosphere


def test_energy_parseval_full_basis():
    """With all N eigenvectors E(N) = 1 (Parseval in the M inner product); a deformation built
    from the first j eigenvectors has E(j) = 1 and E(j-1) < 1."""
    V, F = icosphere(1)  # 42 vertices: the complete basis is cheap
    K, m = laplace_operators(V, F)
    lam, U = la.eigh(K.toarray(), np.diag(m))  # independent: dense generalised eigh, all N pairs
    full = SpectralBasis(U, lam, m)
    rng = np.random.default_rng(0)
    D = rng.standard_normal((4, len(V), 3))
    E = energy_below_k(D, full)
    assert np.all(np.diff(E) >= -1e-15) and 0 < E[0] < 1
    np.testing.assert_allclose(E[-1], 1.0, atol=1e-12)
    j = 7
    D2 = np.einsum("nk,bkc->bnc", U[:, :j], rng.standard_normal((3, j, 3)))
    E2 = energy_below_k(D2, full)
    np.testing.assert_allclose(E2[j - 1:], 1.0, atol=1e-12)
    assert E2[j - 2] < 1 - 1e-6


def test_energy_needs_deformation(small_basis):
    with pytest.raises(SpectralMeshError):
        energy_below_k(np.zeros((2, small_basis.n_vertices, 3)), small_basis)
    with pytest.raises(SpectralMeshError):
        deformations_from_mean(np.zeros((1, 5, 3)))

