"""Figures and tables of the applications (paper 7.2-7.3), shared by the demo and the evaluation reports.

* :func:`interpolation_figures`: the alpha x beta grid of eq. 10 per model (Figure 9) and eq. 11;
* :func:`edit_figures`: one band's code resampled, the other kept (Figure 10), with heat maps of
  the change on one colour scale per band;
* :func:`disentanglement_rows`: the energy share of an edit's change in the other band;
* :func:`diversity_rows`: how far samples lie from the mean head, against the data;
* :func:`swap_figures`: band swaps against the generator's truth (A, B, T, S, |S - R_A|, |T - A|);
* :func:`render_detail_figure`: ict-multi meshes with and without their wrinkles and pores.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

TILE = (220, 260)


def scaled(tile: tuple[int, int], scale: float) -> tuple[int, int]:
    """A figure tile (width, height) times ``scale`` (at least 32 pixels a side): smaller reports."""
    import math

    from ..errors import SpectralMeshError

    if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not math.isfinite(scale) or scale <= 0:
        raise SpectralMeshError(f"tile_scale {scale!r}: must be a number > 0")
    return (max(32, round(tile[0] * scale)), max(32, round(tile[1] * scale)))


def interpolation_figures(models: dict[str, object], A: np.ndarray, B: np.ndarray, steps: int, figs: Path,
                          tile=TILE) -> list[tuple[Path, str]]:
    from ..apps.interpolate import interpolation_grid, vertex_interpolation
    from ..render import Framing, figure_grid, figure_interpolation_grid, render_mesh

    out = []
    fr = Framing.from_meshes([A, B], view="front", aspect=tile[0] / tile[1])
    F = next(iter(models.values())).faces
    for label, m in models.items():
        grid, al, be = interpolation_grid(m, A, B, steps=steps)
        p = figs / f"interpolation_{_slug(label)}.png"
        figure_interpolation_grid(grid, F, al, be, framing=fr, size=tile, path=p,
                                  title=f"{label}: rows beta (low band), columns alpha (high band)")
        out.append((p, f"{label}. Green: decoding of A, purple: decoding of B (eq. 10)."))
    lin = vertex_interpolation(A, B, steps)
    p = figs / "interpolation_vertex.png"
    figure_grid([[render_mesh(v, F, framing=fr, size=tile) for v in lin]],
                col_labels=[f"delta={d:.2f}" for d in np.linspace(0, 1, steps)], row_labels=["eq. 11"],
                title="vertex-space interpolation", path=p)
    out.append((p, "Eq. 11: linear interpolation in vertex space gives only one path."))
    return out


def swap_figures(models: dict[str, object], dataset, names: list[str], figs: Path, n_rows: int = 2,
                 tile=(260, 300), zoom: bool = False) -> list[tuple[Path, str]]:
    """Per model one figure of band swaps of test pairs (eval/swap.py's pairs), the ``n_rows``
    pairs whose true detail change |T - A| is largest: A, B, the truth T, the transfer S, and
    |S - R_A| beside |T - A| on one colour scale."""
    from ..apps.transfer import transfer
    from ..eval.swap import swap_pairs, swap_truth
    from ..render import Framing
    from ..render.figures import figure_swap_rows

    pairs = swap_pairs(names)
    A, B, T = swap_truth(dataset, pairs)
    out = []
    for label, m in models.items():
        fr = m.frame
        Aa, Ba, Ta = fr.align(A)[0], fr.align(B)[0], fr.align(T)[0]
        pick = np.argsort(-np.linalg.norm((Ta - Aa).reshape(len(Aa), -1), axis=1))[:n_rows]
        S = transfer(m, Aa[pick], Ba[pick])
        R = m.reconstruct(Aa[pick])
        X = Aa[pick[0]]
        if zoom:  # the upper front of the head (forehead, eyes): where the wrinkles show at this size
            up, front = X[:, 1] > np.quantile(X[:, 1], 0.62), X[:, 2] > np.quantile(X[:, 2], 0.45)
            X = X[up & front]
        framing = Framing.from_meshes(X, view="front", aspect=tile[0] / tile[1])
        p = figs / f"swap_{_slug(label)}.png"
        figure_swap_rows(Aa[pick], Ba[pick], Ta[pick], S, R, m.faces, framing=framing, size=tile, path=p,
                         row_labels=[f"{pairs[i][0][-3:]}+{pairs[i][1][-3:]}" for i in pick],
                         title=f"{label}: A's low code with B's high code")
        out.append((p, f"{label}: detail transfer. The last two columns share one colour scale: what the swap "
                       "moved (|S - R_A|) beside what it should move (|T - A|)."))
    return out


def edit_figures(models: dict[str, object], A0: np.ndarray, n: int, seed: int, figs: Path,
                 tile=TILE) -> list[tuple[Path, str]]:
    """Per model and band: the reconstruction, ``n`` edits (that band's code drawn anew from the
    training codes' Gaussian) and heat maps of |change| on one scale per band."""
    from ..apps.edit import edit
    from ..render import ColorScale, Framing, figure_grid, render_mesh

    fr = Framing.from_meshes([A0], view="three_quarter", aspect=tile[0] / tile[1])
    edits, bases = {}, {}
    for label, m in models.items():
        bases[label] = m.reconstruct(A0[None])[0]
        for band in m.bands:
            edits[label, band] = edit(m, A0, band, resample=True, seed=seed, n=n)
    bands = sorted({b for _, b in edits})
    scales = {}
    for band in bands:
        ch = [np.linalg.norm(E - bases[label], axis=-1) for (label, b), E in edits.items() if b == band]
        vmax = float(np.percentile(np.concatenate([c.ravel() for c in ch]), 99)) or 1e-6
        scales[band] = ColorScale.from_values([np.zeros(1), np.full(1, vmax)], label=f"|change|, {band} edits (cube)",
                                              vmax=vmax)
    out = []
    for (label, band), E in edits.items():
        base, scale = bases[label], scales[band]
        faces = models[label].faces
        tiles = [render_mesh(base, faces, framing=fr, size=tile)]
        heat = [render_mesh(base, faces, framing=fr, size=tile, colors=scale.colors(np.zeros(len(base))))]
        for e in E:
            tiles.append(render_mesh(e, faces, framing=fr, size=tile))
            heat.append(render_mesh(e, faces, framing=fr, size=tile, colors=scale.colors(np.linalg.norm(e - base, axis=1))))
        p = figs / f"edit_{_slug(label)}_{band}.png"
        figure_grid([tiles, heat], row_labels=["mesh", "change"], col_labels=["original"] + [f"edit {i + 1}" for i in range(n)],
                    colorbars=[scale], title=f"{label}: {band} band resampled", path=p)
        out.append((p, f"{label}, {band}-band code drawn anew (training codes' Gaussian), the other band's kept; "
                        f"bottom: displacement from the reconstruction (scale 0-{scale.vmax:.3g} cube units)."))
    return out


def disentanglement_rows(models: dict[str, object], A: np.ndarray, n_edits: int, seed: int) -> tuple[list, dict]:
    """Rows [model, edited band, energy share in the other band, std, RMS change] and the raw results."""
    from ..apps.disentangle import band_leak

    rows, raw = [], {}
    for label, m in models.items():
        d = band_leak(m, A, n_edits=n_edits, seed=seed)
        raw[label] = d
        for b, r in d.items():
            rows.append([label, f"{b} code", r["leak_mean"], r["share_std"][b], r["rms_change"]])
    return rows, raw


def diversity_rows(models: dict[str, object], data: np.ndarray, n: int = 32, seed: int = 0) -> tuple[list, dict]:
    """Mean L1 (cube units, x1e3) from the training mean head: the data, samples from the training
    codes' Gaussian (``sample``'s default), and samples from the prior N(0, I)."""
    from ..apps.sample import sample

    rows, raw = [], {}
    for label, m in models.items():
        mean = m.frame.mean
        d_data = float(np.abs(data - mean).mean() * 1e3)
        fitted = sample(m, n, seed=seed)
        prior = sample(m, n, seed=seed, prior=True)
        r = {"data": d_data, "fitted": float(np.abs(fitted - mean).mean() * 1e3),
             "prior": float(np.abs(prior - mean).mean() * 1e3),
             "fitted_spread": float(np.abs(fitted - fitted.mean(0)).mean() * 1e3)}
        raw[label] = r
        rows.append([label, r["data"], r["fitted"], r["prior"], r["fitted_spread"]])
    return rows, raw


def _slug(label: str) -> str:
    """An ASCII file-name part of a label ("ours γ=0.4" -> "ours_gamma_0_4")."""
    label = label.replace("γ", "gamma").replace("=", " ")
    return "_".join("".join(c if c.isascii() and c.isalnum() else " " for c in label).split()).lower()


def render_detail_figure(path: str | Path, seed: int = 0, rows: int = 3, candidates: int = 12,
                         src: str | Path | None = None, size: tuple[int, int] = (420, 460),
                         rho: float = 0.0) -> Path:
    """A PNG of a few meshes of the ``data ict-multi`` set (:mod:`spectralmesh.data.ict_multi`) ``seed`` with and without detail, and |detail| as a heat map.

    The rows are, among the first ``candidates`` meshes of the set, those with the highest
    detail level and then evenly spaced lower ranks (down to the median), so the figure shows
    typical meshes, not only the most wrinkled; each row is labelled with its mesh and level.
    Columns: the shape S (G2), the mesh P = S + h n(S) (G1) from the three-quarter view and a
    frontal close-up of the face, and |h| in mm. One camera per row for all its tiles.
    """
    from ..data.ict import REGIONS
    from ..data.ict_multi import sample_factors, synthesize_parts
    from ..render import ColorScale, Framing, figure_grid, render_mesh

    f = sample_factors(candidates, seed=seed, rho=rho)
    order = np.argsort(-f.detail_level, kind="stable")
    picks = order[np.linspace(0, (candidates - 1) // 2, rows).round().astype(int)]
    sub = f.subset(picks)
    S, D, F = synthesize_parts(sub, src)
    P = S + D
    mag = 10.0 * np.linalg.norm(D, axis=2)  # mm
    scale = ColorScale.from_values(mag, label="|detail| mm", vmax=float(np.percentile(mag, 99.9)))
    tiles, labels = [], []
    face = slice(*REGIONS["face"])
    for b in range(len(sub)):
        tq = Framing.from_meshes([S[b], P[b]], view="three_quarter", aspect=size[0] / size[1])
        fr = Framing.from_meshes([S[b][face]], view=(20, 5), aspect=size[0] / size[1], margin=0.85)
        tiles.append([render_mesh(S[b], F, framing=tq, size=size), render_mesh(P[b], F, framing=tq, size=size),
                      render_mesh(S[b], F, framing=fr, size=size), render_mesh(P[b], F, framing=fr, size=size),
                      render_mesh(P[b], F, framing=fr, size=size, colors=scale.colors(mag[b]))])
        labels.append(f"mesh {picks[b]}\nlevel {sub.detail_level[b]:.2f}")
    cols = ["shape only", "with detail", "shape only (face)", "with detail (face)", "|detail|"]
    figure_grid(tiles, row_labels=labels, col_labels=cols, colorbars=[scale], path=path,
                title=f"ict-multi seed {seed}: ICT identity + expressions, with and without wrinkles and pores")
    return Path(path)
