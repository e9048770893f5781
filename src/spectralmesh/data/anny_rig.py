"""The ``anny`` body model (optional extra ``spectralmesh[anny]``) as a numpy rig for ``data anny``.

anny (NAVER, Apache-2.0 code, CC0 MakeHuman assets) builds a rigged mesh from six phenotype
values and poses it by linear blend skinning (LBS). This module wraps it with what the generator
needs, all in float64 on the CPU:

* :meth:`Rig.rest` -- the rest mesh and bone frames of given phenotypes (anny's blend shapes);
* :meth:`Rig.skin` -- those rest meshes, optionally displaced, posed by per-bone rotations in the
  bones' own rest frames (anny's ``local-bone`` parameterisation, :mod:`spectralmesh.data.poses`).

Caches: anny's first build of a model writes about 1.4 GB of processed assets (about two minutes);
they go to ``<spectralmesh cache>/anny`` (:func:`spectralmesh.cache.cache_root`) unless
``$ANNY_CACHE_DIR`` names another folder. Skinning uses anny's pure-PyTorch LBS, so NVIDIA Warp
(anny's default skinning back end, which prints a CUDA warning on a machine without a GPU) is
never imported.
"""
from __future__ import annotations

import functools
import os
from pathlib import Path

import numpy as np

from ..errors import SpectralMeshError
from .poses import PartSpec, bone_rotations, part_spec

EXTRA_HINT = "pip install 'spectralmesh[anny]'"
#: meshes posed per call into anny (bounds the working memory: ~0.4 GB for the 13.7k-vertex body)
CHUNK = 64


def anny_cache_dir() -> Path:
    """``$ANNY_CACHE_DIR`` if set, else the ``anny`` folder of the spectralmesh cache."""
    env = os.environ.get("ANNY_CACHE_DIR")
    if env:
        return Path(env)
    from ..cache import cache_root

    return cache_root() / "anny"


def import_anny():
    """The ``anny`` module, with its cache folder set; one line naming the extra if it is missing."""
    try:
        import anny
        import anny.paths
    except ImportError as e:
        raise SpectralMeshError(f"the anny data sets need the optional package anny ({e.name or e} is not "
                                f"installed): {EXTRA_HINT}") from None
    anny.paths.set_anny_cache_path(anny_cache_dir())
    return anny


def anny_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("anny")
    except PackageNotFoundError:
        return "unknown"


