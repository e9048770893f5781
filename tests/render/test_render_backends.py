"""Headless rendering: both backends give a shaded, framed face; cameras agree between backends."""
import warnings

import numpy as np
import pytest

from spectralmesh.data.ict import load_template
from spectralmesh.render import (
    Framing, VIEWS, pyrender_available, render_mesh, render_numpy, resolve_backend,
)
from spectralmesh.errors import SpectralMeshError
from spectralmesh.render import backends as B

SIZE = (192, 192)


@pytest.fixture(scope="module")
def head():
    return load_template()


def _backends():
    out = ["numpy"]
    if pyrender_available():
        out.append("pyrender")
    return out


def foreground(img, bg=255):
    return np.any(img < bg - 3, axis=-1)


@pytest.mark.parametrize("backend", _backends())
def test_face_is_shaded_and_solid(head, backend):
    V, F = head
    img = render_mesh(V, F, view="front", size=SIZE, backend=backend)
    assert img.shape == (SIZE[1], SIZE[0], 3) and img.dtype == np.uint8
    fg = foreground(img)
    assert 0.2 < fg.mean() < 0.8  # not blank, not all mesh
    lum = img.mean(axis=-1)
    face = lum[fg]
    assert face.std() > 12 and np.ptp(face) > 80  # shaded, not flat
    assert len(np.unique(face.astype(int))) > 60
    # solid surface, not a point cloud: a patch on the forehead/cheeks is entirely covered
    ys, xs = np.nonzero(fg)
    cy, cx = int(np.median(ys)), int(np.median(xs))
    assert fg[cy - 10:cy + 10, cx - 10:cx + 10].all()
    # smooth shading: neighbouring face pixels differ little compared with the overall range
    inner = fg & np.roll(fg, 1, 0) & np.roll(fg, 1, 1)
    grad = np.abs(np.diff(lum, axis=1))[inner[:, 1:]]
    assert np.median(grad) < 3


@pytest.mark.parametrize("view", sorted(VIEWS))
def test_presets_frame_the_head(head, view):
    V, F = head
    img = render_mesh(V, F, view=view, size=SIZE, backend="numpy")
    ys, xs = np.nonzero(foreground(img))
    h = ys.max() - ys.min() + 1
    assert h > 0.8 * SIZE[1]  # fills the frame vertically (margin 6%)
    assert ys.min() > 0 and ys.max() < SIZE[1] - 1 and xs.min() > 0 and xs.max() < SIZE[0] - 1
    assert abs((xs.min() + xs.max()) / 2 - SIZE[0] / 2) < 0.2 * SIZE[0]


def test_front_view_looks_at_the_face(head):
    V, F = head
    fr = Framing.from_meshes(V, "front")
    assert fr.rotation[:, 2] @ [0, 0, 1] == pytest.approx(1.0)  # camera on +Z, face looks +Z
    side = Framing.from_meshes(V, "side")
    assert side.rotation[:, 2] @ [1, 0, 0] == pytest.approx(1.0)
    assert fr.rotation[:, 1] @ [0, 1, 0] == pytest.approx(1.0)  # Y up


def test_shared_framing_and_projection(head):
    V, F = head
    moved = V + [4.0, 0.0, 0.0]
    fr = Framing.from_meshes([V, moved], "front")
    for M in (V, moved):
        px, depth = fr.project(M, *SIZE)
        assert (depth > 0).all()
        assert px.min() >= -0.5 and px.max() <= SIZE[0] - 0.5
    a = foreground(render_mesh(V, F, framing=fr, size=SIZE, backend="numpy"))
    b = foreground(render_mesh(moved, F, framing=fr, size=SIZE, backend="numpy"))
    assert a.sum() == pytest.approx(b.sum(), rel=0.05)
    assert np.nonzero(b)[1].mean() > np.nonzero(a)[1].mean() + 10  # moved right in the image


def test_square_silhouette_matches_projection():
    # an analytic check of the rasteriser: pixel centres inside the projected square are covered
    V = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], float)
    F = np.array([[0, 1, 2], [0, 2, 3]])
    fr = Framing.from_meshes(V * 1.5, "front")
    img = render_numpy(V, F, np.full((4, 3), 0.5), fr, (64, 64), ssaa=1)
    px, _ = fr.project(V, 64, 64)
    x0, x1 = px[:, 0].min(), px[:, 0].max()
    y0, y1 = px[:, 1].min(), px[:, 1].max()
    yy, xx = np.mgrid[0:64, 0:64]
    expected = (xx >= x0) & (xx <= x1) & (yy >= y0) & (yy <= y1)
    got = foreground(img)
    assert (got != expected).sum() <= 2 * 64 * 0.05  # only boundary pixels may differ
    assert got[32, 32]


@pytest.mark.skipif(not pyrender_available(), reason="offscreen OpenGL unavailable")
def test_backends_share_the_camera(head):
    V, F = head
    fr = Framing.from_meshes(V, "three_quarter")
    a = foreground(render_mesh(V, F, framing=fr, size=SIZE, backend="numpy"))
    b = foreground(render_mesh(V, F, framing=fr, size=SIZE, backend="pyrender"))
    iou = (a & b).sum() / (a | b).sum()
    assert iou > 0.97


