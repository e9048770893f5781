"""A linear path beside each band's graph VAE, started at the band's principal components.

Beyond the paper (issue 20). The band VAEs of 4.2-4.3 reach their code through five pooling
levels down to 8 latent vertices; on data whose high band is sparse detail (wrinkle patches
covering ~10 % of the head) that path learnt, in the measured budgets, nothing better than the
per-vertex mean, so the high code carried no detail (docs/evaluation.md, the ablation). This
module adds to band ``b``, with flattened features ``x`` (N C numbers) and its own code ``z_b``
(K = n_latent x c_b numbers)::

    mu_b      = W_e x + c_e + g_b mu_b^graph(x)                       (encoder)
    logvar_b  = l_b + g_b logvar_b^graph(x)
    F_b(Z)    = W_d z_b + D_b^graph(Z)                                (decoder, plus the vertex bias)

``g_b`` is a learned scalar started at 0 (the graph encoder's contribution grows from nothing,
as in ReZero), ``l_b`` a learned log-variance per code element, started at ``INIT_LOGVAR``. The
linear decoder reads **only the band's own code**: the conditioning of section 5 (the other
bands' codes, masked with probability 1 - gamma) still reaches ``D_b^graph``, so the linear part
of every band is disentangled by construction and gamma acts on what the graph decoder adds.

Start (:func:`pca_start`, closed form): with the centred training features in the loss's
physical units, ``Y = (X - mean) * s`` (``s`` the band's scale, eq. 7's L1 is taken in those
units), the first K principal directions ``V`` (D x K, orthonormal) and their standard
deviations ``sigma``,

    W_e = diag(1 / sigma) V^T diag(s),   c_e = -W_e mean,   W_d = diag(1 / s) V diag(sigma)

so at step 0 each code element is a whitened principal coefficient (unit variance over the train
set, what the KL term of eq. 8 pulls towards) and the model *is* the PCA model of the band. A
model with only this path (architecture ``linear``, no training steps) is the closed-form linear
reference of the evaluation (``spectral_pca``).

The path runs in fp32 even under bf16 autocast: the detail sits at ~1e-2 of the normalised range,
beside values that bf16 resolves only to ~4e-3.
"""
from __future__ import annotations

import math

import torch
from torch import nn

#: initial log-variance of the codes' posterior (sigma = 0.1 in whitened units)
INIT_LOGVAR = 2.0 * math.log(0.1)


class LinearBandPath(nn.Module):
    """The linear encoder/decoder pair of one band (see the module docstring)."""

    def __init__(self, n_vertices: int, channels: int, n_latent: int, latent_channels: int):
        super().__init__()
        self.shape = (int(n_vertices), int(channels))
        self.code_shape = (int(n_latent), int(latent_channels))
        d, k = self.shape[0] * self.shape[1], self.code_shape[0] * self.code_shape[1]
        self.enc = nn.Linear(d, k)
        self.dec = nn.Linear(k, d)
        self.gate = nn.Parameter(torch.zeros(()))
        self.logvar = nn.Parameter(torch.full(self.code_shape, INIT_LOGVAR))
        with torch.no_grad():  # before pca_start: a path that does nothing
            for p in self.maps():
                p.zero_()

    def encode(self, x: torch.Tensor, mu_graph: torch.Tensor, logvar_graph: torch.Tensor):
        """x (B, N, C) features; graph statistics (B, n_latent, c) -> (mu, logvar) (B, n_latent, c), fp32."""
        with torch.autocast(device_type=x.device.type, enabled=False):
            lin = self.enc(x.float().flatten(1)).view(len(x), *self.code_shape)
            return (lin + self.gate * mu_graph.float(), self.logvar + self.gate * logvar_graph.float())

    def decode(self, z_own: torch.Tensor) -> torch.Tensor:
        """The band's own code (B, n_latent, c) -> (B, N, C) fp32."""
        with torch.autocast(device_type=z_own.device.type, enabled=False):
            return self.dec(z_own.float().flatten(1)).view(len(z_own), *self.shape)

    def maps(self) -> list[nn.Parameter]:
        """The linear maps (weights and biases), frozen at the PCA start unless trained (``linear_lr``)."""
        return [self.enc.weight, self.enc.bias, self.dec.weight, self.dec.bias]

    def flops(self) -> int:
        return 2 * (self.enc.weight.numel() + self.dec.weight.numel())


