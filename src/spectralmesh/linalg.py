"""Principal component analysis: the package's one implementation and its one rank rule.

Two entry points, one rule:

* :func:`principal_components` -- PCA of samples, rows ``Y`` (n, D), centred by the caller,
  with n << D (meshes flattened to 3N coordinates, a band's features, codes): through the
  n x n Gram matrix ``Y Y^T = U L U^T`` (``torch.linalg.eigh`` in float64; no D x D matrix is
  formed), directions
  ``V = L^{-1/2} U^T Y`` (orthonormal rows), standard deviations ``sigma = sqrt(L / (n - 1))``
  and whitened scores ``U sqrt(n - 1)`` (unit variance, uncorrelated). Used by the PCA baseline
  (:class:`spectralmesh.eval.pca.PCAModel`), the linear path's start
  (:func:`spectralmesh.nn.linear_path.pca_start`) and the studio's slider directions of a model
  without stored code statistics.
* :func:`covariance_axes` -- the principal directions of a given covariance (d, d), a full
  orthonormal basis: the code Gaussian of a trained model (``MeshModel.code_distribution``),
  shared by the studio's sliders and the blend-shape rig's shapes, so that a rig weight on shape
  j is the studio's slider j.

**Rank rule** (:func:`rank_of`): a direction is kept when its variance exceeds
:data:`RANK_RTOL` = 1e-12 of the largest variance (its standard deviation 1e-6 of the largest),
and at most ``n - 1`` directions of n samples carry variance (centring removes one). Below that
share a direction's variance is the rounding of the float64 Gram (or covariance) matrix, whose
eigenvalues are accurate to ~1e-16 of the largest, amplified by the float32 features and codes
the package stores (~1e-7 relative): no data set holds a real direction there, and its whitened
coefficient (a division by that standard deviation) would be noise.
"""
from __future__ import annotations

import numpy as np

#: a direction carries variance when it holds more than this share of the largest variance
RANK_RTOL = 1e-12
#: eigenvalues of a covariance closer than this share of the largest one are one eigenspace
#: (:func:`covariance_axes`): float32 codes resolve a variance to ~1e-7 of the largest
TIE_RTOL = 1e-5


def rank_of(variances: np.ndarray, k: int | None = None) -> int:
    """How many of the descending ``variances`` carry variance (module docstring: more than
    :data:`RANK_RTOL` of the largest), at most ``k``."""
    v = np.asarray(variances, dtype=np.float64)
    if v.size == 0 or not v[0] > 0:
        return 0
    r = int(np.count_nonzero(v > RANK_RTOL * v[0]))
    return r if k is None else min(r, int(k))


def principal_components(Y, k: int):
    """The leading principal directions of centred rows ``Y`` (n, D), in float64.

    Returns ``(V (r, D) orthonormal rows, sigma (r,) standard deviations, descending,
    U (n, r) the Gram matrix's eigenvectors)`` with ``r = rank_of(sigma^2, min(k, n - 1))``;
    ``Y ~ U diag(sigma sqrt(n - 1)) V`` and the whitened scores are ``U sqrt(n - 1)``. ``Y`` a
    numpy array gives numpy arrays, a torch tensor tensors on its device (the linear path's
    start); both through ``torch.linalg.eigh``, so either gives the same numbers.
    """
    import torch

    is_numpy = not isinstance(Y, torch.Tensor)
    T = torch.as_tensor(np.asarray(Y, dtype=np.float64) if is_numpy else Y).to(torch.float64)
    n = T.shape[0]
    if n < 2:
        V, sigma, U = T.new_zeros((0, T.shape[-1])), T.new_zeros((0,)), T.new_zeros((n, 0))
    else:
        L, U = torch.linalg.eigh(T @ T.T)
        L, U = L.flip(0), U.flip(1)
        r = rank_of(L.cpu().numpy(), min(int(k), n - 1))
        L, U = L[:r].contiguous(), U[:, :r].contiguous()
        V = ((T.T @ U) / L.sqrt()).T
        sigma = (L / (n - 1)).sqrt()
    if is_numpy:
        return V.numpy(), sigma.numpy(), U.numpy()
    return V, sigma, U


def _axes_nearest(V: np.ndarray) -> np.ndarray:
    """The orthonormal basis of the span of the columns of ``V`` (d, m) nearest to m of the
    coordinate axes (those the span holds most of, in index order): the polar factor of
    ``V^T E`` (orthogonal Procrustes), so an eigenspace that *is* spanned by axes gives them."""
    m = V.shape[1]
    axes = np.sort(np.argsort(-np.einsum("ij,ij->i", V, V), kind="stable")[:m])
    P, _, Qt = np.linalg.svd(V[axes].T)
    return V @ (P @ Qt)


def covariance_axes(cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Principal directions of a covariance (d, d): ``(A (d, d) orthonormal rows, sigma (d,))``,
    the standard deviation along each row, descending; rows past :func:`rank_of` get sigma 0.

    An eigenspace of several (near-)equal eigenvalues (within :data:`TIE_RTOL` of the largest,
    the zero eigenspace included) has no principal directions of its own: its rows are the basis
    of it nearest to the code's own axes (:func:`_axes_nearest`), ordered by axis, each row's
    sigma the standard deviation along it. So a diagonal covariance gives the code axes, with
    the elements' own standard deviations (the whitened codes of the closed-form model, whose
    covariance is the identity on the elements it uses and 0 elsewhere).
    """
    C = np.asarray(cov, dtype=np.float64)
    C = 0.5 * (C + C.T)
    w, V = np.linalg.eigh(C)
    w, V = np.clip(w[::-1], 0.0, None), V[:, ::-1]
    d = len(w)
    r = rank_of(w)
    w[r:] = 0.0
    tol = TIE_RTOL * (w[0] if d else 0.0)
    start = 0
    for i in range(1, d + 1):
        if i == d or w[i - 1] - w[i] > tol or (i == r and r < d):
            if i - start > 1:
                V[:, start:i] = _axes_nearest(V[:, start:i])
                if start < r:
                    w[start:i] = np.einsum("ij,ik,kj->j", V[:, start:i], C, V[:, start:i])
            start = i
    sigma = np.sqrt(np.clip(w, 0.0, None))
    return np.ascontiguousarray(V.T), sigma
