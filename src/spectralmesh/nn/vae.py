"""One band's fully convolutional graph encoder and decoder (paper 4.2, 4.3).

Encoder: five :class:`~spectralmesh.nn.vcconv.DownBlock` (stride 2, kernel radius 2, 35 basis
matrices), channels ``[|f|, 32, 64, 128, 128, 2 c]``: the last block has no ELU and its
``2 c`` channels on the ``n_latent`` vertices are the mean and log-variance of ``q(Z_band | F)``
(``mu, sigma in R^{8 x 4}`` in the paper). Decoder: the mirror, five
:class:`~spectralmesh.nn.vcconv.UpBlock` from the *whole* code ``Z`` (all bands' channels) back to
``|f|`` channels on the mesh. Tensors are vertex-major ``(V, B, C)`` inside this module.

:class:`PooledEncoder` / :class:`PooledDecoder` are the same five-level layout for the other
architectures (:mod:`spectralmesh.nn.architectures`): any convolution on a level's graph with
fixed down/up-sampling between the levels.
"""
from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

from .hierarchy import Hierarchy
from .vcconv import N_BASIS, DownBlock, UpBlock, compute_dtype


class BandEncoder(nn.Module):
    """``x`` (N, B, |f|) -> ``(mu, logvar)``, each (n_latent, B, latent_channels)."""

    def __init__(self, hierarchy: Hierarchy, in_channels: int, latent_channels: int,
                 hidden: list[int], n_basis: int = N_BASIS):
        super().__init__()
        if len(hidden) + 1 != len(hierarchy.levels):
            raise ValueError(f"{len(hidden) + 1} blocks need as many hierarchy levels, got {len(hierarchy.levels)}")
        ch = [in_channels, *hidden, 2 * latent_channels]
        n = len(ch) - 1
        self.blocks = nn.ModuleList(
            DownBlock(hierarchy.levels[i], ch[i], ch[i + 1], activation=i < n - 1, n_basis=n_basis)
            for i in range(n))
        self.latent_channels = latent_channels

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        x = x.to(compute_dtype(x))
        for b in self.blocks:
            x = b(x)
        c = self.latent_channels
        return x[..., :c], x[..., c:]

    def reset_parameters(self) -> None:
        """Every block's own :meth:`reset_parameters`."""
        for b in self.blocks:
            b.reset_parameters()

    def extra_repr(self) -> str:
        return f"latent_channels={self.latent_channels}"

    def flops(self) -> int:
        return sum(b.flops() for b in self.blocks)


class BandDecoder(nn.Module):
    """``z`` (n_latent, B, code_channels) -> features (N, B, |f|).

    With ``vertex_bias`` the output gets a learned per-vertex, per-channel bias (Zhou et al.'s
    per-point bias option) and the last block starts at zero (``UpBlock(zero_init=True)``: its
    basis and channel mix), so the initial output is the bias, which the trainer sets to the band's mean training
    features: training starts from the mean shape and the code models deviations from it,
    instead of first unlearning a random output larger than the targets.
    """

    def __init__(self, hierarchy: Hierarchy, code_channels: int, out_channels: int,
                 hidden: list[int], n_basis: int = N_BASIS, vertex_bias: bool = False):
        super().__init__()
        ch = [code_channels, *reversed(hidden), out_channels]
        n = len(ch) - 1
        levels = list(reversed(hierarchy.levels))
        # with the vertex bias the last block starts at zero (its own init option, see UpBlock)
        self.blocks = nn.ModuleList(
            UpBlock(levels[i], ch[i], ch[i + 1], activation=i < n - 1, n_basis=n_basis,
                    zero_init=vertex_bias and i == n - 1)
            for i in range(n))
        self.vertex_bias = nn.Parameter(torch.zeros(hierarchy.sizes[0], out_channels)) if vertex_bias else None

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        z = z.to(compute_dtype(z))
        for b in self.blocks:
            z = b(z)
        if self.vertex_bias is not None:
            z = z.float() + self.vertex_bias.unsqueeze(1)  # in fp32: bf16 would round the mean to ~4e-3
        return z

    @torch.no_grad()
    def reset_parameters(self) -> None:
        """Every block's own :meth:`reset_parameters` (the last one at zero with the vertex bias); bias 0."""
        for b in self.blocks:
            b.reset_parameters()
        if self.vertex_bias is not None:
            self.vertex_bias.zero_()

    def extra_repr(self) -> str:
        return f"vertex_bias={self.vertex_bias is not None}"

    def input_independent(self) -> bool:
        """True when the output is the same for every code at the current weights (the last
        block's :meth:`~spectralmesh.nn.vcconv.UpBlock.input_independent`)."""
        return self.blocks[-1].input_independent()

    def flops(self) -> int:
        return sum(b.flops() for b in self.blocks)


