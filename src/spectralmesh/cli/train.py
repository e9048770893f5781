"""``spectralmesh train PREPARED --preset paper --gamma 1.0 --out RUN``: train the band VAEs."""
from __future__ import annotations

import argparse

from .options import add_overwrite, add_threads, nonneg_float, nonneg_int, positive_float, positive_int, unit_float


def register(sub: argparse._SubParsersAction) -> None:
    from ..train.presets import PRESETS

    p = sub.add_parser("train", help="train the band VAEs on a prepared directory (paper 4.4, 6)",
                       description="Train one variational graph autoencoder per band on a prepared directory. "
                                   "The --out directory becomes the model directory (config.json, weights.safetensors, ...), "
                                   "with losses.csv and a checkpoint after every epoch. The directory is locked while "
                                   "a run lives; a second run into it is refused.")
    p.add_argument("prepared", nargs="?", help="prepared directory (from `spectralmesh prepare`); "
                                               "with --resume, defaults to the one the run used")
    p.add_argument("--out", required=True, help="run / model directory")
    p.add_argument("--preset", default=None, choices=sorted(PRESETS),
                   help="training preset (default quick: this package's short schedule with the PCA-started linear path; "
                        "paper: section 6 as written; pca: the closed-form linear model, no training)")
    p.add_argument("--gamma", type=unit_float, default=None, help="Conditioning Factor in [0, 1] (default 1.0)")
    p.add_argument("--epochs", type=nonneg_int, default=None, help="override the preset's epoch count")
    p.add_argument("--steps", type=positive_int, default=None, help="define the schedule by optimiser steps instead")
    p.add_argument("--seed", type=nonneg_int, default=None, help="seed of weights, data order and noise (default 0)")
    p.add_argument("--device", default="auto", choices=["auto", "cpu", "cuda"])
    p.add_argument("--resume", action="store_true", help="continue the run in --out from its last checkpoint")
    p.add_argument("--latent-channels", type=positive_int, default=None,
                   help="code channels per band (default 4; 8 for a single band)")
    p.add_argument("--precision", default=None, choices=["auto", "fp32", "bf16"],
                   help="fp32, bf16 autocast, or auto (bf16 on CPUs with native bf16); default: the preset's")
    p.add_argument("--lr", type=positive_float, default=None, help="override the preset's learning rate")
    p.add_argument("--batch-size", type=positive_int, default=None, help="override the preset's batch size")
    p.add_argument("--vertex-bias", default=None, action=argparse.BooleanOptionalAction,
                   help="decoders' per-vertex output bias started at the mean (not in the paper; on in quick)")
    p.add_argument("--clip-grad", type=positive_float, default=None, help="clip each band's gradient norm")
    p.add_argument("--linear-path", default=None, action=argparse.BooleanOptionalAction,
                   help="a linear path per band started at its PCA model, beside the graph network (not in the "
                        "paper; on in quick: the high code then carries the detail, docs/evaluation.md)")
    p.add_argument("--conditioning", default=None, choices=["all", "coarser"],
                   help="which other bands' codes each decoder sees (section 5): all (the paper's) or only the "
                        "coarser ones (default in quick: the low decoder never sees the high code)")
    p.add_argument("--linear-basis", default=None, choices=["euclidean", "features"],
                   help="the linear path's code: principal coefficients of the band's Euclidean displacements "
                        "(default) or of its features")
    p.add_argument("--linear-lr", type=nonneg_float, default=None,
                   help="learning rate of the linear maps relative to --lr (default 0: kept at the PCA start)")
    from ..nn.architectures import available_architectures

    p.add_argument("--arch", default=None, choices=available_architectures(),
                   help="band encoder/decoder architecture (default vcconv, the paper's)")
    p.add_argument("--arch-option", action="append", default=[], metavar="KEY=VALUE",
                   help="an option of the architecture (repeatable; VALUE is JSON, e.g. n_basis=20 or lengths=[9,9,9,9,9])")
    add_threads(p, "torch threads (default: torch's choice)")
    p.add_argument("--nproc", type=positive_int, default=None,
                   help="train data-parallel in this many processes on this machine (torchrun --standalone; for "
                        "several machines run torchrun yourself, see the README)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-cache", action="store_true",
                   help="write nothing to the cache of mesh hierarchies and graph tables ($SPECTRALMESH_CACHE, "
                        "default ~/.cache/spectralmesh); entries already there are still used")
    add_overwrite(p)
    p.set_defaults(func=run)


