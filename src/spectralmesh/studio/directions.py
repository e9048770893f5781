"""The studio's slider directions: per band, the main directions of the code and their standard
deviations (the multi-frequency editing of paper 7.3, Figure 10, moves one band's code along them).

A slider j of band b shows ``t_j = (z - mean) . v_j / sigma_j`` and setting it to t moves z along
``v_j`` only; ``v_j`` are the principal directions of the band's training codes (uncorrelated
sliders), ``sigma_j`` the standard deviation along them. They come, in order of preference, from

* the code Gaussian N(mean, cov) the model stores (``MeshModel.code_distribution``):
  :func:`spectralmesh.linalg.covariance_axes`, the very directions of the blend-shape rig's
  shapes (``spectralmesh export``), so slider j at t is the rig at weight t on shape j;
* the codes of (up to :data:`MAX_PCA`) training meshes, encoded:
  :func:`spectralmesh.linalg.principal_components`;
* the prior N(0, I): the first code axes.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: band sliders span +-SLIDER_RANGE standard deviations of the band's training codes
SLIDER_RANGE = 3.0
#: main code directions shown per band
N_DIRECTIONS = 6
#: training meshes encoded for the principal directions when the model has no code statistics
MAX_PCA = 200


@dataclass
class Directions:
    """Main directions of one band's code: orthonormal rows ``vectors`` (n, d) through
    ``mean`` (d,), with standard deviations ``std`` (n,); slider j shows
    t_j = (z - mean) . v_j / std_j and setting it moves z along v_j only."""

    mean: np.ndarray
    vectors: np.ndarray
    std: np.ndarray
    source: str

    @property
    def n(self) -> int:
        return len(self.std)

    def coords(self, z: np.ndarray) -> np.ndarray:
        return (np.asarray(z) - self.mean) @ self.vectors.T / self.std

    def moved(self, z: np.ndarray, j: int, t: float) -> np.ndarray:
        cur = self.coords(z)[j]
        return np.asarray(z) + (t - cur) * self.std[j] * self.vectors[j]


def directions_from_codes(codes: np.ndarray, n: int, source: str) -> Directions | None:
    """Principal directions of codes (B, d) (:func:`spectralmesh.linalg.principal_components`,
    its rank rule); None when fewer than two distinct codes."""
    from ..linalg import principal_components

    codes = np.asarray(codes, dtype=np.float64)
    if codes.ndim != 2 or len(codes) < 2:
        return None
    mu = codes.mean(axis=0)
    V, std, _ = principal_components(codes - mu, n)
    if len(std) < 1:
        return None
    return Directions(mu, V, std, source)


def directions_from_gaussian(mean: np.ndarray, cov: np.ndarray, n: int, source: str) -> Directions | None:
    """The first ``n`` principal directions of a fitted code Gaussian N(mean, cov)
    (:func:`spectralmesh.linalg.covariance_axes`: the rig's shapes), those that carry variance."""
    from ..linalg import covariance_axes

    A, std = covariance_axes(cov)
    k = min(n, int(np.count_nonzero(std > 0)))
    if k < 1:
        return None
    return Directions(np.asarray(mean, np.float64), A[:k].copy(), std[:k].copy(), source)


def prior_directions(d: int, n: int) -> Directions:
    """The first ``n`` axes of the prior N(0, I)."""
    k = min(n, d)
    return Directions(np.zeros(d), np.eye(d)[:k], np.ones(k), "prior N(0, I) axes")


def stored_distribution(model, band: str):
    """(mean, cov) of the band's training codes as the model stores them, or None (none stored,
    or not readable)."""
    from ..errors import SpectralMeshError

    fn = getattr(model, "code_distribution", None)
    if fn is None:
        return None
    try:
        return fn(band)
    except (SpectralMeshError, OSError, KeyError, ValueError):
        return None


def band_directions(model, train_codes: dict[str, np.ndarray] | None, n: int) -> dict[str, Directions]:
    """Every band's :class:`Directions` (module docstring: the stored Gaussian, else the encoded
    training codes ``train_codes`` {band: (B, d)}, else the prior)."""
    out = {}
    for b in model.bands:
        d = None
        dist = stored_distribution(model, b)
        if dist is not None:
            d = directions_from_gaussian(dist[0], dist[1], n, "principal directions of the training codes")
        if d is None and train_codes is not None:
            d = directions_from_codes(train_codes[b], n, f"principal directions of {len(train_codes[b])} training codes")
        out[b] = d if d is not None else prior_directions(model.code_size(b), n)
    return out
