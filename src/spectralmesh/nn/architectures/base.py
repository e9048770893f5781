"""Band encoder/decoder architectures as plug-ins: the interface and its registry.

A :class:`~spectralmesh.nn.model.SpectralMeshVAE` is one encoder ``E_i`` and one decoder ``D_i``
per band sharing the code ``Z`` (Deep Spectral Meshes 3.2, 4.2). *Which* graph network they are
is an architecture: ``ModelConfig.architecture`` names it and ``ModelConfig.arch_options``
holds its options. Registered here: ``vcconv`` (the paper's, Zhou et al. [32], 4.3),
``spiralnet`` (SpiralNet++, Gong et al. 2019), ``neural3dmm`` (Bouritsas et al. 2019) and
``feastnet`` (Verma et al. 2018) — the comparisons of the paper's Table 2 (section 7.1.1).

Adding one is one module with a subclass of :class:`Architecture` decorated
``@register_architecture("name")``, imported by :mod:`spectralmesh.nn.architectures`.

The interface (``arch = get_architecture(name)``; every method is pure, no global state)::

    arch.options(given: dict | None) -> dict
        the full options: defaults filled in, unknown keys refused, JSON types (config.json)
    arch.build_artifacts(faces, n_vertices, config, cache_dir=None, vertices=None, use_cache=True)
            -> artifacts
        the template tables the layers need (vcconv: the Hierarchy; spiral nets: hierarchy +
        spiral index tables + down/up-sampling; feastnet: hierarchy + edge lists + sampling).
        Deterministic; cached on disk by a content key (faces, sizes, options; vertex positions
        where used) under ``cache_dir`` (default :func:`spectralmesh.cache.cache_root`).
        ``vertices`` (N, 3) template positions: required where ``needs_vertices`` is True.
    arch.save_artifacts(artifacts, folder) / arch.load_artifacts(folder) -> artifacts
        safetensors + JSON metadata, no pickle. vcconv writes ``hierarchy.safetensors`` only (the
        file of every existing model directory); the others add ``architecture.safetensors``.
    arch.encoder(artifacts, in_channels, latent_channels, hidden, options) -> nn.Module
        x (N, B, in_channels) vertex-major -> (mu, logvar), each (n_latent, B, latent_channels)
    arch.decoder(artifacts, code_channels, out_channels, hidden, options, vertex_bias) -> nn.Module
        z (n_latent, B, code_channels) -> (N, B, out_channels); ``vertex_bias``: a per-vertex
        output bias ``module.vertex_bias`` (N, out_channels) (else ``None``) and a last layer
        that starts at zero by its own init option, so training starts from the mean
    arch.summary(artifacts) -> dict
        JSON-able sizes and key for logs and config.json
    arch.check_artifacts(artifacts, config)
        raises SpectralMeshError when the artefacts do not fit the config

``artifacts`` is any object with ``sizes`` (vertex counts from the mesh to the ``n_latent``
latent vertices) and ``key`` (a content hash). Encoder and decoder modules have ``flops()``
(analytic forward FLOPs per mesh); :func:`parameter_count` counts parameters. ``hidden`` are the
channels between the five levels, ``[32, 64, 128, 128]`` for every architecture by default
(the encoder runs ``[|f|, *hidden, 2 c]``, the decoder ``[C_Z, *reversed(hidden), |f|]``).
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from torch import nn

from ...errors import SpectralMeshError
from ...registry import Registry

__all__ = ["Architecture", "ARCHITECTURES", "register_architecture", "get_architecture", "available_architectures",
           "parameter_count"]

ARCHITECTURES: Registry = Registry("architecture")
register_architecture = ARCHITECTURES.register  # class decorator: ``@register_architecture("name")``


def available_architectures() -> list[str]:
    return ARCHITECTURES.names()


def get_architecture(name: str) -> "Architecture":
    """The architecture registered as ``name`` (e.g. ``get_architecture("spiralnet")``)."""
    return ARCHITECTURES.get(name)()


def parameter_count(module: nn.Module) -> int:
    """Number of trainable scalars of a module."""
    return int(sum(p.numel() for p in module.parameters() if p.requires_grad))


def _jsonable(v: Any) -> Any:
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.generic):
        return v.item()
    return v


class Architecture(ABC):
    """One kind of band encoder/decoder (see the module docstring for the contract)."""

    name: ClassVar[str] = ""
    #: option defaults; :meth:`options` fills these in and refuses other keys
    defaults: ClassVar[dict[str, Any]] = {}
    #: build_artifacts needs the template vertex positions
    needs_vertices: ClassVar[bool] = False

    def options(self, given: dict | None = None) -> dict:
        given = dict(given or {})
        unknown = sorted(set(given) - set(self.defaults))
        if unknown:
            raise SpectralMeshError(f"architecture {self.name!r}: unknown options {unknown} "
                                    f"(known: {sorted(self.defaults)})")
        out = {k: _jsonable(given.get(k, v)) for k, v in self.defaults.items()}
        self.validate_options(out)
        return out

    def validate_options(self, options: dict) -> None:
        """Raise SpectralMeshError on bad option values (override)."""

    @abstractmethod
    def build_artifacts(self, faces: np.ndarray, n_vertices: int, config, cache_dir: str | Path | None = None,
                        vertices: np.ndarray | None = None, use_cache: bool = True):
        ...

    @abstractmethod
    def save_artifacts(self, artifacts, folder: str | Path) -> None:
        ...

    @abstractmethod
    def load_artifacts(self, folder: str | Path):
        ...

    @abstractmethod
    def encoder(self, artifacts, in_channels: int, latent_channels: int, hidden: list[int],
                options: dict) -> nn.Module:
        ...

    @abstractmethod
    def decoder(self, artifacts, code_channels: int, out_channels: int, hidden: list[int], options: dict,
                vertex_bias: bool) -> nn.Module:
        ...

    @abstractmethod
    def summary(self, artifacts) -> dict:
        ...

    def check_artifacts(self, artifacts, config) -> None:
        """Sizes must run from ``config.n_vertices`` to ``config.n_latent`` over ``len(hidden) + 1`` levels."""
        sizes = list(getattr(artifacts, "sizes", []))
        if (not sizes or sizes[0] != config.n_vertices or sizes[-1] != config.n_latent
                or len(sizes) != config.n_levels + 1):
            raise SpectralMeshError(
                f"model: hierarchy sizes {sizes} do not match n_vertices={config.n_vertices}, "
                f"n_latent={config.n_latent}, {config.n_levels} levels")

    def _need_vertices(self, vertices, n_vertices: int) -> np.ndarray:
        if vertices is None:
            raise SpectralMeshError(f"architecture {self.name!r} needs the template vertex positions "
                                    "(build_artifacts(..., vertices=(N, 3) array))")
        v = np.asarray(vertices, dtype=np.float64)
        if v.shape != (n_vertices, 3) or not np.isfinite(v).all():
            raise SpectralMeshError(f"architecture {self.name!r}: vertices must be finite ({n_vertices}, 3), "
                                    f"got {v.shape}")
        return v
