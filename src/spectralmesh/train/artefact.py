"""The model directory: everything inference needs, loaded without unpickling.

Layout (the training run directory is the model directory)::

    config.json               model config, preset, data summary, provenance, format/version
    weights.safetensors       network weights (float32); metadata "epoch"
    hierarchy.safetensors     pooling lists of the template (see spectralmesh.nn.hierarchy)
    architecture.safetensors  further template tables of the architecture, if it has any (spirals, edges)
    normalisation.safetensors "<band>/scale", "<band>/offset" (N, C): physical = x*scale + offset
    codes.safetensors         "<band>/mean" (d,), "<band>/cov" (d, d): the training codes' Gaussian
                              (what ``sample`` draws from; written when training ends)
    prepared/                 every file of the prepared directory except features.safetensors
"""
from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path

import torch

from ..errors import SpectralMeshError
from ..nn.architectures import get_architecture
from ..nn.hierarchy import Hierarchy
from ..nn.model import ModelConfig, SpectralMeshVAE
from ..prepared import META
from .checkpoint import atomic_save_tensors, atomic_write_json, load_tensors

MODEL_FORMAT = "spectralmesh-model"
CONFIG = "config.json"
WEIGHTS = "weights.safetensors"
HIERARCHY = "hierarchy.safetensors"
NORMALISATION = "normalisation.safetensors"
PREPARED = "prepared"
CODES = "codes.safetensors"
REQUIRED = (CONFIG, WEIGHTS, HIERARCHY, NORMALISATION, f"{PREPARED}/{META}")


def copy_prepared(src: str | Path, run: str | Path) -> Path:
    """Copy the prepared directory (all but the features) into ``run/prepared``."""
    src, dst = Path(src), Path(run) / PREPARED
    dst.mkdir(parents=True, exist_ok=True)
    for p in sorted(src.iterdir()):
        if p.name == "features.safetensors" or p.name.startswith("."):
            continue
        if p.is_dir():
            shutil.copytree(p, dst / p.name, dirs_exist_ok=True)
        else:
            shutil.copy2(p, dst / p.name)
    return dst


def write_static(run: str | Path, config_doc: dict, architecture: str, artifacts,
                 scale: dict[str, torch.Tensor], offset: dict[str, torch.Tensor]) -> None:
    """Files that do not change during training: config, the architecture's tables, normalisation."""
    run = Path(run)
    get_architecture(architecture).save_artifacts(artifacts, run)
    t = {f"{b}/scale": s for b, s in scale.items()}
    t.update({f"{b}/offset": o for b, o in offset.items()})
    atomic_save_tensors(run / NORMALISATION, t)
    write_config(run, config_doc)


def write_config(run: str | Path, config_doc: dict) -> None:
    """config.json of the model directory (format and version first), written atomically."""
    atomic_write_json(Path(run) / CONFIG, {"format": MODEL_FORMAT, "version": 1, **config_doc})


def write_weights(run: str | Path, model: torch.nn.Module, epoch: int = 0) -> None:
    atomic_save_tensors(Path(run) / WEIGHTS, model.state_dict(), metadata={"epoch": str(int(epoch))})


def write_code_stats(run: str | Path, stats: dict[str, tuple[torch.Tensor, torch.Tensor]]) -> None:
    """Per band (mean (d,), covariance (d, d)) of the training meshes' latent means."""
    t = {}
    for b, (m, c) in stats.items():
        t[f"{b}/mean"], t[f"{b}/cov"] = m, c
    atomic_save_tensors(Path(run) / CODES, t)


def read_code_stats(run: str | Path) -> dict[str, tuple[torch.Tensor, torch.Tensor]] | None:
    p = Path(run) / CODES
    if not p.is_file():
        return None
    t = load_tensors(p)
    out = {}
    for k in t:
        if k.endswith("/mean"):
            b = k[: -len("/mean")]
            if f"{b}/cov" not in t:
                raise SpectralMeshError(f"{p}: no '{b}/cov'")
            out[b] = (t[k], t[f"{b}/cov"])
    return out


