"""Disentanglement against the truth: band swaps on a data set with known factors (issue 12, item 2).

For pairs (A, B) of meshes of an ``ict-multi`` data set (:mod:`spectralmesh.data.ict_multi`) the
swap decodes ``[Z_high(B) | Z_low(A)]`` (:func:`spectralmesh.apps.transfer.transfer`) and compares
it with the ground truth T = ``synthesize(swap_detail(factors, A, B))``: A's identity and
expression with B's wrinkles and pores. All in the model frame (T aligned like any mesh,
:meth:`~spectralmesh.geometry.alignment.Frame.align`).

Reported per model (means over the pairs): the swap error L1 / DAME* / |Δθ| of the swap vs T;
next to it the plain reconstruction error of A and of T itself (the error a perfect swap would
still have: the model's reconstruction error of such a mesh); and the leakage of
:func:`spectralmesh.apps.disentangle.swap_leakage` (how much a high-code swap moves the low band
relative to a low-code swap, and the reverse).

The swap error is dominated by the model's error on the low band, so it cannot tell a swap that
moved the detail from one that did nothing (both land ~equally close to T when the detail is
small). Hence also the **detail transferred**, per pair

    tau = <S - R_A, T - A> / ||T - A||^2          (sums over vertices and coordinates)

with S the swap, R_A the reconstruction of A, all in the model frame: the share of the true
change (B's detail in place of A's) that the swap adds to A's reconstruction, along that change.
tau = 1: the detail moved exactly; 0: the swap changed nothing in that direction (or changed
something unrelated); negative: away from the truth. Reported as the mean over the pairs; it is
undefined (NaN, left out of the mean) for a pair with identical detail.

Controls (tests/eval/test_swap.py): a model whose swap returns the truth and whose
reconstruction returns its input scores tau = 1 to float precision (T and A are aligned by the
same similarity transform, so the alignment scales T - A and S - R_A alike and cancels); a model
that ignores the high code scores tau = 0 exactly.

The leaks are reported as a **ratio of means** over the pairs (``leak_high_to_low`` =
mean ||low(H - R)||_M / mean ||low(L - R)||_M, and the reverse), which a pair with a near-zero
denominator cannot blow up, with the median and the 10-90 % range of the per-pair ratios beside
them (``*_median``, ``*_p10_p90``).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import SpectralMeshError


def swap_pairs(names: list[str], n_pairs: int | None = None) -> list[tuple[str, str]]:
    """Deterministic pairs (name_i, name_{i+1 mod n}) of a split's meshes."""
    if len(names) < 2:
        raise SpectralMeshError("a band swap needs at least two meshes")
    pairs = [(names[i], names[(i + 1) % len(names)]) for i in range(len(names))]
    return pairs[:n_pairs] if n_pairs else pairs


def swap_truth(dataset: str | Path, pairs: list[tuple[str, str]]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, T) in input units for ``pairs`` of mesh names of an ict-multi folder: T is A with
    B's detail (:func:`group_truths` of the detail group)."""
    A, B, T = group_truths(dataset, pairs, groups=("detail",))
    return A, B, T["detail"]


def detail_transferred(S: np.ndarray, R_A: np.ndarray, A: np.ndarray, T: np.ndarray) -> np.ndarray:
    """tau per pair (see the module docstring): (B, N, 3) arrays in one frame -> (B,)."""
    d = (T - A).reshape(len(T), -1)
    moved = (S - R_A).reshape(len(S), -1)
    den = np.einsum("bi,bi->b", d, d)
    num = np.einsum("bi,bi->b", moved, d)
    out = np.full(len(d), np.nan)
    ok = den > 0
    out[ok] = num[ok] / den[ok]
    return out


def _ratio_of_means(num: np.ndarray, den: np.ndarray) -> float:
    d = float(np.mean(den))
    return float(np.mean(num)) / d if d > 0 else 0.0


def _leak_summary(leak: dict) -> dict:
    out = {"leak_high_to_low": _ratio_of_means(leak["norm_low_of_high_swap"], leak["norm_low_of_low_swap"]),
           "leak_low_to_high": _ratio_of_means(leak["norm_high_of_low_swap"], leak["norm_high_of_high_swap"])}
    for k in ("leak_high_to_low", "leak_low_to_high"):
        r = np.asarray(leak[k], dtype=np.float64)
        out[k + "_median"] = float(np.median(r))
        out[k + "_p10_p90"] = [float(np.percentile(r, 10)), float(np.percentile(r, 90))]
    return out


def band_swap_scores(model, dataset: str | Path, names: list[str], n_pairs: int | None = None) -> dict:
    """Swap error vs the truth, reconstruction errors and leakage for one model (see module doc)."""
    from ..apps.disentangle import swap_leakage
    from ..apps.transfer import transfer
    from ..metrics.scoring import score_reconstructions

    pairs = swap_pairs(names, n_pairs)
    A, B, T = swap_truth(dataset, pairs)
    fr = model.frame
    Aa, _ = fr.align(A)
    Ba, _ = fr.align(B)
    Ta, _ = fr.align(T)
    S = transfer(model, Aa, Ba)
    swap = score_reconstructions(S, Ta, model.faces)
    Ra = model.reconstruct(Aa)
    rec_a = score_reconstructions(Ra, Aa, model.faces)
    tau = detail_transferred(S, Ra, Aa, Ta)
    rec_t = score_reconstructions(model.reconstruct(Ta), Ta, model.faces)
    leak = swap_leakage(model, Aa, Ba)
    keys = ("l1_x1e3", "dame_x1e2", "dihedral_x1e2")
    return {"pairs": [list(p) for p in pairs], "n": len(pairs),
            "swap": {k: swap[k] for k in keys}, "reconstruct_A": {k: rec_a[k] for k in keys},
            "reconstruct_truth": {k: rec_t[k] for k in keys},
            "detail_transferred": float(np.nanmean(tau)) if np.isfinite(tau).any() else None,
            **_leak_summary(leak),
            "detail_transferred_per_pair": [None if not np.isfinite(t) else float(t) for t in tau],
            "per_pair_swap_l1_x1e3": swap["per_mesh_l1_x1e3"]}


