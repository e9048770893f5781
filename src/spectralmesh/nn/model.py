"""The multi-band model: one variational graph autoencoder per band sharing one code (3.2, 4.2, 5).

Each band ``i`` has an encoder ``E_i`` giving ``(mu_i, logvar_i)`` on the ``n_latent`` latent
vertices and a decoder ``D_i``. The code is ``Z = [Z_0 | Z_1 | ...]`` (bands concatenated along
the channel axis, ``Z in R^{8 x 8}`` for the paper's two bands of 4 channels), sampled by
reparameterisation ``Z = mu + exp(logvar / 2) * eps`` (4.2). Every decoder takes the whole ``Z``:
its own band's channels and the other bands' channels as *conditioning*.

Gradient separation (4.4): inside :meth:`SpectralMeshVAE.forward` the other bands' codes reach a
decoder detached, so ``L_i`` reaches only ``E_i`` and ``D_i`` — exactly what two Adam optimisers
over separate losses do, in one backward pass of ``sum_i L_i``.

Conditioning Factor ``gamma`` (section 5). During training every element of the other bands'
codes entering a decoder is zeroed with probability ``1 - gamma`` (Bernoulli mask, drawn
independently per sample, element and decoder). Convention: *plain* zeroing, no ``1/gamma``
rescale — the paper's description ("randomly zeroed"), and the original dropout of its reference
[41]; consistently, outside training (``model.eval()``) the conditioning codes are multiplied
by ``gamma``, their expected value under the training mask, so the decoder sees inputs of the
same mean as in training. The other convention (inverted dropout, ``x / gamma`` in training,
identity at inference) differs only by a constant factor on those input channels, which the
first decoder layer's weights absorb; the plain one also stays defined at ``gamma = 0``, where a
decoder never sees the other bands, neither in training nor at inference (no conditioning).
``gamma = 1`` draws no mask at all (full conditioning). One band: a plain single VAE.

Beyond the paper's text (an implementation detail of [32]): each decoder may add a per-vertex
output bias (``vertex_bias``), started at the band's mean training features with the last layer
at zero (that layer's own init option), so training starts from the mean.

The encoders and decoders come from an architecture plug-in (``ModelConfig.architecture``,
:mod:`spectralmesh.nn.architectures`): the paper's vcConv network by default, or SpiralNet++,
Neural 3DMM, FeaStNet (the comparisons of Table 2, section 7.1.1) with the same code layout.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field

import torch
from torch import nn

from ..errors import SpectralMeshError
from .architectures import get_architecture, parameter_count
from .inference import cached
from .linear_path import LinearBandPath, pca_start


@dataclass
class NetworkBand:
    """A band as the network sees it: its name, feature representation, input channels ``|f|`` and
    code channels. (Which eigenvectors the band holds is :class:`spectralmesh.features.BandSpec`,
    the prepared directory's fact; this one is the model's.)"""

    name: str
    representation: str
    channels: int
    latent_channels: int = 4


_LEGACY_OPTIONS = ("n_basis", "stride", "radius")


@dataclass(init=False)
class ModelConfig:
    """Everything that defines the network (JSON-serialisable via :meth:`to_dict`).

    ``architecture`` names a registered band encoder/decoder
    (:mod:`spectralmesh.nn.architectures`) and ``arch_options`` holds its options, completed with
    the architecture's defaults (vcconv: ``n_basis``, ``stride``, ``radius``). For the
    transition, ``n_basis``/``stride``/``radius`` are still accepted as keywords (merged into
    ``arch_options``) and readable as attributes (``None`` where the architecture has no such
    option), and :meth:`from_dict` reads old config dicts (no ``architecture``, those three at
    the top level) as vcconv with those options.
    """

    bands: list[NetworkBand]
    n_vertices: int
    hidden: list[int] = field(default_factory=lambda: [32, 64, 128, 128])
    n_latent: int = 8
    gamma: float = 1.0
    vertex_bias: bool = True  # per-vertex output bias of each decoder (see BandDecoder)
    architecture: str = "vcconv"
    arch_options: dict = field(default_factory=dict)
    linear_path: bool = False  # a PCA-started linear path per band (spectralmesh.nn.linear_path)
    condition_on: dict | None = None  # band -> the other bands its decoder sees (None: all others, the paper)

    def __init__(self, bands: list, n_vertices: int, hidden: list[int] | None = None, n_latent: int = 8,
                 n_basis: int | None = None, stride: int | None = None, radius: int | None = None,
                 gamma: float = 1.0, vertex_bias: bool = True, architecture: str = "vcconv",
                 arch_options: dict | None = None, linear_path: bool = False, condition_on: dict | None = None):
        self.bands = bands
        self.n_vertices = n_vertices
        self.hidden = [32, 64, 128, 128] if hidden is None else hidden
        self.n_latent = n_latent
        self.gamma = gamma
        self.vertex_bias = vertex_bias
        self.linear_path = bool(linear_path)
        self.condition_on = None if condition_on is None else {str(k): [str(x) for x in v]
                                                                for k, v in dict(condition_on).items()}
        self.architecture = str(architecture)
        opts = dict(arch_options or {})
        for k, v in (("n_basis", n_basis), ("stride", stride), ("radius", radius)):
            if v is None:
                continue
            if k in opts and opts[k] != v:
                raise SpectralMeshError(f"model: {k}={v!r} and arch_options[{k!r}]={opts[k]!r} disagree")
            opts[k] = v
        self.arch_options = opts
        self.__post_init__()

    def __post_init__(self):
        self.bands = [b if isinstance(b, NetworkBand) else NetworkBand(**b) for b in self.bands]
        names = [b.name for b in self.bands]
        if not names:
            raise SpectralMeshError("model: need at least one band")
        if len(set(names)) != len(names):
            raise SpectralMeshError(f"model: band names must be unique, got {names}")
        if not 0.0 <= float(self.gamma) <= 1.0:
            raise SpectralMeshError(f"model: conditioning factor gamma must be in [0, 1], got {self.gamma}")
        self.hidden = [int(h) for h in self.hidden]
        self.n_vertices, self.n_latent = int(self.n_vertices), int(self.n_latent)
        self.arch_options = get_architecture(self.architecture).options(self.arch_options)
        if self.condition_on is not None:
            for k, v in self.condition_on.items():
                bad = [x for x in [k, *v] if x not in names] + ([k] if k in v else [])
                if bad:
                    raise SpectralMeshError(f"model: condition_on {self.condition_on}: {bad[0]!r} is not another band "
                                            f"of {names}")

    def sees(self, name: str) -> list[str]:
        """The other bands whose codes decoder ``name`` is conditioned on (section 5)."""
        others = [b.name for b in self.bands if b.name != name]
        if self.condition_on is None:
            return others
        return [b for b in others if b in self.condition_on.get(name, [])]

    # --- read-only views of the architecture options (transition) ---------------------
    @property
    def n_basis(self) -> int | None:
        return self.arch_options.get("n_basis")

    @property
    def stride(self) -> int | None:
        return self.arch_options.get("stride")

    @property
    def radius(self) -> int | None:
        return self.arch_options.get("radius")

    @property
    def code_channels(self) -> int:
        return sum(b.latent_channels for b in self.bands)

    @property
    def n_levels(self) -> int:
        return len(self.hidden) + 1

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "ModelConfig":
        """A config from :meth:`to_dict` output, or an old one (vcconv options at the top level)."""
        known = {k: d[k] for k in cls.__dataclass_fields__ if k in d}
        legacy = {k: d[k] for k in _LEGACY_OPTIONS if k in d}
        return cls(**known, **legacy)


def kl_divergence(mu: torch.Tensor, logvar: torch.Tensor) -> torch.Tensor:
    """KL(q || N(0, I)) per sample, summed over the latent elements: (B,).

    ``-1/2 sum(1 + logvar - mu^2 - exp(logvar))``; the paper writes the arguments of eq. 7-8 in
    the other order, this is the usual VAE term it weights with ``phi``.
    """
    return -0.5 * (1 + logvar - mu.pow(2) - logvar.exp()).flatten(1).sum(1)


class SpectralMeshVAE(nn.Module):
    """Band VAEs sharing one code. Public tensors are batch-major: features (B, N, C), Z (B, n_latent, C_Z).

    ``artifacts``: what ``get_architecture(config.architecture).build_artifacts(...)`` (or
    ``load_artifacts``) returns — for vcconv the :class:`~spectralmesh.nn.hierarchy.Hierarchy`,
    so ``SpectralMeshVAE(config, hierarchy)`` works as before. The encoders and decoders come
    from the architecture's factories; this class never looks inside them.
    """

    def __init__(self, config: ModelConfig, artifacts):
        super().__init__()
        arch = get_architecture(config.architecture)
        arch.check_artifacts(artifacts, config)
        self.config = config
        self.gamma = float(config.gamma)
        cz = config.code_channels
        opts = config.arch_options
        self.encoders = nn.ModuleDict({
            b.name: arch.encoder(artifacts, b.channels, b.latent_channels, config.hidden, opts)
            for b in config.bands})
        self.decoders = nn.ModuleDict({
            b.name: arch.decoder(artifacts, cz, b.channels, config.hidden, opts, config.vertex_bias)
            for b in config.bands})
        self.linear = nn.ModuleDict({
            b.name: LinearBandPath(config.n_vertices, b.channels, config.n_latent, b.latent_channels)
            for b in config.bands}) if config.linear_path else None
        # skip_idle(): whether idle graph paths are skipped; what is idle and each idle decoder's
        # constant output are kept under spectralmesh.nn.inference's rule (cache on: MeshModel.load)
        self._skip_idle = False
        self._frozen = None
        self.latent_slices: dict[str, slice] = {}
        c0 = 0
        for b in config.bands:
            self.latent_slices[b.name] = slice(c0, c0 + b.latent_channels)
            c0 += b.latent_channels

    @property
    def band_names(self) -> list[str]:
        return [b.name for b in self.config.bands]

    @property
    def latent_shape(self) -> tuple[int, int]:
        return (self.config.n_latent, self.config.code_channels)

    @torch.no_grad()
    def init_vertex_bias(self, mean_features: dict[str, torch.Tensor]) -> None:
        """Start each decoder's per-vertex bias at the band's mean features (N, C)."""
        for name, dec in self.decoders.items():
            if dec.vertex_bias is not None and name in mean_features:
                dec.vertex_bias.copy_(mean_features[name].to(dec.vertex_bias))

    @torch.no_grad()
    def init_linear_path(self, train_features: dict[str, torch.Tensor], scale: dict[str, torch.Tensor],
                         directions: dict[str, torch.Tensor] | None = None) -> dict:
        """Start each band's linear path at its PCA model (:func:`~spectralmesh.nn.linear_path.pca_start`)
        from the training features (n, N, C) and the bands' scales (``directions``: per band the
        Euclidean band displacements whose principal coefficients become the code); returns per
        band what was fitted."""
        if self.linear is None:
            return {}
        directions = directions or {}
        return {name: pca_start(path, train_features[name], scale[name],
                                mean_in_decoder=self.decoders[name].vertex_bias is None,
                                directions=directions.get(name))
                for name, path in self.linear.items()}

    def band_parameters(self, name: str) -> list[nn.Parameter]:
        """Parameters of ``E_name`` and ``D_name`` (what ``L_name`` updates), linear path included."""
        out = list(self.encoders[name].parameters()) + list(self.decoders[name].parameters())
        if self.linear is not None:
            out += list(self.linear[name].parameters())
        return out

    # --- paths that do nothing -----------------------------------------------------------
    @torch.no_grad()
    def idle_paths(self) -> dict[str, list[str]]:
        """The graph paths that cannot change the output at the current weights.

        ``encoders``: bands whose linear path's gate ``g_b`` is exactly 0, so ``mu_b`` and
        ``logvar_b`` are the linear path's alone (``spectralmesh.nn.linear_path``); ``decoders``:
        bands whose graph decoder outputs the same features for every code
        (``BandDecoder.input_independent``). Both hold for a model that kept its closed-form
        start (``spectralmesh.train.selection``: epoch 0).
        """
        enc = [n for n in self.band_names if self.linear is not None and not bool(self.linear[n].gate.any())]
        dec = [n for n in self.band_names
               if getattr(self.decoders[n], "input_independent", lambda: False)()]
        return {"encoders": enc, "decoders": dec}

    @torch.no_grad()
    def skip_idle(self, on: bool = True) -> dict[str, list[str]]:
        """Inference only: skip the paths :meth:`idle_paths` finds idle (the results are the same to
        the bit: an idle encoder adds ``0 * mu_graph``, an idle decoder is its constant output).
        Never in training mode. What is idle, and each idle decoder's constant, are kept under the
        rule of :mod:`spectralmesh.nn.inference` (made again once a weight changes; with the cache
        off, computed at every call). Returns what is skipped now."""
        self._skip_idle = bool(on)
        return self._idle() if on else {"encoders": [], "decoders": []}

    def _idle(self) -> dict[str, list[str]]:
        return cached(self, "idle paths", list(self.parameters()), self.idle_paths)

    def _skipped(self, name: str, side: str) -> bool:
        """Whether band ``name``'s graph path on ``side`` (encoders / decoders) is skipped now."""
        return self._skip_idle and not self.training and name in self._idle()[side]

    def _idle_output(self, name: str) -> torch.Tensor:
        """The constant output (1, N, C) of band ``name``'s idle graph decoder."""
        dec = self.decoders[name]

        def make():
            p = next(self.parameters())
            z0 = torch.zeros(*self.latent_shape, dtype=p.dtype, device=p.device).unsqueeze(1)  # (n_latent, 1, C_Z)
            return dec(z0).transpose(0, 1).contiguous()

        return cached(self, f"idle output {name}", [*dec.parameters(), *dec.buffers()], make)

    # --- encoder side -----------------------------------------------------------------
    def encode(self, features: dict[str, torch.Tensor]) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
        """Per band ``(mu, logvar)``, each (B, n_latent, latent_channels)."""
        out = {}
        for name, enc in self.encoders.items():
            if name not in features:
                raise SpectralMeshError(f"model: no features for band '{name}'")
            x = features[name]
            if x.dim() != 3 or x.shape[1] != self.config.n_vertices:
                raise SpectralMeshError(f"model: band '{name}' features must be (B, {self.config.n_vertices}, C), got {tuple(x.shape)}")
            if self._skipped(name, "encoders"):  # g_b = 0: the graph statistics add 0
                shape = (len(x), *self.linear[name].code_shape)
                mu = logvar = torch.zeros(shape, dtype=torch.float32, device=x.device)
            else:
                mu, logvar = enc(x.transpose(0, 1).contiguous())
                mu, logvar = mu.transpose(0, 1).float(), logvar.transpose(0, 1).float()  # code statistics in fp32
            if self.linear is not None:
                mu, logvar = self.linear[name].encode(x, mu, logvar)
            out[name] = (mu, logvar)
        return out

    def join(self, parts: dict[str, torch.Tensor]) -> torch.Tensor:
        """Concatenate per-band codes (B, n_latent, c_i) into Z (B, n_latent, C_Z)."""
        return torch.cat([parts[n] for n in self.band_names], dim=-1)

    def split(self, z: torch.Tensor) -> dict[str, torch.Tensor]:
        return {n: z[..., s] for n, s in self.latent_slices.items()}

    @staticmethod
    def _draw(kind: str, shape, generator, device, dtype, rows) -> torch.Tensor:
        """Noise of ``shape``; with ``rows = (index, full_batch)`` it is drawn for the whole batch
        and the rows of this process are taken, so data-parallel ranks that each hold a part of a
        batch see exactly the noise one process would draw for the whole batch."""
        full = shape if rows is None else (int(rows[1]), *shape[1:])
        fn = torch.randn if kind == "normal" else torch.rand
        x = fn(full, generator=generator, device=device, dtype=dtype)
        return x if rows is None else x.index_select(0, rows[0].to(x.device))

    @staticmethod
    def reparameterize(mu: torch.Tensor, logvar: torch.Tensor, generator: torch.Generator | None = None,
                       rows=None) -> torch.Tensor:
        eps = SpectralMeshVAE._draw("normal", mu.shape, generator, mu.device, mu.dtype, rows)
        return mu + torch.exp(0.5 * logvar) * eps

    # --- decoder side -----------------------------------------------------------------
    def decoder_input(self, name: str, parts: dict[str, torch.Tensor], generator: torch.Generator | None = None,
                      detach_others: bool = False, rows=None) -> torch.Tensor:
        """The code decoder ``name`` sees: its own channels, the others conditioned (section 5)."""
        cols = []
        seen = set(self.config.sees(name))
        for other in self.band_names:
            z = parts[other]
            if other != name and other not in seen:
                z = torch.zeros_like(z)  # not conditioned on this band at all (ModelConfig.condition_on)
            elif other != name:
                if detach_others:
                    z = z.detach()
                if self.training:
                    if self.gamma < 1.0:
                        keep = self._draw("uniform", z.shape, generator, z.device, torch.float32, rows) < self.gamma
                        z = z * keep.to(z.dtype)
                elif self.gamma < 1.0:
                    z = z * self.gamma
            cols.append(z)
        return torch.cat(cols, dim=-1)

    def _run_decoder(self, name: str, zin: torch.Tensor) -> torch.Tensor:
        const = self._idle_output(name) if self._skipped(name, "decoders") else None
        if const is not None:  # skip_idle: this decoder's output does not depend on zin
            out = const.expand(len(zin), -1, -1)
        else:
            out = self.decoders[name](zin.transpose(0, 1).contiguous()).transpose(0, 1)
        if self.linear is not None:  # the band's own code only (see spectralmesh.nn.linear_path)
            out = out.float() + self.linear[name].decode(zin[..., self.latent_slices[name]])
        return out

    def decode(self, z: torch.Tensor, generator: torch.Generator | None = None) -> dict[str, torch.Tensor]:
        """Z (B, n_latent, C_Z) -> per band features (B, N, C) (network space, normalised)."""
        if z.dim() != 3 or tuple(z.shape[1:]) != self.latent_shape:
            raise SpectralMeshError(f"model: Z must be (B, {self.latent_shape[0]}, {self.latent_shape[1]}), got {tuple(z.shape)}")
        parts = self.split(z)
        return {n: self._run_decoder(n, self.decoder_input(n, parts, generator)) for n in self.band_names}

    def forward(self, features: dict[str, torch.Tensor], generator: torch.Generator | None = None,
                sample: bool = True, rows=None) -> dict[str, dict[str, torch.Tensor]]:
        """Encode, sample Z (or take the means), decode with detached conditioning.

        ``rows = (index, full_batch)``: this call holds rows ``index`` of a batch of ``full_batch``
        meshes (data-parallel training); the noise is that of the whole batch, restricted to them.
        Returns ``{"out": {band: (B,N,C)}, "mu": {...}, "logvar": {...}, "z": Z}``.
        """
        stats = self.encode(features)
        parts = {n: (self.reparameterize(mu, lv, generator, rows) if sample else mu) for n, (mu, lv) in stats.items()}
        out = {n: self._run_decoder(n, self.decoder_input(n, parts, generator, detach_others=True, rows=rows))
               for n in self.band_names}
        return {"out": out, "mu": {n: s[0] for n, s in stats.items()},
                "logvar": {n: s[1] for n, s in stats.items()}, "z": self.join(parts)}

    def parameter_count(self) -> dict[str, int]:
        """Trainable scalars per band (``E_i`` + ``D_i``) and ``"total"``."""
        out = {n: parameter_count(self.encoders[n]) + parameter_count(self.decoders[n]) for n in self.band_names}
        out["total"] = parameter_count(self)
        return out

    def flops_per_mesh(self) -> dict[str, int]:
        """Analytic forward FLOPs per mesh (2 x multiply-adds of the layers, padded slots included)."""
        lin = (lambda n: self.linear[n].flops()) if self.linear is not None else (lambda n: 0)
        return {n: self.encoders[n].flops() + self.decoders[n].flops() + lin(n) for n in self.band_names}
