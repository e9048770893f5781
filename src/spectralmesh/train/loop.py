"""Training (paper 4.4, 6): band losses eq. 7-8, separated gradients, checkpoints, resume.

Loss of band ``i`` (eq. 7, 8): ``L_i = L1_i + phi * KL_i`` with

* ``L1_i = mean |scale_i * (D_i(Z) - F_i)|``: the L1 distance of the *denormalised* output and
  target (``denorm(x) = x * scale + offset``; the offset cancels), averaged over the batch, the
  vertices and the channels, so it is in the band's physical units per feature element. Both
  decoders output network-space features; for the low band this is eq. 8 up to where the
  destandardisation sits (the paper's ``D_low`` emits destandardised coordinates directly, ours
  emits standardised ones that are destandardised before the loss: the same affine map).
* ``KL_i`` = KL(q(Z_i | F_i) || N(0, I)) summed over the code elements, averaged over the batch;
  ``phi = 1e-6``.

One backward pass of ``sum_i L_i`` updates each band only by its own loss because the other
bands' codes enter a decoder detached (:class:`~spectralmesh.nn.model.SpectralMeshVAE`); the
single Adam optimiser (one parameter group per band) is element-wise, so it is the paper's two
Adam optimisers. The learning rate decays by ``lr_decay`` after every epoch (ExponentialLR).

Schedule (:mod:`spectralmesh.train.presets`): ``epochs`` or optimiser ``steps`` (then epochs =
ceil(steps / steps per epoch)); an optional linear lr warm-up over the first steps and a
gradient-norm clip per band (the ``quick`` preset: both; ``paper``: neither, as written).

Structure: :func:`resolve_settings` turns the arguments of a fresh or a resumed run into one
:class:`RunSettings`; :func:`build_run` builds model, optimiser, data and state (restored from
the checkpoint when resuming); :func:`train_step` is one optimiser step (also used by ``bench
train``); :func:`run_epoch` one pass; :func:`validate` the validation losses; :func:`train` runs
them under the directory lock (:mod:`spectralmesh.train.lock`) and writes the checkpoints.

Determinism: weights are initialised from ``torch.manual_seed(seed)``; the data order comes from
a generator seeded ``seed``, the reparameterisation noise and conditioning masks from one seeded
``seed + 1``. Both states, the global RNG state, the Adam state and the scheduler go into the
per-epoch checkpoint, so a resumed run reproduces the uninterrupted one bit for bit (same device
and thread count).
"""
from __future__ import annotations

import csv
import io
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import torch

from ..errors import SpectralMeshError
from ..io.files import atomic_write_text, remove_stale_temporaries
from ..nn.architectures import get_architecture
from ..nn.model import NetworkBand, ModelConfig, SpectralMeshVAE, kl_divergence
from . import artefact
from .checkpoint import CHECKPOINT_JSON, read_checkpoint, restore_checkpoint, save_checkpoint
from .data import PreparedData, read_prepared
from .cores import REFRESH_STEPS
from .distributed import SINGLE, DistInfo, shard, wrap
from .lock import LOCK_NAME, RunLock
from .presets import DEFAULT_PRESET, Preset, Schedule, default_latent_channels, get_preset, preset_from_dict
from .selection import Selection, val_l1

LOSSES_CSV = "losses.csv"
#: on CUDA, features up to this size are copied once into page-locked memory; larger sets stay
#: memory-mapped (bounded memory) and each batch is copied from the map
PIN_LIMIT = 2 * 2**30
_ALLOCATOR_TUNED = False


def tune_allocator() -> bool:
    """Keep freed memory in the process heap (glibc ``mallopt``) instead of unmapping it.

    Torch frees and re-allocates the same tens of MB per layer and step; glibc serves blocks
    over 128 KB-32 MB with fresh ``mmap`` pages, each first touch a page fault (slow in
    containers). With mmap off and no trimming, steady-state steps reuse warm pages. Process
    wide; set ``SPECTRALMESH_NO_MALLOPT=1`` to skip. Returns whether it was applied.
    """
    global _ALLOCATOR_TUNED
    if _ALLOCATOR_TUNED:
        return True
    if os.environ.get("SPECTRALMESH_NO_MALLOPT") or not sys.platform.startswith("linux"):
        return False
    try:
        import ctypes

        libc = ctypes.CDLL("libc.so.6")
        M_TRIM_THRESHOLD, M_MMAP_MAX = -1, -4
        ok = libc.mallopt(M_MMAP_MAX, 0) == 1 and libc.mallopt(M_TRIM_THRESHOLD, 2**31 - 1) == 1
    except (OSError, AttributeError):
        return False
    _ALLOCATOR_TUNED = bool(ok)
    return _ALLOCATOR_TUNED