class PooledEncoder(nn.Module):
    """Convolve-then-pool band encoder (SpiralNet++, Neural 3DMM, FeaStNet architectures).

    Block ``l`` on the graph ``G_l`` of the hierarchy: ``x <- D_l act(conv_l(x))`` with ``act`` =
    ELU except on the last block (whose ``2 c`` output channels are ``(mu, logvar)``, as in
    :class:`BandEncoder`) and ``D_l`` the fixed down-sampling of :mod:`spectralmesh.nn.resample`.
    ``x`` (N, B, |f|) -> ``(mu, logvar)``, each (n_latent, B, latent_channels).
    """

    def __init__(self, convs: list[nn.Module], downs: list[nn.Module], latent_channels: int):
        super().__init__()
        if len(convs) != len(downs):
            raise ValueError("one down-sampling per convolution")
        self.convs = nn.ModuleList(convs)
        self.downs = nn.ModuleList(downs)
        self.latent_channels = latent_channels

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        x = x.to(compute_dtype(x))
        n = len(self.convs)
        for i, (conv, down) in enumerate(zip(self.convs, self.downs)):
            x = conv(x)
            if i < n - 1:
                x = F.elu(x)
            x = down(x)
        c = self.latent_channels
        return x[..., :c], x[..., c:]

    def reset_parameters(self) -> None:
        """Every convolution's own :meth:`reset_parameters`."""
        for conv in self.convs:
            conv.reset_parameters()

    def extra_repr(self) -> str:
        return f"latent_channels={self.latent_channels}"

    def flops(self) -> int:
        return sum(conv.flops() + down.flops(conv.c_out) for conv, down in zip(self.convs, self.downs))


class PooledDecoder(nn.Module):
    """Up-sample-then-convolve band decoder, the mirror of :class:`PooledEncoder`.

    Block ``k`` from the latent vertices back to the mesh: ``z <- act(conv_k(U_k z))`` (ELU except
    on the last block), plus the optional per-vertex output bias (see :class:`BandDecoder`; the
    last convolution is then built with ``zero_init=True`` by the architecture, so the initial
    output is the bias). ``z`` (n_latent, B, code_channels) -> (N, B, |f|).
    """

    def __init__(self, ups: list[nn.Module], convs: list[nn.Module], n_vertices: int, out_channels: int,
                 vertex_bias: bool = False):
        super().__init__()
        if len(convs) != len(ups):
            raise ValueError("one up-sampling per convolution")
        self.ups = nn.ModuleList(ups)
        self.convs = nn.ModuleList(convs)
        self.vertex_bias = nn.Parameter(torch.zeros(n_vertices, out_channels)) if vertex_bias else None

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        z = z.to(compute_dtype(z))
        n = len(self.convs)
        for i, (up, conv) in enumerate(zip(self.ups, self.convs)):
            z = conv(up(z))
            if i < n - 1:
                z = F.elu(z)
        if self.vertex_bias is not None:
            z = z.float() + self.vertex_bias.unsqueeze(1)  # in fp32: bf16 would round the mean to ~4e-3
        return z

    @torch.no_grad()
    def reset_parameters(self) -> None:
        """Every convolution's own :meth:`reset_parameters` (the last one at zero with the vertex bias); bias 0."""
        for conv in self.convs:
            conv.reset_parameters()
        if self.vertex_bias is not None:
            self.vertex_bias.zero_()

    def extra_repr(self) -> str:
        return f"vertex_bias={self.vertex_bias is not None}"

    def flops(self) -> int:
        return sum(up.flops(conv.c_in) + conv.flops() for up, conv in zip(self.ups, self.convs))
