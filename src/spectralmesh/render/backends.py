"""Headless, smooth-shaded mesh rendering on CPU: pyrender (OpenGL via EGL/OSMesa) or numpy.

``backend="pyrender"`` uses pyrender's OffscreenRenderer. Unless ``PYOPENGL_PLATFORM`` is already
set, this module selects ``egl`` *before* OpenGL is imported; with Mesa's EGL (llvmpipe) this
needs no display and no GPU. ``backend="numpy"`` is a vectorised z-buffer rasteriser with
per-pixel (Phong) interpolation of vertex normals and colours, supersampled for anti-aliasing.
``backend="auto"`` (default) takes the environment variable ``SPECTRALMESH_RENDER_BACKEND``
(``pyrender`` or ``numpy``; any other value is refused in one line) and without it uses pyrender
when a probe render in a subprocess succeeds (a broken GL stack can crash the process instead of
raising). When pyrender is unavailable, or fails with an OpenGL/EGL error at run time, the process
renders with numpy from then on and says so once (a ``RuntimeWarning`` naming the backend and the
reason; :func:`backend_in_use` gives the same). An error of any other kind is a bug and is raised.
Both backends share the camera
(:class:`~spectralmesh.render.camera.Framing`) and the light rig, so framing is identical.
"""
from __future__ import annotations

import os
import subprocess
import sys
import warnings

import numpy as np

from ..errors import SpectralMeshError
from ..geometry.normals import vertex_normals

from .camera import Framing, resolve_framing

BACKENDS = ("auto", "pyrender", "numpy")
ENV_VAR = "SPECTRALMESH_RENDER_BACKEND"
BASE_COLOR = (0.74, 0.74, 0.74)
BACKGROUND = (1.0, 1.0, 1.0)
# light rig in camera coordinates: (direction towards the light, strength); plus ambient
LIGHTS = (
    (np.array([-0.45, 0.55, 1.0]), 0.80),  # key: upper left, in front
    (np.array([0.70, 0.05, 0.70]), 0.30),  # fill: right
    (np.array([0.0, -0.60, 0.80]), 0.12),  # bounce from below
)
AMBIENT = 0.10
SPECULAR = 0.06
SHININESS = 24.0

_STATE: dict = {"auto": None, "renderers": {}}


# --------------------------------------------------------------------------------------- shared

def srgb_to_linear(c: np.ndarray) -> np.ndarray:
    c = np.clip(c, 0.0, 1.0)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def _vertex_colors(colors, n: int, base_color) -> np.ndarray:
    """(N,3) sRGB floats in [0,1] from None, a single colour or per-vertex colours (float/uint8)."""
    if colors is None:
        return np.tile(np.asarray(base_color, dtype=np.float64)[:3], (n, 1))
    c = np.asarray(colors)
    scale = 255.0 if c.dtype == np.uint8 else 1.0
    c = c.astype(np.float64) / scale
    if c.ndim == 1:
        return np.tile(c[:3], (n, 1))
    if c.shape[0] != n:
        raise SpectralMeshError(f"colors must have one row per vertex ({n}), got {c.shape}")
    return c[:, :3]


def _world_lights(framing: Framing):
    R = framing.rotation
    return [(R @ (d / np.linalg.norm(d)), s) for d, s in LIGHTS]


# --------------------------------------------------------------------------------------- pyrender

def _import_pyrender():
    if "OpenGL" not in sys.modules:
        os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    import pyrender  # noqa: WPS433 (deliberately lazy)

    return pyrender


def _pyrender_renderer(width: int, height: int):
    pyrender = _import_pyrender()
    key = (width, height)
    r = _STATE["renderers"].get(key)
    if r is None:
        r = pyrender.OffscreenRenderer(width, height)
        _STATE["renderers"][key] = r
    return r