def resolve_device(name: str = "auto") -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise SpectralMeshError(f"--device {name}: no CUDA device available")
    if name.startswith("cuda:") and name[5:].isdigit():
        return torch.device(name)
    if name not in ("cpu", "cuda"):
        raise SpectralMeshError(f"unknown device '{name}' (auto, cpu, cuda)")
    return torch.device(name)


def cpu_has_bf16() -> bool:
    """Whether this CPU computes bf16 natively (AMX or AVX-512 BF16): Linux /proc/cpuinfo flags."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("flags"):
                    flags = set(line.split(":", 1)[1].split())
                    return bool({"amx_bf16", "avx512_bf16"} & flags)
    except OSError:
        pass
    return False


def resolve_precision(precision: str, device: torch.device) -> str:
    """``auto``: bf16 autocast on a CPU with native bf16 (about 1.5x faster here, same losses) or a
    CUDA device that supports bf16, otherwise fp32. ``fp16`` (with a gradient scaler) is CUDA only."""
    if precision == "auto":
        if device.type == "cuda":
            return "bf16" if torch.cuda.is_bf16_supported() else "fp32"
        return "bf16" if device.type == "cpu" and cpu_has_bf16() else "fp32"
    if precision not in ("fp32", "bf16", "fp16"):
        raise SpectralMeshError(f"unknown precision '{precision}' (auto, fp32, bf16, fp16)")
    if precision == "fp16" and device.type != "cuda":
        raise SpectralMeshError("--precision fp16 needs a CUDA device (use bf16 on a CPU)")
    return precision


def autocast_context(device: torch.device, precision: str):
    if precision not in ("fp32", "bf16", "fp16"):
        raise SpectralMeshError(f"unknown precision '{precision}' (fp32, bf16, fp16)")
    dtype = torch.float16 if precision == "fp16" else torch.bfloat16
    return torch.autocast(device_type=device.type, dtype=dtype, enabled=precision != "fp32")


def band_losses(res: dict, targets: dict[str, torch.Tensor], scale: dict[str, torch.Tensor],
                kl_weight: float) -> dict[str, dict[str, torch.Tensor]]:
    """Eq. 7-8 per band: {"loss", "l1", "kl"} (scalars); L1 in physical units (mean over B, N, C)."""
    out = {}
    for name, y in res["out"].items():
        l1 = (scale[name] * (y.float() - targets[name])).abs().mean()
        kl = kl_divergence(res["mu"][name].float(), res["logvar"][name].float()).mean()
        out[name] = {"loss": l1 + kl_weight * kl, "l1": l1, "kl": kl}
    return out


def build_model_config(data: PreparedData, preset: Preset, gamma: float, latent_channels: int | None = None) -> ModelConfig:
    lc = latent_channels or preset.latent_channels or default_latent_channels(len(data.bands))
    bands = [NetworkBand(name=b["name"], representation=str(b.get("representation", "")), channels=int(b["channels"]),
                      latent_channels=int(b.get("latent_channels", lc))) for b in data.bands]
    arch = get_architecture(preset.architecture)
    return ModelConfig(bands=bands, n_vertices=data.n_vertices, hidden=list(preset.hidden), n_latent=preset.n_latent,
                       architecture=preset.architecture, arch_options=arch.options(preset.arch_options),
                       gamma=float(gamma), vertex_bias=preset.vertex_bias, linear_path=preset.linear_path,
                       condition_on=conditioning_map(data.bands, preset.conditioning))


def conditioning_map(bands: list[dict], mode: str) -> dict | None:
    """``ModelConfig.condition_on`` for a preset's ``conditioning``: None for "all" (the paper's:
    every decoder sees every other band's code); for "coarser", each band's decoder sees only the
    bands below it in frequency (``k_start`` smaller): the detail is conditioned on the shape,
    the shape never on the detail."""
    if mode == "all" or len(bands) < 2:
        return None
    start = {b["name"]: int(b.get("k_start") or 0) for b in bands}
    return {n: [m for m in start if start[m] < s] for n, s in start.items()}


def history_csv(history: list[dict]) -> str:
    if not history:
        return ""
    cols: list[str] = []
    for row in history:
        cols += [k for k in row if k not in cols]
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, lineterminator="\n")
    w.writeheader()
    for row in history:
        w.writerow({k: (f"{v:.8g}" if isinstance(v, float) else v) for k, v in row.items()})
    return buf.getvalue()


def make_optimizer(model: SpectralMeshVAE, preset: Preset, lr_decay: float | None = None):
    """One Adam group per band (4.4). The linear path's maps (:mod:`spectralmesh.nn.linear_path`)
    get ``lr * linear_lr``, and are frozen at their closed-form start when ``linear_lr`` is 0: their
    weights are O(1e-3) (unit-variance codes onto 1e5 features), so one Adam step at the networks'
    lr (every weight moves by ~lr) would erase the PCA start (measured: the high band's training L1
    rose from the PCA's to 0.080, above the mean predictor's 0.051)."""
    groups = []
    for n in model.band_names:
        maps = model.linear[n].maps() if model.linear is not None else []
        for p in maps:
            p.requires_grad_(preset.linear_lr > 0)
        ids = {id(p) for p in maps}
        groups.append({"params": [p for p in model.band_parameters(n) if id(p) not in ids], "name": n})
        if maps and preset.linear_lr > 0:
            groups.append({"params": maps, "name": f"{n}/linear", "lr": preset.lr * preset.linear_lr})
    opt = torch.optim.Adam(groups, lr=preset.lr, betas=tuple(preset.betas), fused=True)
    decay = lr_decay if lr_decay is not None else (preset.lr_decay if preset.lr_decay is not None else 1.0)
    sched = torch.optim.lr_scheduler.ExponentialLR(opt, gamma=decay)
    return opt, sched


# ----------------------------------------------------------------------------- settings

@dataclass
class RunSettings:
    """Everything that defines one training run, fresh or resumed, after defaults and checks."""

    prepared: Path
    out: Path
    preset: Preset
    gamma: float
    seed: int
    precision: str
    device: torch.device
    epochs: int | None  # target epoch count (None: the preset's schedule)
    latent_channels: int | None
    resume: bool
    model_config: ModelConfig | None = None  # stored config when resuming
    stored: dict | None = None  # the run's config.json when resuming


def resolve_settings(prepared, out, preset: str | None = None, gamma: float | None = None, epochs: int | None = None,
                     seed: int | None = None, device: str = "auto", resume: bool = False,
                     latent_channels: int | None = None, precision: str | None = None,
                     **preset_overrides) -> RunSettings:
    """Defaults for a fresh run; the stored settings for a resumed one (a conflicting argument is an error)."""
    out = Path(out)
    dev = resolve_device(device)
    if epochs is not None and (isinstance(epochs, bool) or not isinstance(epochs, int) or epochs < 0):
        raise SpectralMeshError(f"--epochs {epochs!r}: must be an integer >= 0")
    if gamma is not None and not (math.isfinite(gamma) and 0.0 <= gamma <= 1.0):
        raise SpectralMeshError(f"--gamma {gamma!r}: the conditioning factor must be in [0, 1]")
    if not resume:
        # a fresh run's epoch count is a preset field (a step-defined preset then spreads its lr
        # decay over those epochs); when resuming, ``epochs`` is the new target of the stored schedule
        pst = get_preset(preset or DEFAULT_PRESET, precision=precision, epochs=epochs, **preset_overrides)
        if prepared is None:
            raise SpectralMeshError("train: PREPARED is required (unless --resume)")
        return RunSettings(prepared=Path(prepared), out=out, preset=pst, gamma=1.0 if gamma is None else float(gamma),
                           seed=0 if seed is None else int(seed), precision=resolve_precision(pst.precision, dev),
                           device=dev, epochs=None, latent_channels=latent_channels, resume=False)
    doc = artefact.read_config(out) if (out / artefact.CONFIG).is_file() else None
    if doc is None or not (out / CHECKPOINT_JSON).is_file():
        raise SpectralMeshError(f"{out}: no training run to resume (no {artefact.CONFIG} and {CHECKPOINT_JSON})")
    tr, stored_preset = doc.get("training", {}), doc.get("preset", {})
    checks = [("gamma", gamma, tr.get("gamma")), ("seed", seed, tr.get("seed")), ("preset", preset, stored_preset.get("name")),
              ("precision", None if precision == "auto" else precision, tr.get("precision")),
              ("latent_channels", latent_channels, None)]
    checks += [(k, v, stored_preset.get(k)) for k, v in preset_overrides.items()]
    for name, given, value in checks:
        if given is not None and given != value:
            raise SpectralMeshError(f"--resume: {name} {given!r} differs from the run's {value!r} ({out / artefact.CONFIG})")
    pst = preset_from_dict(stored_preset)
    mcfg = ModelConfig.from_dict(doc["model"])
    return RunSettings(prepared=Path(prepared) if prepared else Path(tr["prepared"]), out=out, preset=pst,
                       gamma=float(mcfg.gamma), seed=int(tr["seed"]), precision=tr["precision"], device=dev,
                       epochs=epochs if epochs is not None else int(tr["epochs"]), latent_channels=None,
                       resume=True, model_config=mcfg, stored=doc)


# ----------------------------------------------------------------------------- the run

@dataclass
class Run:
    """A built run: the network, its optimiser state, the data and the bookkeeping."""

    settings: RunSettings
    data: PreparedData
    model_config: ModelConfig
    artifacts: object  # the architecture's template tables (vcConv: the mesh hierarchy)
    model: SpectralMeshVAE
    optimizer: torch.optim.Optimizer
    scheduler: object
    schedule: Schedule
    generators: dict[str, torch.Generator]
    scale: dict[str, torch.Tensor]
    target_epochs: int
    config_doc: dict
    history: list[dict] = field(default_factory=list)
    start_epoch: int = 0
    step: int = 0  # optimiser steps taken (for the warm-up)
    dist: DistInfo = SINGLE
    ddp: torch.nn.Module | None = None  # the DistributedDataParallel wrapper when dist.enabled
    scaler: object = None  # torch.amp.GradScaler for fp16 (CUDA)
    cores: object = None  # spectralmesh.train.cores.CoreShare: the thread pools' share of the cores
    selection: Selection | None = None  # which state the model directory holds (spectralmesh.train.selection)

    @property
    def names(self) -> list[str]:
        return [b.name for b in self.model_config.bands]


def run_provenance(data: PreparedData, preset: Preset, schedule: Schedule, mcfg: ModelConfig, seed: int) -> dict:
    """What a trained run is made from (compared by :func:`spectralmesh.train.runs.ensure_trained`);
    the target epoch count is not part of it (a longer run continues a shorter one)."""
    from ..provenance import record

    p = preset.to_dict()
    for k in ("epochs", "steps", "name"):
        p.pop(k, None)
    p["lr_decay_per_epoch"] = schedule.lr_decay
    return record(prepared=str(data.meta.get("key", "")), preset=p, model=mcfg.to_dict(), seed=int(seed))


def band_displacements(prepared: str | Path, split: str) -> dict[str, torch.Tensor]:
    """Per band the Euclidean displacements ``P_i - P̄`` (n, N, 3) of a split's aligned meshes (eq. 5)."""
    from ..features import FeaturePipeline
    from ..prepared import load_aligned

    pipe = FeaturePipeline.load(prepared)
    parts = pipe.split(load_aligned(prepared, split))
    return {b: torch.from_numpy(p - pipe.mean) for b, p in parts.items()}


