"""New meshes from the model: codes drawn per band from the training codes' Gaussian (default)
or from the prior N(0, I).

With a KL weight of 1e-6 (paper 4.4) the encoder's codes need not match N(0, I): on the ICT heads
they spread much less, and decoding N(0, I) draws collapses towards the mean head. ``sample``
therefore draws each band's code from N(mu_b, Sigma_b), the mean and covariance of the training
meshes' latent means (stored in the model directory, ``codes.safetensors``), unless the prior is
asked for (``prior=True``) or the model predates these statistics.
"""
from __future__ import annotations

import numpy as np

from ..errors import SpectralMeshError
from .model import MeshModel


def draw_band(model: MeshModel, band: str, n: int, rng: np.random.Generator, prior: bool = False) -> np.ndarray:
    """``n`` codes of one band: from the fitted Gaussian of the training codes, or N(0, I)."""
    d = model.code_size(band)
    dist = None if prior else model.code_distribution(band)
    if dist is None:
        return rng.standard_normal((n, d))
    mean, cov = dist
    # a symmetric square root of the covariance (eigh: robust to a singular covariance)
    w, V = np.linalg.eigh(0.5 * (cov + cov.T))
    root = V * np.sqrt(np.clip(w, 0.0, None))
    return mean + rng.standard_normal((n, d)) @ root.T


def sample_codes(model: MeshModel, n: int, seed: int = 0, band: str | None = None,
                 base: dict[str, np.ndarray] | None = None, prior: bool = False) -> dict[str, np.ndarray]:
    """Codes of ``n`` samples. With ``band``, only that band is drawn; the others come from
    ``base`` (one code per band, e.g. a mesh's encoding) or are the distribution's mean."""
    if n < 1:
        raise SpectralMeshError(f"--n {n}: need at least one sample")
    rng = np.random.default_rng(seed)
    if band is not None and band not in model.bands:
        raise SpectralMeshError(f"--band {band!r}: the model has no such band; its bands are {', '.join(model.bands)}")
    out = {}
    for b in model.bands:
        d = model.code_size(b)
        if band is None or b == band:
            out[b] = draw_band(model, b, n, rng, prior)
        elif base is not None:
            out[b] = np.repeat(np.asarray(base[b][:1]), n, axis=0)
        else:
            dist = None if prior else model.code_distribution(b)
            out[b] = np.zeros((n, d)) if dist is None else np.repeat(dist[0][None], n, axis=0)
    return out


def sample(model: MeshModel, n: int, seed: int = 0, band: str | None = None,
           base: dict[str, np.ndarray] | None = None, prior: bool = False) -> np.ndarray:
    return model.decode(sample_codes(model, n, seed, band, base, prior))