def render_pyrender(V, F, colors, framing: Framing, size, background=BACKGROUND) -> np.ndarray:
    """Render with pyrender's OffscreenRenderer (PBR, 4x MSAA): (H,W,3) uint8."""
    pyrender = _import_pyrender()
    W, H = size
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    lin = srgb_to_linear(colors)  # pyrender shades in linear space and gamma-encodes the output
    prim = pyrender.Primitive(
        positions=V.astype(np.float32), normals=vertex_normals(V, F).astype(np.float32),
        indices=F.astype(np.uint32), color_0=np.c_[lin, np.ones(len(V))].astype(np.float32),
        material=pyrender.MetallicRoughnessMaterial(
            baseColorFactor=[1.0, 1.0, 1.0, 1.0], metallicFactor=0.0, roughnessFactor=0.65,
            doubleSided=True),
        mode=4,  # GL_TRIANGLES
    )
    scene = pyrender.Scene(bg_color=[float(b) for b in background] + [1.0],
                           ambient_light=[AMBIENT] * 3)
    scene.add(pyrender.Mesh([prim]))
    cam = pyrender.PerspectiveCamera(yfov=framing.yfov, aspectRatio=W / H, znear=framing.znear,
                                     zfar=framing.zfar)
    scene.add(cam, pose=framing.pose())
    for d, s in _world_lights(framing):
        # a directional light shines along its pose's -z: put +z on the direction towards it
        z = d
        x = np.cross([0.0, 1.0, 0.0], z)
        if np.linalg.norm(x) < 1e-6:
            x = np.array([1.0, 0.0, 0.0])
        x /= np.linalg.norm(x)
        pose = np.eye(4)
        pose[:3, :3] = np.stack([x, np.cross(z, x), z], axis=1)
        # pyrender's diffuse BRDF is albedo/pi * intensity * n.l
        scene.add(pyrender.DirectionalLight(color=np.ones(3), intensity=float(s * np.pi)), pose=pose)
    color, _ = _pyrender_renderer(W, H).render(scene)
    return np.ascontiguousarray(color[..., :3])


# --------------------------------------------------------------------------------------- numpy