def build_run(st: RunSettings, cache_dir: str | Path | None = None, dist: DistInfo = SINGLE) -> Run:
    """Model, optimiser, data and state for ``st`` (restored from the checkpoint when resuming)."""
    data = read_prepared(st.prepared)
    mcfg = st.model_config or build_model_config(data, st.preset, st.gamma, st.latent_channels)
    names = [b.name for b in mcfg.bands]
    if names != data.band_names:
        raise SpectralMeshError(f"{data.path}: bands {data.band_names} do not match the run's {names}")
    schedule = st.preset.schedule(data.n("train"))
    if st.resume and st.stored is not None:
        schedule = Schedule(**{**schedule.__dict__, "lr_decay": st.stored["training"].get("lr_decay", schedule.lr_decay)})
    target = int(st.epochs if st.epochs is not None else schedule.epochs)
    arch = get_architecture(mcfg.architecture)
    artifacts = arch.build_artifacts(data.faces, data.n_vertices, mcfg, cache_dir=cache_dir, vertices=data.mean)
    torch.manual_seed(st.seed)
    model = SpectralMeshVAE(mcfg, artifacts).to(st.device)
    opt, sched = make_optimizer(model, st.preset, schedule.lr_decay)
    gens = {"data": torch.Generator().manual_seed(st.seed),
            "noise": torch.Generator(device=st.device).manual_seed(st.seed + 1)}
    config_doc = {
        "model": mcfg.to_dict(),
        "preset": st.preset.to_dict(),
        "preset_description": st.preset.describe(),
        "training": {"gamma": mcfg.gamma, "seed": st.seed, "epochs": target, "precision": st.precision,
                     "prepared": str(Path(st.prepared).resolve()), "n_train": data.n("train"), "n_val": data.n("val"),
                     "kl_weight": st.preset.kl_weight, "steps_per_epoch": schedule.steps_per_epoch,
                     "steps": target * schedule.steps_per_epoch, "lr_decay": schedule.lr_decay,
                     "warmup_steps": schedule.warmup_steps},
        "data": {"n_vertices": data.n_vertices, "bands": data.bands,
                 "splits": {k: len(v) for k, v in data.splits.items()}},
        "hierarchy": arch.summary(artifacts),
        "parameters": model.parameter_count(),
        "latent_slices": {n: [s.start, s.stop] for n, s in model.latent_slices.items()},
        "provenance": run_provenance(data, st.preset, schedule, mcfg, st.seed),
    }
    run = Run(settings=st, data=data, model_config=mcfg, artifacts=artifacts, model=model, optimizer=opt,
              scheduler=sched, schedule=schedule, generators=gens, scale={b: s.to(st.device) for b, s in data.scale.items()},
              target_epochs=target, config_doc=config_doc)
    if st.resume:
        cdoc, tensors = read_checkpoint(st.out)
        restore_checkpoint(cdoc, tensors, model, opt, sched, gens, path=st.out / cdoc["tensors"])
        run.history = list(cdoc.get("history", []))
        run.start_epoch = int(cdoc["epoch"])
        run.step = int(cdoc.get("step", run.start_epoch * schedule.steps_per_epoch))
        if cdoc.get("selection") is not None:
            run.selection = Selection.from_dict(cdoc["selection"], str(st.out / CHECKPOINT_JSON))
    else:
        if mcfg.vertex_bias:
            model.init_vertex_bias({b: t.mean(0) for b, t in data.features["train"].items()})
        if mcfg.linear_path:
            dirs = band_displacements(data.path, "train") if st.preset.linear_basis == "euclidean" else None
            fitted = model.init_linear_path(data.features["train"], data.scale, directions=dirs)
            config_doc["linear_path"] = {"basis": st.preset.linear_basis, "bands": fitted}
    nbytes = sum(t.numel() * t.element_size() for sp in data.features.values() for t in sp.values())
    if st.device.type == "cuda" and nbytes <= PIN_LIMIT:  # page-locked copies: asynchronous uploads
        for split in data.features.values():
            for b in split:
                split[b] = split[b].pin_memory()
    run.dist = dist
    run.ddp = wrap(model, dist, st.device) if dist.enabled else None
    if st.precision == "fp16":
        run.scaler = torch.amp.GradScaler("cuda")
    return run


