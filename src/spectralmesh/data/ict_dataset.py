"""Write a sampled ICT-FaceKit dataset: PLY meshes, manifest (seed, weights, source, licence), split."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import SpectralMeshError
from ..io import write_mesh
from ..provenance import package_version
from .dataset_writer import begin_dataset, finish_dataset
from .ict import LICENCE_NOTICE, N_IDENTITIES, default_source, sample_faces
from .splits import make_split


def build_ict_dataset(out: str | Path, n: int = 150, seed: int = 0, region: str = "head",
                      n_modes: int = N_IDENTITIES, src: str | Path | None = None,
                      progress: bool = True, overwrite: bool = False) -> Path:
    """Sample ``n`` faces (neutral + sum_i w_i (identity_i - neutral), w ~ N(0,1)) and write them.

    Output is byte-identical for the same arguments (binary PLY, JSON without timestamps). The
    folder must be empty unless ``overwrite`` (see :mod:`spectralmesh.data.dataset_writer`).
    """
    from tqdm.auto import tqdm

    if n < 1:
        raise SpectralMeshError(f"--n {n}: need at least one mesh")
    names = [f"ict_{region}_{i:04d}" for i in range(n)]
    split = make_split(names, seed=seed, where=f"--n {n}")  # refuses a set too small before anything is written
    od = begin_dataset(out, overwrite=overwrite)
    out = od.path
    src = Path(src) if src is not None else default_source()
    verts, faces, weights = sample_faces(n, seed=seed, region=region, n_modes=n_modes, src=src)
    for name, v in tqdm(list(zip(names, verts)), desc="writing meshes", unit="mesh", disable=not progress):
        write_mesh(out / f"{name}.ply", v, faces, comments=[LICENCE_NOTICE])
    manifest = {
        "format": "spectralmesh-ict-dataset",
        "version": 1,
        "generator": f"spectralmesh {package_version()}",
        "source": "ICT-FaceKit FaceXModel (generic_neutral_mesh + identity000..)",
        "source_path": str(src),
        "region": region,
        "n": n,
        "seed": seed,
        "n_modes": n_modes,
        "rule": "P = neutral + sum_i w_i (identity_i - neutral), w_i ~ N(0,1) (numpy PCG64, default_rng(seed).standard_normal((n, n_modes)))",
        "units": "cm (as ICT ships them)",
        "licence": LICENCE_NOTICE,
        "meshes": [f"{nm}.ply" for nm in names],
        "weights": np.round(weights, 12).tolist(),
    }
    return finish_dataset(od, manifest, split, seed)
