"""The studio's mesh library: what the picker offers.

The files given on the command line (their own units and pose), codes files, the training and
test meshes of the model's prepared directory (up to :data:`MAX_LISTED` of each split), samples
drawn from the model and, with a pose map, the pose synthesis. Each is a :class:`MeshEntry`;
labels are kept unique (the picker shows labels).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import SpectralMeshError

#: meshes of each prepared split offered in the picker
MAX_LISTED = 50
#: the prepared splits the picker lists
LISTED_SPLITS = ("train", "test")


@dataclass
class MeshEntry:
    """One mesh of the picker. ``geometry`` is the mesh itself in the model frame (None for codes
    and samples); ``pose`` is set for mesh files, given in their own units and pose: edits of
    them are exported there (:meth:`MeshModel.unalign`); the others are exported in the
    training data's units, as ``spectralmesh decode`` writes codes without a pose."""

    id: str
    label: str
    kind: str  # "input", "codes", "train", "test", "sample", "pose"
    geometry: np.ndarray | None = None  # model frame (N,3): the mesh itself (None: decoded)
    pose: Any = None
    codes: dict[str, np.ndarray] | None = None  # {band: (d,)}
    start: np.ndarray | None = None  # decoded codes, model frame (N,3)


def add_entry(library: dict[str, MeshEntry], entry: MeshEntry) -> None:
    """Add ``entry`` to ``library`` (id -> entry), its label made unique with `` (2)``, `` (3)``, ..."""
    labels = {e.label for e in library.values()}
    base, i = entry.label, 1
    while entry.label in labels:
        i += 1
        entry.label = f"{base} ({i})"
    library[entry.id] = entry


def prepared_meshes(prep: Path, n_vertices: int, notes: list[str]) -> dict[str, np.ndarray] | None:
    """{split: model-frame meshes (B, N, 3)} of the listed splits of ``prep`` that are readable
    and fit the model (``n_vertices``), None when none is readable; what is missing or does not
    fit is said in ``notes``."""
    from ..prepared import load_prepared_split

    splits = {}
    for split in LISTED_SPLITS:
        try:
            splits[split] = load_prepared_split(prep, split)
        except (SpectralMeshError, OSError, KeyError, ValueError) as e:
            msg = str(e).splitlines()[0] if str(e) else type(e).__name__
            notes.append(f"{split} meshes not available ({msg})")
    fit = {}
    for split, M in splits.items():
        if M.ndim != 3 or M.shape[1:] != (n_vertices, 3):
            notes.append(f"{split} meshes of {prep} do not match the model; not listed")
            continue
        fit[split] = M
    return fit if splits else None
