"""Camera presets and shared framing for figures (used by both render backends).

Meshes are assumed Y-up with the face looking +Z (ICT-FaceKit convention, units arbitrary).
A view is an (azimuth, elevation) in degrees: the camera sits at direction
d = (sin(az) cos(el), sin(el), cos(az) cos(el)) from the framed centre and looks back at it.
A :class:`Framing` fixes the camera (centre, distance, field of view) so that every tile of a
figure is rendered with the same camera, computed once from a reference mesh or the union of
all meshes of the figure.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..errors import SpectralMeshError

VIEWS: dict[str, tuple[float, float]] = {
    "front": (0.0, 0.0),
    "three_quarter": (35.0, 8.0),
    "side": (90.0, 0.0),
}
DEFAULT_YFOV_DEG = 20.0


def view_angles(view) -> tuple[float, float]:
    """(azimuth, elevation) in degrees of a preset name or an explicit pair."""
    if isinstance(view, str):
        key = view.replace("-", "_").replace(" ", "_").lower()
        if key not in VIEWS:
            raise SpectralMeshError(f"unknown view {view!r}; presets: {sorted(VIEWS)}")
        return VIEWS[key]
    az, el = view
    return float(az), float(el)


def view_rotation(view) -> np.ndarray:
    """Camera-to-world rotation (3,3), columns = camera x (right), y (up), z (towards camera)."""
    az, el = np.radians(view_angles(view))
    z = np.array([np.sin(az) * np.cos(el), np.sin(el), np.cos(az) * np.cos(el)])
    up = np.array([0.0, 1.0, 0.0])
    x = np.cross(up, z)
    if np.linalg.norm(x) < 1e-9:  # looking straight up/down
        x = np.array([1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=1)


@dataclass(frozen=True)
class Framing:
    """A fixed perspective camera: ``pose`` (camera-to-world, OpenGL: looks down -z), ``yfov``."""

    view: tuple[float, float]
    center: np.ndarray
    distance: float
    yfov: float  # radians
    aspect: float  # width / height the framing was computed for
    znear: float
    zfar: float

    @classmethod
    def from_meshes(cls, meshes: Sequence[np.ndarray] | np.ndarray, view="front", aspect: float = 1.0,
                    margin: float = 1.06, yfov_deg: float = DEFAULT_YFOV_DEG) -> "Framing":
        """Frame the union bounding box (in the view's camera axes) of all ``meshes``.

        ``meshes`` is one (N,3) array, a (B,N,3) stack or a list of (N_i,3) arrays.
        """
        if isinstance(meshes, np.ndarray) and meshes.ndim == 2:
            pts = meshes
        else:
            pts = np.concatenate([np.asarray(m, dtype=np.float64).reshape(-1, 3) for m in meshes])
        pts = np.asarray(pts, dtype=np.float64).reshape(-1, 3)
        if len(pts) == 0:
            raise SpectralMeshError("no vertices to frame")
        R = view_rotation(view)
        q = pts @ R  # camera-axis coordinates (rotation only)
        lo, hi = q.min(axis=0), q.max(axis=0)
        half = np.maximum(0.5 * (hi - lo), 1e-9)
        center = R @ (0.5 * (lo + hi))
        yfov = np.radians(yfov_deg)
        h = max(half[1], half[0] / aspect) * margin
        distance = half[2] + h / np.tan(yfov / 2)
        znear = max(distance - 2.0 * half[2] - h, 1e-3 * distance)
        zfar = distance + 2.0 * half[2] + h
        return cls(view=view_angles(view), center=center, distance=float(distance), yfov=float(yfov),
                   aspect=float(aspect), znear=float(znear), zfar=float(zfar))

    @property
    def rotation(self) -> np.ndarray:
        return view_rotation(self.view)

    @property
    def eye(self) -> np.ndarray:
        return self.center + self.distance * self.rotation[:, 2]

    def pose(self) -> np.ndarray:
        """4x4 camera-to-world matrix (OpenGL convention)."""
        M = np.eye(4)
        M[:3, :3] = self.rotation
        M[:3, 3] = self.eye
        return M

    def project(self, V: np.ndarray, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates (N,2) (x right, y down, pixel centres at integers) and depth (N,)."""
        cam = (np.asarray(V, dtype=np.float64) - self.eye) @ self.rotation
        depth = -cam[:, 2]
        t = np.tan(self.yfov / 2)
        asp = width / height
        safe = np.where(depth > 1e-12, depth, 1e-12)
        xn = cam[:, 0] / (safe * t * asp)
        yn = cam[:, 1] / (safe * t)
        px = (xn + 1.0) * 0.5 * width - 0.5
        py = (1.0 - yn) * 0.5 * height - 0.5
        return np.stack([px, py], axis=1), depth


def resolve_framing(V: np.ndarray, view, framing: Framing | None, size: tuple[int, int]) -> Framing:
    """The given framing, or one computed from ``V`` alone for ``view`` and the image aspect."""
    if framing is not None:
        return framing
    return Framing.from_meshes(V, view=view, aspect=size[0] / size[1])
