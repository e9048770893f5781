"""Figure grids of rendered meshes (paper Figures 4-5, 9, 10), composed with matplotlib (Agg).

Every tile of a figure is rendered with one shared :class:`~spectralmesh.render.camera.Framing`
(computed from the union of the figure's meshes unless given), so differences between tiles are
differences of shape, not of camera. Error heat-maps share one colour scale per metric, shown by
a colour bar: per-vertex L1 (|dx|+|dy|+|dz|, Section 7.1.1) and DAME [47] per edge averaged onto
vertices.
"""
from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from ..errors import SpectralMeshError

from .backends import render_mesh
from .camera import Framing
from .colormap import DEFAULT_CMAP, ColorScale

TILE = (256, 256)
OUTLINE_COLORS = {"green": "#2ca02c", "purple": "#8e44ad"}


def save_png(img: np.ndarray, path) -> Path:
    """Write an (H,W,3|4) uint8 image as PNG (parent folders created)."""
    from PIL import Image

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(np.ascontiguousarray(img)).save(path)
    return path


def _stack(meshes) -> list[np.ndarray]:
    return [np.asarray(m, dtype=np.float64) for m in meshes]


# Pixels per colour bar: gap, bar, tick labels such as 0.00014, and the label written along the bar.
BAR_W = 120


