"""``linear``: no graph network at all; the band is its linear path alone (issue 20, item 1).

With ``ModelConfig.linear_path`` every band has the PCA-started linear encoder/decoder of
:mod:`spectralmesh.nn.linear_path`; this architecture adds nothing to it (its encoder returns a
zero mean and log-variance, its decoder the per-vertex bias only), so a model of it trained for
zero steps is the closed-form PCA model of each band, with the same code sizes as the network
(8 x 4 = 32 numbers per band): the linear reference ``spectral_pca`` of the evaluation, loadable
by every application (``transfer``, ``edit``, ``studio``). The linear maps stay frozen at that
start unless the preset's ``linear_lr`` is above 0 (then training fine-tunes them under eq. 7-8;
:func:`spectralmesh.train.loop.make_optimizer`). Artefacts: the vcConv hierarchy (so a model directory has the same
files as any other; only its sizes are used).
"""
from __future__ import annotations

import torch
from torch import nn

from ...errors import SpectralMeshError
from .vcconv import VCConvArchitecture
from .base import register_architecture


class NullEncoder(nn.Module):
    """x (N, B, C) -> zero (mu, logvar), each (n_latent, B, latent_channels)."""

    def __init__(self, n_latent: int, latent_channels: int):
        super().__init__()
        self.n_latent, self.latent_channels = int(n_latent), int(latent_channels)

    def forward(self, x: torch.Tensor):
        z = x.new_zeros((self.n_latent, x.shape[1], self.latent_channels), dtype=torch.float32)
        return z, z

    def flops(self) -> int:
        return 0


class NullDecoder(nn.Module):
    """z (n_latent, B, C_Z) -> the per-vertex bias (N, B, C) (zero without it)."""

    def __init__(self, n_vertices: int, out_channels: int, vertex_bias: bool):
        super().__init__()
        self.shape = (int(n_vertices), int(out_channels))
        self.vertex_bias = nn.Parameter(torch.zeros(self.shape)) if vertex_bias else None

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        out = z.new_zeros((self.shape[0], z.shape[1], self.shape[1]), dtype=torch.float32)
        return out + self.vertex_bias.unsqueeze(1) if self.vertex_bias is not None else out

    def flops(self) -> int:
        return 0


@register_architecture("linear")
class LinearArchitecture(VCConvArchitecture):
    defaults = {"stride": 2, "radius": 2}

    def validate_options(self, options: dict) -> None:
        for k in ("stride", "radius"):
            if not isinstance(options[k], int) or isinstance(options[k], bool) or options[k] < 1:
                raise SpectralMeshError(f"architecture 'linear': {k} must be a positive integer, got {options[k]!r}")

    def encoder(self, artifacts, in_channels, latent_channels, hidden, options):
        return NullEncoder(self._hierarchy(artifacts).sizes[-1], latent_channels)

    def decoder(self, artifacts, code_channels, out_channels, hidden, options, vertex_bias):
        return NullDecoder(self._hierarchy(artifacts).sizes[0], out_channels, bool(vertex_bias))

    def check_artifacts(self, artifacts, config) -> None:
        super().check_artifacts(artifacts, config)
        if not getattr(config, "linear_path", False):
            raise SpectralMeshError("architecture 'linear' is the linear path alone: it needs linear_path=True")