def bench_run(model: SpectralMeshVAE, preset: Preset, device: torch.device, precision: str,
              scale: dict[str, torch.Tensor]) -> Run:
    """A run around a given model without data or files, for ``bench train`` (which then times
    :func:`train_step` itself, not a copy of it)."""
    opt, sched = make_optimizer(model, preset)
    st = RunSettings(prepared=Path("."), out=Path("."), preset=preset, gamma=float(model.gamma), seed=0,
                     precision=resolve_precision(precision, device), device=device, epochs=None,
                     latent_channels=None, resume=False)
    run = Run(settings=st, data=None, model_config=model.config, artifacts=None, model=model, optimizer=opt,
              scheduler=sched, schedule=Schedule(1, 1, 1, 1.0, 0), generators={"noise": torch.Generator(device=device)},
              scale=scale, target_epochs=1, config_doc={})
    if st.precision == "fp16":
        run.scaler = torch.amp.GradScaler("cuda")
    return run


def train_step(run: Run, batch: dict[str, torch.Tensor], rows=None, weight: float = 1.0,
               check: bool = True, optimizer_step: bool = True) -> dict[str, dict[str, torch.Tensor]]:
    """One optimiser step on ``batch`` (eq. 7-8 per band, separated gradients, warm-up, clipping).

    Data-parallel: ``batch`` holds this rank's ``rows = (index, full_batch)`` of the global batch
    and ``weight`` scales its loss so the averaged gradient is the whole batch's
    (:mod:`spectralmesh.train.distributed`). ``check``: stop at a non-finite loss (a host sync;
    the epoch loop checks once per epoch instead on CUDA and under DDP).
    """
    st, pst = run.settings, run.settings.preset
    model, opt = run.model, run.optimizer
    net = run.ddp if run.ddp is not None else model
    with autocast_context(st.device, st.precision):
        res = net(batch, generator=run.generators["noise"], rows=rows)
    losses = band_losses(res, batch, run.scale, pst.kl_weight)
    total = sum(d["loss"] for d in losses.values())
    if check and not torch.isfinite(total):
        raise SpectralMeshError(f"{st.out}: training diverged at step {run.step + 1} (loss {float(total)}); "
                                "lower the learning rate")
    opt.zero_grad(set_to_none=True)
    scaled = total * weight if weight != 1.0 else total
    if run.scaler is not None:
        run.scaler.scale(scaled).backward()
    else:
        scaled.backward()
    if not optimizer_step:
        return losses
    if pst.clip_grad is not None:
        if run.scaler is not None:
            run.scaler.unscale_(opt)
        for name in run.names:
            torch.nn.utils.clip_grad_norm_(model.band_parameters(name), pst.clip_grad)
    warm = min(1.0, (run.step + 1) / run.schedule.warmup_steps) if run.schedule.warmup_steps else 1.0
    base = [g["lr"] for g in opt.param_groups]
    if warm < 1.0:
        for g in opt.param_groups:
            g["lr"] = g["lr"] * warm
    if run.scaler is not None:
        run.scaler.step(opt)
        run.scaler.update()
    else:
        opt.step()
    if warm < 1.0:
        for g, lr in zip(opt.param_groups, base):
            g["lr"] = lr
    run.step += 1
    return losses


