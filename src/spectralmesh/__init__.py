"""spectralmesh: multi-frequency parametric models of registered 3D meshes.

Implements *Deep Spectral Meshes* (Kosk et al., Electronics 2024): spectral band split of
deformations (eq. 1-5), per-band representations (standardised Euclidean, normalised DR),
band VAEs sharing one latent code with a Conditioning Factor, final assembly (eq. 9).

The public API is importable from the package root (loaded on first use, so ``import
spectralmesh`` stays light)::

    from spectralmesh import MeshSet, MeshModel, reconstruct
    from spectralmesh.prepare import prepare          # (prepare and train are also the
    from spectralmesh.train import train              #  names of their modules)
"""
from __future__ import annotations

import importlib

__version__ = "0.3.0"

#: public name -> module that defines it
_EXPORTS = {
    "MeshSet": "spectralmesh.data.meshset",
    "build_ict_dataset": "spectralmesh.data.ict_dataset",
    "read_mesh": "spectralmesh.io.mesh_io",
    "write_mesh": "spectralmesh.io.mesh_io",
    "Frame": "spectralmesh.geometry.alignment",
    "fit_frame": "spectralmesh.geometry.alignment",
    "compute_basis": "spectralmesh.spectral.basis",
    "BandSplitter": "spectralmesh.spectral.bands",
    "BandSpec": "spectralmesh.features",
    "FeaturePipeline": "spectralmesh.features",
    "get_representation": "spectralmesh.representations.base",
    "load_aligned": "spectralmesh.prepared",
    "get_preset": "spectralmesh.train.presets",
    "MeshModel": "spectralmesh.apps.model",
    "reconstruct": "spectralmesh.apps.reconstruct",
    "interpolation_grid": "spectralmesh.apps.interpolate",
    "edit": "spectralmesh.apps.edit",
    "sample": "spectralmesh.apps.sample",
    "build_rig": "spectralmesh.apps.export.rig",
    "export_model": "spectralmesh.workflows.export",
    "l1_error": "spectralmesh.metrics.l1",
    "dame": "spectralmesh.metrics.dame",
    "score_reconstructions": "spectralmesh.metrics.scoring",
    "SpectralMeshError": "spectralmesh.errors",
}
__all__ = sorted(_EXPORTS) + ["__version__"]


def __getattr__(name: str):
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'spectralmesh' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
