"""Pose-driven skin creases of ``data anny``: where each crease lies and how deep it is.

Every crease (:class:`~spectralmesh.data.poses.CreaseSpec`) is a scalar height field on the rest
mesh of the part's template (the middle of every phenotype range), attached to vertex indices as
the wrinkle families of :mod:`spectralmesh.data.detail` are. At the head ``c`` of its bone, with
the bone's axis ``a`` (from the head towards the skinning-weighted centroid of the vertices the
bone carries) and the flexion direction ``p``: the summed displacement of the template's vertices,
perpendicular to ``a``, when the driving degree of freedom turns by +10 degrees from rest, normalised (measured on the rig itself, so no
convention of the rig's frames can flip it; ``p`` reversed for an ``extend`` crease),
a vertex x with template normal n gets the profile

    g(x) = -W(((x - c) . a - offset)^2 / sigma^2) cos(2 pi ((x - c) . a - offset) / L)
           * smoothstep((n . p - 0.2) / 0.5) * smoothstep((w_bone(x) + w_parent(x) - 0.3) / 0.4)   (C1)

with W the compact window (D2) of :mod:`spectralmesh.data.detail`, the cosine left out for a
single groove (L = 0), and ``w`` the skinning weights of the crease's bone and its parent (so a
finger's crease never reaches the next finger). Mesh b's crease heights are

    h_b(x) = gain_b sum_c depth_c drive_c(angle_bc) g_c(x)                                    (C2)
    drive(angle) = smoothstep((angle - lo) / (hi - lo))       (flex side: deepens as it bends)
    drive(angle) = 1 - smoothstep((angle - lo) / (hi - lo))   (extend side: knuckle folds flatten)      (C3)

[lo, hi] the driving dof's drawn range and ``gain_b`` the subject's crease gain. The heights
displace the subject's rest mesh along its own normals and the skinning carries them into the
pose: the creases move with the skin, and their depth is a known, non-linear function of the
pose (the truth of a synthesis of new poses).
"""
from __future__ import annotations

import functools

import numpy as np

from ..geometry.normals import vertex_normals
from .detail import BandNoise, smoothstep, window
from .poses import CreaseSpec, PartSpec

#: side factor smoothstep((n . p - SIDE_LO) / SIDE_WIDTH) of (C1)
SIDE_LO, SIDE_WIDTH = 0.2, 0.5
#: membership factor smoothstep((w_bone + w_parent - MEMBER_LO) / MEMBER_WIDTH) of (C1)
MEMBER_LO, MEMBER_WIDTH = 0.3, 0.4
#: the angle (degrees) by which a driving dof is turned to measure its flexion direction p
FLEX_PROBE_DEG = 10.0
#: the pore field's peak wavelength in median edge lengths of the template (ICT's 7 mm is 2.5 face edges)
PORE_EDGES = 2.5


def drive(spec: PartSpec, crease: CreaseSpec, angle_deg: np.ndarray) -> np.ndarray:
    """(C3): the crease's depth factor in [0, 1] at the driving angle (degrees)."""
    d = spec.dof(crease.dof)
    t = smoothstep((np.asarray(angle_deg, dtype=np.float64) - d.lo) / (d.hi - d.lo))
    return t if crease.side == "flex" else 1.0 - t


def median_edge(V: np.ndarray, F: np.ndarray) -> float:
    E = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    return float(np.median(np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1)))


