"""Disentanglement of band codes, measured (the paper shows it only in pictures, Figures 9-10).

For a random edit of one group of latent dimensions (a band's code, resampled from N(0, I)),
the output change ΔP = P'(edited) - P'(original) is split into the spectral bands of a reference
pipeline (eq. 5); its M-norm energy per band is ||ΔP_i||²_M = Σ_v m_v |ΔP_i(v)|². The *leak* of
an edit of band b is the share of the change's energy outside band b:

    leak_b = Σ_{i != b} ||ΔP_i||²_M / Σ_i ||ΔP_i||²_M            (0: perfectly disentangled).

For a single-band VAE (no band codes) the code is cut into groups of the same sizes as a
two-band model's codes; the shares of each group's edits then show what an entangled model does.
"""
from __future__ import annotations

import numpy as np

from ..errors import SpectralMeshError
from ..features import FeaturePipeline
from .model import MeshModel


def energy_shares(model: MeshModel, A: np.ndarray, groups: dict[str, tuple[str, slice]],
                  reference: FeaturePipeline, n_edits: int = 4, seed: int = 0) -> dict[str, dict]:
    """Per group: mean/std over edits of each reference band's energy share of ΔP.

    groups: name -> (model band, slice of that band's flat code dims to resample).
    """
    rng = np.random.default_rng(seed)
    codes = model.encode(A)
    base = model.decode(codes)
    out: dict[str, dict] = {}
    for gname, (band, sl) in groups.items():
        if band not in codes:
            raise SpectralMeshError(f"unknown band {band!r}; model bands are {model.bands}")
        reps = {b: np.repeat(v, n_edits, axis=0) for b, v in codes.items()}
        d = reps[band].copy()
        idx = np.arange(d.shape[1])[sl]
        d[:, idx] = rng.standard_normal((len(d), len(idx)))
        reps[band] = d
        edited = model.decode(reps)
        delta = edited - np.repeat(base, n_edits, axis=0)
        e = reference.band_energy(delta)
        total = sum(e.values())
        ok = total > 0  # an edit that changes nothing has no shares
        shares = {b: v[ok] / total[ok] for b, v in e.items()}
        out[gname] = {
            "edited": band,
            "dims": int(len(idx)),
            "n": int(len(delta)),
            "n_changed": int(ok.sum()),
            "share_mean": {b: float(s.mean()) if s.size else 0.0 for b, s in shares.items()},
            "share_std": {b: float(s.std()) if s.size else 0.0 for b, s in shares.items()},
            "rms_change": float(np.sqrt(np.mean(delta ** 2))),
        }
    return out


def band_leak(model: MeshModel, A: np.ndarray, n_edits: int = 4, seed: int = 0,
              reference: FeaturePipeline | None = None) -> dict[str, dict]:
    """Leak of each band's edits for a multi-band model (reference: the model's own bands)."""
    ref = reference or model.pipeline
    groups = {b: (b, slice(None)) for b in model.bands}
    res = energy_shares(model, A, groups, ref, n_edits, seed)
    for b, r in res.items():
        if b in r["share_mean"]:
            r["leak_mean"] = float(1.0 - r["share_mean"][b]) if r["n_changed"] else 0.0
    return res


def single_band_reference(model: MeshModel, A: np.ndarray, reference: FeaturePipeline, sizes: dict[str, int],
                          n_edits: int = 4, seed: int = 0) -> dict[str, dict]:
    """A single-band VAE's code cut into groups of ``sizes`` (e.g. {'high': 32, 'low': 32}) in order;
    the leak of group g is the energy share outside the reference band of the same name."""
    if len(model.bands) != 1:
        raise SpectralMeshError("single_band_reference needs a one-band model")
    band = model.bands[0]
    groups, start = {}, 0
    for name, n in sizes.items():
        groups[name] = (band, slice(start, start + n))
        start += n
    if start > model.code_size(band):
        raise SpectralMeshError(f"group sizes {sizes} exceed the code size {model.code_size(band)}")
    res = energy_shares(model, A, groups, reference, n_edits, seed)
    for name, r in res.items():
        if name in r["share_mean"]:
            r["leak_mean"] = float(1.0 - r["share_mean"][name]) if r["n_changed"] else 0.0
    return res


def swap_leakage(model: MeshModel, A: np.ndarray, B: np.ndarray, high: str = "high", low: str = "low",
                 reference: FeaturePipeline | None = None) -> dict[str, np.ndarray]:
    """How much a band swap moves the *other* band (per pair of model-frame meshes A_i, B_i).

    With R = decode(Z(A)), the high-code swap H = decode([Z_high(B) | Z_low(A)]) and the low-code
    swap L = decode([Z_high(A) | Z_low(B)]), and ||.||_M the mass-weighted norm of one band of a
    displacement (eq. 5 split of the reference pipeline):

        leak_high_to_low = ||low(H - R)||_M / ||low(L - R)||_M
        leak_low_to_high = ||high(L - R)||_M / ||high(H - R)||_M

    i.e. the other band's change caused by swapping one band's code, relative to the change that
    swapping the other band's own code causes. 0 = perfectly separated (gamma = 0 gives exactly 0:
    each decoder then sees only its own band's code, and eq. 9 keeps only each band's part).
    """
    from .transfer import swap_codes

    ref = reference or model.pipeline
    cA, cB = model.encode(A), model.encode(B)
    R = model.decode(cA)
    H = model.decode(swap_codes(cA, cB, high, low))
    L = model.decode(swap_codes(cB, cA, high, low))
    eH, eL = ref.band_energy(H - R), ref.band_energy(L - R)

    def ratio(a, b):
        a, b = np.sqrt(a), np.sqrt(b)
        return np.where(b > 0, a / np.where(b > 0, b, 1.0), 0.0)

    return {"leak_high_to_low": ratio(eH[low], eL[low]), "leak_low_to_high": ratio(eL[high], eH[high]),
            # the M-norms behind the ratios (per pair), for ratios of means
            "norm_low_of_high_swap": np.sqrt(eH[low]), "norm_low_of_low_swap": np.sqrt(eL[low]),
            "norm_high_of_low_swap": np.sqrt(eL[high]), "norm_high_of_high_swap": np.sqrt(eH[high]),
            "high_swap_rms": np.sqrt(np.mean((H - R) ** 2, axis=(1, 2))),
            "low_swap_rms": np.sqrt(np.mean((L - R) ** 2, axis=(1, 2)))}
