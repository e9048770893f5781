"""Multi-frequency interpolation (paper 7.2, eq. 10) and vertex-space interpolation (eq. 11)."""
from __future__ import annotations

import numpy as np

from ..errors import SpectralMeshError
from .model import MeshModel


def interpolate_codes(c1: dict[str, np.ndarray], c2: dict[str, np.ndarray], weights: dict[str, float],
                      ) -> dict[str, np.ndarray]:
    """Per-band linear interpolation: Z_band = (1 - w_band) Z1_band + w_band Z2_band (eq. 10)."""
    return {b: (1.0 - weights[b]) * c1[b] + weights[b] * c2[b] for b in c1}


def check_weights(model: MeshModel, weights: dict[str, float], flag: str = "--weights") -> dict[str, float]:
    """One weight per band of the model (eq. 10 for n bands): unknown bands are refused, bands not
    named keep A's code (weight 0); each weight must be in [0, 1]."""
    unknown = [b for b in weights if b not in model.bands]
    if unknown:
        raise SpectralMeshError(f"{flag}: the model has no band {unknown[0]!r}; its bands are {', '.join(model.bands)}")
    out = {b: float(weights.get(b, 0.0)) for b in model.bands}
    bad = [b for b, w in out.items() if not 0.0 <= w <= 1.0]
    if bad:
        raise SpectralMeshError(f"{flag}: weight of band {bad[0]!r} must be in [0, 1], got {out[bad[0]]}")
    return out


def encode_pair(model: MeshModel, A: np.ndarray, B: np.ndarray) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """The codes of A and of B ({band: (1, d)} each), encoded in one batch: the two ends of eq. 10."""
    codes = model.encode(np.stack([A, B]))
    return {b: v[:1] for b, v in codes.items()}, {b: v[1:] for b, v in codes.items()}


def blend(model: MeshModel, A: np.ndarray, B: np.ndarray, weight_sets: list[dict[str, float]]) -> np.ndarray:
    """Eq. 10 with one weight per band: for each weight set, Z_b = (1 - w_b) Z_b(A) + w_b Z_b(B)
    decoded (model frame, (len(weight_sets), N, 3)); bands not named keep A's code."""
    ws = [check_weights(model, w) for w in weight_sets]
    c1, c2 = encode_pair(model, A, B)
    mixed = [interpolate_codes(c1, c2, w) for w in ws]
    return model.decode({b: np.concatenate([m[b] for m in mixed]) for b in model.bands})


def grid_weights(steps: int) -> tuple[np.ndarray, np.ndarray]:
    """(alphas, betas) of an eq. 10 grid: ``steps`` values each, evenly spaced in [0, 1]."""
    if steps < 2:
        raise SpectralMeshError("interpolation needs at least 2 steps")
    ts = np.linspace(0.0, 1.0, steps)
    return ts, ts.copy()


def interpolation_grid(model: MeshModel, A: np.ndarray, B: np.ndarray, steps: int = 5,
                       high: str = "high", low: str = "low", others: dict[str, float] | None = None,
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The α × β grid of eq. 10 for two model-frame meshes A, B (N,3).

    α weights the high band, β the low band: Z_{α,β} = [(1-β) Z1_low + β Z2_low | (1-α) Z1_high + α Z2_high].
    With more than two bands the others are held at the weights ``others`` (default 0: A's codes).
    Returns (grid (steps_β, steps_α, N, 3) with rows β and columns α, alphas, betas).
    """
    alphas, betas = grid_weights(steps)
    if high not in model.bands or low not in model.bands:
        raise SpectralMeshError(f"model bands are {model.bands}; interpolation needs {high!r} and {low!r}")
    held = check_weights(model, others or {})
    c1, c2 = encode_pair(model, A, B)
    batch = {b: [] for b in model.bands}
    for beta in betas:
        for alpha in alphas:
            w = dict(held)
            w[high], w[low] = alpha, beta
            for b, v in interpolate_codes(c1, c2, w).items():
                batch[b].append(v)
    meshes = model.decode({b: np.concatenate(v) for b, v in batch.items()})
    return meshes.reshape(steps, steps, -1, 3), alphas, betas


def vertex_interpolation(P1: np.ndarray, P2: np.ndarray, steps: int = 5) -> np.ndarray:
    """Eq. 11: P_δ = P1 + δ (P2 - P1), δ in linspace(0, 1, steps); (steps, N, 3)."""
    d = np.linspace(0.0, 1.0, steps)[:, None, None]
    return np.asarray(P1)[None] + d * (np.asarray(P2) - np.asarray(P1))[None]