def _rasterise(px: np.ndarray, depth: np.ndarray, F: np.ndarray, W: int, H: int, znear: float,
               max_fragments: int = 4_000_000):
    """Z-buffer: covered pixel ids (M,), their nearest face (M,), perspective-correct barycentrics (M,3).

    Barycentrics b0, b1 and the inverse depth 1/z are affine in screen space, so each is
    evaluated per candidate pixel (pixel centres in each triangle's bounding box) as
    base + a * dx + b * dy from per-triangle coefficients; the nearest inside fragment wins.
    """
    tri = px[F]  # (T,3,2)
    dz = depth[F]  # (T,3)
    x0, y0 = tri[:, 0, 0], tri[:, 0, 1]
    x1, y1 = tri[:, 1, 0], tri[:, 1, 1]
    x2, y2 = tri[:, 2, 0], tri[:, 2, 1]
    area = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)
    xmin = np.maximum(np.ceil(tri[:, :, 0].min(axis=1)), 0)
    xmax = np.minimum(np.floor(tri[:, :, 0].max(axis=1)), W - 1)
    ymin = np.maximum(np.ceil(tri[:, :, 1].min(axis=1)), 0)
    ymax = np.minimum(np.floor(tri[:, :, 1].max(axis=1)), H - 1)
    nx = (xmax - xmin + 1).astype(np.int64)
    ny = (ymax - ymin + 1).astype(np.int64)
    ok = (np.abs(area) > 1e-12) & (nx > 0) & (ny > 0) & (dz.min(axis=1) > znear)
    tids = np.flatnonzero(ok)
    zbuf = np.full(W * H, -np.inf, dtype=np.float32)
    win_face = np.full(W * H, -1, dtype=np.int64)
    win_b = np.zeros((W * H, 2), dtype=np.float32)
    if len(tids) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 3))
    inv = 1.0 / area[tids]
    x0, y0, x1, y1, x2, y2 = (v[tids] for v in (x0, y0, x1, y1, x2, y2))
    # b0 = (A0 x + B0 y + C0)/area (vertex 0's weight), b1 likewise, b2 = 1 - b0 - b1
    A0, B0, C0 = (y1 - y2) * inv, (x2 - x1) * inv, (x1 * y2 - x2 * y1) * inv
    A1, B1, C1 = (y2 - y0) * inv, (x0 - x2) * inv, (x2 * y0 - x0 * y2) * inv
    r0, r1, r2 = (1.0 / dz[tids, k] for k in range(3))
    AZ, BZ = A0 * (r0 - r2) + A1 * (r1 - r2), B0 * (r0 - r2) + B1 * (r1 - r2)
    CZ = C0 * (r0 - r2) + C1 * (r1 - r2) + r2
    ox, oy = xmin[tids], ymin[tids]
    # per-triangle coefficient columns (contiguous float32: cheap 1-D gathers per candidate)
    k0, k1, kz = (np.ascontiguousarray(np.stack(v, 0).astype(np.float32)) for v in (
        (A0 * ox + B0 * oy + C0, A0, B0), (A1 * ox + B1 * oy + C1, A1, B1), (AZ * ox + BZ * oy + CZ, AZ, BZ)))
    pix0 = (oy * W + ox).astype(np.int64)
    w_all = nx[tids]
    counts = w_all * ny[tids]
    csum = np.cumsum(counts)
    bounds = np.searchsorted(csum, np.arange(max_fragments, csum[-1], max_fragments))
    eps = np.float32(-1e-5)
    for sl in np.split(np.arange(len(tids)), bounds):
        if len(sl) == 0:
            continue
        cnt = counts[sl]
        t = np.repeat(sl, cnt)
        local = np.arange(len(t), dtype=np.int64) - np.repeat(np.cumsum(cnt) - cnt, cnt)
        ly, lx = np.divmod(local, w_all[t])
        fx, fy = lx.astype(np.float32), ly.astype(np.float32)
        b0 = k0[0][t] + k0[1][t] * fx + k0[2][t] * fy
        b1 = k1[0][t] + k1[1][t] * fx + k1[2][t] * fy
        inside = np.flatnonzero((b0 >= eps) & (b1 >= eps) & (b0 + b1 <= 1 - eps))
        t, fx, fy, b0, b1 = t[inside], fx[inside], fy[inside], b0[inside], b1[inside]
        iz = kz[0][t] + kz[1][t] * fx + kz[2][t] * fy
        pid = pix0[t] + ly[inside] * W + lx[inside]
        np.maximum.at(zbuf, pid, iz)
        win = np.flatnonzero(iz >= zbuf[pid])
        pid = pid[win]
        win_face[pid] = tids[t[win]]
        win_b[pid, 0] = b0[win]
        win_b[pid, 1] = b1[win]
    # perspective-correct barycentrics of the winners: q_k = b_k / z_k, normalised
    hit = np.flatnonzero(win_face >= 0)
    faces = win_face[hit]
    fz = dz[faces]
    bb = win_b[hit].astype(np.float64)
    q = np.stack([bb[:, 0] / fz[:, 0], bb[:, 1] / fz[:, 1], (1.0 - bb[:, 0] - bb[:, 1]) / fz[:, 2]], axis=1)
    q = np.clip(q, 0.0, None)
    return hit, faces, q / np.maximum(q.sum(axis=1, keepdims=True), 1e-300)


