"""Data sets with known factors: which generators' folders give band swaps and syntheses a truth.

A generator that records every factor of its meshes (``data ict-multi``, ``data anny``) plugs in
one :class:`FactorSet` subclass, registered under the ``format`` its ``manifest.json`` names
(:data:`FACTOR_SETS`, declared here by module so a lookup imports it). Evaluation code asks
:func:`factor_set` for a folder and gets ``None`` for a folder of plain meshes; it never names a
generator. A subclass implements ``__init__(folder)`` (read and check the manifest and the
factors) and :meth:`FactorSet.truth`.
"""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from ..errors import SpectralMeshError
from ..registry import Registry

FACTOR_SETS: Registry = Registry("factor set format")
FACTOR_SETS.declare("spectralmesh-ict-multi-dataset", "spectralmesh.data.ict_multi")
FACTOR_SETS.declare("spectralmesh-anny-dataset", "spectralmesh.data.articulated")


class FactorSet:
    """The factors of one generated folder. ``groups``: the factor groups a swap can take from a
    donor, ``detail`` among them (the one a high-band swap should move)."""

    groups: tuple[str, ...] = ()
    #: the truth of a high-band swap, in words (reports print it)
    swap_words: str = "A with B's detail"

    def __init__(self, folder: str | Path):
        self.folder = Path(folder)
        self.manifest: dict = {}

    def index(self, names: Sequence[str]) -> np.ndarray:
        """Row of each mesh name (file stem) in the factors; an unknown name is one line."""
        rows = {Path(m).stem: i for i, m in enumerate(self.manifest.get("meshes", []))}
        missing = [n for n in names if n not in rows]
        if missing:
            raise SpectralMeshError(f"{self.folder}/manifest.json: no factors for mesh {missing[0]!r}")
        return np.array([rows[n] for n in names], dtype=np.int64)

    def truth(self, a: np.ndarray, b: np.ndarray | None = None, group: str | None = None) -> np.ndarray:
        """(n, N, 3) meshes a (rows) in the folder's units; with ``b`` and ``group``, each with that
        factor group taken from the donor b (the truth of "A with B's <group>")."""
        raise NotImplementedError


def factor_set(folder: str | Path) -> FactorSet | None:
    """The folder's factor set, or None if its manifest names no registered format (or it has none)."""
    from ..io.files import read_json

    man = Path(folder) / "manifest.json"
    if not man.is_file():
        return None
    doc = read_json(man, "manifest")
    fmt = doc.get("format") if isinstance(doc, dict) else None
    if not isinstance(fmt, str) or fmt not in FACTOR_SETS:
        return None
    return FACTOR_SETS.get(fmt)(folder)


def has_factors(folder: str | Path) -> bool:
    """Whether ``folder`` is a generated set whose factors give band swaps a ground truth."""
    from ..io.files import read_json

    man = Path(folder) / "manifest.json"
    if not man.is_file():
        return False
    doc = read_json(man, "manifest")
    return isinstance(doc, dict) and doc.get("format") in FACTOR_SETS
