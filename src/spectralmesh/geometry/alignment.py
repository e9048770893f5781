"""Rigid alignment of a registered set and scaling into the [-1,1] cube (paper section 4.1).

One implementation for ``prepare``, ``evaluate`` and every inference command:

* :func:`fit_frame` runs generalised Procrustes analysis (GPA) on the **training** meshes only:
  each is centred, rotated onto the mean (Kabsch rotations, det +1, no scaling) until the mean
  stops changing; the mean's orientation is anchored to a reference (default: the first training
  mesh) so the result does not depend on the input poses. One global uniform scale ``s`` then
  puts the training set into [-1,1]^3 with one coordinate reaching +-1. The mean, ``s`` and the
  range of the training meshes' relative sizes form the :class:`Frame`.
* :meth:`Frame.align` brings any mesh (training, validation, test or new) into that frame:

      rigid:       a = s (x - c) R^T,          R = argmin_R || s (x - c) R^T - mean ||
      similarity:  a = g (x - c) R^T / m,      g = <mean, (x - c) R^T / m> / ||(x - c) R^T / m||^2

  (``m`` = the mesh's largest centred coordinate, so nothing overflows for meshes in any unit).
  For a training mesh the rigid result is exactly GPA's (at convergence GPA's rotations are the
  Kabsch rotations onto the final mean). The *relative size* of a mesh is rho = s m / g (the
  rigid over the similarity scale; ~1 for meshes of the training set's size and units).
  ``mode="auto"`` (inference default) aligns rigidly when rho lies within the training range
  widened by :data:`SIZE_MARGIN`, else by similarity and flags the mesh (other units), so a mesh
  in millimetres works with a model trained in centimetres.
* :meth:`Frame.unalign` maps model-frame results back to each input's units and pose:
  x = (a / scale_b) R_b + c_b.

A frame fitted with ``motion="fixed"`` (``prepare --align fixed``) keeps the data set's own frame
instead: one centre ``c0`` (the mean of the training meshes' centroids) and no rotation for every
mesh, a = s (x - c0), so the same scale puts the training set into the cube. That is for sets
whose meshes already share a frame that means something, such as posed meshes of a rig with its
root fixed (``data anny``): there a per-mesh rotation would turn the whole hand as a finger bends,
and what the skinning makes linear in the bones' transforms (docs/data_anny.md) would no longer be.
``similarity`` and ``auto`` then measure the relative size about each mesh's own centroid (no
rotation) and take a mesh aligned by similarity as the set's frame in other units,
a = (s / rho) (x - rho c0).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import SpectralMeshError

#: a mesh whose relative size lies outside the training range widened by this factor (either
#: way) is aligned by a similarity transform in ``mode="auto"``: natural size spread of a
#: registered set is a few per cent (ICT identities: 0.96-1.04), a unit mix-up is 2.54x-1000x.
SIZE_MARGIN = 1.25
MODES = ("rigid", "similarity", "auto")
#: how a mesh's own motion is taken out before the cube scale: "rigid" (its centroid and a Kabsch
#: rotation, section 4.1) or "fixed" (one centre for every mesh, no rotation; the module docstring)
MOTIONS = ("rigid", "fixed")


def kabsch(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Rotations R (B,3,3), det +1, minimising ||src_b @ R_b.T - dst_b|| for centred point sets.

    src: (B,N,3) or (N,3); dst: same or broadcastable (N,3).
    """
    src = np.asarray(src, dtype=np.float64)
    single = src.ndim == 2
    if single:
        src = src[None]
    dst = np.broadcast_to(np.asarray(dst, dtype=np.float64), src.shape)
    H = np.einsum("bni,bnj->bij", src, dst)  # sum src^T dst
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(np.einsum("bij,bjk->bik", U, Vt)))
    d[d == 0] = 1.0
    D = np.zeros_like(H)
    D[:, 0, 0] = 1
    D[:, 1, 1] = 1
    D[:, 2, 2] = d
    R = np.einsum("bji,bjk,blk->bil", Vt, D, U)  # V D U^T
    return R[0] if single else R


