"""The prepared directory: its file names, format, metadata reader and aligned-mesh reader.

Written by :func:`spectralmesh.prepare.prepare`, read by training, evaluation and inference; this
module is the one owner of the format, so neither side imports the other.

Layout::

  prepared.json          format/version, bands, splits, names, sizes, k, frame, provenance
  features.safetensors   "<band>/<split>" float32 (B,N,C) network-space features; "<band>/scale",
                         "<band>/offset" (N,C): physical = x * scale + offset;
                         "aligned/<split>" float64 (B,N,3): the meshes in the model frame
  alignment.safetensors  per-mesh poses (rotations, centroids, scales, relative sizes) in name order
  pipeline.json, template.safetensors, basis.safetensors, representations.safetensors
                         the FeaturePipeline (everything inference needs; see spectralmesh.features)
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .data.splits import SPLITS  # noqa: F401  (the one split list, read by train.data and prepare)
from .errors import SpectralMeshError
from .features import BASIS, PIPELINE, REPRESENTATIONS, TEMPLATE
from .io.files import read_json
from .io.schema import field, list_of, one_of, positive

FORMAT = "spectralmesh-prepared"
VERSION = 2
SUPPORTED_VERSIONS = (1, 2)
META = "prepared.json"
FEATURES = "features.safetensors"
ALIGNMENT = "alignment.safetensors"


#: the files a prepared directory is made of: this format's and the pipeline's (features.py)
FILES = (META, FEATURES, ALIGNMENT, TEMPLATE, PIPELINE, BASIS, REPRESENTATIONS)
#: what prepared.json says of the coordinates its features are in
UNITS = "model frame: aligned to the training mean, scaled into [-1,1]^3 (input units = cube units / frame.scale)"


def prepared_meta(*, key: str, provenance: dict, dataset: str, n_meshes: int, n_vertices: int, n_faces: int,
                  k: int | None, k_computed: int | None, seed: int, solver: str, basis_seconds: float,
                  bands: list[dict], splits: dict, names: list[str], frame: dict, warnings: list[str],
                  k_choice: dict | None = None) -> dict:
    """The content of prepared.json (read back by :func:`read_prepared_meta`), in its field order."""
    return {
        "format": FORMAT, "version": VERSION, "key": key, "provenance": provenance, "dataset": dataset,
        "n_meshes": n_meshes, "n_vertices": n_vertices, "n_faces": n_faces, "k": k, "k_computed": k_computed,
        "seed": seed, "solver": solver, "basis_seconds": basis_seconds, "bands": bands, "splits": splits,
        "names": names, "frame": frame, "warnings": warnings, **({"k_choice": k_choice} if k_choice is not None else {}),
        "units": UNITS,
    }


def read_prepared_meta(path: str | Path) -> dict:
    """prepared.json of a prepared directory, checked field by field (one-line errors)."""
    path = Path(path)
    if not path.is_dir():
        raise SpectralMeshError(f"{path}: prepared directory not found")
    mf = path / META
    if not mf.is_file():
        raise SpectralMeshError(f"{mf}: missing (not a prepared directory; run `spectralmesh prepare`)")
    meta = read_json(mf, "prepared.json")
    if not isinstance(meta, dict):
        raise SpectralMeshError(f"{mf}: must hold a JSON object")
    fmt = field(meta, "format", "str", mf)
    if fmt != FORMAT:
        raise SpectralMeshError(f"{mf}: format is {fmt!r}, expected {FORMAT!r}")
    field(meta, "version", "int", mf, check=one_of(*SUPPORTED_VERSIONS))
    field(meta, "n_vertices", "int", mf, check=positive)
    for i, b in enumerate(list_of(meta, "bands", "dict", mf, min_len=1)):
        field(b, "name", "str", mf, f"bands[{i}]")
        field(b, "channels", "int", mf, f"bands[{i}]", check=positive)
    splits = field(meta, "splits", "dict", mf, required=False, default={})
    for s, names in splits.items():
        list_of(splits, s, "str", mf, "splits")
    field(meta, "k", "int", mf, required=False, nullable=True)
    return meta


def load_aligned(folder: str | Path, split: str) -> np.ndarray:
    """Ground-truth model-frame meshes (B,N,3) of one split."""
    from .io.tensors import open_tensors

    folder = Path(folder)
    if split not in SPLITS:
        raise SpectralMeshError(f"unknown split {split!r} (choose from {', '.join(SPLITS)})")
    with open_tensors(folder / FEATURES) as f:
        key = f"aligned/{split}"
        if key not in f.keys():
            raise SpectralMeshError(f"{folder / FEATURES}: no meshes in split {split!r}")
        return f.get(key)


def load_prepared_split(folder: str | Path, split: str) -> np.ndarray:
    """:func:`load_aligned` as float64: the model-frame meshes (B,N,3) of one split, what the
    studio's picker and ``spectralmesh export``'s measurement read from a model's prepared copy."""
    return np.asarray(load_aligned(folder, split), dtype=np.float64)


def prepared_dir_of(model) -> Path | None:
    """The prepared directory a model was trained on (its ``config.json: training.prepared``, for a
    :class:`~spectralmesh.apps.model.MeshModel` ``model.net.config``), or None when none is recorded."""
    try:
        p = model.net.config["training"]["prepared"]
    except (AttributeError, KeyError, TypeError):
        return None
    return Path(p) if isinstance(p, str) and p else None


def split_names(folder: str | Path, split: str) -> list[str]:
    """Mesh names of one split, in the order of :func:`load_aligned`."""
    meta = read_prepared_meta(folder)
    return list(meta.get("splits", {}).get(split, []))


def describe_bands(meta: dict) -> str:
    """The bands of a prepared.json as words, e.g. ``high: euclidean_std (eigenvectors 128..N), low: ...``;
    a DR band says its normalisation (per channel or per vertex, paper 4.1.2). What every report
    prints about the representation, read from the file, never a fixed sentence."""
    words = []
    for b in meta.get("bands", []):
        rep = b.get("representation", "?")
        if str(rep).startswith("dr_norm"):
            rep += " (normalised DR, " + ("per vertex" if b.get("options", {}).get("per_vertex") or rep.endswith("vertex")
                                          else "per channel") + ")"
        lo, hi = b.get("k_start", 0), b.get("k_stop")
        words.append(f"{b.get('name')}: {rep} (eigenvectors {lo}..{'N' if hi is None else hi})")
    return "; ".join(words)