def figure_grid(tiles: Sequence[Sequence[np.ndarray | None]], row_labels: Sequence[str] | None = None,
                col_labels: Sequence[str] | None = None, title: str | None = None,
                outlines: Mapping[tuple[int, int], str] | None = None,
                colorbars: Sequence[ColorScale] = (), row_axis_label: str | None = None,
                col_axis_label: str | None = None, path=None, fontsize: int = 12) -> np.ndarray:
    """Compose a grid of equally sized tiles with labels, coloured outlines and colour bars.

    ``tiles[r][c]`` is an (H,W,3) uint8 image or None (blank). ``outlines`` maps (row, col) to a
    colour. Returns the figure as an (H,W,3) uint8 array; writes a PNG if ``path`` is given.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.colorbar import ColorbarBase
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure
    from matplotlib import colormaps

    nr = len(tiles)
    nc = max(len(r) for r in tiles)
    first = next(t for r in tiles for t in r if t is not None)
    th, tw = first.shape[:2]
    gap = 6
    left = (110 if row_labels is not None else 10) + (28 if row_axis_label else 0)
    top = (10 + (34 if title else 0) + (30 if col_labels is not None else 0) + (26 if col_axis_label else 0))
    right = 10 + BAR_W * len(colorbars)
    bottom = 10
    Wt = left + nc * tw + (nc - 1) * gap + right
    Ht = top + nr * th + (nr - 1) * gap + bottom
    dpi = 100
    fig = Figure(figsize=(Wt / dpi, Ht / dpi), dpi=dpi, facecolor="white")
    canvas = FigureCanvasAgg(fig)

    def box(x, y, w, h):  # pixel box (origin top-left) -> figure fraction rect
        return [x / Wt, 1 - (y + h) / Ht, w / Wt, h / Ht]

    outlines = dict(outlines or {})
    for r in range(nr):
        for c in range(nc):
            x = left + c * (tw + gap)
            y = top + r * (th + gap)
            ax = fig.add_axes(box(x, y, tw, th))
            ax.set_xticks([])
            ax.set_yticks([])
            img = tiles[r][c] if c < len(tiles[r]) else None
            if img is not None:
                ax.imshow(img, interpolation="nearest")
            else:
                ax.set_facecolor("white")
            color = outlines.get((r, c))
            for sp in ax.spines.values():
                sp.set_visible(color is not None)
                if color is not None:
                    sp.set_edgecolor(OUTLINE_COLORS.get(color, color))
                    sp.set_linewidth(4)
    if title:
        fig.text(0.5, 1 - 20 / Ht, title, ha="center", va="center", fontsize=fontsize + 2)
    if col_labels is not None:
        y = top - 16
        for c, lab in enumerate(col_labels):
            x = left + c * (tw + gap) + tw / 2
            fig.text(x / Wt, 1 - y / Ht, str(lab), ha="center", va="center", fontsize=fontsize)
    if col_axis_label:
        y = top - (30 if col_labels is not None else 0) - 14
        x = left + (nc * tw + (nc - 1) * gap) / 2
        fig.text(x / Wt, 1 - y / Ht, col_axis_label, ha="center", va="center", fontsize=fontsize + 1)
    if row_labels is not None:
        for r, lab in enumerate(row_labels):
            y = top + r * (th + gap) + th / 2
            fig.text((left - 8) / Wt, 1 - y / Ht, str(lab), ha="right", va="center", fontsize=fontsize)
    if row_axis_label:
        y = top + (nr * th + (nr - 1) * gap) / 2
        fig.text(14 / Wt, 1 - y / Ht, row_axis_label, ha="center", va="center", rotation=90,
                 fontsize=fontsize + 1)
    grid_h = nr * th + (nr - 1) * gap
    for k, sc in enumerate(colorbars):
        x = left + nc * tw + (nc - 1) * gap + 18 + BAR_W * k
        h = min(grid_h, max(th, 160))
        y = top + (grid_h - h) / 2
        cax = fig.add_axes(box(x, y, 16, h))
        ColorbarBase(cax, cmap=colormaps[sc.cmap], norm=Normalize(sc.vmin, sc.vmax))
        cax.tick_params(labelsize=fontsize - 3)
        cax.yaxis.get_offset_text().set_fontsize(fontsize - 3)
        if sc.label:  # beside the bar, along it: a title above would be cut at the figure's edge
            cax.set_ylabel(sc.label, fontsize=fontsize - 2, rotation=90, labelpad=6)
    canvas.draw()
    out = np.asarray(canvas.buffer_rgba())[..., :3].copy()
    if path is not None:
        save_png(out, path)
    return out


def figure_interpolation_grid(meshes, F, alphas: Sequence[float], betas: Sequence[float], view="front",
                              framing: Framing | None = None, size=TILE, backend: str = "auto",
                              endpoints: Mapping[tuple[int, int], str] | None = None,
                              title: str | None = None, path=None) -> np.ndarray:
    """The alpha x beta interpolation grid of Figure 9 (Eq. 10): rows beta, columns alpha.

    ``meshes[r][c]`` (or an array (len(betas), len(alphas), N, 3)) is the mesh decoded at
    (alpha = alphas[c], beta = betas[r]). ``endpoints`` outlines tiles, by default the two
    encoded subjects: (0, 0) green and (last, last) purple as in Figure 9.
    """
    rows = [_stack(r) for r in meshes]
    if len(rows) != len(betas) or any(len(r) != len(alphas) for r in rows):
        raise SpectralMeshError("meshes must be indexed [beta][alpha] with len(betas) x len(alphas) entries")
    fr = framing or Framing.from_meshes([m for r in rows for m in r], view=view, aspect=size[0] / size[1])
    tiles = [[render_mesh(m, F, framing=fr, size=size, backend=backend) for m in r] for r in rows]
    if endpoints is None:
        endpoints = {(0, 0): "green", (len(betas) - 1, len(alphas) - 1): "purple"}
    return figure_grid(tiles, row_labels=[f"β = {b:g}" for b in betas],
                       col_labels=[f"α = {a:g}" for a in alphas], outlines=endpoints, title=title,
                       row_axis_label="low-frequency weight β", col_axis_label="high-frequency weight α",
                       path=path)


def figure_edit_rows(rows, F, row_labels: Sequence[str] | None = None, col_labels: Sequence[str] | None = None,
                     view="front", framing: Framing | None = None, size=TILE, backend: str = "auto",
                     outlines: Mapping[tuple[int, int], str] | None = None, title: str | None = None,
                     path=None) -> np.ndarray:
    """Editing rows as in Figure 10: each row a sequence of edited meshes (e.g. one method or gamma).

    ``rows[r][c]`` is an (N,3) mesh; all rows share one framing.
    """
    rows = [_stack(r) for r in rows]
    fr = framing or Framing.from_meshes([m for r in rows for m in r], view=view, aspect=size[0] / size[1])
    tiles = [[render_mesh(m, F, framing=fr, size=size, backend=backend) for m in r] for r in rows]
    return figure_grid(tiles, row_labels=row_labels, col_labels=col_labels, outlines=outlines,
                       title=title, path=path)


def figure_reconstruction_rows(reference, reconstructions: Mapping[str, np.ndarray], F, view="front",
                               framing: Framing | None = None, size=TILE, backend: str = "auto",
                               row_labels: Sequence[str] | None = None, show_l1: bool = True,
                               show_dame: bool = True, l1_scale: ColorScale | None = None,
                               dame_scale: ColorScale | None = None, cmap: str = DEFAULT_CMAP,
                               title: str | None = None, path=None) -> np.ndarray:
    """Input / reconstruction / error rows as in Figures 4-5.

    ``reference`` is (N,3) or (R,N,3) ground truth; ``reconstructions`` maps a method name to
    meshes of the same shape. Row r shows the ground truth, then per method its reconstruction,
    its per-vertex L1 heat-map and its DAME heat-map (per-edge DAME averaged onto vertices), both
    drawn on the reconstruction. Scales are shared by the whole figure (default 0 .. the 99th
    percentile of all values) and drawn as colour bars.
    """
    from ..metrics import dame_per_vertex, l1_per_vertex

    ref = np.asarray(reference, dtype=np.float64)
    ref = ref[None] if ref.ndim == 2 else ref
    recs = {k: (np.asarray(v, dtype=np.float64)[None] if np.ndim(v) == 2 else np.asarray(v, dtype=np.float64))
            for k, v in reconstructions.items()}
    for k, v in recs.items():
        if v.shape != ref.shape:
            raise SpectralMeshError(f"reconstruction {k!r} has shape {v.shape}, reference {ref.shape}")
    l1v = {k: l1_per_vertex(v, ref) for k, v in recs.items()} if show_l1 else {}
    dmv = {k: dame_per_vertex(v, ref, F) for k, v in recs.items()} if show_dame else {}
    if show_l1 and l1_scale is None:
        l1_scale = ColorScale.from_values(list(l1v.values()), cmap=cmap, label="L1")
    if show_dame and dame_scale is None:
        dame_scale = ColorScale.from_values(list(dmv.values()), cmap=cmap, label="DAME (rad)")
    everything = [ref] + list(recs.values())
    fr = framing or Framing.from_meshes(np.concatenate(everything).reshape(-1, 3), view=view,
                                        aspect=size[0] / size[1])
    tiles, cols = [], ["ground truth"]
    for name in recs:
        cols.append(name)
        if show_l1:
            cols.append(f"{name}: L1")
        if show_dame:
            cols.append(f"{name}: DAME")
    for r in range(len(ref)):
        row = [render_mesh(ref[r], F, framing=fr, size=size, backend=backend)]
        for name, v in recs.items():
            row.append(render_mesh(v[r], F, framing=fr, size=size, backend=backend))
            if show_l1:
                row.append(render_mesh(v[r], F, framing=fr, size=size, backend=backend,
                                       colors=l1_scale.colors(l1v[name][r])))
            if show_dame:
                row.append(render_mesh(v[r], F, framing=fr, size=size, backend=backend,
                                       colors=dame_scale.colors(dmv[name][r])))
        tiles.append(row)
    bars = [s for s, on in ((l1_scale, show_l1), (dame_scale, show_dame)) if on]
    return figure_grid(tiles, row_labels=row_labels, col_labels=cols, colorbars=bars, title=title, path=path)


def figure_swap_rows(A, B, T, S, R_A, F, row_labels: Sequence[str] | None = None, view="front",
                     framing: Framing | None = None, size=TILE, backend: str = "auto", cmap: str = DEFAULT_CMAP,
                     title: str | None = None, path=None) -> np.ndarray:
    """Band-swap rows (issue 20): per pair A, B, the truth T, the transfer S, then |S - R_A| beside
    |T - A| (per-vertex displacement length, on **one** colour scale, drawn on A), so what the swap
    moved can be compared with what it should have moved. All (R, N, 3) in one frame."""
    A, B, T, S, R_A = (np.asarray(x, dtype=np.float64) for x in (A, B, T, S, R_A))
    if not (A.shape == B.shape == T.shape == S.shape == R_A.shape) or A.ndim != 3:
        raise SpectralMeshError("swap rows need A, B, T, S and R_A of one (R, N, 3) shape")
    moved = np.linalg.norm(S - R_A, axis=2)
    truth = np.linalg.norm(T - A, axis=2)
    scale = ColorScale.from_values([moved, truth], cmap=cmap, label="|displacement|")
    fr = framing or Framing.from_meshes(np.concatenate([A, B, T, S]).reshape(-1, 3), view=view,
                                        aspect=size[0] / size[1])
    tiles = []
    for r in range(len(A)):
        row = [render_mesh(m[r], F, framing=fr, size=size, backend=backend) for m in (A, B, T, S)]
        row += [render_mesh(A[r], F, framing=fr, size=size, backend=backend, colors=scale.colors(v[r]))
                for v in (moved, truth)]
        tiles.append(row)
    cols = ["A (shape)", "B (detail)", "truth T", "transfer S", "|S - R_A|: moved", "|T - A|: should move"]
    return figure_grid(tiles, row_labels=row_labels, col_labels=cols, colorbars=[scale], title=title, path=path)