def _centred_unit(verts: np.ndarray, what: str = "mesh") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(centroids (B,3), centred meshes divided by their extent (B,N,3), extents m (B,))."""
    verts = np.asarray(verts, dtype=np.float64)
    if verts.ndim != 3 or verts.shape[2] != 3 or len(verts) == 0:
        raise SpectralMeshError(f"alignment needs vertices (B,N,3), got {verts.shape}")
    if not np.isfinite(verts).all():
        raise SpectralMeshError(f"{what}: NaN or Inf coordinates")
    big = np.abs(verts).max(axis=(1, 2))
    big = np.where(big > 0, big, 1.0)
    c = (verts / big[:, None, None]).mean(axis=1) * big[:, None]
    Y = verts - c[:, None]
    m = np.abs(Y).max(axis=(1, 2))
    if (m == 0).any():
        raise SpectralMeshError(f"{what} {int(np.argmax(m == 0))}: all vertices coincide (collapsed mesh)")
    return c, Y / m[:, None, None], m


@dataclass
class Pose:
    """Where meshes were in their input space: x = (a / scales_b) @ R_b + c_b."""

    rotations: np.ndarray  # (B,3,3)
    centroids: np.ndarray  # (B,3) input-space centroids c_b
    scales: np.ndarray  # (B,) cube units per input unit (s for rigid alignment)
    relative_size: np.ndarray  # (B,) rho_b (see module docstring)
    similarity: np.ndarray  # (B,) bool: aligned with a fitted scale

    def __len__(self) -> int:
        return len(self.rotations)

    def take(self, index) -> "Pose":
        index = np.atleast_1d(np.asarray(index))
        return Pose(self.rotations[index], self.centroids[index], self.scales[index],
                    self.relative_size[index], self.similarity[index])

    def repeat(self, n: int) -> "Pose":
        """This (single) pose ``n`` times, for ``n`` results derived from one input."""
        return Pose(*(np.repeat(a[:1], n, axis=0) for a in
                      (self.rotations, self.centroids, self.scales, self.relative_size, self.similarity)))

    def to_arrays(self) -> dict[str, np.ndarray]:
        return {"rotations": self.rotations, "centroids": self.centroids, "scales": self.scales,
                "relative_size": self.relative_size, "similarity": self.similarity.astype(np.uint8)}

    @classmethod
    def from_arrays(cls, d: dict) -> "Pose":
        return cls(np.asarray(d["rotations"], float), np.asarray(d["centroids"], float),
                   np.asarray(d["scales"], float), np.asarray(d["relative_size"], float),
                   np.asarray(d["similarity"]).astype(bool))


@dataclass
class Frame:
    """The model frame: mean (N,3, cube units, centred), scale s, training range of relative sizes."""

    mean: np.ndarray
    scale: float
    size_range: tuple[float, float] = (1.0, 1.0)
    iterations: int = 0
    fitted_on: str = "train"
    motion: str = "rigid"
    centre: np.ndarray | None = None  # (3,) input-space centre c0 of a "fixed" frame

    def __post_init__(self):
        if self.motion not in MOTIONS:
            raise SpectralMeshError(f"frame motion {self.motion!r}: choose from {', '.join(MOTIONS)}")
        if self.motion == "fixed":
            c = None if self.centre is None else np.asarray(self.centre, dtype=np.float64)
            if c is None or c.shape != (3,) or not np.isfinite(c).all():
                raise SpectralMeshError("a fixed frame needs a finite centre (3 numbers)")
            self.centre = c

    def align(self, verts: np.ndarray, mode: str = "rigid", what: str = "mesh") -> tuple[np.ndarray, Pose]:
        """Input-space meshes (B,N,3) -> model frame; see the module docstring for the modes."""
        if mode not in MODES:
            raise SpectralMeshError(f"alignment mode {mode!r}: choose from {', '.join(MODES)}")
        verts = np.asarray(verts, dtype=np.float64)
        if verts.ndim == 2:
            verts = verts[None]
        if verts.shape[1:] != self.mean.shape:
            raise SpectralMeshError(f"{what}: {verts.shape[1]} vertices, the frame has {len(self.mean)}")
        if self.motion == "fixed":
            return self._align_fixed(verts, mode, what)
        c, Z, m = _centred_unit(verts, what)
        R = kabsch(Z, self.mean)
        Z = np.einsum("bnj,bij->bni", Z, R)
        g = np.einsum("bnc,nc->b", Z, self.mean) / np.einsum("bnc,bnc->b", Z, Z)
        if (g <= 0).any():
            raise SpectralMeshError(f"{what} {int(np.argmax(g <= 0))}: cannot be aligned to the model's mean shape")
        rho = (self.scale * m) / g
        sim = self._by_similarity(mode, rho)
        k = np.where(sim, g, self.scale * m)  # cube units per unit-extent coordinate
        A = Z * k[:, None, None]
        return A, Pose(R, c, k / m, rho, sim)

    def _by_similarity(self, mode: str, rho: np.ndarray) -> np.ndarray:
        """Which meshes ``mode`` aligns by similarity: none (rigid), all, or (auto) those whose
        relative size lies outside the training range widened by :data:`SIZE_MARGIN`."""
        if mode in ("rigid", "similarity"):
            return np.full(len(rho), mode == "similarity")
        lo, hi = self.size_range
        return (rho < lo / SIZE_MARGIN) | (rho > hi * SIZE_MARGIN)

    def _align_fixed(self, verts: np.ndarray, mode: str, what: str) -> tuple[np.ndarray, Pose]:
        """:meth:`align` on a fixed frame: a = s (x - c0), no rotation. The relative size rho is
        measured about each mesh's own centroid (so a shift is not taken for a change of units);
        a mesh aligned by similarity is taken as the set's frame in other units,
        a = (s / rho) (x - rho c0), exact for a pure change of units."""
        c, Z, m = _centred_unit(verts, what)
        g = np.einsum("bnc,nc->b", Z, self.mean - self.mean.mean(axis=0)) / np.einsum("bnc,bnc->b", Z, Z)
        if (g <= 0).any():
            raise SpectralMeshError(f"{what} {int(np.argmax(g <= 0))}: cannot be aligned to the model's mean shape")
        rho = (self.scale * m) / g
        sim = self._by_similarity(mode, rho)
        unit = np.where(sim, rho, 1.0)  # input units per training unit
        centres = unit[:, None] * self.centre
        k = self.scale / unit
        A = (verts - centres[:, None]) * k[:, None, None]
        return A, Pose(np.broadcast_to(np.eye(3), (len(verts), 3, 3)).copy(), centres, k, rho, sim)

    def unalign(self, aligned: np.ndarray, pose: Pose) -> np.ndarray:
        """Model-frame meshes (B,N,3) -> the input units and poses of ``pose``."""
        aligned = np.asarray(aligned, dtype=np.float64)
        single = aligned.ndim == 2
        if single:
            aligned = aligned[None]
        if len(pose) != len(aligned):
            raise SpectralMeshError(f"{len(aligned)} meshes but {len(pose)} poses")
        x = np.einsum("bni,bij->bnj", aligned / pose.scales[:, None, None], pose.rotations) + pose.centroids[:, None]
        return x[0] if single else x

    def size_note(self, pose: Pose, names: list[str]) -> list[str]:
        """One line per mesh aligned by similarity (a unit mix-up or a mesh far from the training sizes)."""
        lo, hi = self.size_range
        return [f"{n}: {r:.3g}x the size of the training meshes (their range {lo:.3g}-{hi:.3g}x; other units?): "
                f"aligned by a similarity transform, results mapped back to its own units"
                for n, r, s in zip(names, pose.relative_size, pose.similarity) if s]

    def to_dict(self) -> dict:
        d = {"scale": self.scale, "size_range": list(self.size_range), "iterations": self.iterations,
             "fitted_on": self.fitted_on}
        if self.motion != "rigid":  # a rigid frame's record stays as it always was
            d.update(motion=self.motion, centre=[float(x) for x in self.centre])
        return d


def fit_frame(train_verts: np.ndarray, reference: np.ndarray | None = None, tol: float = 1e-12,
              max_iter: int = 100, fitted_on: str = "train", index: np.ndarray | None = None,
              chunk: int = 256, motion: str = "rigid") -> Frame:
    """Generalised Procrustes + cube scale on the training meshes (B,N,3), section 4.1.

    ``motion="fixed"``: no Procrustes; every mesh centred on the mean of the training centroids,
    not rotated (the module docstring); the mean and the cube scale as for a rigid frame.

    ``index`` picks the training meshes out of ``train_verts`` (which may be a memory map of a
    whole data set); they are read ``chunk`` at a time, so memory stays bounded whatever the set's
    size. reference: (N,3) mesh whose orientation anchors the mean (default: the first mesh).
    """
    if motion not in MOTIONS:
        raise SpectralMeshError(f"frame motion {motion!r}: choose from {', '.join(MOTIONS)}")
    V = train_verts
    ids = np.arange(len(V)) if index is None else np.asarray(index, dtype=np.int64)
    if len(ids) == 0:
        raise SpectralMeshError("alignment needs at least one training mesh")
    blocks = [ids[i:i + chunk] for i in range(0, len(ids), chunk)]
    cs, ms = [], []
    for b in blocks:  # centroids and extents, once
        c, _, m = _centred_unit(np.asarray(V[b]), "training mesh")
        cs.append(c)
        ms.append(m)
    c_all, m_all = np.concatenate(cs), np.concatenate(ms)
    unit = m_all.max()  # common units, largest extent 1 (overflow-safe)
    centre = None
    if motion == "fixed":
        centre = (c_all / unit).mean(axis=0) * unit
        c_all = np.broadcast_to(centre, c_all.shape)

    def Y(k: int) -> np.ndarray:
        b = blocks[k]
        off = sum(len(x) for x in blocks[:k])
        return (np.asarray(V[b], dtype=np.float64) - c_all[off:off + len(b), None]) / unit

    ref = Y(0)[0] if reference is None else (np.asarray(reference, float) - np.mean(reference, axis=0)) / unit
    mean = ref.copy()
    it = 0
    n = len(ids)

    def rotations(y: np.ndarray, target: np.ndarray) -> np.ndarray:
        return kabsch(y, target) if motion == "rigid" else np.broadcast_to(np.eye(3), (len(y), 3, 3))

    for it in range(1, max_iter + 1 if motion == "rigid" else 1):
        total = np.zeros_like(mean)
        for k in range(len(blocks)):
            y = Y(k)
            total += np.einsum("bnj,bij->ni", y, kabsch(y, mean))
        new_mean = total / n
        Q = kabsch(new_mean, ref)  # anchor the mean's orientation to the reference
        new_mean = new_mean @ Q.T
        change = np.linalg.norm(new_mean - mean) / max(np.linalg.norm(new_mean), 1e-300)
        mean = new_mean
        if change < tol:
            break
    total = np.zeros_like(mean)
    extent = 0.0
    for k in range(len(blocks)):
        y = Y(k)
        a = np.einsum("bnj,bij->bni", y, rotations(y, mean))
        total += a.sum(axis=0)
        extent = max(extent, float(np.abs(a).max()))
    s_unit = 1.0 / extent
    frame = Frame(mean=total / n * s_unit, scale=s_unit / unit, iterations=it, fitted_on=fitted_on, motion=motion,
                  centre=centre)
    rho = np.concatenate([frame.align(np.asarray(V[b]), mode="rigid")[1].relative_size for b in blocks])
    frame.size_range = (float(rho.min()), float(rho.max()))
    return frame


def align_to_mean(verts: np.ndarray, reference: np.ndarray | None = None, tol: float = 1e-12,
                  max_iter: int = 100) -> tuple[np.ndarray, Frame, Pose]:
    """GPA on all of ``verts`` and their rigid alignment: (aligned (B,N,3), frame, poses)."""
    frame = fit_frame(verts, reference, tol, max_iter, fitted_on="all")
    A, pose = frame.align(verts, mode="rigid")
    return A, frame, pose
