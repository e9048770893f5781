"""Registered mesh sets: many meshes sharing one vertex count and one face table.

:class:`MeshSet` holds faces (F,3), vertices (B,N,3) and names. Loading validates the set and
names the first offending file (exit code 2 at the command line):

* a different vertex count, a different face table (the first differing face), NaN/Inf
  coordinates, empty or truncated files, two files of one name (``x.obj`` beside ``x.ply``), a
  file stem that is not a valid mesh name (:func:`spectralmesh.data.splits.mesh_name`, the rule
  ``split.json`` is read by);
* a collapsed mesh (all vertices within :data:`COLLAPSE_RTOL` of the set's median size);
* a mesh in other units: per-mesh RMS radius r_b about the centroid, factor f_b = r_b / median(r);
  an outlier has max(f, 1/f) >= :data:`SCALE_FACTOR` and a robust z-score
  |log f_b| / (1.4826 MAD(log r)) >= :data:`SCALE_Z` (MAD floored at log 1.01, a 1 % spread).

Warnings (legal, but they harm the Laplacian, the DR or the alignment): zero-area faces (in any
mesh), unreferenced vertices, duplicate faces, non-manifold edges, inconsistently oriented
edges, and meshes that are mirror images of the others (their best orthogonal map onto the
first mesh has determinant -1 and fits much better than the best rotation).
"""
from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from ..errors import MeshSetError, SpectralMeshError
from ..geometry.topology import face_areas, submesh
from ..io import MESH_SUFFIXES, read_polygons, triangulate_faces

#: a face is reported as zero-area when its area is below this fraction of the median face area
ZERO_AREA_RTOL = 1e-12
#: a mesh whose RMS radius is below this fraction of the set's median is collapsed (an error)
COLLAPSE_RTOL = 1e-6
#: scale outliers (mixed units): factor from the median radius and robust z-score, both needed
SCALE_FACTOR = 2.0
SCALE_Z = 6.0
#: a mesh is a mirror image when the reflection's residual is below this fraction of the rotation's
MIRROR_RATIO = 0.5
#: meshes per chunk in the vectorised per-mesh checks (bounded memory for large sets)
CHECK_CHUNK = 32


def _unit_centred(V: np.ndarray) -> np.ndarray:
    """Meshes (B,N,3) centred and divided by their largest coordinate (overflow-safe in any units)."""
    V = np.asarray(V, dtype=np.float64)
    Y = V / np.maximum(np.abs(V).max(axis=(1, 2)), 1e-300)[:, None, None]
    Y = Y - Y.mean(axis=1, keepdims=True)
    return Y / np.maximum(np.abs(Y).max(axis=(1, 2)), 1e-300)[:, None, None]