def run_epoch(run: Run, epoch: int, bar=None) -> dict[str, float]:
    """One pass over the training split in a seeded order; the epoch's mean losses (over all ranks).

    Losses are summed on the device and read once per epoch (no host sync per step, except the
    divergence check and the progress bar in a single CPU process, where a sync costs nothing).
    """
    model, feats = run.model, run.data.features["train"]
    model.train()
    n_train, bs = run.data.n("train"), run.settings.preset.batch_size
    perm = torch.randperm(n_train, generator=run.generators["data"])
    dev = run.settings.device
    cheap_sync = dev.type == "cpu" and not run.dist.enabled
    keys = [f"train_{what}_{b}" for b in run.names for what in ("loss", "l1", "kl")]
    sums = torch.zeros(len(keys), dtype=torch.float64, device=dev)
    for s in range(0, n_train, bs):
        idx = perm[s:s + bs]
        local, weight = shard(len(idx), run.dist)
        mine = idx[local]
        batch = {b: t[mine].to(dev, non_blocking=True) for b, t in feats.items()}
        rows = (local, len(idx)) if run.dist.enabled else None
        losses = train_step(run, batch, rows=rows, weight=weight, check=cheap_sync)
        if run.cores is not None and run.step % REFRESH_STEPS == 0:
            run.cores.refresh()  # another job started or ended: take our share of the cores
        k = len(local) if weight > 0 else 0
        sums += torch.stack([losses[b][what].detach().double() for b in run.names
                             for what in ("loss", "l1", "kl")]) * k
        if bar is not None:
            bar.update(len(idx))
            bar.set_description(f"epoch {epoch + 1}/{run.target_epochs}")
            if cheap_sync:
                bar.set_postfix({f"L_{b}": f"{d['loss'].item():.4g}" for b, d in losses.items()}, refresh=False)
    if run.dist.enabled:
        import torch.distributed as tdist

        tdist.all_reduce(sums)
    vals = (sums / n_train).tolist()
    if not all(v == v and abs(v) != float("inf") for v in vals):
        raise SpectralMeshError(f"{run.settings.out}: training diverged in epoch {epoch + 1}; lower the learning rate")
    row = dict(zip(keys, vals))
    row["train_loss"] = sum(row[f"train_loss_{b}"] for b in run.names)
    return row


