"""``spectralmesh prepare DATASET --k 500 --out DIR`` (or ``--k auto [--k-criterion energy|knee|validated]``)."""
from __future__ import annotations

import argparse
import time

from ..spectral.bands import DEFAULT_K
from .options import add_overwrite, finite_float, name_value_pairs, nonneg_int, positive_int


def k_value(text: str):
    """``--k``: a positive integer, or ``auto`` (chosen by ``--k-criterion``)."""
    if text.strip().lower() == "auto":
        return "auto"
    try:
        return positive_int(text)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1 or 'auto', got {text!r}") from None


def band_edges(text: str) -> list[int]:
    """``--bands``: ascending eigenvector counts, comma separated (``60,500``: three bands)."""
    parts = [t.strip() for t in text.split(",")]
    try:
        edges = [positive_int(t) for t in parts]
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"must be ascending integers >= 1 separated by commas, got {text!r}") from None
    from ..errors import SpectralMeshError
    from ..features import check_edges

    try:
        return check_edges(edges, None)
    except SpectralMeshError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def band_reprs(text: str) -> dict[str, str]:
    """``--band-repr``: ``NAME=REP`` pairs, comma separated (``mid=euclidean_std,high=dr_norm``)."""
    return name_value_pairs(text, str, "REPRESENTATION")


def _known_representation(flag: str, name: str) -> None:
    """An unknown representation is one line naming the option that gave it."""
    from ..errors import SpectralMeshError
    from ..representations import get_representation

    try:
        get_representation(name)
    except SpectralMeshError as e:
        raise SpectralMeshError(f"{flag}: {e}") from None


def bands_of(args):
    """The BandSpecs of ``prepare``'s options (``--single``, ``--bands``/``--k``, ``--band-repr``,
    ``--low``/``--high``)."""
    from ..errors import SpectralMeshError
    from ..features import BandSpec

    if args.single:
        if args.bands is not None or args.band_repr is not None:
            raise SpectralMeshError(f"--single: no band split, so no {'--bands' if args.bands else '--band-repr'}")
        _known_representation(f"--single {args.single}", args.single)
        return BandSpec.single(args.single)
    if args.bands is not None and args.k is not None:
        raise SpectralMeshError("--bands: give the band edges or --k (the one edge of two bands), not both")
    if args.k == "auto":
        edges = [1]  # with --k auto prepare moves the cut to the chosen k
    else:
        edges = args.bands if args.bands is not None else [args.k if args.k is not None else DEFAULT_K]
    reps = dict(args.band_repr or {})
    names = BandSpec.names_for(len(edges) + 1)
    for band in ("low", "high"):
        given = getattr(args, band)
        if given is not None and reps.get(band, given) != given:
            raise SpectralMeshError(f"--{band} {given} and --band-repr {band}={reps[band]} disagree")
    bad = [b for b in reps if b not in names]
    if bad:
        raise SpectralMeshError(f"--band-repr: no band {bad[0]!r}; {len(names)} bands are {', '.join(names)}")
    for b, r in reps.items():
        _known_representation(f"--band-repr {b}={r}", r)
    for band in ("low", "high"):
        if getattr(args, band):
            _known_representation(f"--{band} {getattr(args, band)}", getattr(args, band))
            reps.setdefault(band, getattr(args, band))
    return BandSpec.at_edges(edges, reps)


