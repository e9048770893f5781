"""Procedural skin detail on the ICT head: wrinkle families and band-limited pore noise.

This is the high-frequency part of the ``ict-multi`` generator (:mod:`spectralmesh.data.ict_multi`).
Everything is a scalar *height field* ``h (n, N)`` defined on the vertices of the neutral ICT head
(its own frame: X to the subject's left, Y up, Z forward, centimetres), so a wrinkle is attached to
the skin (to the vertex indices), as on registered scans. The generator displaces a shaped mesh
along its own vertex normals, ``P = S + h n(S)``.

Wrinkle families
----------------
A family is one patch of parallel (or, for a fold, slightly bent) grooves. It has a centre ``c`` on
the template surface and a tangent frame ``(t1, t2, nc)`` there (``nc``: the mean template normal
within 1.5 cm; ``t2``: Y projected onto the tangent plane, "up on the skin"; ``t1 = t2 x nc``,
pointing to +X). Each vertex gets in-plane coordinates ``(u, v) = ((x - c - o) . t1, (x - c - o) . t2)``
with the per-mesh position jitter ``o = o1 t1 + o2 t2``. With the per-mesh across-angle ``theta`` the
coordinates across and along the grooves are

    s = u cos(theta) + v sin(theta),   l = -u sin(theta) + v cos(theta),   s' = s - kappa l^2

(``kappa`` bends the grooves: 0 except for the nasolabial fold) and the height is

    h = -a * W(s', l) * cos(2 pi s' / L + phi) * mask(x)                                  (D1)
    W = max(0, 1 - r^2 / 8)^4,   r^2 = (s'/sigma_s)^2 + (l/sigma_l)^2                     (D2)

``a`` (cm) the amplitude, ``L`` (cm) the wavelength, ``phi`` the phase (``phi = 0``: a groove through
the centre; the minus sign makes it a groove, not a ridge). ``W`` is the polynomial
``(1 - r^2/(2m))^m`` with m = 4: close to the Gaussian ``exp(-r^2/2)`` (within 0.08) but exactly
zero beyond ``r = sqrt 8 = 2.83`` and C^3 there, so a family touches a bounded set of vertices
and adds no kink. A Gaussian-like window keeps a Gabor patch's spectrum narrow (its energy lies
within about ``1 / (sqrt 2 sigma_s)`` of the carrier's wavenumber ``2 pi / L``): with the
windows below, >= 90 % of the detail energy is above the k = 500 band edge of the head, whose
500th eigenfunction has wavenumber sqrt(lambda_500) = 1.74 rad/cm (a 36 mm wavelength; see the
docs, ``docs/data_ict_multi.md``). ``mask`` is the product of

* a facing factor ``smoothstep((n(x) . nc - 0.3) / 0.4)`` (template normals): zero where the skin
  turns more than 72 degrees away from the patch (the back of the head, the underside of the jaw);
* an off-plane factor ``smoothstep((w_max - |w|) / 0.5)``, ``w = (x - c) . nc``: zero for skin more
  than ``w_max`` cm in front of or behind the patch's tangent plane (the nose beside the fold,
  the chin above the neck);
* keep-out factors around the eyes, the lips and the nose (:data:`KEEPOUTS`): no wrinkle on an
  eyelid, a lip or the nose.

Phase and position make the detail non-linear in its parameters (a shifted groove is not a
multiple of the unshifted one), as on real skin, unlike the linear identity and expression models.

The families (subject's left ``_L`` = +X; ``_R`` is the mirror image: centre X negated,
across-angle ``180 - theta``). ``lm i`` is landmark i of the 68-point convention in ICT's
``vertex_indices.json``; the centre target (X, Y) is snapped to the nearest front-facing
template vertex in the XY plane. Every family's position jitter is uniform in a square.

=============  ==================================  =========  =======  =====  =============  ======  =========
family         centre target (X, Y)                theta deg  L mm     max a  sigma_s,        jitter  keep-outs,
                                                                        mm     sigma_l cm     mm      w_max cm
=============  ==================================  =========  =======  =====  =============  ======  =========
forehead       brow tops (lm 19, 24) + (0, 2.6)    90 +- 8    13-20    1.4    1.2, 2.4       +-5     eyes, 4.5
crows_feet_L   outer eye corner (lm 45)            90 +- 20   10-14    1.0    0.7, 0.9       +-3     eye, 1.2
               + (1.5, -0.3)
nasolabial_L   midpoint of nose wing (lm 35) and   20 +- 8    15-22    1.5    0.42 L, 1.2    +-3     lips, nose,
               mouth corner (lm 54) + (0.8, 0)     kappa                                             1.5
                                                   -0.08/cm
neck           chin (lm 8) + (0, -5.0)             90 +- 6    16-25    1.4    1.3, 2.6       +-5     -, 2.5
=============  ==================================  =========  =======  =====  =============  ======  =========

theta = 90 makes horizontal grooves (forehead lines, neck rings; crow's feet: lines running out
from the eye corner, +-20 degrees); the fold runs down and out from the nose wing to beside the
mouth corner (direction -70 degrees) and bows outwards (kappa < 0: its ends lie 3 mm medial of
its middle at l = +-2 cm; seen from the front a ")" on the subject's left cheek, a "(" on the
right). The wavelengths span the issue's 10-25 mm: at the face's median edge of 2.8 mm that is
3.6 (the finest crow's feet) to 9 edges per wavelength. The fold's across window scales with its
wavelength (``sigma_s = 0.42 L``: one groove with a shoulder either side, like a nasolabial
crease). Energy above k = 500 on the head (docs/data_ict_multi.md): forehead, crow's feet > 99 %,
neck 97 %, fold ~90 % (its narrow window spreads its spectrum the most).

Pores
-----
Fine, band-limited noise: white noise ``xi`` on the template (area-weighted so every patch of skin
gets the same variance) filtered by a difference of two implicit heat-diffusion steps,

    g = (M + t1 K)^-1 M xi - (M + t2 K)^-1 M xi,   t1 = 1 / (2 lambda*),  t2 = 2 / lambda*    (D3)

(``K``, ``M`` the cotangent stiffness and Voronoi mass of the template, eq. 4 and 1 of the paper).
In the eigenbasis this multiplies mode j by ``1/(1 + t1 lambda_j) - 1/(1 + t2 lambda_j)``: zero at
lambda = 0, peaked at ``lambda* = (2 pi / 7 mm)^2``, so the noise lives above the k = 500 band
edge (lambda_500 = 3.0 cm^-2, response there 15 % of the peak in amplitude; 7 mm is 2.5 face
edges: the finest pattern the mesh carries). ``M + t K`` is symmetric positive definite, so each
is factored once (SuperLU, symmetric ordering, no pivoting). The field is scaled to a given RMS
over the face (mask-weighted: ``sum m h^2 / sum m mask^2 = A^2``) and multiplied by the face mask
(the indicator of ICT's face vertex range 0..9408 diffused for ``t = 0.5 cm^2`` by the same
implicit step, then ``smoothstep((x - 0.2) / 0.6)``, times the eye and lip keep-outs).
"""
from __future__ import annotations