class CreaseLayout:
    """The profiles (C1) of a part's creases on its template, and the heights (C2) of meshes."""

    def __init__(self, spec: PartSpec, V: np.ndarray, F: np.ndarray, heads: np.ndarray,
                 bones: list[str], parents: np.ndarray, weights: np.ndarray, flexed: dict[str, np.ndarray]):
        """``V`` the template at rest and ``heads`` (B, 3) its bone heads, ``flexed[dof]`` the
        template with that degree of freedom at +10 degrees, all in one frame."""
        self.spec = spec
        normals = vertex_normals(V, F)
        self.support: list[np.ndarray] = []
        self.profiles: list[np.ndarray] = []
        self.geometry: dict[str, dict] = {}
        for cr in spec.creases:
            j = bones.index(cr.bone)
            head = heads[j]
            a = weights[:, j] @ (V - head)  # towards the skin the bone carries (skinning-weighted)
            a /= np.linalg.norm(a)
            d = (flexed[cr.dof] - V).sum(axis=0)  # where the skin the joint moves goes
            p = d - (d @ a) * a
            p /= np.linalg.norm(p)
            if cr.side == "extend":
                p = -p
            s = (V - head) @ a - cr.offset
            g = -window((s / cr.sigma) ** 2)
            if cr.wavelength > 0:
                g = g * np.cos(2.0 * np.pi * s / cr.wavelength)
            w = weights[:, j] + (weights[:, parents[j]] if parents[j] >= 0 else 0.0)
            g = g * smoothstep((normals @ p - SIDE_LO) / SIDE_WIDTH) * smoothstep((w - MEMBER_LO) / MEMBER_WIDTH)
            ids = np.flatnonzero(g != 0)
            self.support.append(ids)
            self.profiles.append(g[ids])
            self.geometry[cr.name] = {"head": head.tolist(), "axis": a.tolist(), "flex_direction": p.tolist(),
                                      "support_vertices": int(len(ids))}
        self.n_vertices = len(V)

    def depths(self, angles_deg: np.ndarray, gain: np.ndarray) -> np.ndarray:
        """(n, C): each crease's depth (m) gain_b depth_c drive_c(angle_bc) of (C2)."""
        A = np.asarray(angles_deg, dtype=np.float64).reshape(-1, len(self.spec.dofs))
        names = self.spec.dof_names
        cols = [drive(self.spec, cr, A[:, names.index(cr.dof)]) * cr.depth for cr in self.spec.creases]
        return np.asarray(gain, dtype=np.float64)[:, None] * np.stack(cols, axis=1)

    def heights(self, angles_deg: np.ndarray, gain: np.ndarray) -> np.ndarray:
        """(n, N) crease heights h_b of (C2)."""
        D = self.depths(angles_deg, gain)
        h = np.zeros((len(D), self.n_vertices))
        for c, (ids, g) in enumerate(zip(self.support, self.profiles)):
            h[:, ids] += D[:, c:c + 1] * g[None]
        return h


class PartDetail:
    """A part's template (rest mesh of the middle phenotype), its crease layout and pore field."""

    def __init__(self, part: str):
        from .anny_rig import rig

        r = rig(part)
        spec = r.spec
        mid = np.array([[(lo + hi) / 2 for _, lo, hi in spec.phenotypes]])
        V, poses = r.rest(mid)
        rest = np.zeros((1, len(spec.dofs)))
        self.template = r.skin(V, poses, rest)[0]  # the rest pose in the written meshes' frame (anny's)
        self.faces = r.faces
        drives = sorted({c.dof for c in spec.creases})
        angles = np.zeros((len(drives), len(spec.dofs)))
        for i, name in enumerate(drives):
            angles[i, spec.dof_names.index(name)] = FLEX_PROBE_DEG
        bent = r.skin(np.repeat(V, len(drives), axis=0), np.repeat(poses, len(drives), axis=0), angles)
        self.creases = CreaseLayout(spec, self.template, r.faces, r.posed_heads(poses, rest)[0], r.bones, r.parents,
                                    r.weights, dict(zip(drives, bent)))
        self.pore_wavelength = PORE_EDGES * median_edge(V[0], r.faces)
        self.pores = BandNoise(V[0], r.faces, self.pore_wavelength)


@functools.lru_cache(maxsize=3)
def part_detail(part: str) -> PartDetail:
    return PartDetail(part)
