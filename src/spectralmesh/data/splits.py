"""Seeded train/val/test splits (paper section 6: 85:5:10) and the one rule for mesh names.

A mesh's name is its file's stem; ``split.json`` lists names. :func:`mesh_name` is the single
rule both sides go through (``data check`` and ``prepare`` alike): a plain, visible file name
(:func:`spectralmesh.io.files.safe_name`: later commands write files named after meshes) with no
leading or trailing white space, compared in Unicode NFC form (a name typed into split.json
matches the file even where the file system stores it decomposed, as macOS does). Spaces and
any other Unicode inside a name are fine.
"""
from __future__ import annotations

import unicodedata
from pathlib import Path
from typing import Sequence

import numpy as np

from ..errors import SpectralMeshError

#: the splits of a data set, in their order (split.json, the prepared directory, every report)
SPLITS = ("train", "val", "test")
DEFAULT_RATIOS = (0.85, 0.05, 0.10)
#: meshes the train split needs: one mesh has no deformation statistics (mean, spread) to model
MIN_TRAIN = 2
#: meshes a generated split needs: MIN_TRAIN to train and one to test
MIN_MESHES = MIN_TRAIN + 1


def mesh_name(name, what: str) -> str:
    """``name`` in NFC form if it is a valid mesh name, else a :class:`SpectralMeshError`
    ``"<what> <name>: <problem>"`` (``what`` names the file, e.g. ``"split.json: train[3]"``)."""
    from ..io.files import safe_name

    safe_name(name, what)
    if name != name.strip():
        raise SpectralMeshError(f"{what} {name!r}: begins or ends with white space")
    return unicodedata.normalize("NFC", name)


def make_split(names: Sequence[str], seed: int = 0, ratios: tuple[float, float, float] = DEFAULT_RATIOS,
               where: str | Path | None = None) -> dict[str, list[str]]:
    """Shuffle names with a seeded generator and cut train / val / test.

    train = floor(0.85 n), test = round(0.10 n), val = the rest (150 meshes: 127 / 8 / 15); train
    keeps at least :data:`MIN_TRAIN` meshes and test at least one, val gets one where that leaves
    them so (3 meshes: 2 / 0 / 1). Each split keeps the input order of its names, so the result
    depends only on (names, seed). ``where`` (the data set's folder, or the option) prefixes the
    error of a set too small to split.
    """
    n = len(names)
    if n < MIN_MESHES:
        prefix = "" if where is None else f"{where}: "
        raise SpectralMeshError(f"{prefix}need at least {MIN_MESHES} meshes for a train/val/test split "
                                f"({MIN_TRAIN} to train, 1 to test), got {n}")
    if abs(sum(ratios) - 1) > 1e-9:
        raise SpectralMeshError(f"split ratios must sum to 1, got {ratios}")
    n_train = max(MIN_TRAIN, int(np.floor(ratios[0] * n)))
    n_test = max(1, int(round(ratios[2] * n)))
    n_val = n - n_train - n_test
    if n_val < 1 and n_train > MIN_TRAIN:
        n_train -= 1 - n_val
        n_val = 1
    perm = np.random.default_rng(seed).permutation(n)
    parts = dict(zip(SPLITS, (perm[:n_train], perm[n_train:n_train + n_val], perm[n_train + n_val:])))
    return {k: [names[i] for i in sorted(v)] for k, v in parts.items()}


def save_split(path: str | Path, split: dict[str, list[str]], seed: int) -> None:
    from ..io.files import write_json

    write_json(path, {"seed": seed, **split})


def validate_split(split: dict[str, list[str]], names: Sequence[str], path: str | Path) -> dict[str, list[str]]:
    """Splits must be disjoint, cover every mesh of the set, name only meshes of the set (by
    :func:`mesh_name`), and train must hold at least :data:`MIN_TRAIN` meshes; each problem is one
    line naming ``path``. Returns the split with the set's own spelling of each name."""
    known = {unicodedata.normalize("NFC", n): n for n in names}
    seen: dict[str, str] = {}
    out: dict[str, list[str]] = {}
    for s in SPLITS:
        out[s] = []
        for i, raw in enumerate(split[s]):
            n = mesh_name(raw, f"{path}: {s}[{i}]")
            if n not in known:
                hint = [k for k in known if k.casefold() == n.strip().casefold()]
                raise SpectralMeshError(f"{path}: {s!r} names {raw!r}, which is not a mesh of the data set"
                                        + (f" (did you mean {known[hint[0]]!r}?)" if hint else ""))
            if n in seen:
                if seen[n] == s:
                    raise SpectralMeshError(f"{path}: {raw!r} is listed twice in {s!r}")
                raise SpectralMeshError(f"{path}: {raw!r} is in both {seen[n]!r} and {s!r} (splits must be disjoint)")
            seen[n] = s
            out[s].append(known[n])
    missing = [known[n] for n in known if n not in seen]
    if missing:
        raise SpectralMeshError(f"{path}: {len(missing)} mesh(es) in no split (first: {missing[0]!r}); "
                                "every mesh must be in train, val or test")
    if not out["train"]:
        raise SpectralMeshError(f"{path}: the train split is empty")
    if len(out["train"]) < MIN_TRAIN:
        raise SpectralMeshError(f"{path}: the train split has {len(out['train'])} mesh; training needs at least "
                                f"{MIN_TRAIN} (one mesh has no deformation statistics to model)")
    return out


def load_split(path: str | Path, names: Sequence[str] | None = None) -> dict[str, list[str]]:
    """Read split.json (``{"train": [...], "val": [...], "test": [...]}``); with ``names``, validate it."""
    from ..io.files import read_json
    from ..io.schema import list_of

    d = read_json(path, "split file")
    split = {k: list(list_of(d, k, "str", path)) for k in SPLITS}
    if names is not None:
        split = validate_split(split, names, path)
    return split


def dataset_split(names: Sequence[str], dataset: str | Path, seed: int = 0) -> tuple[dict[str, list[str]], Path | None]:
    """The split ``prepare`` uses for the meshes ``names`` of ``dataset`` (a folder or one file):
    its ``split.json`` validated, else :func:`make_split` with ``seed``; and the split file (or None)."""
    dataset = Path(dataset)
    split_file = dataset / "split.json" if dataset.is_dir() else None
    if split_file is not None and split_file.is_file():
        return load_split(split_file, names), split_file
    return make_split(names, seed=seed, where=dataset), None
