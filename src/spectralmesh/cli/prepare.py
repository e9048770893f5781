"""``spectralmesh prepare DATASET --k 500 --out DIR``."""
from __future__ import annotations

import argparse
import time

from .options import add_overwrite, nonneg_int, positive_int


def _prepare(args) -> int:
    from ..features import BandSpec
    from ..prepare import prepare
    from ..prepared import read_prepared_meta

    if args.single:
        bands = BandSpec.single(args.single)
    else:
        bands = [BandSpec("high", args.high, args.k, None), BandSpec("low", args.low, 0, args.k)]
    t0 = time.perf_counter()
    out = prepare(args.dataset, args.out, k=args.k, bands=bands, seed=args.seed, solver=args.solver,
                  force=args.force, progress=not args.quiet, overwrite=args.overwrite)
    meta = read_prepared_meta(out)
    sizes = ", ".join(f"{s} {len(v)}" for s, v in meta["splits"].items())
    for w in meta.get("warnings", []):
        print(f"warning: {w}")
    print(f"prepared {meta['n_meshes']} meshes ({meta['n_vertices']} vertices; {sizes}; frame fitted on "
          f"{meta.get('frame', {}).get('fitted_on', '?')}) in {time.perf_counter() - t0:.1f} s -> {out}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("prepare", help="align, split into bands, build features and statistics")
    p.add_argument("dataset", help="folder of registered .obj/.ply meshes (split.json used if present)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--k", type=positive_int, default=500, help="eigenvectors in the low band (default 500)")
    p.add_argument("--seed", type=nonneg_int, default=0, help="seed of the 85:5:10 split (when the dataset has none)")
    p.add_argument("--high", default="euclidean_std",
                   help="representation of the high band (default euclidean_std, this package's default since issue "
                        "20; dr_norm: the paper's normalised DR, per channel; dr_norm_vertex: DR per vertex)")
    p.add_argument("--low", default="euclidean_std", help="representation of the low band (default euclidean_std)")
    p.add_argument("--single", default=None, metavar="REP",
                   help="no band split: one band with this representation (baselines)")
    p.add_argument("--solver", default="auto", help="eigen solver (default auto)")
    p.add_argument("--force", action="store_true", help="recompute even if DIR is up to date")
    p.add_argument("--quiet", action="store_true")
    add_overwrite(p)
    p.set_defaults(func=_prepare)
