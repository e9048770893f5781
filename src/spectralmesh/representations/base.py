"""Common interface of the band representations g_i / g_i^-1 (paper sec. 3.1) and their registry.

A representation turns the absolute vertex positions of a band mesh, P_band (B, N, 3) (eq. 5:
P_low = X P-hat + P-bar, P_high = (I - X) P-hat + P-bar), into per-vertex network features
F (B, N, C) and back. It is fitted once on the training set (template, statistics) and exposes
the affine map from network space to physical feature space, x_phys = x * scale + offset, used by
the L1 losses of eq. 7-8: |scale * (out - target)|.

Adding a representation is one module with a subclass decorated ``@register("name")``; the
registry is filled by importing :mod:`spectralmesh.representations`.

Persistence: ``state_dict()`` returns (arrays, JSON-able config); ``save``/``load_representation``
write/read one safetensors file (arrays + metadata, no pickle).
"""
from __future__ import annotations

import json
from abc import ABC, abstractmethod
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from ..errors import SpectralMeshError
from ..registry import Registry

__all__ = ["Representation", "REPRESENTATIONS", "register", "get_representation", "available_representations",
           "representation_from_state", "load_representation"]

_FORMAT = "spectralmesh.representation/1"
REPRESENTATIONS: Registry = Registry("representation")
register = REPRESENTATIONS.register  # class decorator: ``@register("name")``


def available_representations() -> list[str]:
    return REPRESENTATIONS.names()


def get_representation(name: str, **config: Any) -> "Representation":
    """A new (unfitted) representation by registry name, e.g. ``get_representation("dr_norm")``."""
    return REPRESENTATIONS.get(name)(**config)


def _batch(P: np.ndarray, n: int | None, c: int, what: str) -> tuple[np.ndarray, bool]:
    P = np.asarray(P, dtype=np.float64)
    single = P.ndim == 2
    if single:
        P = P[None]
    if P.ndim != 3 or P.shape[2] != c or (n is not None and P.shape[1] != n):
        want = f"(B, {n if n is not None else 'N'}, {c})"
        raise SpectralMeshError(f"{what}: expected {want} or without B, got {np.shape(P)}")
    return P, single


