"""How much of a data set's deformation lies below each k, and plots of a spectrum.

For deformations d_b = P_b - P_bar, the M-norm energy ||d||_M^2 = d^T M d splits over the
M-orthonormal eigenvectors (Parseval): ||d||_M^2 = sum_j (u_j^T M d)^2 over all N of them, so

    E(k) = sum_b ||U_(k)^T M d_b||^2 / sum_b ||d_b||_M^2

is the fraction of the energy that the low band of eq. 5 (X d = U_(k) U_(k)^T M d) keeps.
:func:`energy_spectrum` accumulates it a chunk of meshes at a time; :func:`smallest_k_reaching`
and :func:`knee_index` read a k off the curve (the ``energy`` and ``knee`` criteria of
``prepare --k auto``, :mod:`spectralmesh.spectral.k_criteria`); the ``spectrum`` command's plots
are in :mod:`spectralmesh.workflows.spectrum`.
"""
from __future__ import annotations

from typing import Any, Iterable

import numpy as np

from ..errors import SpectralMeshError


def energy_below_k(deformations: np.ndarray, basis: Any) -> np.ndarray:
    """E(k) for k = 1..basis.k: cumulative fraction of the M-norm energy (k,), nondecreasing."""
    return energy_fraction(*energy_spectrum([deformations], basis))


def energy_spectrum(chunks: Iterable[np.ndarray], basis: Any, mean: np.ndarray | None = None
                    ) -> tuple[np.ndarray, float]:
    """Streamed: (e, total) with e_j = sum_b (u_j^T M d_b)^2 (k,) the energy on eigenvector j
    and total = sum_b ||d_b||_M^2, over the deformations d_b = P_b - ``mean`` of every chunk of
    shapes (B, N, C) (``mean`` None: the chunks are deformations already). E(k) is
    cumsum(e)[k-1] / total (:func:`energy_fraction`); memory is one chunk, whatever the set."""
    m = np.asarray(basis.mass, dtype=np.float64)
    splitter = basis.splitter()
    per_k = np.zeros(basis.k)
    total = 0.0
    for P in chunks:
        D = np.asarray(P, dtype=np.float64)
        if D.ndim == 2:
            D = D[None]
        if D.ndim != 3 or D.shape[1] != basis.n_vertices:
            raise SpectralMeshError(f"deformations must be (B, {basis.n_vertices}, C), got {D.shape}")
        if mean is not None:
            D = D - np.asarray(mean, dtype=np.float64)
        total += float(np.einsum("bnc,n,bnc->", D, m, D))
        coef = splitter.coefficients(D)  # (B, k, C): U^T M d_b
        per_k += np.einsum("bkc,bkc->k", coef, coef)
    return per_k, total


def energy_fraction(per_k: np.ndarray, total: float) -> np.ndarray:
    """E(k) = sum_{j<=k} e_j / total for k = 1..len(e) (module docstring; Parseval in the M inner product)."""
    if not total > 0:
        raise SpectralMeshError("the deformations are all zero: no energy to split (need a data set of shapes)")
    return np.cumsum(per_k) / total


def smallest_k_reaching(E: np.ndarray, share: float) -> int | None:
    """The smallest k (1-based) with E(k) >= share, or None when no k of the curve reaches it."""
    hit = np.flatnonzero(np.asarray(E) >= share)
    return int(hit[0]) + 1 if len(hit) else None


def knee_index(E: np.ndarray) -> tuple[int | None, np.ndarray]:
    """(k*, y - x): the 1-based knee of a nondecreasing curve E(k), k = 1..n (Kneedle, Satopaa et al.
    2011): with x_k = (k - 1) / (n - 1) and y_k = (E(k) - E(1)) / (E(n) - E(1)), k* = argmax (y_k - x_k),
    the point farthest above the chord; None when no point lies above it (no bend)."""
    E = np.asarray(E, dtype=np.float64)
    n = len(E)
    if n < 3 or not E[-1] > E[0]:
        return None, np.zeros(n)
    x = np.arange(n) / (n - 1)
    gap = (E - E[0]) / (E[-1] - E[0]) - x
    i = int(np.argmax(gap))
    return (i + 1 if gap[i] > 1e-12 else None), gap


def deformations_from_mean(shapes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(P_b - P_bar, P_bar) for registered shapes (B, N, 3)."""
    P = np.asarray(shapes, dtype=np.float64)
    if P.ndim != 3 or len(P) < 2:
        raise SpectralMeshError(f"need at least two registered shapes (B, N, 3), got {P.shape}")
    mean = P.mean(axis=0)
    return P - mean, mean