def validate(run: Run) -> dict[str, float]:
    """Validation losses with the mean code (no sampling, inference-mode conditioning)."""
    feats = run.data.features.get("val", {})
    n = int(next(iter(feats.values())).shape[0]) if feats else 0
    if n == 0:
        return {}
    st, model, bs = run.settings, run.model, run.settings.preset.batch_size
    model.eval()
    sums: dict[str, float] = {}
    with torch.no_grad(), autocast_context(st.device, st.precision):
        for s in range(0, n, bs):
            batch = {b: t[s:s + bs].to(st.device) for b, t in feats.items()}
            res = model(batch, sample=False)
            k = len(next(iter(batch.values())))
            for b, d in band_losses(res, batch, run.scale, st.preset.kl_weight).items():
                for what in ("loss", "l1"):
                    sums[f"val_{what}_{b}"] = sums.get(f"val_{what}_{b}", 0.0) + float(d[what]) * k
    return {k: v / n for k, v in sums.items()}


@torch.no_grad()
def code_statistics(run: Run) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
    """Mean and covariance of the training meshes' latent means per band (flattened codes)."""
    model, feats, st = run.model, run.data.features["train"], run.settings
    model.eval()
    mus: dict[str, list[torch.Tensor]] = {b: [] for b in run.names}
    n = run.data.n("train")
    for s in range(0, n, 32):
        stats = model.encode({b: t[s:s + 32].to(st.device) for b, t in feats.items()})
        for b, (mu, _) in stats.items():
            mus[b].append(mu.reshape(len(mu), -1).double().cpu())
    out = {}
    for b, parts in mus.items():
        X = torch.cat(parts)
        mean = X.mean(0)
        cov = torch.cov(X.T) if len(X) > 1 else torch.zeros(X.shape[1], X.shape[1], dtype=X.dtype)
        out[b] = (mean.float(), torch.atleast_2d(cov).float())
    return out


# ----------------------------------------------------------------------------- the whole run

@dataclass
class TrainResult:
    run: Path
    history: list[dict] = field(default_factory=list)
    epochs_done: int = 0  # epochs of the run in total
    epochs_trained: int = 0  # epochs trained by this call
    seconds: float = 0.0


