"""``spectralmesh evaluate DATASET --preset quick --out DIR``: Tables 3-4 and Figure 3 on one dataset;
``--ks 100,250,500,1000`` / ``--bands 500 60,500``: quality against the band partition
(:mod:`spectralmesh.workflows.band_study`)."""
from __future__ import annotations

import argparse
from pathlib import Path

from ..spectral.bands import DEFAULT_K
from .options import add_overwrite, add_threads, nonneg_int, positive_int


def _band_study(args) -> int:
    from ..errors import SpectralMeshError
    from ..workflows.band_study import BandStudyConfig, band_study

    if args.ks is not None and args.bands is not None:
        raise SpectralMeshError("--ks: give --ks (two-band sets) or --bands (band sets), not both")
    for flag, given in (("--variants", args.variants), ("--table", args.table != 3), ("--k", args.k is not None)):
        if given:
            raise SpectralMeshError(f"{flag}: not with {'--ks' if args.ks is not None else '--bands'} "
                                    "(the band study trains one model per band set)")
    sets = [[k] for k in args.ks] if args.ks is not None else args.bands
    cfg = BandStudyConfig(dataset=Path(args.dataset), out=Path(args.out), band_sets=sets, preset=args.preset,
                          epochs=args.epochs, seed=args.seed, device=args.device, precision=args.precision,
                          threads=args.threads, progress=not args.quiet, overwrite=args.overwrite,
                          reference=not args.no_reference, latent_channels=args.latent_channels)
    summary = band_study(cfg)
    for r in summary["rows"]:
        t = r["test"]
        tau = "" if r.get("tau_detail") is None else f"  tau(high->detail) {r['tau_detail']:.3f}"
        print(f"{r['preset']:<6} {','.join(map(str, r['band_set'])):<10} ({', '.join(r['bands'])}): test L1 "
              f"{t['l1_x1e3']:.3f}e-3  DAME* {t['dame_x1e2']:.3f}e-2{tau}")
    print(f"wrote {cfg.out / 'results.json'} and {cfg.out / 'report.md'}"
          + (f" and {', '.join(summary['figures'])}" if summary["figures"] else ""))
    return 0


def _evaluate(args) -> int:
    from ..workflows.evaluate import DEFAULT_VARIANTS, EvalConfig, evaluate

    if args.ks is not None or args.bands is not None:
        return _band_study(args)
    for flag, given in (("--no-reference", args.no_reference), ("--latent-channels", args.latent_channels)):
        if given:
            from ..errors import SpectralMeshError

            raise SpectralMeshError(f"{flag}: only with --ks or --bands")
    args.k = DEFAULT_K if args.k is None else args.k

    from ..workflows.evaluate import TABLE2_VARIANTS

    if args.variants is not None:
        variants = tuple(v.strip() for v in args.variants.split(",") if v.strip())
        if not variants:
            from ..errors import SpectralMeshError

            raise SpectralMeshError(f"--variants {args.variants!r}: names no variant (a comma list, e.g. ours,pca64)")
    else:
        variants = TABLE2_VARIANTS if args.table == 2 else DEFAULT_VARIANTS
    cfg = EvalConfig(dataset=Path(args.dataset), out=Path(args.out), preset=args.preset, epochs=args.epochs,
                     k=args.k, seed=args.seed, device=args.device, variants=variants, progress=not args.quiet,
                     overwrite=args.overwrite, precision=args.precision, threads=args.threads)
    summary = evaluate(cfg)
    print(f"preset {summary['preset']}; DAME* = this package's masking (comparable within spectralmesh only)")
    for v, d in summary["variants"].items():
        print(f"{d['label']:<30} test L1 {d['test']['l1_x1e3']:.3f}e-3  DAME* {d['test']['dame_x1e2']:.3f}e-2  "
              f"|Δθ| {d['test']['dihedral_x1e2']:.3f}e-2")
    print(f"wrote {cfg.out / 'results.json'} and {cfg.out / 'report.md'}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    from ..workflows.evaluate import DEFAULT_VARIANTS

    p = sub.add_parser("evaluate", help="train and score every representation (paper Tables 3-4, Figure 3)")
    p.add_argument("dataset", help="folder of registered meshes")
    p.add_argument("--out", required=True)
    from ..train.presets import PRESETS
    from ..workflows.evaluate import LABELS

    p.add_argument("--preset", default="quick", choices=sorted(PRESETS))
    p.add_argument("--epochs", type=nonneg_int, default=None, help="override the preset's epochs")
    p.add_argument("--k", type=positive_int, default=None,
                   help=f"the band cut of the two-band variants (default {DEFAULT_K})")
    from .prepare import band_edges

    p.add_argument("--ks", type=band_edges, default=None, metavar="K1,K2,...",
                   help="quality against k: one two-band model per k (e.g. 100,250,500,1000), scored on the test "
                        "split (L1, DAME*, and on an ict-multi set the band swaps); table, report and k_sweep.png")
    p.add_argument("--bands", type=band_edges, nargs="+", default=None, metavar="EDGES",
                   help="compare band partitions: one model per set of edges, e.g. --bands 500 60,500 (two bands "
                        "against three)")
    p.add_argument("--latent-channels", type=positive_int, default=None, metavar="C",
                   help="with --ks/--bands: code channels per band (default 4): e.g. two bands at 6 against three "
                        "at 4 holds the code size fixed")
    p.add_argument("--no-reference", action="store_true",
                   help="with --ks/--bands: skip the closed-form pca model fitted beside each network")
    p.add_argument("--seed", type=nonneg_int, default=0)
    p.add_argument("--device", default="auto", choices=["auto", "cpu", "cuda"])
    p.add_argument("--variants", default=None,
                   help=f"comma list of {', '.join(LABELS)} (default: {','.join(DEFAULT_VARIANTS)})")
    p.add_argument("--table", type=int, choices=[3, 2], default=3,
                   help="3: the representations of Tables 3-4 (default); 2: ours vs four architectures (Table 2)")
    p.add_argument("--precision", default=None, choices=["auto", "fp32", "bf16"],
                   help="override the preset's precision (e.g. bf16 autocast for the paper preset on a CPU)")
    add_threads(p, "torch threads per training")
    p.add_argument("--quiet", action="store_true")
    add_overwrite(p)
    p.set_defaults(func=_evaluate)
