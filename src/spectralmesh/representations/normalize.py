"""Feature normalisers with exact inverses and safetensors persistence (paper sec. 4.1.2, 4.1.3, 4.4).

* :class:`MinMaxNormalizer` maps the training set's features to [-1, 1] (the DR high band,
  sec. 4.1.2): norm(x) = (x - offset) / scale, offset = (max + min)/2, scale = (max - min)/2.
* :class:`Standardizer` subtracts the training mean and divides by the standard deviation (the
  Euclidean low band, sec. 4.1.3): std(x) = (x - mean) / sd.

Both expose the affine map back to physical feature space, x_phys = x * scale + offset (``denorm``
/ ``destd`` of eq. 7-8), with ``scale`` and ``offset`` broadcastable to (N, C), so that the L1
training loss in physical space is |scale * (out - target)|.

Noise guard: a channel whose spread over the training set (the largest over vertices) is below
:data:`NOISE_RTOL` times the channel's magnitude (its largest |value|) is floating-point noise
around a constant, not data: it is treated as constant (scale 1), never stretched to [-1, 1]
(identical training meshes gave scales of 1e-13 before; ``prepare`` refuses such sets).

Statistics are arrays (float64) plus a JSON-able config; ``save``/``load`` write safetensors
(no pickle). Inputs are (B, N, C) (or (N, C) for one sample) float arrays.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import SpectralMeshError

__all__ = ["MinMaxNormalizer", "Standardizer", "IdentityNormalizer", "load_normalizer"]

_FORMAT = "spectralmesh.normalizer/1"
#: a channel's spread below this fraction of its magnitude is rounding noise (float64 carries ~16
#: digits, the pipeline's band split and DR lose at most ~4; no measured data varies that little)
NOISE_RTOL = 1e-8


def _noise_guard(scale: np.ndarray, spread: np.ndarray, magnitude: np.ndarray) -> np.ndarray:
    """``scale`` with every channel whose largest ``spread`` (over vertices, axis 0) is within
    :data:`NOISE_RTOL` of its largest ``magnitude`` set to 1 (constant: nothing to stretch)."""
    ref = spread.max(axis=0, keepdims=True)
    mag = magnitude.max(axis=0, keepdims=True)
    noise = (ref <= NOISE_RTOL * mag) | (ref <= 0)
    return np.where(noise, 1.0, scale)


def _batch(X: np.ndarray, what: str) -> np.ndarray:
    X = np.asarray(X, dtype=np.float64)
    if X.ndim == 2:
        X = X[None]
    if X.ndim != 3 or X.shape[0] == 0:
        raise SpectralMeshError(f"{what}: expected a non-empty (B, N, C) array, got {X.shape}")
    return X


class _Affine:
    """Common part: x_phys = x * scale + offset; state as arrays + config."""

    kind = ""
    scale: np.ndarray | None
    offset: np.ndarray | None

    def __init__(self) -> None:
        self.scale = None
        self.offset = None

    @property
    def fitted(self) -> bool:
        return self.scale is not None

    def _check(self) -> None:
        if not self.fitted:
            raise SpectralMeshError(f"{type(self).__name__} is not fitted")

    def forward(self, X: np.ndarray) -> np.ndarray:
        """Physical -> network space, (X - offset) / scale."""
        self._check()
        return (np.asarray(X, dtype=np.float64) - self.offset) / self.scale

    def inverse(self, Z: np.ndarray) -> np.ndarray:
        """Network -> physical space, Z * scale + offset."""
        self._check()
        return np.asarray(Z, dtype=np.float64) * self.scale + self.offset

    def physical_affine(self) -> tuple[np.ndarray, np.ndarray]:
        """(scale, offset), each broadcastable to (N, C): x_phys = x * scale + offset."""
        self._check()
        return self.scale, self.offset

    def config(self) -> dict[str, Any]:
        return {}

    def state_dict(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        self._check()
        return {"scale": np.ascontiguousarray(self.scale), "offset": np.ascontiguousarray(self.offset)}, \
            {"kind": self.kind, **self.config()}

    @classmethod
    def from_state(cls, arrays: dict[str, np.ndarray], config: dict[str, Any]):
        cfg = {k: v for k, v in config.items() if k != "kind"}
        obj = cls(**cfg)
        obj.scale = np.asarray(arrays["scale"], dtype=np.float64)
        obj.offset = np.asarray(arrays["offset"], dtype=np.float64)
        return obj

    def save(self, path: str | Path) -> None:
        from ..io.tensors import save_numpy

        arrays, config = self.state_dict()
        save_numpy(path, arrays, metadata={"format": _FORMAT, "config": json.dumps(config)})

    @classmethod
    def load(cls, path: str | Path):
        obj = load_normalizer(path)
        if not isinstance(obj, cls):
            raise SpectralMeshError(f"{path}: holds a {type(obj).__name__}, not a {cls.__name__}")
        return obj


class MinMaxNormalizer(_Affine):
    """Scale features to [-1, 1] from the training set's min and max (sec. 4.1.2).

    ``per_vertex=False`` (default): one min/max per channel over all vertices (the literal "each
    channel" of sec. 4.1.2), which keeps relative magnitudes. ``per_vertex=True``: statistics per
    vertex and channel, as the DR-VAE of Tan et al. [12] scales each feature dimension; every
    vertex then uses the full range whatever its amount of deformation (a cheek and the back of
    the head alike), and eq. 7's loss in physical space weights the errors back by the true range.

    Constant-channel guard: the half range is floored at ``floor`` times the largest half range of
    that channel (over vertices), and a channel constant everywhere gets scale 1, so nothing
    divides by zero and near-static vertices are not blown up by more than 1/floor. The training
    set still maps into [-1, 1] (up to rounding, |x| <= 1 + 1e-15).
    """

    kind = "minmax"

    def __init__(self, per_vertex: bool = False, floor: float = 1e-3):
        super().__init__()
        if not 0 <= floor <= 1:
            raise SpectralMeshError("floor must be in [0, 1]")
        self.per_vertex = bool(per_vertex)
        self.floor = float(floor)

    def config(self) -> dict[str, Any]:
        return {"per_vertex": self.per_vertex, "floor": self.floor}

    def fit(self, X: np.ndarray) -> "MinMaxNormalizer":
        return self.begin().partial_fit(X).finish()

    def begin(self) -> "MinMaxNormalizer":
        """Start a streaming fit: :meth:`partial_fit` per chunk of samples, then :meth:`finish`."""
        self._hi = self._lo = None
        return self

    def partial_fit(self, X: np.ndarray) -> "MinMaxNormalizer":
        X = _batch(X, "MinMaxNormalizer.fit")
        if not np.isfinite(X).all():
            raise SpectralMeshError("MinMaxNormalizer.fit: non-finite features")
        axes = (0,) if self.per_vertex else (0, 1)
        hi, lo = X.max(axis=axes), X.min(axis=axes)  # (N, C) or (C,)
        if not self.per_vertex:
            hi, lo = hi[None], lo[None]
        self._hi = hi if self._hi is None else np.maximum(self._hi, hi)
        self._lo = lo if self._lo is None else np.minimum(self._lo, lo)
        return self

    def finish(self) -> "MinMaxNormalizer":
        if getattr(self, "_hi", None) is None:
            raise SpectralMeshError("MinMaxNormalizer.fit: no samples")
        hi, lo = self._hi, self._lo
        del self._hi, self._lo
        half = 0.5 * (hi - lo)
        ref = half.max(axis=0, keepdims=True)  # largest half range per channel
        scale = np.maximum(half, self.floor * ref)
        scale = np.where(scale > 0, scale, 1.0)
        self.offset = 0.5 * (hi + lo)
        self.scale = _noise_guard(scale, half, np.maximum(np.abs(hi), np.abs(lo)))
        return self

    def norm(self, X: np.ndarray) -> np.ndarray:
        """Normalise physical features to the network range ([-1, 1] on the training set)."""
        return self.forward(X)

    def denorm(self, Z: np.ndarray) -> np.ndarray:
        """Exact inverse of :meth:`norm` (eq. 7's denorm)."""
        return self.inverse(Z)


class Standardizer(_Affine):
    """Per-vertex, per-coordinate standardisation with training mean and std (sec. 4.1.3).

    The std (population, ddof 0) is floored at ``floor`` times the channel's largest std over
    vertices (a channel with zero spread everywhere gets 1), so a vertex that barely moves in the
    training set does not amplify noise by more than 1/floor.
    """

    kind = "standardize"

    def __init__(self, floor: float = 1e-3):
        super().__init__()
        if not 0 <= floor <= 1:
            raise SpectralMeshError("floor must be in [0, 1]")
        self.floor = float(floor)

    def config(self) -> dict[str, Any]:
        return {"floor": self.floor}

    def fit(self, X: np.ndarray) -> "Standardizer":
        return self.begin().partial_fit(X).finish()

    def begin(self) -> "Standardizer":
        """Start a streaming fit (Chan et al.'s pairwise update of count, mean and sum of squared
        deviations per vertex and channel): :meth:`partial_fit` per chunk, then :meth:`finish`.
        One chunk gives exactly numpy's ``mean`` and ``std`` (ddof 0)."""
        self._n, self._mean, self._m2 = 0, None, None
        return self

    def partial_fit(self, X: np.ndarray) -> "Standardizer":
        X = _batch(X, "Standardizer.fit")
        if not np.isfinite(X).all():
            raise SpectralMeshError("Standardizer.fit: non-finite features")
        nb = len(X)
        mb = X.mean(axis=0)
        d = X - mb
        m2b = (d * d).sum(axis=0)
        if self._mean is None:
            self._n, self._mean, self._m2 = nb, mb, m2b
        else:
            n = self._n + nb
            delta = mb - self._mean
            self._mean = self._mean + delta * (nb / n)
            self._m2 = self._m2 + m2b + delta * delta * (self._n * nb / n)
            self._n = n
        return self

    def finish(self) -> "Standardizer":
        if getattr(self, "_mean", None) is None:
            raise SpectralMeshError("Standardizer.fit: no samples")
        mean, sd = self._mean, np.sqrt(self._m2 / self._n)
        del self._n, self._mean, self._m2
        spread = sd
        ref = sd.max(axis=0, keepdims=True)
        sd = np.maximum(sd, self.floor * ref)
        self.offset = mean
        self.scale = _noise_guard(np.where(sd > 0, sd, 1.0), spread, np.abs(mean) + spread)
        return self

    def std(self, X: np.ndarray) -> np.ndarray:
        """Standardise: (X - mean) / sd."""
        return self.forward(X)

    def destd(self, Z: np.ndarray) -> np.ndarray:
        """Exact inverse of :meth:`std` (eq. 8's destd)."""
        return self.inverse(Z)


class IdentityNormalizer(_Affine):
    """No normalisation (the ablations of Table 4): scale 1, offset 0 for C channels."""

    kind = "identity"

    def __init__(self, channels: int = 0):
        super().__init__()
        self.channels = int(channels)
        if self.channels > 0:
            self.scale = np.ones((1, self.channels))
            self.offset = np.zeros((1, self.channels))

    def config(self) -> dict[str, Any]:
        return {"channels": self.channels}

    def fit(self, X: np.ndarray) -> "IdentityNormalizer":
        X = _batch(X, "IdentityNormalizer.fit")
        self.channels = X.shape[2]
        self.scale = np.ones((1, self.channels))
        self.offset = np.zeros((1, self.channels))
        return self


_KINDS = {c.kind: c for c in (MinMaxNormalizer, Standardizer, IdentityNormalizer)}


def normalizer_from_state(arrays: dict[str, np.ndarray], config: dict[str, Any]) -> _Affine:
    kind = config.get("kind")
    if kind not in _KINDS:
        raise SpectralMeshError(f"unknown normalizer kind {kind!r}")
    return _KINDS[kind].from_state(arrays, config)


def load_normalizer(path: str | Path) -> _Affine:
    """Load a normaliser written by ``save`` (safetensors with a JSON config in the metadata)."""
    from .base import read_state_file

    return normalizer_from_state(*read_state_file(path, _FORMAT, "normalizer"))