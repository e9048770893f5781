"""The ICT-FaceKit morphable face model as a source of registered meshes.

ICT-FaceKit (USC Institute for Creative Technologies, MIT licence) ships a generic neutral mesh
and 100 identity shape modes as absolute meshes; a face is
    P = neutral + sum_i w_i (identity_i - neutral),  w_i ~ N(0, 1).
Both the compact files (``v``/``f`` only) and the original ones (quads, ``vt``, materials) are
read. Regions select a vertex range (faces with all corners inside are kept, reindexed).
"""
from __future__ import annotations

import functools
import os
from pathlib import Path

import numpy as np

from ..errors import SpectralMeshError
from ..geometry.topology import submesh
from ..io import read_mesh
from ..io.obj import read_obj_vertices

ENV_VAR = "SPECTRALMESH_ICT"
#: ICT's face vertices: the first 9,409 of the generic mesh (the skin of the face)
FACE_VERTICES = 9409
#: vertex ranges [start, stop) of the named regions of the ICT generic mesh
REGIONS: dict[str, tuple[int, int] | None] = {
    "face": (0, FACE_VERTICES),
    "head": (0, 11248),
    "narrow": (0, 6706),
    "full": None,
}
N_IDENTITIES = 100
LICENCE_NOTICE = (
    "Meshes derived from ICT-FaceKit, Copyright (c) 2020 USC Institute for Creative Technologies, "
    "MIT licence (https://github.com/ICT-VGL/ICT-FaceKit)."
)


def default_source() -> Path:
    """$SPECTRALMESH_ICT, else ``../shared/ict-facekit`` beside the checkout or the cwd."""
    env = os.environ.get(ENV_VAR)
    if env:
        return Path(env)
    here = Path(__file__).resolve()
    candidates = [Path.cwd() / ".." / "shared" / "ict-facekit", Path.cwd() / "shared" / "ict-facekit"]
    candidates += [p / ".." / "shared" / "ict-facekit" for p in here.parents]
    for c in candidates:
        if (c / "FaceXModel").is_dir() or (c / "generic_neutral_mesh.obj").is_file():
            return c.resolve()
    return candidates[0].resolve()


def _model_dir(src: str | Path | None) -> Path:
    src = Path(src) if src is not None else default_source()
    for d in (src / "FaceXModel", src):
        if (d / "generic_neutral_mesh.obj").is_file():
            return d
    raise SpectralMeshError(
        f"{src}: no ICT-FaceKit model found (expected FaceXModel/generic_neutral_mesh.obj); "
        f"pass --src or set {ENV_VAR}"
    )


def region_range(region: str, n_total: int) -> np.ndarray:
    if region not in REGIONS:
        raise SpectralMeshError(f"unknown ICT region '{region}' (choose from {', '.join(REGIONS)})")
    r = REGIONS[region]
    return np.arange(n_total) if r is None else np.arange(*r)


def load_template(src: str | Path | None = None, region: str = "head") -> tuple[np.ndarray, np.ndarray]:
    """Neutral vertices (N,3) and triangles (F,3) of an ICT region."""
    mesh = read_mesh(_model_dir(src) / "generic_neutral_mesh.obj")
    ids = region_range(region, len(mesh.vertices))
    faces, _ = submesh(mesh.faces, ids)
    return mesh.vertices[ids], faces


@functools.lru_cache(maxsize=4)
def _load_modes_cached(model_dir: str, region: str, n_modes: int):
    d = Path(model_dir)
    neutral_full = read_mesh(d / "generic_neutral_mesh.obj")
    ids = region_range(region, len(neutral_full.vertices))
    faces, _ = submesh(neutral_full.faces, ids)
    deltas = np.empty((n_modes, len(ids), 3))
    for i in range(n_modes):
        p = d / f"identity{i:03d}.obj"
        if not p.is_file():
            raise SpectralMeshError(f"{p}: identity mode missing (need {n_modes} modes)")
        v = read_obj_vertices(p)
        if v.shape != neutral_full.vertices.shape:
            raise SpectralMeshError(f"{p}: {len(v)} vertices, neutral has {len(neutral_full.vertices)}")
        deltas[i] = v[ids] - neutral_full.vertices[ids]
    out = (neutral_full.vertices[ids], deltas, faces)
    for a in out:
        a.flags.writeable = False
    return out


def load_modes(src: str | Path | None = None, region: str = "head", n_modes: int = N_IDENTITIES,
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(neutral (N,3), identity deltas (n_modes,N,3), faces) for a region."""
    if not 0 <= n_modes <= N_IDENTITIES:
        raise SpectralMeshError(f"n_modes must be in 0..{N_IDENTITIES}, got {n_modes}")
    return _load_modes_cached(str(_model_dir(src)), region, n_modes)


def sample_weights(n: int, n_modes: int, seed: int) -> np.ndarray:
    """Identity weights w ~ N(0,1), (n, n_modes), from a seeded PCG64 generator."""
    return np.random.default_rng(seed).standard_normal((n, n_modes))


def sample_faces(n: int, seed: int = 0, region: str = "head", n_modes: int = N_IDENTITIES,
                 src: str | Path | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """n random ICT faces: (vertices (n,N,3), faces (F,3), weights (n,n_modes))."""
    neutral, deltas, faces = load_modes(src, region, n_modes)
    w = sample_weights(n, n_modes, seed)
    verts = neutral[None] + np.einsum("bm,mnc->bnc", w, deltas)
    return verts, faces, w