def _prepare(args) -> int:
    from ..prepare import prepare
    from ..prepared import read_prepared_meta

    bands = bands_of(args)
    if args.bands is None and args.k is None:
        args.k = DEFAULT_K
    elif args.bands is not None:
        args.k = None  # prepare takes k from the band edges (and names --bands in its messages)
    t0 = time.perf_counter()
    out = prepare(args.dataset, args.out, k=args.k, bands=bands, seed=args.seed, solver=args.solver,
                  force=args.force, progress=not args.quiet, overwrite=args.overwrite, use_cache=not args.no_cache,
                  k_criterion=args.k_criterion, k_options={"energy": args.k_energy, "k_max": args.k_max, "sweep": args.k_sweep,
                                                      "preset": args.k_preset, "steps": args.k_steps},
                  align=args.align)
    meta = read_prepared_meta(out)
    sizes = ", ".join(f"{s} {len(v)}" for s, v in meta["splits"].items())
    for w in meta.get("warnings", []):
        print(f"warning: {w}")
    fixed = ", fixed: no per-mesh rotation" if meta.get("frame", {}).get("motion") == "fixed" else ""
    print(f"prepared {meta['n_meshes']} meshes ({meta['n_vertices']} vertices; {sizes}; frame fitted on "
          f"{meta.get('frame', {}).get('fitted_on', '?')}{fixed}) in {time.perf_counter() - t0:.1f} s -> {out}")
    if isinstance(meta.get("k_choice"), dict) and isinstance(meta["k_choice"].get("line"), str):
        print(meta["k_choice"]["line"])  # which criterion chose k, and why (prepared.json: k_choice)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("prepare", help="align, split into bands, build features and statistics")
    p.add_argument("dataset", help="folder of registered .obj/.ply meshes (split.json used if present)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--k", type=k_value, default=None,
                   help=f"eigenvectors in the low band (default {DEFAULT_K}), or 'auto': chosen from the data by --k-criterion "
                        "and recorded in prepared.json (k_choice)")
    p.add_argument("--bands", type=band_edges, default=None, metavar="EDGES",
                   help="more than two bands (paper section 8): ascending band edges in eigenvectors, e.g. 60,500 "
                        "for low [0,60), mid [60,500), high [500,N); four or more bands are named low, mid1, mid2, "
                        "..., high. Instead of --k")
    p.add_argument("--band-repr", type=band_reprs, default=None, metavar="NAME=REP,...",
                   help="each band's representation, e.g. mid=euclidean_std,high=dr_norm (default: "
                        "euclidean_std for every band; --low/--high set those two)")
    p.add_argument("--k-criterion", default=None, metavar="NAME",
                   help="with --k auto: energy (default; the smallest k whose low band holds --k-energy of the train "
                        "deformations' M-norm energy), knee (the knee of that energy curve), validated (a pca model "
                        "per k of a sweep up to --k-max, scored on the validation split with L1 and DAME*)")
    p.add_argument("--k-energy", type=finite_float, default=None, metavar="SHARE",
                   help="with --k-criterion energy: the share of the energy to keep, in (0, 1) (default 0.99)")
    p.add_argument("--k-max", type=positive_int, default=None, metavar="N",
                   help="with --k auto: the largest k considered (default min(1000, vertices - 1))")
    p.add_argument("--k-sweep", type=band_edges, default=None, metavar="K1,K2,...",
                   help="with --k-criterion validated: the ks tried (default --k-max x 1/20, 1/10, 1/4, 1/2, 1)")
    p.add_argument("--k-preset", default=None, metavar="PRESET",
                   help="with --k-criterion validated: the model fitted per k (default pca, closed form; quick with "
                        "--k-steps N: a budgeted network)")
    p.add_argument("--k-steps", type=positive_int, default=None, metavar="N",
                   help="with --k-criterion validated and a network --k-preset: optimiser steps per k")
    p.add_argument("--seed", type=nonneg_int, default=0, help="seed of the 85:5:10 split (when the dataset has none)")
    p.add_argument("--high", default=None,
                   help="representation of the high band (default euclidean_std, this package's default since issue "
                        "20; dr_norm: the paper's normalised DR, per channel; dr_norm_vertex: DR per vertex)")
    p.add_argument("--low", default=None, help="representation of the low band (default euclidean_std)")
    p.add_argument("--single", default=None, metavar="REP",
                   help="no band split: one band with this representation (baselines)")
    p.add_argument("--solver", default="auto", help="eigen solver (default auto)")
    p.add_argument("--align", choices=("rigid", "fixed"), default="rigid",
                   help="rigid (default, section 4.1): each mesh's centroid and rotation taken out before the "
                        "cube scale; fixed: the meshes' own shared frame kept (one centre, no rotation), for "
                        "posed meshes of a rig with its root fixed (data anny)")
    p.add_argument("--force", action="store_true", help="recompute even if DIR is up to date")
    p.add_argument("--quiet", action="store_true")
    p.add_argument("--no-cache", action="store_true",
                   help="write nothing to the basis cache ($SPECTRALMESH_CACHE, default ~/.cache/spectralmesh; "
                        "written only when prepare succeeds); a basis already there is still used")
    add_overwrite(p)
    p.set_defaults(func=_prepare)