class Rig:
    """One part's anny model (see the module docstring); every array float64 numpy."""

    def __init__(self, spec: PartSpec):
        import torch

        anny = import_anny()
        kw = {} if spec.rig is None else {"rig": spec.rig, "topology": spec.topology}
        try:
            self.model = anny.Anny(skinning_method="lbs", **kw).to(torch.float64)
        except OSError as e:
            raise SpectralMeshError(f"{anny_cache_dir()}: anny could not build its model there ({e}); "
                                    "set ANNY_CACHE_DIR or SPECTRALMESH_CACHE to a writable folder") from None
        self.spec = spec
        self.bones = list(self.model.bone_labels)
        missing = [b for b in spec.posed_bones if b not in self.bones]
        if missing:
            raise SpectralMeshError(f"anny {anny_version()}: rig of part {spec.name} has no bone {missing[0]!r}")
        self.posed_index = np.array([self.bones.index(b) for b in spec.posed_bones], dtype=np.int64)
        self.parents = np.asarray(self.model.bone_parents, dtype=np.int64)
        self.faces = self.model.get_triangular_faces().cpu().numpy().astype(np.int64)
        N = self.model.template_vertices.shape[0]
        idx = self.model.vertex_bone_indices.cpu().numpy().astype(np.int64)
        w = self.model.vertex_bone_weights.cpu().numpy().astype(np.float64)
        self.weights = np.zeros((N, len(self.bones)))  # dense skinning weights (N, B)
        np.add.at(self.weights, (np.repeat(np.arange(N), idx.shape[1]), idx.ravel()), w.ravel())
        self._rest_motion: tuple[bytes, np.ndarray, np.ndarray] | None = None  # see bone_motion

    @property
    def n_vertices(self) -> int:
        return self.weights.shape[0]

    def _phenotype_kwargs(self, phenotypes: np.ndarray) -> dict:
        import torch

        P = np.asarray(phenotypes, dtype=np.float64).reshape(-1, len(self.spec.phenotypes))
        return {name: torch.from_numpy(np.ascontiguousarray(P[:, j])) for j, name in enumerate(self.spec.phenotype_names)}

    def rest(self, phenotypes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(rest vertices (n, N, 3), rest bone frames (n, B, 4, 4)) of ``phenotypes`` (n, P)."""
        import torch

        with torch.no_grad():
            coeffs = self.model.get_phenotype_blendshape_coefficients(**self._phenotype_kwargs(phenotypes))
            out = self.model.get_rest_model(coeffs)
        return out["rest_vertices"].numpy().copy(), out["rest_bone_poses"].numpy().copy()

    def local_transforms(self, angles_deg: np.ndarray) -> np.ndarray:
        """(n, B, 4, 4) per-bone local transforms: identity but the posed bones' rotations (A1)."""
        R = bone_rotations(self.spec, angles_deg)
        T = np.broadcast_to(np.eye(4), (len(R), len(self.bones), 4, 4)).copy()
        T[:, self.posed_index, :3, :3] = R
        return T

    def skin(self, rest_vertices: np.ndarray, rest_poses: np.ndarray, angles_deg: np.ndarray) -> np.ndarray:
        """LBS of rest meshes (n, N, 3) with their bone frames (n, B, 4, 4) at ``angles_deg`` (n, D)."""
        import torch

        T = torch.from_numpy(self.local_transforms(angles_deg))
        with torch.no_grad():
            bt, _ = self.model.get_bone_transforms(T, torch.from_numpy(np.ascontiguousarray(rest_poses)),
                                                   pose_parameterization="local-bone")
            V = self.model.get_skinned_vertices(bone_transforms=bt,
                                                rest_vertices=torch.from_numpy(np.ascontiguousarray(rest_vertices)))
        return V.numpy().copy()

    def bone_transforms(self, rest_poses: np.ndarray, angles_deg: np.ndarray) -> np.ndarray:
        """(n, B, 4, 4) what LBS applies per bone: x = sum_j w_j T_j [rest x; 1] (:meth:`skin`)."""
        import torch

        T = torch.from_numpy(self.local_transforms(angles_deg))
        with torch.no_grad():
            bt, _ = self.model.get_bone_transforms(T, torch.from_numpy(np.ascontiguousarray(rest_poses)),
                                                   pose_parameterization="local-bone")
        return bt.numpy().copy()

    def bone_motion(self, phenotypes: np.ndarray, angles_deg: np.ndarray) -> np.ndarray:
        """(n, 12 B) the posed bones' LBS transforms (:meth:`bone_transforms`, rows 0-2) minus
        those of the rest pose of the same phenotype: the world motion of each bone, in which the
        skinned vertices of one rest mesh are linear."""
        P = np.asarray(phenotypes, dtype=np.float64)
        A = np.asarray(angles_deg, dtype=np.float64)
        key = P.tobytes()
        cached = self._rest_motion
        if cached is None or cached[0] != key:  # the studio asks again and again for one phenotype
            rest_poses = self.rest(P)[1]
            at_rest = self.bone_transforms(rest_poses, np.zeros_like(A))[:, self.posed_index, :3, :4]
            cached = self._rest_motion = (key, rest_poses, at_rest)
        bt = self.bone_transforms(cached[1], A)[:, self.posed_index, :3, :4]
        return (bt - cached[2]).reshape(len(A), -1)

    def vertex_transforms(self, rest_poses: np.ndarray, angles_deg: np.ndarray) -> np.ndarray:
        """(n, N, 4, 4) each vertex's blended LBS transform sum_j w_vj T_j."""
        return np.einsum("vb,nbij->nvij", self.weights, self.bone_transforms(rest_poses, angles_deg))

    def posed_heads(self, rest_poses: np.ndarray, angles_deg: np.ndarray) -> np.ndarray:
        """(n, B, 3) bone heads in the frame :meth:`skin` writes (the root at the origin, fixed):
        anny's rest model lives in the whole body's frame, its skinning maps the root to identity."""
        bt = self.bone_transforms(rest_poses, angles_deg)
        heads = rest_poses[:, :, :3, 3]
        return np.einsum("nbij,nbj->nbi", bt[:, :, :3, :3], heads) + bt[:, :, :3, 3]


@functools.lru_cache(maxsize=3)
def rig(part: str) -> Rig:
    """The rig of a part, built once per process (anny's own caches make later processes fast)."""
    return Rig(part_spec(part))
