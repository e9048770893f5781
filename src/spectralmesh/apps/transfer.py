"""Multi-frequency deformation transfer (the paper's future work, section 8): A's low band with B's high band.

Both meshes are encoded; the decoder gets ``Z = [Z_high(B) | Z_low(A)]`` (4.2): B's detail on
A's overall shape; with more bands (``prepare --bands``), any subset of the bands comes from B
(``transfer --bands mid,high``), as far as the model disentangles the bands (section 5: with gamma > 0 each
decoder also sees the other band's code, so A's shape may pull on the decoded detail and vice
versa; gamma = 0 removes that conditioning).
"""
from __future__ import annotations

import numpy as np

from ..errors import SpectralMeshError
from .model import MeshModel


def swap_codes(codes_shape: dict[str, np.ndarray], codes_detail: dict[str, np.ndarray], high: str = "high",
               low: str = "low") -> dict[str, np.ndarray]:
    """{low: the first's low code, high: the second's high code} (row by row)."""
    for b in (high, low):
        if b not in codes_shape or b not in codes_detail:
            raise SpectralMeshError(f"detail transfer needs bands {high!r} and {low!r}; codes have {sorted(codes_shape)}")
    return take_bands(codes_shape, codes_detail, [high])


def take_bands(codes_a: dict[str, np.ndarray], codes_b: dict[str, np.ndarray], bands) -> dict[str, np.ndarray]:
    """A's codes with the codes of ``bands`` (one name or several) taken from B, row by row."""
    bands = [bands] if isinstance(bands, str) else list(bands)
    missing = [b for b in bands if b not in codes_a or b not in codes_b]
    if missing:
        raise SpectralMeshError(f"no band {missing[0]!r}; the codes have bands {list(codes_a)}")
    out = {k: np.asarray(v, dtype=np.float64).copy() for k, v in codes_a.items()}
    for b in bands:
        out[b] = np.asarray(codes_b[b], dtype=np.float64).copy()
    return out


def detail_bands(model: MeshModel) -> list[str]:
    """The bands a detail transfer takes from the detail mesh by default: the top one (the
    remainder above the last edge; ``high`` for the bands of ``prepare``)."""
    from ..features import cuts_of

    return [cuts_of(model.pipeline.bands)[1][-1]]


def check_transfer_bands(model: MeshModel, bands) -> list[str]:
    """``bands`` (None: :func:`detail_bands`) checked against the model: known, not every band."""
    bands = detail_bands(model) if bands is None else ([bands] if isinstance(bands, str) else list(bands))
    if len(model.bands) < 2:
        raise SpectralMeshError(f"the model has one band ({model.bands[0]!r}): nothing to transfer between meshes")
    unknown = [b for b in bands if b not in model.bands]
    if unknown:
        raise SpectralMeshError(f"--bands: the model has no band {unknown[0]!r}; its bands are {', '.join(model.bands)}")
    if not bands or len(set(bands)) == len(model.bands):
        raise SpectralMeshError(f"--bands: name some but not all of the bands {', '.join(model.bands)} "
                                "(all of them would copy the detail mesh)")
    if len(set(bands)) != len(bands):
        raise SpectralMeshError(f"--bands: a band is named twice in {bands}")
    return bands


def transfer(model: MeshModel, A_shape: np.ndarray, B_detail: np.ndarray, bands=None) -> np.ndarray:
    """Model-frame meshes (B,N,3): each A decoded with the matching B's codes of ``bands`` (default
    the top band, :func:`detail_bands`: B's fine detail on A's shape); the other bands stay A's."""
    A = model._check_vertices(A_shape)
    B = model._check_vertices(B_detail)
    if len(A) != len(B):
        raise SpectralMeshError(f"{len(A)} shape meshes but {len(B)} detail meshes")
    bands = check_transfer_bands(model, bands)
    return model.decode(take_bands(model.encode(A), model.encode(B), bands))