_RUN_FILES = (artefact.CONFIG, artefact.WEIGHTS, artefact.HIERARCHY, artefact.NORMALISATION, artefact.CODES,
              "architecture.safetensors", CHECKPOINT_JSON, LOSSES_CSV)


def _clear_run(out: Path) -> None:
    """Remove the files of a previous run in ``out`` (``overwrite``); anything else is refused."""
    import shutil

    foreign = [p.name for p in out.iterdir() if p.name not in _RUN_FILES and p.name not in (LOCK_NAME, artefact.PREPARED)
               and not p.name.startswith("checkpoint-") and not p.name.startswith(".")]
    if foreign:
        raise SpectralMeshError(f"--out {out}: holds files that are not a training run ({sorted(foreign)[0]}); "
                                "choose an empty folder")
    for p in out.iterdir():
        if p.name == LOCK_NAME:
            continue
        if p.is_dir():
            shutil.rmtree(p)
        else:
            p.unlink()


def train(prepared: str | Path | None, out: str | Path, preset: str | None = None, gamma: float | None = None,
          epochs: int | None = None, seed: int | None = None, device: str = "auto", resume: bool = False,
          progress: bool = True, latent_channels: int | None = None, precision: str | None = None,
          threads: int | None = None, cache_dir: str | Path | None = None,
          log: Callable[[str], None] | None = None, overwrite: bool = False, **preset_overrides) -> TrainResult:
    """Train the band VAEs on a prepared directory into the model directory ``out``.

    ``preset`` defaults to ``quick`` (:data:`DEFAULT_PRESET`); ``preset_overrides`` (e.g. ``lr``, ``batch_size``, ``steps``,
    ``vertex_bias``) replace preset fields. A fresh run needs an empty ``out`` (``overwrite``
    replaces a previous run there); ``resume`` continues it with its stored settings (conflicting
    ones are an error). ``epochs`` overrides the epoch count, also when resuming (train on up to
    that epoch). The directory is locked while the run lives. Under torchrun the processes train
    data-parallel (:mod:`spectralmesh.train.distributed`); rank 0 writes everything.
    ``threads`` (default: the cores this process may use, :func:`~.distributed.cores_for_process`)
    sizes torch's and the BLAS thread pools.
    """
    from . import distributed
    from .cores import CoreShare

    if threads is not None and threads < 1:
        raise SpectralMeshError(f"--threads {threads}: must be >= 1")
    want_cuda = device in ("auto", "cuda") and torch.cuda.is_available()
    dist = distributed.init(torch.device("cuda" if want_cuda else "cpu"))
    device = distributed.device_for(dist, device)
    log = log or (lambda s: print(s, file=sys.stderr))
    if not dist.is_main:
        log, progress = (lambda s: None), False
    tune_allocator()
    try:
        with CoreShare(fixed=threads) as share:
            return _train(prepared, out, preset, gamma, epochs, seed, device, resume, progress, latent_channels,
                          precision, cache_dir, log, overwrite, dist, share=share, **preset_overrides)
    finally:
        distributed.finish(dist)


def _train(prepared, out, preset, gamma, epochs, seed, device, resume, progress, latent_channels, precision,
           cache_dir, log, overwrite, dist, share=None, **preset_overrides) -> TrainResult:
    """Settings, the directory checks and lock (rank 0; failures reach every rank), then the epochs."""
    from . import distributed

    main = dist.is_main
    problem = None
    try:
        st = resolve_settings(prepared, out, preset, gamma, epochs, seed, device, resume, latent_channels, precision,
                              **preset_overrides)
    except SpectralMeshError as e:
        if not dist.enabled:
            raise
        st, problem = None, str(e)
    distributed.broadcast_error(dist, problem)
    out = st.out

    def refuse_non_empty(probe: bool = True) -> None:
        if probe and out.is_dir():
            RunLock.refuse_if_held(out)  # a live run is named (PID) before any advice about flags
        if resume or not out.is_dir():
            return
        if (out / CHECKPOINT_JSON).exists() and not overwrite:
            raise SpectralMeshError(f"{out}: holds a training run already (use --resume, --overwrite, or another --out)")
        if any(p.name != LOCK_NAME for p in out.iterdir()) and not overwrite:
            raise SpectralMeshError(f"--out {out}: not empty; pass --overwrite to replace it, or choose another folder")

    lock = RunLock(out) if main else None
    try:
        problem = None
        if main:
            try:
                refuse_non_empty()  # before the lock file is created in a folder we may not use
                if out.exists() and not out.is_dir():
                    raise SpectralMeshError(f"--out {out}: exists and is not a directory")
                lock.acquire()
                remove_stale_temporaries(out, locked=True)
                refuse_non_empty(probe=False)  # again under the lock: another run may have started meanwhile
                if not resume and any(p.name != LOCK_NAME for p in out.iterdir()):
                    _clear_run(out)
            except SpectralMeshError as e:
                if not dist.enabled:
                    raise
                problem = str(e)
        distributed.broadcast_error(dist, problem)
        run, trained, t_start = _run_epochs(st, cache_dir, dist, log, progress, share)
    finally:
        if lock is not None:
            lock.release()
    done = run.history[-1]["epoch"] if run.history else run.start_epoch
    return TrainResult(run=out, history=run.history, epochs_done=done, epochs_trained=trained,
                       seconds=time.perf_counter() - t_start)