def check_architecture(args: argparse.Namespace) -> None:
    """What the preset and the options make together, refused naming the option (before any work):
    the ``linear`` architecture without the linear path it consists of, and a network architecture
    asked of a run that trains nothing (``--preset pca``: 0 epochs, its parameters would be stored
    untrained beside a model that is the plain PCA)."""
    from ..errors import SpectralMeshError
    from ..train.presets import DEFAULT_PRESET, get_preset

    pst = get_preset(args.preset or DEFAULT_PRESET)
    arch = args.arch or pst.architecture
    linear = pst.linear_path if args.linear_path is None else args.linear_path
    if arch == "linear" and not linear:
        if args.linear_path is False:
            whose = "--arch linear" if args.arch else f"preset {pst.name}'s architecture, linear,"
            raise SpectralMeshError(f"--no-linear-path: {whose} is the linear path alone; leave the linear path on")
        raise SpectralMeshError(f"--arch linear: the linear path alone, but preset {pst.name} has no linear path "
                                "(add --linear-path)")
    epochs = pst.epochs if args.epochs is None else args.epochs
    trains = args.steps is not None or (args.epochs is None and pst.steps is not None) or bool(epochs)
    if args.arch is not None and args.arch != "linear" and not trains:
        raise SpectralMeshError(f"--arch {args.arch}: preset {pst.name} trains nothing (0 epochs), so the {args.arch} "
                                f"network would be stored untrained; give --epochs or --steps to train it, or leave "
                                "--arch out")


def run(args: argparse.Namespace) -> int:
    from ..errors import SpectralMeshError
    from ..train.loop import train

    if not args.resume and not args.prepared:
        raise SpectralMeshError("train: PREPARED is required (unless --resume)")
    from ..train import distributed

    if args.nproc and args.nproc > 1 and not distributed.launched():
        argv, skip = [], False
        for a in args.argv:
            if skip:
                skip = False
                continue
            if a == "--nproc":
                skip = True
                continue
            if a.startswith("--nproc="):
                continue
            argv.append(a)
        return distributed.launch(argv, args.nproc)
    if args.resume and args.overwrite:
        raise SpectralMeshError("--resume and --overwrite exclude each other")
    if not args.resume:
        check_architecture(args)
    arch_options = None
    if args.arch_option:
        import json

        arch_options = {}
        for item in args.arch_option:
            if "=" not in item:
                raise SpectralMeshError(f"--arch-option {item!r}: use KEY=VALUE")
            k, v = item.split("=", 1)
            try:
                arch_options[k.strip()] = json.loads(v)
            except ValueError:
                arch_options[k.strip()] = v
    from ..cache import deferred_writes

    with deferred_writes(commit=not args.no_cache):  # a failed training leaves the cache as it was
        res = train(args.prepared, args.out, preset=args.preset, gamma=args.gamma, epochs=args.epochs,
                    seed=args.seed, device=args.device, resume=args.resume, progress=not args.no_progress,
                    latent_channels=args.latent_channels, precision=args.precision, threads=args.threads,
                    lr=args.lr, batch_size=args.batch_size, steps=args.steps, vertex_bias=args.vertex_bias,
                    clip_grad=args.clip_grad, overwrite=args.overwrite, architecture=args.arch,
                    linear_path=args.linear_path, linear_basis=args.linear_basis, linear_lr=args.linear_lr,
                    conditioning=args.conditioning,
                    arch_options=arch_options)
    last = res.history[-1] if res.history else {}
    from ..train.selection import VAL_L1

    parts = [f"{k}={v:.4g}" for k, v in last.items() if k.startswith(("train_l1_", VAL_L1))]
    first = res.epochs_done - res.epochs_trained
    span = f" (epochs {first}->{res.epochs_done})" if first else ""
    print(f"trained {res.epochs_trained} epochs{span} in {res.seconds:.1f} s -> {res.run}"
          + (f" ({', '.join(parts)})" if parts else ""))
    return 0