class Representation(ABC):
    """Band representation: ``fit`` -> ``encode`` (positions -> features) / ``decode`` (features -> positions).

    Subclasses set ``channels`` and implement the abstract methods. ``encode`` returns features
    in network space (normalised where the representation normalises); ``decode`` is its inverse
    (exact for the Euclidean ones; least squares for the DR, sec. 4.5). Both accept a single mesh
    without the batch axis.
    """

    name: ClassVar[str] = ""
    channels: ClassVar[int] = 0

    def __init__(self, **config: Any):
        self.config: dict[str, Any] = dict(config)
        self.mean: np.ndarray | None = None
        self.faces: np.ndarray | None = None

    # ---------------------------------------------------------------- fitting
    @property
    def fitted(self) -> bool:
        return self.mean is not None

    def _check(self) -> None:
        if not self.fitted:
            raise SpectralMeshError(f"representation {self.name!r} is not fitted")

    @property
    def n_vertices(self) -> int:
        self._check()
        return len(self.mean)

    def fit(self, P_train: np.ndarray, mean: np.ndarray, faces: np.ndarray) -> "Representation":
        """Fit to training band meshes P_train (B, N, 3) with template ``mean`` (N, 3) and ``faces``."""
        self.begin_fit(mean, faces)
        self.update_fit(P_train)
        return self.end_fit()

    # Streaming fit (bounded memory for data sets of any size): ``begin_fit`` once, ``update_fit``
    # per chunk of training meshes, ``end_fit``. A representation with statistics overrides
    # ``_stats_begin`` / ``_stats_update`` / ``_stats_end``; the default keeps the chunks and calls
    # ``_fit_stats`` on all of them at the end (correct for any plug-in, but not bounded).
    def begin_fit(self, mean: np.ndarray, faces: np.ndarray) -> "Representation":
        mean = np.asarray(mean, dtype=np.float64)
        if mean.ndim != 2 or mean.shape[1] != 3:
            raise SpectralMeshError(f"mean must be (N, 3), got {mean.shape}")
        self.mean = mean
        self.faces = np.asarray(faces, dtype=np.int64)
        self._setup()
        self._stats_begin()
        return self

    def update_fit(self, P_chunk: np.ndarray) -> "Representation":
        return self.fold_fit(self.prepare_fit(P_chunk))

    def prepare_fit(self, P_chunk: np.ndarray):
        """The expensive, stateless part of a fit step (e.g. the DR forward): safe to run for
        several chunks at once in threads; :meth:`fold_fit` then folds the results in order."""
        if getattr(self, "_fitting", None) is None:
            raise SpectralMeshError(f"representation {self.name!r}: update_fit before begin_fit")
        P_chunk, _ = _batch(P_chunk, len(self.mean), 3, f"{self.name}.fit")
        return self._stats_prepare(P_chunk)

    def fold_fit(self, prepared) -> "Representation":
        self._stats_update(prepared)
        return self

    def _stats_prepare(self, P: np.ndarray):
        return P

    def end_fit(self) -> "Representation":
        self._stats_end()
        self._fitting = None
        return self

    def _stats_begin(self) -> None:
        self._fitting = []

    def _stats_update(self, P: np.ndarray) -> None:
        self._fitting.append(P)

    def _stats_end(self) -> None:
        parts = self._fitting
        self._fit_stats(parts[0] if len(parts) == 1 else np.concatenate(parts))

    def fit_encode(self, P_train: np.ndarray, mean: np.ndarray, faces: np.ndarray) -> np.ndarray:
        """``fit`` then ``encode(P_train)``; representations may reuse work done by the fit."""
        return self.fit(P_train, mean, faces).encode(P_train)

    def _setup(self) -> None:
        """Build whatever depends on the template only (also run by ``from_state``)."""

    def _fit_stats(self, P_train: np.ndarray) -> None:
        """Fit statistics on the training set (none by default)."""

    # ---------------------------------------------------------------- mapping
    def encode(self, P: np.ndarray) -> np.ndarray:
        """Features F (B, N, C) in network space of band meshes P (B, N, 3) (or (N, 3) -> (N, C))."""
        self._check()
        P, single = _batch(P, self.n_vertices, 3, f"{self.name}.encode")
        F = self._encode(P)
        return F[0] if single else F

    def decode(self, F: np.ndarray) -> np.ndarray:
        """Band meshes P (B, N, 3) from network-space features F (B, N, C) (or (N, C) -> (N, 3))."""
        self._check()
        F, single = _batch(F, self.n_vertices, self.channels, f"{self.name}.decode")
        P = self._decode(F)
        return P[0] if single else P

    @abstractmethod
    def _encode(self, P: np.ndarray) -> np.ndarray: ...

    @abstractmethod
    def _decode(self, F: np.ndarray) -> np.ndarray: ...

    @abstractmethod
    def physical_affine(self) -> tuple[np.ndarray, np.ndarray]:
        """(scale, offset), broadcastable to (N, C): physical features = network features * scale + offset."""

    # ---------------------------------------------------------------- state
    def _extra_arrays(self) -> dict[str, np.ndarray]:
        return {}

    def _load_extra(self, arrays: dict[str, np.ndarray]) -> None:
        pass

    def state_dict(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """(arrays, config): arrays for safetensors, config JSON-able (includes ``name``)."""
        self._check()
        arrays = {"mean": np.ascontiguousarray(self.mean), "faces": np.ascontiguousarray(self.faces)}
        arrays.update(self._extra_arrays())
        return arrays, {"name": self.name, **self.config}

    @classmethod
    def from_state(cls, arrays: dict[str, np.ndarray], config: dict[str, Any]) -> "Representation":
        """Rebuild a fitted representation from :meth:`state_dict` output (any registered class)."""
        cfg = dict(config)
        name = cfg.pop("name", cls.name)
        klass = REPRESENTATIONS.find(name)
        if klass is None:
            raise SpectralMeshError(f"unknown representation {name!r} in state")
        if cls is not Representation and not issubclass(klass, cls):
            raise SpectralMeshError(f"state is a {name!r} representation, not {cls.name!r}")
        obj = klass(**cfg)
        obj.mean = np.asarray(arrays["mean"], dtype=np.float64)
        obj.faces = np.asarray(arrays["faces"], dtype=np.int64)
        obj._setup()
        obj._load_extra(arrays)
        return obj

    def save(self, path: str | Path) -> None:
        """Write the fitted state to a safetensors file."""
        from ..io.tensors import save_numpy

        arrays, config = self.state_dict()
        save_numpy(path, arrays, metadata={"format": _FORMAT, "config": json.dumps(config)})

    def __repr__(self) -> str:
        n = len(self.mean) if self.fitted else None
        return (f"{type(self).__name__}(name={self.name!r}, channels={self.channels}, vertices={n}, "
                f"config={self.config})")


def representation_from_state(arrays: dict[str, np.ndarray], config: dict[str, Any]) -> Representation:
    return Representation.from_state(arrays, config)


def read_state_file(path: str | Path, fmt: str, what: str) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """(arrays, config) of a safetensors file whose metadata holds ``format`` = fmt and a JSON ``config``."""
    from ..io.tensors import open_tensors

    path = Path(path)
    with open_tensors(path) as f:
        if f.metadata.get("format") != fmt:
            raise SpectralMeshError(f"{path}: not a spectralmesh {what} file")
        arrays = {k: f.get(k) for k in f.keys()}
        config = f.json_meta("config")
    return arrays, config


def load_representation(path: str | Path) -> Representation:
    """Load a representation written by :meth:`Representation.save`."""
    return Representation.from_state(*read_state_file(path, _FORMAT, "representation"))