@torch.no_grad()
def principal_components(Y: torch.Tensor, k: int) -> tuple[torch.Tensor, torch.Tensor]:
    """The first principal directions of centred rows ``Y`` (n, D), float64:
    :func:`spectralmesh.linalg.principal_components` (through the n x n Gram matrix, its rank
    rule: at most ``min(k, n - 1)``, variances above 1e-12 of the largest). Returns
    ``(V (D, r), sigma (r,))``.
    """
    from ..linalg import principal_components as pca

    V, sigma, _ = pca(Y, k)
    return V.T, sigma


@torch.no_grad()
def whitened_scores(E: torch.Tensor, k: int) -> torch.Tensor:
    """Whitened principal coefficients (n, r) of centred rows E (n, D'): unit variance, uncorrelated
    (``U sqrt(n - 1)`` of :func:`spectralmesh.linalg.principal_components`)."""
    from ..linalg import principal_components as pca

    _, _, U = pca(E, k)
    return U * math.sqrt(max(E.shape[0] - 1, 1))


@torch.no_grad()
def pca_start(path: LinearBandPath, X: torch.Tensor, scale: torch.Tensor, mean_in_decoder: bool,
              directions: torch.Tensor | None = None) -> dict:
    """Set ``path`` to the band's PCA model (module docstring) from training features X (n, N, C).

    ``scale`` broadcastable to (N, C) (physical = x * scale + offset); ``mean_in_decoder``: the
    decoder's bias holds the mean (a model without the per-vertex output bias), else 0.

    ``directions`` (n, N, 3), optional: the same meshes' band as Euclidean displacements. The code
    is then the whitened principal coefficients ``Z`` (n, r) *of those displacements* (the energy
    that L1 and the detail transfer measure), not of the features: the decoder is the least-squares
    map from ``Z`` to the centred physical features, ``W_d s = Y^T Z / (n - 1)``, and the encoder the
    least-squares inverse of that decoder, ``W_e = (W_d'^T W_d')^-1 W_d'^T diag(s)`` with
    ``W_d' = W_d s`` (without ``directions``: ``Z`` = the features' own coefficients, where both
    formulas reduce to those of the module docstring).
    Returns ``{"components": r, "explained": share of the train feature variance the decoder holds}``.
    """
    N, C = path.shape
    k = path.code_shape[0] * path.code_shape[1]
    Xf = X.to(torch.float64).reshape(len(X), N * C)
    s = torch.broadcast_to(torch.as_tensor(scale).to(torch.float64), (N, C)).reshape(-1)
    mean = Xf.mean(0)
    Y = (Xf - mean) * s
    We = torch.zeros(k, N * C, dtype=torch.float64)
    Wd = torch.zeros(N * C, k, dtype=torch.float64)
    if directions is None:
        V, sigma = principal_components(Y, k)
        r = V.shape[1]
        if r:
            We[:r] = (V * s[:, None]).T / sigma[:, None]
            Wd[:, :r] = (V * sigma) / s[:, None]
        held = float((sigma ** 2).sum() * max(len(X) - 1, 1))
    else:
        E = directions.to(torch.float64).reshape(len(X), -1)
        Z = whitened_scores(E - E.mean(0), k)
        r = Z.shape[1]
        if r:
            Dp = Y.T @ Z / (len(X) - 1)  # (D, r) physical decoder
            A = Dp.T @ Dp
            A = A + torch.eye(r, dtype=A.dtype) * (1e-10 * float(A.diagonal().mean()))
            We[:r] = torch.linalg.solve(A, Dp.T) * s[None, :]
            Wd[:, :r] = Dp / s[:, None]
            fit = Z @ Dp.T
            held = float((fit * fit).sum())
        else:
            held = 0.0
    path.enc.weight.copy_(We.to(path.enc.weight))
    path.enc.bias.copy_((-(We @ mean)).to(path.enc.bias))
    path.dec.weight.copy_(Wd.to(path.dec.weight))
    path.dec.bias.copy_((mean if mean_in_decoder else torch.zeros_like(mean)).to(path.dec.bias))
    total = float((Y * Y).sum())
    return {"components": int(r), "explained": held / total if total > 0 else 0.0}