def render_numpy(V, F, colors, framing: Framing, size, background=BACKGROUND, ssaa: int = 2) -> np.ndarray:
    """Vectorised z-buffer rasteriser with Phong shading of interpolated normals: (H,W,3) uint8.

    Shading (linear light, then gamma 1/2.2 like pyrender): albedo * (ambient + sum_k s_k max(0, n.l_k))
    + a small Blinn-Phong highlight, with the light rig of :data:`LIGHTS` fixed to the camera.
    Rendered at ``ssaa`` x the size and box-filtered (anti-aliasing).
    """
    W, H = size
    s = max(int(ssaa), 1)
    Ws, Hs = W * s, H * s
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    px, depth = framing.project(V, Ws, Hs)
    hit, hit_face, hit_bary = _rasterise(px, depth, F, Ws, Hs, framing.znear * 0.5)
    bg = srgb_to_linear(np.asarray(background, dtype=np.float64)).astype(np.float32)
    img = np.empty((Hs * Ws, 3), dtype=np.float32)
    img[:] = bg
    if len(hit):
        fv = F[hit_face]  # (M,3)
        b = hit_bary.astype(np.float32)
        b0, b1, b2 = b[:, 0:1], b[:, 1:2], b[:, 2:3]
        vn = vertex_normals(V, F).astype(np.float32)
        n = vn[fv[:, 0]] * b0 + vn[fv[:, 1]] * b1 + vn[fv[:, 2]] * b2
        n /= np.maximum(np.sqrt(np.einsum("ij,ij->i", n, n)), 1e-12)[:, None]
        # back faces (inside of eye sockets / mouth) keep their normal and get ambient light
        # only, as in pyrender: the holes read as dark openings. The camera is far compared with
        # the mesh, so one view direction (hence one half-vector per light) serves every pixel.
        lin = srgb_to_linear(colors).astype(np.float32)
        if np.all(lin == lin[:1]):
            albedo = lin[:1]
        else:
            albedo = lin[fv[:, 0]] * b0 + lin[fv[:, 1]] * b1 + lin[fv[:, 2]] * b2
        view = framing.rotation[:, 2]
        diffuse = np.full(len(hit), AMBIENT, dtype=np.float32)
        spec = np.zeros(len(hit), dtype=np.float32)
        for d, strength in _world_lights(framing):
            ndl = np.clip(n @ d.astype(np.float32), 0.0, None)
            diffuse += np.float32(strength) * ndl
            h = (view + d) / np.linalg.norm(view + d)
            ndh = np.clip(n @ h.astype(np.float32), 0.0, None)
            spec += np.float32(strength * SPECULAR) * ndh ** np.float32(SHININESS) * (ndl > 0)
        img[hit] = albedo * diffuse[:, None] + spec[:, None]
    img = img.reshape(Hs, Ws, 3)
    if s > 1:
        acc = np.zeros((H, W, 3), dtype=np.float32)
        for dy in range(s):
            for dx in range(s):
                acc += img[dy::s, dx::s]
        img = acc / (s * s)
    out = np.clip(img, 0.0, 1.0) ** np.float32(1.0 / 2.2)
    return (out * 255.0 + 0.5).astype(np.uint8)


# --------------------------------------------------------------------------------------- selection

_PROBE = (
    "import os; os.environ.setdefault('PYOPENGL_PLATFORM', 'egl');"
    "import numpy as np, pyrender;"
    "s = pyrender.Scene();"
    "s.add(pyrender.Mesh([pyrender.Primitive(positions=np.array([[0,0,0],[1,0,0],[0,1,0]], np.float32),"
    " indices=np.array([[0,1,2]], np.uint32), mode=4)]));"
    "s.add(pyrender.PerspectiveCamera(yfov=1.0), pose=np.array([[1,0,0,0],[0,1,0,0],[0,0,1,3],[0,0,0,1.]]));"
    "c, _ = pyrender.OffscreenRenderer(16, 16).render(s); print('ok', c.shape)"
)


def pyrender_available(timeout: float = 120.0) -> bool:
    """Whether an offscreen pyrender render works here (probed once, in a subprocess)."""
    if _STATE["auto"] is None:
        env = dict(os.environ)
        env.setdefault("PYOPENGL_PLATFORM", "egl")
        try:
            res = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True,
                                 timeout=timeout, env=env)
            _STATE["auto"] = res.returncode == 0 and "ok" in res.stdout
            _STATE["probe_error"] = (res.stderr or "").strip().splitlines()[-1:] if not _STATE["auto"] else []
        except (OSError, subprocess.SubprocessError) as e:
            _STATE["auto"] = False
            _STATE["probe_error"] = [repr(e)]
    return bool(_STATE["auto"])


