"""Multi-frequency editing (paper 7.3): change one band's code while the others stay."""
from __future__ import annotations

import numpy as np

from ..errors import SpectralMeshError
from .model import MeshModel


def parse_assignments(text: str | None, flag: str = "--set") -> dict[int, float]:
    """'0=1.5,3=-2' -> {0: 1.5, 3: -2.0} (latent dimension indices of the band's flat code); errors
    name ``flag``, the option that gave ``text``."""
    out: dict[int, float] = {}
    if not text:
        return out
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        if "=" not in part:
            raise SpectralMeshError(f"{flag} {part!r}: bad assignment, use DIM=VALUE, e.g. 0=1.5,3=-2")
        k, v = part.split("=", 1)
        try:
            dim, val = int(k), float(v)
        except ValueError:
            raise SpectralMeshError(f"{flag} {part!r}: bad assignment, DIM must be an integer and VALUE a number") from None
        if not np.isfinite(val) or abs(val) > 1e3:
            raise SpectralMeshError(f"{flag} {part!r}: bad assignment, VALUE must be a finite number within +-1000")
        if dim in out:
            raise SpectralMeshError(f"{flag} {part!r}: bad assignment, dimension {dim} given twice")
        out[dim] = val
    return out


def edit_codes(model: MeshModel, codes: dict[str, np.ndarray], band: str, set_dims: dict[int, float] | None = None,
               add_dims: dict[int, float] | None = None, resample: bool = False, seed: int = 0,
               n: int = 1, prior: bool = False) -> dict[str, np.ndarray]:
    """Codes of ``n`` edits of one mesh's ``band`` code; other bands are copied unchanged.

    ``set_dims``/``add_dims`` set or add values at latent dimensions; ``resample`` draws the whole
    band code (``n`` draws, seeded) from the training codes' Gaussian, or N(0, I) with ``prior``
    (:func:`spectralmesh.apps.sample.draw_band`).
    """
    from .sample import draw_band

    if band not in model.bands:
        raise SpectralMeshError(f"--band {band!r}: the model has no such band; its bands are {', '.join(model.bands)}")
    if n < 1:
        raise SpectralMeshError(f"--n {n}: need at least one edit")
    d = model.code_size(band)
    for flag, dims in (("--set", set_dims or {}), ("--add", add_dims or {})):
        bad = [k for k in dims if not 0 <= k < d]
        if bad:
            raise SpectralMeshError(f"{flag}: latent dimension(s) {bad} outside 0..{d - 1} of band {band!r} "
                                    f"(its code has {d} dimensions)")
    base = {b: np.repeat(np.asarray(v[:1]), n, axis=0) for b, v in codes.items()}
    new = base[band].copy()
    if resample:
        new = draw_band(model, band, n, np.random.default_rng(seed), prior)
    for k, v in (set_dims or {}).items():
        new[:, k] = v
    for k, v in (add_dims or {}).items():
        new[:, k] += v
    base[band] = new
    return base


def edit(model: MeshModel, A: np.ndarray, band: str, **kw) -> np.ndarray:
    """Edited model-frame meshes (n, N, 3) of one model-frame mesh A (N,3)."""
    codes = model.encode(np.asarray(A)[None])
    return model.decode(edit_codes(model, codes, band, **kw))