def group_truths(dataset: str | Path, pairs: list[tuple[str, str]], groups=None) -> tuple[np.ndarray, np.ndarray, dict]:
    """(A, B, {group: T_group}) in input units: T_group is A with B's factor group (identity,
    expression or detail of ict-multi; phenotype, pose or detail of anny) for ``pairs`` of mesh
    names of a folder with known factors (:func:`spectralmesh.data.factor_sets.factor_set`)."""
    from ..data.factor_sets import factor_set

    fs = factor_set(dataset)
    if fs is None:
        raise SpectralMeshError(f"{dataset}: no manifest.json of a generator with known factors (band swaps need one)")
    a = fs.index([p[0] for p in pairs])
    b = fs.index([p[1] for p in pairs])
    A, B = fs.truth(a), fs.truth(b)
    T = {g: fs.truth(a, b, g) for g in (groups or fs.groups)}
    return A, B, T


def _tau_mean(t: np.ndarray) -> float | None:
    return float(np.nanmean(t)) if np.isfinite(t).any() else None


def factor_shares(S: np.ndarray, R: np.ndarray, A: np.ndarray, truths: dict[str, np.ndarray]) -> dict:
    """Per pair, the change S - R regressed jointly on the true changes d_f = T_f - A of every
    factor group (least squares, one coefficient per group and pair):

        S - R ~ sum_f c_f d_f + r,      unexplained = ||r||^2 / ||S - R||^2

    c_f = 1: the swap moved all of factor f's change, 0: none of it. Joint, unlike tau (a
    projection on one d_f), so a change along identity is not also counted as expression where
    their d_f overlap. Returns {group: (B,) coefficients} and "unexplained" (B,)."""
    groups = list(truths)
    D = np.stack([(truths[g] - A).reshape(len(A), -1) for g in groups], axis=2)  # (B, 3N, G)
    y = (S - R).reshape(len(S), -1)
    coef = np.full((len(A), len(groups)), np.nan)
    unexplained = np.full(len(A), np.nan)
    for i in range(len(A)):  # one small (3N x G) least-squares problem per pair
        keep = np.linalg.norm(D[i], axis=0) > 0
        if not keep.any():
            continue
        c, *_ = np.linalg.lstsq(D[i][:, keep], y[i], rcond=None)
        coef[i, keep] = c
        den = float(y[i] @ y[i])
        unexplained[i] = float(np.sum((y[i] - D[i][:, keep] @ c) ** 2)) / den if den > 0 else np.nan
    return {**{g: coef[:, j] for j, g in enumerate(groups)}, "unexplained": unexplained}


def band_swap_matrix(model, dataset: str | Path, names: list[str], n_pairs: int | None = None) -> dict:
    """Per band b and factor group f: the share c[b][f] of the true change "A with B's f" that
    swapping B's code of band b into A's adds to A's reconstruction (:func:`factor_shares`, all
    groups at once), and the same for the **oracle** swap on the true meshes,
    O_b = A + (B_b - A_b) (the band components of eq. 2): what any model with this band partition
    reaches with perfect codes. A band partition that separates the factors has c ~1 on its
    band's factor and ~0 elsewhere. Means over the pairs; also tau of each band against each
    truth (the projection of the module docstring) and the swap's L1 against each truth."""
    from ..apps.transfer import take_bands
    from ..metrics.scoring import score_reconstructions

    pairs = swap_pairs(names, n_pairs)
    A, B, T = group_truths(dataset, pairs)
    fr = model.frame
    Aa, _ = fr.align(A)
    Ba, _ = fr.align(B)
    Ta = {g: fr.align(t)[0] for g, t in T.items()}
    cA, cB = model.encode(Aa), model.encode(Ba)
    Ra = model.decode(cA)
    parts_a, parts_b = model.pipeline.split(Aa), model.pipeline.split(Ba)
    share, oracle, tau, l1 = {}, {}, {}, {}
    for b in model.bands:
        S = model.decode(take_bands(cA, cB, b))
        O = Aa + (parts_b[b] - parts_a[b])
        share[b] = {g: _tau_mean(v) for g, v in factor_shares(S, Ra, Aa, Ta).items()}
        oracle[b] = {g: _tau_mean(v) for g, v in factor_shares(O, Aa, Aa, Ta).items()}
        tau[b] = {g: _tau_mean(detail_transferred(S, Ra, Aa, t)) for g, t in Ta.items()}
        l1[b] = {g: score_reconstructions(S, t, model.faces)["l1_x1e3"] for g, t in Ta.items()}
    rec = score_reconstructions(Ra, Aa, model.faces)
    return {"pairs": [list(p) for p in pairs], "n": len(pairs), "bands": list(model.bands),
            "groups": list(Ta), "share": share, "oracle_share": oracle, "tau": tau, "swap_l1_x1e3": l1,
            "reconstruct_A": {k: rec[k] for k in ("l1_x1e3", "dame_x1e2", "dihedral_x1e2")}}