def env_backend() -> str:
    """The backend named by ``SPECTRALMESH_RENDER_BACKEND`` ('auto' when unset or empty)."""
    v = os.environ.get(ENV_VAR, "").strip()
    if v in ("", "auto"):
        return "auto"
    if v not in ("pyrender", "numpy"):
        raise SpectralMeshError(f"{ENV_VAR}={v!r}: unknown render backend (pyrender or numpy)")
    return v


def _fall_back(reason: str) -> None:
    """Render with numpy from now on in this process; say so once, with the reason."""
    _STATE["auto"] = False
    _STATE["why"] = reason
    if not _STATE.get("warned"):
        _STATE["warned"] = True
        warnings.warn(f"rendering with the numpy rasteriser from now on, not pyrender: {reason} "
                      f"(set {ENV_VAR}=numpy to choose it, or =pyrender to make this an error)",
                      RuntimeWarning, stacklevel=3)


def resolve_backend(backend: str = "auto") -> str:
    """'pyrender' or 'numpy' for a requested backend ('auto': the environment variable, else a GL
    probe once per process)."""
    if backend not in BACKENDS:
        raise SpectralMeshError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if backend == "auto":
        backend = env_backend()
    if backend != "auto":
        return backend
    if pyrender_available():
        return "pyrender"
    if not _STATE.get("why"):
        _STATE["why"] = "offscreen OpenGL is unavailable (probe: " + (
            " ".join(_STATE.get("probe_error", [])) or "no output") + ")"
    _fall_back(_STATE["why"])
    return "numpy"


def backend_in_use() -> tuple[str, str]:
    """(backend, why) that ``render_mesh(..., backend="auto")`` renders with now in this process."""
    which = resolve_backend("auto")
    if which == "pyrender":
        return which, "the offscreen OpenGL probe rendered"
    if env_backend() == "numpy":
        return which, f"{ENV_VAR}=numpy"
    return which, _STATE.get("why", "")


def _gl_errors() -> tuple[type[BaseException], ...]:
    """What a broken or missing GL stack raises at run time (OpenGL/EGL errors, a missing library)."""
    errs: tuple[type[BaseException], ...] = (ImportError, OSError, RuntimeError)
    try:
        from OpenGL.error import Error as GLBase
    except ImportError:
        return errs
    return errs + (GLBase,)


def render_mesh(V, F, view="front", colors=None, framing: Framing | None = None,
                size: tuple[int, int] = (512, 512), backend: str = "auto", background=BACKGROUND,
                base_color=BASE_COLOR) -> np.ndarray:
    """Smooth-shaded render of a triangle mesh: (H,W,3) uint8 with ``size = (width, height)``.

    ``colors``: None (uniform ``base_color``), one colour, or per-vertex (N,3) sRGB floats in
    [0,1] / uint8 (e.g. from :class:`~spectralmesh.render.colormap.ColorScale`). ``framing``
    fixes the camera for a whole figure (its own view is used, ``view`` is ignored); without it
    the camera frames this mesh alone from the preset ``view`` ('front', 'three_quarter', 'side'
    or an (azimuth, elevation) pair in degrees).
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    size = (int(size[0]), int(size[1]))
    fr = resolve_framing(V, view, framing, size)
    cols = _vertex_colors(colors, len(V), base_color)
    which = resolve_backend(backend)
    if which == "pyrender":
        try:
            return render_pyrender(V, F, cols, fr, size, background)
        except _gl_errors() as e:  # GL failed at run time: in "auto" mode a figure still gets drawn
            if backend != "auto" or env_backend() == "pyrender":
                raise
            _fall_back(f"pyrender failed at run time ({type(e).__name__}: {e})")
    return render_numpy(V, F, cols, fr, size, background)