def test_colors_and_uint8_colors(head):
    V, F = head
    red = render_mesh(V, F, colors=(1.0, 0.0, 0.0), size=(96, 96), backend="numpy")
    fg = foreground(red)
    assert red[fg][:, 0].mean() > 3 * red[fg][:, 1].mean()
    c8 = np.tile(np.array([0, 0, 255], np.uint8), (len(V), 1))
    blue = render_mesh(V, F, colors=c8, size=(96, 96), backend="numpy")
    assert blue[fg][:, 2].mean() > 3 * blue[fg][:, 0].mean()
    with pytest.raises(ValueError):
        render_mesh(V, F, colors=np.zeros((5, 3)), size=(32, 32), backend="numpy")


def test_auto_falls_back_with_warning(head, monkeypatch):
    V, F = head
    monkeypatch.setitem(B._STATE, "auto", False)
    monkeypatch.setitem(B._STATE, "warned", False)
    monkeypatch.delenv("SPECTRALMESH_RENDER_BACKEND", raising=False)
    with pytest.warns(RuntimeWarning, match="numpy"):
        assert resolve_backend("auto") == "numpy"
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # warned once only
        img = render_mesh(V, F, size=(48, 48))
    assert foreground(img).any()
    monkeypatch.setenv("SPECTRALMESH_RENDER_BACKEND", "numpy")
    assert resolve_backend("auto") == "numpy"
    with pytest.raises(ValueError):
        resolve_backend("vulkan")


@pytest.fixture
def fresh_state(monkeypatch):
    """The renderer's per-process choice, emptied for one test (restored after it)."""
    monkeypatch.setattr(B, "_STATE", {"auto": True, "renderers": {}})
    monkeypatch.delenv(B.ENV_VAR, raising=False)
    return B._STATE


def test_env_variable_chooses_and_refuses_unknown_values(fresh_state, monkeypatch):
    fresh_state["auto"] = False  # the probe would fail: the variable still decides
    monkeypatch.setenv(B.ENV_VAR, "pyrender")
    assert resolve_backend("auto") == "pyrender" and resolve_backend("numpy") == "numpy"
    monkeypatch.setenv(B.ENV_VAR, "numpy")
    assert resolve_backend("auto") == "numpy" and B.backend_in_use() == ("numpy", f"{B.ENV_VAR}=numpy")
    assert not fresh_state.get("warned")  # a choice, not a fallback: nothing to warn about
    monkeypatch.setenv(B.ENV_VAR, "vulkan")
    with pytest.raises(SpectralMeshError) as e:
        render_mesh(np.eye(3), np.array([[0, 1, 2]]), size=(8, 8))
    assert str(e.value) == f"{B.ENV_VAR}='vulkan': unknown render backend (pyrender or numpy)"
    monkeypatch.setenv(B.ENV_VAR, "")
    fresh_state["auto"] = True
    assert resolve_backend("auto") == "pyrender"


def test_gl_failure_at_run_time_falls_back_once_and_says_why(fresh_state, monkeypatch, head):
    V, F = head
    calls = []

    def broken(*a, **k):
        calls.append(1)
        raise RuntimeError("eglMakeCurrent failed")

    monkeypatch.setattr(B, "render_pyrender", broken)
    with pytest.warns(RuntimeWarning, match="numpy rasteriser from now on, not pyrender: pyrender failed at run "
                                            "time \\(RuntimeError: eglMakeCurrent failed\\)"):
        img = render_mesh(V, F, size=(48, 48))
    assert foreground(img).any() and len(calls) == 1
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # said once; pyrender is not tried again
        render_mesh(V, F, size=(48, 48))
    assert len(calls) == 1
    assert B.backend_in_use() == ("numpy", "pyrender failed at run time (RuntimeError: eglMakeCurrent failed)")


def test_gl_failure_is_an_error_when_pyrender_is_asked_for(fresh_state, monkeypatch, head):
    V, F = head
    monkeypatch.setattr(B, "render_pyrender", lambda *a, **k: (_ for _ in ()).throw(RuntimeError("no EGL")))
    with pytest.raises(RuntimeError, match="no EGL"):
        render_mesh(V, F, size=(32, 32), backend="pyrender")
    monkeypatch.setenv(B.ENV_VAR, "pyrender")
    with pytest.raises(RuntimeError, match="no EGL"):
        render_mesh(V, F, size=(32, 32))
    assert fresh_state["auto"] is True and not fresh_state.get("warned")


def test_a_bug_in_the_pyrender_path_is_not_hidden_by_the_fallback(fresh_state, monkeypatch, head):
    V, F = head
    monkeypatch.setattr(B, "render_pyrender", lambda *a, **k: (_ for _ in ()).throw(TypeError("bad argument")))
    with pytest.raises(TypeError, match="bad argument"):
        render_mesh(V, F, size=(32, 32))
    assert fresh_state["auto"] is True  # still pyrender for the next figure