import functools
import json
import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from ..errors import SpectralMeshError
from ..geometry.normals import vertex_normals
from .ict import FACE_VERTICES

#: window (D2) exponent m; the support radius is sqrt(2 m)
WINDOW_M = 4
WINDOW_RADIUS = math.sqrt(2 * WINDOW_M)
#: radius (cm) over which template normals are averaged for a family's frame normal
FRAME_RADIUS = 1.5
#: facing factor smoothstep((n . nc - FACING_LO) / FACING_WIDTH)
FACING_LO, FACING_WIDTH = 0.3, 0.4
#: off-plane factor smoothstep((max_offplane - |w|) / OFFPLANE_FADE), w = (x - c) . nc (cm)
OFFPLANE_FADE = 0.5
#: peak wavelength (cm) of the pore band (D3): 2.5 face edges, the finest the mesh can carry
PORE_WAVELENGTH = 0.7
#: diffusion time (cm^2) that smooths the face-range indicator into the pore mask
PORE_MASK_TIME = 0.5


def smoothstep(x: np.ndarray) -> np.ndarray:
    """3 t^2 - 2 t^3 with t = clip(x, 0, 1): a C^1 ramp from 0 to 1."""
    t = np.clip(x, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def window(r2: np.ndarray) -> np.ndarray:
    """(D2): ``max(0, 1 - r^2/(2m))^m``, m = 4, a compactly supported Gaussian ``exp(-r^2/2)``."""
    return np.maximum(1.0 - r2 / (2.0 * WINDOW_M), 0.0) ** WINDOW_M


@dataclass(frozen=True)
class Keepout:
    """An ellipsoid (template frame) where wrinkles and pores fade out.

    centre = mean of ``landmarks``; factor = smoothstep((d - 1) / width), d the ellipsoidal
    distance ``|((x - centre) / semi_axes)|``: 0 inside, 1 beyond ``1 + width`` semi-axes.
    """

    name: str
    landmarks: tuple[int, ...]
    semi_axes: tuple[float, float, float]
    width: float

    def factor(self, X: np.ndarray, lm: np.ndarray) -> np.ndarray:
        c = lm[list(self.landmarks)].mean(axis=0)
        d = np.linalg.norm((X - c) / np.asarray(self.semi_axes), axis=1)
        return smoothstep((d - 1.0) / self.width)


#: eyes: the six eyelid landmarks of each eye (semi-axes cover the lids up to the brow crease);
#: lips: landmarks 48-59 (outer lip contour), semi-axes just beyond the mouth corners (x +-2.53)
KEEPOUTS: dict[str, Keepout] = {
    "eye_R": Keepout("eye_R", tuple(range(36, 42)), (1.8, 1.2, 1.5), 0.6),
    "eye_L": Keepout("eye_L", tuple(range(42, 48)), (1.8, 1.2, 1.5), 0.6),
    "mouth": Keepout("mouth", tuple(range(48, 60)), (2.7, 1.3, 2.0), 0.5),
    "nose": Keepout("nose", tuple(range(27, 36)), (1.6, 2.9, 2.5), 0.4),
}


@dataclass(frozen=True)
class WrinkleFamily:
    """One wrinkle family (D1-D2); lengths in cm, angles in degrees.

    The centre target is ``mean(landmarks).xy + offset`` (X negated for ``mirror``), snapped to
    the nearest front-facing template vertex. ``sigma_across`` is in cm, or, with
    ``across_per_wavelength``, a multiple of each mesh's wavelength (the fold).
    """

    name: str
    landmarks: tuple[int, ...]
    offset: tuple[float, float]
    angle: float
    angle_jitter: float
    wavelength: tuple[float, float]
    depth: float
    sigma_across: float
    sigma_along: float
    curvature: float = 0.0
    across_per_wavelength: bool = False
    position_jitter: float = 0.5
    keepouts: tuple[str, ...] = ()
    max_offplane: float = 3.0
    mirror: bool = False

    def mirrored(self, name: str) -> "WrinkleFamily":
        """The same family on the other side: X -> -X, across-angle -> 180 - angle."""
        swap = {"eye_L": "eye_R", "eye_R": "eye_L"}
        return replace(self, name=name, angle=180.0 - self.angle, mirror=not self.mirror,
                       keepouts=tuple(swap.get(k, k) for k in self.keepouts))

    def max_sigma_across(self) -> float:
        return self.sigma_across * (self.wavelength[1] if self.across_per_wavelength else 1.0)

    def to_json(self) -> dict:
        d = dict(self.__dict__)
        d["landmarks"] = list(self.landmarks)
        d["offset"] = list(self.offset)
        d["wavelength"] = list(self.wavelength)
        d["keepouts"] = list(self.keepouts)
        return d


_FOREHEAD = WrinkleFamily("forehead", (19, 24), (0.0, 2.6), 90.0, 8.0, (1.3, 2.0), 0.14, 1.2, 2.4,
                          keepouts=("eye_L", "eye_R"), max_offplane=4.5)
_CROWS_L = WrinkleFamily("crows_feet_L", (45,), (1.5, -0.3), 90.0, 20.0, (1.0, 1.4), 0.10, 0.7, 0.9,
                         position_jitter=0.3, keepouts=("eye_L",), max_offplane=1.2)
_NASOLABIAL_L = WrinkleFamily("nasolabial_L", (35, 54), (0.8, 0.0), 20.0, 8.0, (1.5, 2.2), 0.15, 0.42, 1.2,
                              curvature=-0.08, across_per_wavelength=True, position_jitter=0.3,
                              keepouts=("mouth", "nose"), max_offplane=1.5)
_NECK = WrinkleFamily("neck", (8,), (0.0, -5.0), 90.0, 6.0, (1.6, 2.5), 0.14, 1.3, 2.6, max_offplane=2.5)

#: the wrinkle families, in the order their factors are drawn
FAMILIES: tuple[WrinkleFamily, ...] = (
    _FOREHEAD,
    _CROWS_L,
    _CROWS_L.mirrored("crows_feet_R"),
    _NASOLABIAL_L,
    _NASOLABIAL_L.mirrored("nasolabial_R"),
    _NECK,
)
FAMILY_NAMES = tuple(f.name for f in FAMILIES)


@dataclass(frozen=True)
class FamilyFrame:
    """A family's centre and tangent frame on the template, and the vertices it may touch."""

    centre: np.ndarray  # (3,)
    t1: np.ndarray  # (3,) in-plane, towards +X
    t2: np.ndarray  # (3,) in-plane, up
    normal: np.ndarray  # (3,)
    support: np.ndarray  # vertex ids with a non-zero static mask within reach of the window
    u0: np.ndarray  # (m,) in-plane coordinates of the support before jitter
    v0: np.ndarray
    mask: np.ndarray  # (m,) facing x keep-outs

    def to_json(self) -> dict:
        return {"centre": self.centre.tolist(), "t1": self.t1.tolist(), "t2": self.t2.tolist(),
                "normal": self.normal.tolist(), "support_vertices": int(len(self.support))}


def _frame(fam: WrinkleFamily, X: np.ndarray, normals: np.ndarray, lm: np.ndarray,
           keep: Mapping[str, np.ndarray]) -> FamilyFrame:
    tx, ty = lm[list(fam.landmarks), :2].mean(axis=0) + np.asarray(fam.offset)
    if fam.mirror:
        tx = -tx
    front = np.flatnonzero(normals[:, 2] > 0.3)
    i = front[np.argmin((X[front, 0] - tx) ** 2 + (X[front, 1] - ty) ** 2)]
    c = X[i]
    near = np.linalg.norm(X - c, axis=1) < FRAME_RADIUS
    nc = normals[near].sum(axis=0)
    nc /= np.linalg.norm(nc)
    up = np.array([0.0, 1.0, 0.0])
    t2 = up - (up @ nc) * nc
    t2 /= np.linalg.norm(t2)
    t1 = np.cross(t2, nc)
    d = X - c
    u, v = d @ t1, d @ t2
    w = d @ nc
    facing = smoothstep((normals @ nc - FACING_LO) / FACING_WIDTH)
    mask = facing * smoothstep((fam.max_offplane - np.abs(w)) / OFFPLANE_FADE)
    for k in fam.keepouts:
        mask *= keep[k]
    reach = WINDOW_RADIUS * max(fam.max_sigma_across(), fam.sigma_along) * 1.3 + math.sqrt(2) * fam.position_jitter
    sup = np.flatnonzero((mask > 0) & (u * u + v * v < reach * reach))
    return FamilyFrame(c, t1, t2, nc, sup, u[sup], v[sup], mask[sup])


class BandNoise:
    """The pore field (D3) on any mesh: white noise filtered by a difference of two implicit
    diffusions, peaked at ``wavelength`` (the mesh's units), times ``mask`` (N,) (default 1).

    ``M + t K`` is symmetric positive definite, so each step is factored once (SuperLU, symmetric
    ordering, no pivoting)."""

    def __init__(self, V: np.ndarray, F: np.ndarray, wavelength: float, mask: np.ndarray | None = None):
        import scipy.sparse as sp
        from scipy.sparse.linalg import splu

        from ..spectral import laplace_operators
        from ..spectral.threads import blas_threads

        self.stiffness, self.mass = laplace_operators(V, F)
        M = sp.diags(self.mass)
        lam = (2.0 * np.pi / wavelength) ** 2
        t1, t2 = 0.5 / lam, 2.0 / lam

        def factor(t):
            return splu(sp.csc_matrix(M + t * self.stiffness), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                        options={"SymmetricMode": True})

        with blas_threads():
            self._s1, self._s2 = factor(t1), factor(t2)
        self.mask = np.ones(len(self.mass)) if mask is None else np.asarray(mask, dtype=np.float64)

    def heights(self, seeds: np.ndarray, amplitude: np.ndarray) -> np.ndarray:
        """(n, N) noise of RMS ``amplitude`` over the mask (mass-weighted), one seed per mesh.

        The white noise of mesh b is ``default_rng(seeds[b]).standard_normal(N) * sqrt(mean(m) / m)``
        (area-weighted: every patch of skin gets the same variance), so a mesh's field depends on
        its seed alone. Meshes with amplitude 0 are skipped (zeros)."""
        seeds = np.asarray(seeds, dtype=np.int64)
        amplitude = np.asarray(amplitude, dtype=np.float64)
        mass, mask = self.mass, self.mask
        out = np.zeros((len(seeds), len(mass)))
        live = np.flatnonzero(amplitude != 0)
        if len(live) == 0:
            return out
        from ..spectral.threads import blas_threads

        w = np.sqrt(mass.mean() / mass)
        xi = np.stack([np.random.default_rng(int(seeds[b])).standard_normal(len(mass)) for b in live], axis=1)
        rhs = mass[:, None] * (xi * w[:, None])
        with blas_threads():  # SuperLU's small supernode kernels: one thread (5x faster on 2 busy cores)
            g = (self._s1.solve(rhs) - self._s2.solve(rhs)).T  # (len(live), N)
        wm = mass * mask * mask
        rms = np.sqrt((g * g) @ wm / wm.sum())
        out[live] = amplitude[live, None] * mask[None] * g / rms[:, None]
        return out


class DetailTemplate:
    """The neutral head with everything the detail needs, computed once (see module docstring).

    ``V`` (N,3) and ``F`` are the neutral ICT head; ``landmarks`` the 68 landmark vertex ids.
    """

    def __init__(self, V: np.ndarray, F: np.ndarray, landmarks: Sequence[int],
                 families: Sequence[WrinkleFamily] = FAMILIES):
        self.V = np.asarray(V, dtype=np.float64)
        self.F = np.asarray(F, dtype=np.int64)
        self.landmarks = np.asarray(landmarks, dtype=np.int64)
        if len(self.landmarks) != 68 or self.landmarks.max() >= len(self.V):
            raise SpectralMeshError("the ICT landmark list must hold 68 vertex ids inside the head region")
        self.families = tuple(families)
        self.normals = vertex_normals(self.V, self.F)
        lm = self.V[self.landmarks]
        self.keepouts = {k: ko.factor(self.V, lm) for k, ko in KEEPOUTS.items()}
        self.frames = {f.name: _frame(f, self.V, self.normals, lm, self.keepouts) for f in self.families}

    @property
    def n_vertices(self) -> int:
        return len(self.V)

    # ------------------------------------------------------------------ wrinkles (pure numpy)

    def family_heights(self, fam: WrinkleFamily, amplitude, wavelength, phase, orientation_deg,
                       offset) -> tuple[np.ndarray, np.ndarray]:
        """(support ids (m,), heights (n, m)) of one family for n meshes (D1-D2).

        amplitude, wavelength (cm), phase (rad), orientation_deg (absolute across-angle) are (n,);
        offset (n, 2) cm in (t1, t2).
        """
        fr = self.frames[fam.name]
        a = np.asarray(amplitude, dtype=np.float64)[:, None]
        L = np.asarray(wavelength, dtype=np.float64)[:, None]
        ph = np.asarray(phase, dtype=np.float64)[:, None]
        th = np.radians(np.asarray(orientation_deg, dtype=np.float64))[:, None]
        off = np.asarray(offset, dtype=np.float64).reshape(-1, 2)
        u = fr.u0[None] - off[:, :1]
        v = fr.v0[None] - off[:, 1:]
        cs, sn = np.cos(th), np.sin(th)
        s = u * cs + v * sn
        ll = -u * sn + v * cs
        s = s - fam.curvature * ll * ll
        sig_s = fam.sigma_across * L if fam.across_per_wavelength else fam.sigma_across
        W = window((s / sig_s) ** 2 + (ll / fam.sigma_along) ** 2)
        h = -a * W * np.cos(2.0 * np.pi * s / L + ph) * fr.mask[None]
        return fr.support, h

    def wrinkle_heights(self, params: Mapping[str, Mapping[str, np.ndarray]], n: int) -> np.ndarray:
        """Sum of all families' heights (n, N); ``params[name]`` holds the family's factor arrays."""
        h = np.zeros((n, self.n_vertices))
        for fam in self.families:
            p = params[fam.name]
            ids, hf = self.family_heights(fam, p["amplitude"], p["wavelength"], p["phase"],
                                          p["orientation_deg"], p["offset"])
            h[:, ids] += hf
        return h

    # ------------------------------------------------------------------------ pores (sparse)

    @functools.cached_property
    def _pores(self) -> "BandNoise":
        from scipy.sparse.linalg import splu
        import scipy.sparse as sp

        from ..spectral.threads import blas_threads

        noise = BandNoise(self.V, self.F, PORE_WAVELENGTH)
        with blas_threads():  # M + t K is symmetric positive definite: symmetric ordering, no pivoting
            sm = splu(sp.csc_matrix(sp.diags(noise.mass) + PORE_MASK_TIME * noise.stiffness),
                      permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True})
        face = np.zeros(self.n_vertices)
        face[:min(FACE_VERTICES, self.n_vertices)] = 1.0
        smooth = sm.solve(noise.mass * face)
        mask = smoothstep((smooth - 0.2) / 0.6)
        for k in ("eye_L", "eye_R", "mouth"):
            mask = mask * self.keepouts[k]
        noise.mask = mask
        return noise

    @property
    def pore_mask(self) -> np.ndarray:
        """(N,) where pores are: smoothed face range x eye and lip keep-outs."""
        return self._pores.mask

    def pore_heights(self, seeds: np.ndarray, amplitude: np.ndarray) -> np.ndarray:
        """(n, N) band-limited noise (D3), RMS ``amplitude`` (cm) over the pore mask, per-mesh seed
        (:meth:`BandNoise.heights`)."""
        return self._pores.heights(seeds, amplitude)

    def geometry_json(self) -> dict:
        """The families' specs and frames, for the manifest (documentation; not read back)."""
        return {f.name: {**f.to_json(), **self.frames[f.name].to_json()} for f in self.families}


def read_landmarks(model_dir: str | Path) -> list[int]:
    """The 68 landmark vertex ids of ICT's ``vertex_indices.json`` (``idx_to_landmark_verts``)."""
    p = Path(model_dir) / "vertex_indices.json"
    if not p.is_file():
        raise SpectralMeshError(f"{p}: missing (ICT's landmark list is needed to place the wrinkle families)")
    try:
        lm = json.loads(p.read_text())["idx_to_landmark_verts"]
    except (ValueError, KeyError) as e:
        raise SpectralMeshError(f"{p}: no landmark list 'idx_to_landmark_verts' ({e})") from None
    return [int(i) for i in lm]
