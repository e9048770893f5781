"""PCA morphable model baseline (a classic 3DMM; beyond the paper's Table 3).

Meshes are flattened to vectors of 3N coordinates; the model is the training mean plus the
leading principal directions (:func:`spectralmesh.linalg.principal_components`, through the
B x B Gram matrix: no N x N or 3N x 3N matrix is formed; its rank rule keeps at most B - 1
directions, those above 1e-12 of the largest variance). Encoding projects onto the components;
decoding maps back.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import SpectralMeshError


@dataclass
class PCAModel:
    mean: np.ndarray  # (N,3)
    components: np.ndarray  # (C, 3N), orthonormal rows
    singular_values: np.ndarray  # (C,)

    @classmethod
    def fit(cls, verts: np.ndarray, n_components: int = 64) -> "PCAModel":
        from ..linalg import principal_components

        verts = np.asarray(verts, dtype=np.float64)
        B = len(verts)
        if n_components < 1:
            raise SpectralMeshError("PCA needs at least one component")
        mean = verts.mean(axis=0)
        V, sigma, _ = principal_components((verts - mean).reshape(B, -1), n_components)
        return cls(mean, V, sigma * np.sqrt(max(B - 1, 1)))

    @property
    def n_components(self) -> int:
        return len(self.components)

    def encode(self, verts: np.ndarray) -> np.ndarray:
        X = (np.asarray(verts, dtype=np.float64) - self.mean).reshape(len(verts), -1)
        return X @ self.components.T

    def decode(self, codes: np.ndarray) -> np.ndarray:
        codes = np.asarray(codes, dtype=np.float64)
        return self.mean + (codes @ self.components).reshape(len(codes), -1, 3)

    def reconstruct(self, verts: np.ndarray) -> np.ndarray:
        return self.decode(self.encode(verts))

    def to_arrays(self) -> dict[str, np.ndarray]:
        return {"mean": self.mean, "components": self.components, "singular_values": self.singular_values}

    @classmethod
    def from_arrays(cls, d: dict[str, np.ndarray]) -> "PCAModel":
        return cls(np.asarray(d["mean"]), np.asarray(d["components"]), np.asarray(d["singular_values"]))