def mirror_images(V: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """(B,) bool: which meshes V (B,N,3) are mirror images of ``ref`` (N,3), in any units and pose.

    Each mesh is fitted to ``ref`` by the best rotation (Kabsch, det +1) and, reflected (x -> -x),
    by the best rotation again (together: the best orthogonal map of det -1), both with their
    optimal scale; a mirror image is one whose reflected fit leaves less than
    :data:`MIRROR_RATIO` of the rotation's residual. A mesh symmetric under the reflection (with
    its vertex correspondence) fits both ways equally and is not flagged.
    """
    from ..geometry.alignment import kabsch

    Y = _unit_centred(V)
    ref = _unit_centred(np.asarray(ref)[None])[0]

    def residual(Z):  # after the optimal rotation and similarity scale
        Z = np.einsum("bnj,bij->bni", Z, kabsch(Z, ref))
        g = np.einsum("bnc,nc->b", Z, ref) / np.maximum(np.einsum("bnc,bnc->b", Z, Z), 1e-300)
        return np.linalg.norm(Z * g[:, None, None] - ref, axis=(1, 2))

    return residual(Y * np.array([-1.0, 1.0, 1.0])) < MIRROR_RATIO * residual(Y)


@dataclass
class MeshSet:
    """A set of registered triangle meshes (same vertex count, same faces)."""

    vertices: np.ndarray  # (B, N, 3) float64
    faces: np.ndarray  # (F, 3) int64
    names: list[str]
    warnings: list[str] = field(default_factory=list)
    source: str | None = None
    files: list[Path] | None = None

    def __post_init__(self) -> None:
        if not (isinstance(self.vertices, np.memmap) and self.vertices.dtype == np.float64):
            self.vertices = np.asarray(self.vertices, dtype=np.float64)
        self.faces = np.asarray(self.faces, dtype=np.int64)
        if self.vertices.ndim != 3 or self.vertices.shape[2] != 3:
            raise MeshSetError(f"vertices must be (B,N,3), got {self.vertices.shape}")
        if len(self.names) != len(self.vertices):
            raise MeshSetError(f"{len(self.names)} names for {len(self.vertices)} meshes")

    def __len__(self) -> int:
        return len(self.vertices)

    @property
    def n_vertices(self) -> int:
        return self.vertices.shape[1]

    # ------------------------------------------------------------------ loading
    @classmethod
    def from_files(cls, files: Sequence[str | Path], workers: int = 4, memmap: str | Path | None = None) -> "MeshSet":
        """Load and validate meshes; the first file defines the vertex count and face table.

        Files are read in chunks (bounded memory); with ``memmap`` the vertices go to that file
        (an ``.npy`` memory map), so a set larger than memory can be loaded.
        """
        from .splits import mesh_name

        files = [Path(f) for f in files]
        if not files:
            raise MeshSetError("no mesh files given")
        names = [mesh_name(p.stem, f"{p}: mesh name") for p in files]  # the rule split.json is read by
        first: dict[str, Path] = {}
        for p, n in zip(files, names):
            if n in first:
                raise MeshSetError(f"{first[n]} and {p}: two meshes named {n!r}; rename or remove one")
            first[n] = p
        v0, s0, f0 = read_polygons(files[0])
        B, N = len(files), v0.shape[0]
        if memmap is not None:
            verts = np.lib.format.open_memmap(str(memmap), mode="w+", dtype=np.float64, shape=(B, N, 3))
        else:
            verts = np.empty((B, N, 3))
        chunk = max(1, 8 * max(1, workers))
        with ThreadPoolExecutor(max_workers=max(1, workers)) as ex:
            for start in range(0, B, chunk):
                part = files[start:start + chunk]
                for b, (path, (v, s, f)) in enumerate(zip(part, ex.map(read_polygons, part)), start):
                    if v.shape[0] != N:
                        raise MeshSetError(f"{path}: {v.shape[0]} vertices, expected {N} (as in {files[0].name})")
                    if s.shape != s0.shape or not np.array_equal(s, s0) or not np.array_equal(f, f0):
                        raise MeshSetError(f"{path}: face table differs from {files[0].name}: {_first_face_diff(s0, f0, s, f)}")
                    bad = ~np.isfinite(v).all(axis=1)
                    if bad.any():
                        raise MeshSetError(f"{path}: vertex {int(np.argmax(bad))} has a NaN or Inf coordinate")
                    verts[b] = v
        tris, _ = triangulate_faces(s0, f0)
        ms = cls(verts, tris, names, source=str(files[0].parent))
        ms.files = files
        ms.validate()
        ms.warnings = ms.check()
        return ms

    @staticmethod
    def list_files(folder: str | Path, pattern: str | None = None) -> list[Path]:
        """The .obj/.ply files of a folder, sorted by name (or those matching ``pattern``)."""
        folder = Path(folder)
        if not folder.is_dir():
            raise SpectralMeshError(f"{folder}: not a directory")
        if pattern:
            files = sorted(folder.glob(pattern))
        else:
            files = sorted(p for p in folder.iterdir() if p.suffix.lower() in MESH_SUFFIXES)
        if not files:
            raise MeshSetError(f"{folder}: no .obj or .ply meshes found")
        return files

    @classmethod
    def from_folder(cls, folder: str | Path, pattern: str | None = None, memmap: str | Path | None = None) -> "MeshSet":
        """Load every .obj/.ply of a folder, sorted by name (or those matching ``pattern``)."""
        ms = cls.from_files(cls.list_files(folder, pattern), memmap=memmap)
        ms.source = str(folder)
        return ms

    @classmethod
    def load(cls, source: str | Path | Iterable[str | Path], memmap: str | Path | None = None) -> "MeshSet":
        """A folder, a single file, or a list of files (``memmap``: see :meth:`from_files`)."""
        if isinstance(source, (str, Path)):
            p = Path(source)
            if p.is_dir():
                return cls.from_folder(p, memmap=memmap)
            if not p.exists():
                raise SpectralMeshError(f"{p}: no such file or directory")
            return cls.from_files([p], memmap=memmap)
        return cls.from_files(list(source), memmap=memmap)

    # ------------------------------------------------------------------ checks
    def _label(self, b: int) -> str:
        return str(self.files[b]) if self.files else self.names[b]

    def radii(self) -> np.ndarray:
        """RMS distance of each mesh's vertices from its centroid (B,), overflow-safe."""
        out = np.empty(len(self))
        for s in range(0, len(self), CHECK_CHUNK):
            V = self.vertices[s:s + CHECK_CHUNK]
            big = np.abs(V).max(axis=(1, 2))
            big = np.where(big > 0, big, 1.0)
            Y = V / big[:, None, None]
            Y = Y - Y.mean(axis=1, keepdims=True)
            out[s:s + CHECK_CHUNK] = np.sqrt((Y * Y).sum(axis=2).mean(axis=1)) * big
        return out

    def validate(self) -> None:
        """Raise a :class:`MeshSetError` naming the file of a collapsed mesh or a scale outlier."""
        if not len(self):
            return
        r = self.radii()
        med = float(np.median(r))
        if med == 0:
            raise MeshSetError(f"{self._label(0)}: all meshes collapse to a point")
        bad = np.flatnonzero(r <= COLLAPSE_RTOL * med)
        if bad.size:
            b = int(bad[0])
            raise MeshSetError(f"{self._label(b)}: collapsed mesh (RMS radius {r[b]:.3g}, the set's median is {med:.3g})")
        if len(self) < 3:
            return
        logr = np.log(r)
        dev = logr - np.median(logr)
        mad = max(1.4826 * float(np.median(np.abs(dev))), np.log(1.01))
        z = np.abs(dev) / mad
        out = np.flatnonzero((np.abs(dev) >= np.log(SCALE_FACTOR)) & (z >= SCALE_Z))
        if out.size:
            b = int(out[np.argmax(np.abs(dev[out]))])
            f = float(np.exp(dev[b]))
            raise MeshSetError(f"{self._label(b)}: {f:.4g}x the median size of the set (RMS radius {r[b]:.4g} vs "
                               f"{med:.4g}; {out.size} such mesh(es)): mixed units? Rescale it or remove it")

    def check(self, topology: bool = True) -> list[str]:
        """Warnings (see the module docstring); every mesh is checked, in chunks."""
        from ..geometry.topology import (duplicate_faces, face_areas_batch, misoriented_edges,
                                         nonmanifold_edges)

        out = []
        used = np.zeros(self.n_vertices, bool)
        used[self.faces.ravel()] = True
        if (~used).any():
            out.append(f"{int((~used).sum())} unreferenced vertices (first: {int(np.argmax(~used))})")
        if topology and len(self.faces):
            dup = duplicate_faces(self.faces)
            if dup.size:
                out.append(f"{dup.size} duplicate faces (first: face {int(dup[0])})")
            nm = nonmanifold_edges(self.faces)
            if len(nm):
                out.append(f"{len(nm)} non-manifold edges (shared by 3+ faces; first: {nm[0].tolist()})")
            mo = misoriented_edges(self.faces)
            if len(mo):
                out.append(f"{len(mo)} edges with inconsistent face orientation (first: {mo[0].tolist()})")
        if not len(self):
            return out
        n_tiny, first_tiny = 0, None
        for s in range(0, len(self), CHECK_CHUNK):
            a = face_areas_batch(self.vertices[s:s + CHECK_CHUNK], self.faces)
            med = np.maximum(np.median(a, axis=1, keepdims=True), 1e-300)
            tiny = a <= ZERO_AREA_RTOL * med
            rows = np.flatnonzero(tiny.any(axis=1))
            n_tiny += rows.size
            if rows.size and first_tiny is None:
                first_tiny = (s + int(rows[0]), int(np.argmax(tiny[rows[0]])), int(tiny[rows[0]].sum()))
        if first_tiny is not None:
            b, f, cnt = first_tiny
            out.append(f"zero-area faces in {n_tiny} mesh(es) (first: {self._label(b)}, {cnt} faces, face {f})")
        if len(self) > 1:
            mirrored = []
            for s in range(0, len(self), CHECK_CHUNK):
                mirrored += (s + np.flatnonzero(mirror_images(self.vertices[s:s + CHECK_CHUNK],
                                                              self.vertices[0]))).tolist()
            if len(mirrored) > len(self) / 2:  # the first mesh is the odd one out
                mirrored = sorted(set(range(len(self))) - set(mirrored))
            if mirrored:
                out.append(f"{len(mirrored)} mesh(es) are mirror images of the others (first: "
                           f"{self._label(mirrored[0])}); alignment cannot undo a reflection")
        return out

    # ------------------------------------------------------------------ views
    def submesh(self, start: int, stop: int) -> "MeshSet":
        """Vertices start..stop-1 and the faces whose vertices all fall inside, reindexed."""
        if not 0 <= start < stop <= self.n_vertices:
            raise SpectralMeshError(f"vertex range {start}..{stop} outside 0..{self.n_vertices}")
        ids = np.arange(start, stop)
        faces, _ = submesh(self.faces, ids)
        return MeshSet(self.vertices[:, ids], faces, list(self.names), source=self.source)

    def subset(self, index: Sequence[int] | np.ndarray) -> "MeshSet":
        index = np.asarray(index, dtype=np.int64)
        return MeshSet(self.vertices[index], self.faces, [self.names[i] for i in index], source=self.source)

    def summary(self) -> dict:
        lo = self.vertices.reshape(-1, 3).min(axis=0)
        hi = self.vertices.reshape(-1, 3).max(axis=0)
        return {
            "source": self.source,
            "meshes": len(self),
            "vertices": self.n_vertices,
            "faces": int(len(self.faces)),
            "bbox_min": lo.tolist(),
            "bbox_max": hi.tolist(),
            "warnings": list(self.warnings),
        }


def _first_face_diff(s0: np.ndarray, f0: np.ndarray, s: np.ndarray, f: np.ndarray) -> str:
    if s.shape != s0.shape:
        return f"{len(s)} faces, expected {len(s0)}"
    if not np.array_equal(s, s0):
        i = int(np.argmax(s != s0))
        return f"face {i} has {int(s[i])} corners, expected {int(s0[i])}"
    starts = np.concatenate([[0], np.cumsum(s0)])
    pos = int(np.argmax(f != f0))
    i = int(np.searchsorted(starts, pos, side="right") - 1)
    a, b = starts[i], starts[i + 1]
    return f"first differing face {i}: {f[a:b].tolist()} vs {f0[a:b].tolist()}"


def read_manifest(folder: str | Path) -> dict | None:
    from ..io.files import read_json

    p = Path(folder) / "manifest.json"
    return read_json(p, "manifest") if p.is_file() else None
