"""Training presets: what each one is, and what of it is the paper.

``paper`` is sections 6 and 4.4 **as written** and nothing else: 500 epochs, Adam (lr 1e-4,
betas 0.9/0.999), learning-rate decay of 1 % after each epoch (ExponentialLR, gamma 0.99),
batch 16, KL weight phi = 1e-6, the vcConv architecture (4.3) with channels
[|f|, 32, 64, 128, 128, 4], weight basis 35, 8 latent vertices, fp32, no output bias, no
gradient clipping, no warm-up. On the 127 training heads of a
150-mesh set it makes 500 x ceil(127/16) = 4,000 optimiser steps.

``quick`` is this package's short schedule (not the paper's): it is defined by **optimiser
steps** (240), so a small set gets as many updates as a large one (34 training meshes: 80 epochs;
127: 30 epochs; 255: 15), with lr 1e-3 decaying to 0.2 x by the end (per-epoch factor derived
from the epoch count), a linear warm-up over the first 5 % of the steps, gradient-norm
clipping at 1.0 per band, the decoders' per-vertex output bias started at the mean features
(``vertex_bias``), and bf16 autocast where the CPU has native bf16 (``precision="auto"``).

Since issue 20 ``quick`` also has the **linear path** (``linear_path``: each band's code starts as
the whitened principal coefficients of the band's Euclidean displacements, decoded by a frozen
closed-form linear map beside the graph decoder, :mod:`spectralmesh.nn.linear_path`) and
**coarser conditioning** (``conditioning="coarser"``: the high decoder sees the low code, masked
by gamma as in section 5; the low decoder never sees the high code). Both depart from the paper
and are measured in docs/evaluation.md (the detail ablation): without them the high code carried
no detail (tau = 0.000), with them 0.39 of it, and a high-code swap moved the low band by 5 % of
a low-code swap with the paper's two-way conditioning, 0 with the coarser one.
``--no-linear-path`` and ``--preset paper`` give the paper's model.

``pca`` is the closed-form linear reference: architecture ``linear`` (the linear path alone),
zero epochs: each band's PCA model with the networks' code sizes, fitted in seconds.

``tiny`` is for the tests: a narrow network (channels 8-16, 8 basis matrices), 20 epochs.

Any field can be overridden (``get_preset("paper", vertex_bias=True)``; the CLI's ``--lr``,
``--batch-size``, ``--epochs``, ``--steps``, ``--vertex-bias``, ...); every report names the preset
and the overrides that produced it (:meth:`Preset.describe`).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields, replace

from ..errors import SpectralMeshError


@dataclass(frozen=True)
class Preset:
    name: str
    lr: float
    epochs: int | None = None  # exactly one of epochs / steps
    steps: int | None = None  # optimiser steps; epochs = ceil(steps / steps_per_epoch)
    lr_decay: float | None = 0.99  # ExponentialLR gamma per epoch (paper: 1 % per epoch) ...
    lr_final: float | None = None  # ... or the lr ratio reached at the end (per-epoch factor derived)
    warmup: float = 0.0  # fraction of the steps with a linear lr warm-up
    clip_grad: float | None = None  # max gradient norm per band (None: no clipping)
    batch_size: int = 16
    betas: tuple[float, float] = (0.9, 0.999)
    kl_weight: float = 1e-6
    hidden: tuple[int, ...] = (32, 64, 128, 128)
    n_latent: int = 8
    architecture: str = "vcconv"  # the band encoder/decoder plug-in (spectralmesh.nn.architectures)
    arch_options: dict = field(default_factory=dict)  # options of ``architecture`` (defaults: the plug-in's)
    latent_channels: int | None = None  # None: 4 per band, 8 for a single band (Z = 8 x 8)
    precision: str = "fp32"  # "bf16" (CPU autocast) or "auto" (bf16 where the CPU has it natively)
    vertex_bias: bool = False  # per-vertex output bias of the decoders, initialised to the mean
    linear_path: bool = False  # a linear path per band started at its PCA model (spectralmesh.nn.linear_path)
    linear_basis: str = "euclidean"  # its code: principal coefficients of the band's "euclidean" displacements or its "features"
    linear_lr: float = 0.0  # learning rate of the linear maps relative to lr (0: they stay the closed-form PCA)
    conditioning: str = "all"  # "all": each decoder sees every other band's code (4.2); "coarser": only lower bands'

    def __post_init__(self):
        if (self.epochs is None) == (self.steps is None):
            raise SpectralMeshError(f"preset {self.name!r}: give exactly one of epochs and steps")
        if self.epochs is not None and (not isinstance(self.epochs, int) or self.epochs < 0):
            raise SpectralMeshError(f"preset {self.name!r}: epochs must be an integer >= 0, got {self.epochs!r}")
        if self.steps is not None and (not isinstance(self.steps, int) or self.steps < 1):
            raise SpectralMeshError(f"preset {self.name!r}: steps must be a positive integer, got {self.steps!r}")
        if (self.lr_decay is None) == (self.lr_final is None):
            raise SpectralMeshError(f"preset {self.name!r}: give exactly one of lr_decay and lr_final")
        for name in ("lr", "lr_decay", "lr_final", "clip_grad"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise SpectralMeshError(f"preset {self.name!r}: {name} must be a finite positive number, got {v!r}")
        if not (math.isfinite(self.linear_lr) and self.linear_lr >= 0):
            raise SpectralMeshError(f"preset {self.name!r}: linear_lr must be a finite number >= 0, got {self.linear_lr!r}")
        if not (math.isfinite(self.kl_weight) and self.kl_weight >= 0):
            raise SpectralMeshError(f"preset {self.name!r}: kl_weight must be a finite number >= 0")
        if not 0 <= self.warmup < 1:
            raise SpectralMeshError(f"preset {self.name!r}: warmup must be in [0, 1), got {self.warmup!r}")
        if self.linear_basis not in ("euclidean", "features"):
            raise SpectralMeshError(f"preset {self.name!r}: linear_basis must be 'euclidean' or 'features', "
                                    f"got {self.linear_basis!r}")
        if self.conditioning not in ("all", "coarser"):
            raise SpectralMeshError(f"preset {self.name!r}: conditioning must be 'all' or 'coarser', "
                                    f"got {self.conditioning!r}")
        if self.batch_size < 1:
            raise SpectralMeshError(f"preset {self.name!r}: batch_size must be >= 1, got {self.batch_size}")

    def to_dict(self) -> dict:
        d = asdict(self)
        d["betas"] = list(self.betas)
        d["hidden"] = list(self.hidden)
        return d

    def schedule(self, n_train: int) -> "Schedule":
        """Epochs, steps and per-epoch lr factor for ``n_train`` training meshes."""
        if n_train < 1:
            raise SpectralMeshError("no training meshes")
        per_epoch = math.ceil(n_train / self.batch_size)
        epochs = self.epochs if self.epochs is not None else math.ceil(self.steps / per_epoch)
        decay = self.lr_decay if self.lr_decay is not None else (
            self.lr_final ** (1.0 / max(epochs, 1)))
        return Schedule(epochs=epochs, steps_per_epoch=per_epoch, steps=epochs * per_epoch, lr_decay=decay,
                        warmup_steps=int(round(self.warmup * epochs * per_epoch)))

    def describe(self) -> str:
        """``quick`` or ``paper (lr=0.001, vertex_bias=True)``: the name and what differs from it."""
        base = PRESETS.get(self.name)
        if base is None:
            return self.name
        diff = [f"{f.name}={getattr(self, f.name)!r}" for f in fields(self)
                if f.name != "name" and getattr(self, f.name) != getattr(base, f.name)]
        return self.name + (f" ({', '.join(diff)})" if diff else "")


@dataclass(frozen=True)
class Schedule:
    epochs: int
    steps_per_epoch: int
    steps: int
    lr_decay: float
    warmup_steps: int


PRESETS: dict[str, Preset] = {
    "paper": Preset(name="paper", epochs=500, lr=1e-4, lr_decay=0.99, arch_options={"n_basis": 35}),
    "quick": Preset(name="quick", steps=240, lr=1e-3, lr_decay=None, lr_final=0.2, warmup=0.05, clip_grad=1.0,
                    precision="auto", vertex_bias=True, linear_path=True, conditioning="coarser",
                    arch_options={"n_basis": 35}),
    "pca": Preset(name="pca", epochs=0, lr=1e-3, lr_decay=1.0, vertex_bias=True, linear_path=True,
                  architecture="linear", arch_options={}),
    "tiny": Preset(name="tiny", epochs=20, lr=1e-2, lr_decay=1.0, batch_size=4, hidden=(8, 16, 16, 16),
                   arch_options={"n_basis": 8}),
}


#: what ``train`` uses without ``--preset`` (and the demo, the evaluation and the studio's models)
DEFAULT_PRESET = "quick"


def get_preset(name: str, **overrides) -> Preset:
    """A preset by name, with ``None``-valued overrides ignored. ``epochs`` given for a
    step-defined preset replaces its steps (and the other way round). Another ``architecture``
    starts from that plug-in's default options (the preset's are for its own architecture)."""
    if name not in PRESETS:
        raise SpectralMeshError(f"unknown preset '{name}' (choose from {', '.join(PRESETS)})")
    kw = {k: v for k, v in overrides.items() if v is not None}
    bad = set(kw) - {f.name for f in fields(Preset)}
    if bad:
        raise SpectralMeshError(f"unknown preset fields: {sorted(bad)}")
    if "hidden" in kw:
        kw["hidden"] = tuple(kw["hidden"])
    if "betas" in kw:
        kw["betas"] = tuple(kw["betas"])
    if "epochs" in kw and "steps" not in kw:
        kw["steps"] = None
    if "steps" in kw and "epochs" not in kw:
        kw["epochs"] = None
    if "lr_decay" in kw and "lr_final" not in kw:
        kw["lr_final"] = None
    if "lr_final" in kw and "lr_decay" not in kw:
        kw["lr_decay"] = None
    base = PRESETS[name]
    if kw.get("architecture", base.architecture) != base.architecture and "arch_options" not in kw:
        kw["arch_options"] = {}
    if "arch_options" in kw:
        kw["arch_options"] = dict(kw["arch_options"])
    return replace(base, **kw)


def preset_from_dict(d: dict) -> Preset:
    """A preset stored in a run's config.json (older runs: no steps/lr_final/warmup/clip fields;
    their ``vertex_bias`` default was on for every preset but ``tiny``)."""
    known = {f.name for f in fields(Preset)}
    kw = {k: v for k, v in d.items() if k in known}
    if "n_basis" in d and "arch_options" not in d:  # before architectures were plug-ins: vcConv's basis size
        kw["arch_options"] = {"n_basis": int(d["n_basis"])}
    kw.setdefault("vertex_bias", d.get("name") != "tiny")
    if "steps" not in kw and "epochs" not in kw:
        raise SpectralMeshError("stored preset has neither epochs nor steps")
    kw.setdefault("steps", None if kw.get("epochs") is not None else kw.get("steps"))
    if kw.get("lr_decay") is None and kw.get("lr_final") is None:
        kw["lr_decay"] = 0.99
    for k in ("hidden", "betas"):
        if k in kw:
            kw[k] = tuple(kw[k])
    return Preset(**kw)


def default_latent_channels(n_bands: int) -> int:
    """4 channels per band (paper 4.2); a single band (baseline VAE) gets 8, so Z is 8 x 8 = 64."""
    return 8 if n_bands == 1 else 4