def _run_epochs(st: RunSettings, cache_dir, dist: DistInfo, log, progress: bool, share=None):
    """Build the run and train its remaining epochs; rank 0 writes the model directory."""
    from tqdm.auto import tqdm

    from . import distributed

    main, out = dist.is_main, st.out
    resume = st.resume
    run = build_run(st, cache_dir, dist)
    run.cores = share
    data, model, mcfg = run.data, run.model, run.model_config
    if main:
        if resume:
            artefact.write_config(out, run.config_doc)
        else:
            artefact.copy_prepared(data.path, out)
            artefact.write_static(out, run.config_doc, mcfg.architecture, run.artifacts, data.scale, data.offset)
        if run.selection is None:  # a fresh run, or one resumed from before model selection: its start
            run.selection = Selection.begin(run.start_epoch, val_l1(validate(run), run.names))
            artefact.write_weights(out, model, run.start_epoch)
    n_train = data.n("train")
    par = f"; {dist.world} processes ({dist.backend}), {torch.get_num_threads()} threads each" if dist.enabled \
        else f"; {torch.get_num_threads()} threads"
    log(f"training {', '.join(f'{b.name} ({b.representation}, {b.channels}ch -> {b.latent_channels})' for b in mcfg.bands)}"
        f" on {n_train} meshes x {data.n_vertices} vertices; {mcfg.architecture} {run.artifacts.sizes}, "
        f"{run.config_doc['parameters']['total']:,} parameters; preset "
        f"{st.preset.describe()}, gamma {mcfg.gamma}, {st.precision}, device {st.device}{par}, epochs "
        f"{run.start_epoch}->{run.target_epochs} ({run.schedule.steps_per_epoch} steps each)")
    bar = tqdm(total=max(0, run.target_epochs - run.start_epoch) * n_train, unit="mesh", disable=not progress,
               dynamic_ncols=True, leave=True)
    t_start = time.perf_counter()
    trained = 0
    try:
        for epoch in range(run.start_epoch, run.target_epochs):
            t0 = time.perf_counter()
            lr = run.optimizer.param_groups[0]["lr"]
            row = {"epoch": epoch + 1, "lr": lr}
            row.update(run_epoch(run, epoch, bar))
            run.scheduler.step()
            train_s = time.perf_counter() - t0
            taken = False
            if main:
                row.update(validate(run))
                taken = run.selection.consider(epoch + 1, val_l1(row, run.names))
                row["selected_epoch"] = run.selection.epoch
            row["seconds"] = time.perf_counter() - t0
            row["meshes_per_s"] = n_train / train_s
            run.history.append(row)
            if main:
                save_checkpoint(out, epoch + 1, model, run.optimizer, run.scheduler, run.generators,
                                {"history": run.history, "step": run.step, "selection": run.selection.to_dict()})
                if taken:
                    artefact.write_weights(out, model, epoch + 1)
                atomic_write_text(out / LOSSES_CSV, history_csv(run.history))
            trained += 1
            post = {f"L_{b}": f"{row[f'train_loss_{b}']:.4g}" for b in run.names}
            post.update({f"val_{b}": f"{v:.4g}" for b, v in val_l1(row, run.names).items()})
            post["mesh/s"] = f"{row['meshes_per_s']:.1f}"
            bar.set_postfix(post)
    finally:
        bar.close()
    if main:
        finish_selection(run)
    distributed.barrier(dist)
    return run, trained, t_start


def finish_selection(run: Run) -> None:
    """Put the selected state (what ``weights.safetensors`` holds) back into the model, write the
    training codes' statistics of that state and record the selection in config.json."""
    out, sel = run.settings.out, run.selection
    last = run.history[-1]["epoch"] if run.history else run.start_epoch
    if sel.epoch != last:
        artefact.load_weights(run.model, artefact.load_tensors(out / artefact.WEIGHTS), out / artefact.WEIGHTS,
                              out / artefact.CONFIG)
    artefact.write_code_stats(out, code_statistics(run))
    run.config_doc["training"]["selected_epoch"] = sel.epoch
    run.config_doc["selection"] = sel.to_dict()
    artefact.write_config(out, run.config_doc)