@dataclass
class LoadedModel:
    """A trained model ready for inference (eval mode).

    ``encode(features)`` -> {band: (mu, logvar)} each (B, n_latent, c_band);
    ``code(features)`` -> the mean code Z (B, n_latent, C_Z); ``decode(z)`` -> {band: (B, N, C)}
    network-space features (``denormalise`` maps them to physical units). ``latent_slices`` gives
    each band's channel slice of Z's last axis.
    """

    path: Path
    config: dict
    model_config: ModelConfig
    module: SpectralMeshVAE
    hierarchy: Hierarchy
    scale: dict[str, torch.Tensor]
    offset: dict[str, torch.Tensor]
    artifacts: object = None

    @property
    def bands(self) -> list[str]:
        return self.module.band_names

    @property
    def band_specs(self):
        return self.model_config.bands

    @property
    def latent_slices(self) -> dict[str, slice]:
        return dict(self.module.latent_slices)

    @property
    def latent_shape(self) -> tuple[int, int]:
        return self.module.latent_shape

    @property
    def prepared_dir(self) -> Path:
        return self.path / PREPARED

    @property
    def device(self) -> torch.device:
        return next(self.module.parameters()).device

    def to(self, device) -> "LoadedModel":
        self.module.to(device)
        return self

    def _inputs(self, features: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        return {k: torch.as_tensor(v, dtype=torch.float32, device=self.device) for k, v in features.items()}

    @torch.no_grad()
    def encode(self, features: dict[str, torch.Tensor]) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
        return self.module.encode(self._inputs(features))

    @torch.no_grad()
    def code(self, features: dict[str, torch.Tensor]) -> torch.Tensor:
        stats = self.encode(features)
        return self.module.join({n: s[0] for n, s in stats.items()})

    @torch.no_grad()
    def decode(self, z: torch.Tensor) -> dict[str, torch.Tensor]:
        return self.module.decode(torch.as_tensor(z, dtype=torch.float32, device=self.device))

    def denormalise(self, band: str, x: torch.Tensor) -> torch.Tensor:
        return x * self.scale[band].to(x.device) + self.offset[band].to(x.device)

    def normalise(self, band: str, x: torch.Tensor) -> torch.Tensor:
        return (x - self.offset[band].to(x.device)) / self.scale[band].to(x.device)


def _unit_interval(v) -> str | None:
    """The Conditioning Factor's range (section 5): gamma in [0, 1]."""
    return None if 0.0 <= v <= 1.0 else f"(the conditioning factor gamma) must be in [0, 1], got {v!r}"


def read_config(path: str | Path) -> dict:
    """config.json of a model directory, checked field by field."""
    from ..io.files import read_json
    from ..io.schema import bad_field, field, list_of, one_of, positive

    cf = Path(path) / CONFIG
    doc = read_json(cf, "model config")
    field(doc, "format", "str", cf, check=one_of(MODEL_FORMAT))
    model = field(doc, "model", "dict", cf)
    for i, b in enumerate(list_of(model, "bands", "dict", cf, "model", min_len=1)):
        field(b, "name", "str", cf, f"model.bands[{i}]")
        field(b, "channels", "int", cf, f"model.bands[{i}]", check=positive)
        field(b, "latent_channels", "int", cf, f"model.bands[{i}]", required=False, check=positive)
    field(model, "n_vertices", "int", cf, "model", check=positive)
    field(model, "n_latent", "int", cf, "model", required=False, check=positive)
    field(model, "gamma", "number", cf, "model", required=False, check=_unit_interval)
    for i, h in enumerate(list_of(model, "hidden", "int", cf, "model", required=False)):
        if h <= 0:
            raise bad_field(cf, f"model.hidden[{i}]", f"must be positive, got {h}")
    tr = field(doc, "training", "dict", cf, required=False, default={})
    field(tr, "epochs", "int", cf, "training", required=False)
    field(tr, "seed", "int", cf, "training", required=False)
    field(doc, "preset", "dict", cf, required=False)
    return doc


def _broadcasts(shape, to: tuple[int, int]) -> bool:
    try:
        return tuple(torch.broadcast_shapes(tuple(shape), to)) == to
    except RuntimeError:
        return False


def load_weights(module: torch.nn.Module, state: dict[str, torch.Tensor], weights: Path, config: Path) -> None:
    """Load ``state`` (read from ``weights``) into ``module`` (built from ``config``) or refuse in one
    line naming the first tensor that is missing, of another shape (found vs expected), unexpected,
    or holding NaN or Inf."""
    expected = module.state_dict()
    cfg = getattr(module, "config", None)
    sizes = "" if cfg is None else (f" (model.hidden {cfg.hidden}, n_latent {cfg.n_latent}, bands "
                                    + ", ".join(f"{b.name}: {b.channels}ch -> {b.latent_channels}" for b in cfg.bands)
                                    + ")")
    for k, t in expected.items():
        if k not in state:
            raise SpectralMeshError(f"{weights}: no tensor {k!r}; {config}{sizes} expects one of shape "
                                    f"{tuple(t.shape)} (weights and config of different models?)")
        if tuple(state[k].shape) != tuple(t.shape):
            raise SpectralMeshError(f"{weights}: tensor {k!r} has shape {tuple(state[k].shape)}, {config}{sizes} "
                                    f"expects {tuple(t.shape)} (weights and config of different models?)")
    extra = [k for k in state if k not in expected]
    if extra:
        raise SpectralMeshError(f"{weights}: tensor {extra[0]!r} is not part of the network {config}{sizes} "
                                f"describes ({len(extra)} such tensor(s); weights and config of different models?)")
    for k, t in state.items():
        if t.is_floating_point() and not torch.isfinite(t).all():
            raise SpectralMeshError(f"{weights}: tensor {k!r} holds NaN or Inf")
    module.load_state_dict(state, strict=True)


def load_model(path: str | Path, device: str | torch.device = "cpu") -> LoadedModel:
    """Load a model directory (safetensors + JSON only; never unpickles)."""
    path = Path(path)
    if not path.is_dir():
        raise SpectralMeshError(f"{path}: model directory not found")
    for name in REQUIRED:
        if not (path / name).is_file():
            raise SpectralMeshError(f"{path / name}: missing from the model directory")
    doc = read_config(path)
    cf = path / CONFIG
    try:
        mcfg = ModelConfig.from_dict(doc["model"])
    except (TypeError, KeyError) as e:
        raise SpectralMeshError(f"{cf}: field 'model' malformed ({e})") from None
    except SpectralMeshError as e:  # a value ModelConfig refuses (band names, gamma, condition_on, options)
        raise SpectralMeshError(f"{cf}: {e}") from None
    arch = get_architecture(mcfg.architecture)
    try:
        artifacts = arch.load_artifacts(path)
    except SpectralMeshError:
        raise
    except Exception as e:  # safetensors' own error types for a truncated or foreign file
        raise SpectralMeshError(f"{path / HIERARCHY}: corrupt or truncated safetensors ({type(e).__name__})") from None
    hierarchy = artifacts if isinstance(artifacts, Hierarchy) else artifacts.hierarchy
    try:
        module = SpectralMeshVAE(mcfg, artifacts)
    except (IndexError, ValueError, RuntimeError) as e:
        tables = HIERARCHY if isinstance(artifacts, Hierarchy) else "architecture tables"
        raise SpectralMeshError(f"{cf}: does not match the model's {tables} ({e})") from None
    load_weights(module, load_tensors(path / WEIGHTS), path / WEIGHTS, cf)
    norm = load_tensors(path / NORMALISATION)
    scale, offset = {}, {}
    for b in mcfg.bands:
        for k, store in (("scale", scale), ("offset", offset)):
            key = f"{b.name}/{k}"
            if key not in norm:
                raise SpectralMeshError(f"{path / NORMALISATION}: no '{key}'")
            t = norm[key]
            if not _broadcasts(t.shape, (mcfg.n_vertices, b.channels)):
                raise SpectralMeshError(f"{path / NORMALISATION}: '{key}' has shape {tuple(t.shape)}, {cf} describes "
                                        f"({mcfg.n_vertices}, {b.channels})")
            if not torch.isfinite(t).all():
                raise SpectralMeshError(f"{path / NORMALISATION}: '{key}' holds NaN or Inf")
            store[b.name] = t
    module.eval()
    out = LoadedModel(path=path, config=doc, model_config=mcfg, module=module, hierarchy=hierarchy, artifacts=artifacts,
                      scale=scale, offset=offset)
    return out.to(device)
