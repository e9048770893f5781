"""``spectralmesh prepare DATASET --k 500 --out DIR`` (or ``--k auto [--k-criterion energy|knee|validated]``)."""
from __future__ import annotations

import argparse
import time

from .options import add_overwrite, finite_float, nonneg_int, positive_int


def k_value(text: str):
    """``--k``: a positive integer, or ``auto`` (chosen by ``--k-criterion``)."""
    if text.strip().lower() == "auto":
        return "auto"
    try:
        return positive_int(text)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1 or 'auto', got {text!r}") from None


def _prepare(args) -> int:
    from ..features import BandSpec
    from ..prepare import prepare
    from ..prepared import read_prepared_meta

    if args.k == "auto":
        from ..workflows import choose_k  # noqa: F401  (registers the validated criterion)
    cut = 1 if args.k == "auto" else args.k  # with --k auto prepare moves the cut to the chosen k
    if args.single:
        bands = BandSpec.single(args.single)
    else:
        bands = [BandSpec("high", args.high, cut, None), BandSpec("low", args.low, 0, cut)]
    t0 = time.perf_counter()
    out = prepare(args.dataset, args.out, k=args.k, bands=bands, seed=args.seed, solver=args.solver,
                  force=args.force, progress=not args.quiet, overwrite=args.overwrite, use_cache=not args.no_cache,
                  k_criterion=args.k_criterion, k_options={"energy": args.k_energy, "k_max": args.k_max})
    meta = read_prepared_meta(out)
    sizes = ", ".join(f"{s} {len(v)}" for s, v in meta["splits"].items())
    for w in meta.get("warnings", []):
        print(f"warning: {w}")
    print(f"prepared {meta['n_meshes']} meshes ({meta['n_vertices']} vertices; {sizes}; frame fitted on "
          f"{meta.get('frame', {}).get('fitted_on', '?')}) in {time.perf_counter() - t0:.1f} s -> {out}")
    if isinstance(meta.get("k_choice"), dict) and isinstance(meta["k_choice"].get("line"), str):
        print(meta["k_choice"]["line"])  # which criterion chose k, and why (prepared.json: k_choice)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("prepare", help="align, split into bands, build features and statistics")
    p.add_argument("dataset", help="folder of registered .obj/.ply meshes (split.json used if present)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--k", type=k_value, default=500,
                   help="eigenvectors in the low band (default 500), or 'auto': chosen from the data by --k-criterion "
                        "and recorded in prepared.json (k_choice)")
    p.add_argument("--k-criterion", default=None, metavar="NAME",
                   help="with --k auto: energy (default; the smallest k whose low band holds --k-energy of the train "
                        "deformations' M-norm energy), knee (the knee of that energy curve), validated (a pca model "
                        "per k of a sweep up to --k-max, scored on the validation split with L1 and DAME*)")
    p.add_argument("--k-energy", type=finite_float, default=None, metavar="SHARE",
                   help="with --k-criterion energy: the share of the energy to keep, in (0, 1) (default 0.99)")
    p.add_argument("--k-max", type=positive_int, default=None, metavar="N",
                   help="with --k auto: the largest k considered (default min(1000, vertices - 1))")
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
    p.add_argument("--no-cache", action="store_true",
                   help="write nothing to the basis cache ($SPECTRALMESH_CACHE, default ~/.cache/spectralmesh; "
                        "written only when prepare succeeds); a basis already there is still used")
    add_overwrite(p)
    p.set_defaults(func=_prepare)
