"""``spectralmesh data ict-multi``: the multi-frequency ICT data set with known factors (issue 12).

``register(dsub)`` adds the action to the ``data`` command's subparsers (called from
:mod:`spectralmesh.cli.data`).
"""
from __future__ import annotations

import argparse

from ..spectral.bands import DEFAULT_K
from .options import add_overwrite, nonneg_int, positive_int, signed_unit_float


def _ict_multi(args) -> int:
    from ..data.ict_multi import build_ict_multi_dataset, read_manifest

    out = build_ict_multi_dataset(args.out, n=args.n, seed=args.seed, region=args.region, rho=args.rho,
                                  pores=not args.no_pores, overwrite=args.overwrite, progress=not args.quiet,
                                  src=args.src, shape_k=args.shape_k)
    man = read_manifest(out)
    detail = "wrinkles" + ("" if args.no_pores else " + pores")
    print(f"wrote {man['n']} meshes ({man['vertices']} vertices, {man['triangles']} triangles; "
          f"identity + expressions + {detail}, rho {man['rho']:g}) to {out}")
    return 0


def register(dsub: argparse._SubParsersAction) -> None:
    m = dsub.add_parser("ict-multi", help="ICT identities + expressions + procedural wrinkles/pores, every factor "
                                         "in the manifest (a data set with a real high band)")
    m.add_argument("--src", default=None, help="ICT-FaceKit folder (default: $SPECTRALMESH_ICT or ../shared/ict-facekit)")
    m.add_argument("--region", default="head", choices=["face", "head", "narrow", "full"])
    m.add_argument("--n", type=positive_int, default=300, help="number of meshes (default 300)")
    m.add_argument("--seed", type=nonneg_int, default=0)
    m.add_argument("--rho", type=signed_unit_float, default=0.0,
                   help="correlation of the detail amplitude with the identity's 'age' direction, in [-1, 1] "
                        "(default 0: detail independent of shape)")
    m.add_argument("--no-pores", action="store_true", help="wrinkles only, no fine pore noise")
    m.add_argument("--shape-k", type=nonneg_int, default=DEFAULT_K,
                   help="low-pass the ICT identity/expression deltas to this many eigenvectors of the neutral "
                        f"head (default {DEFAULT_K}, the band cut; 0: ICT as shipped)")
    m.add_argument("--out", required=True, help="output folder (must be empty, or a data set with --overwrite)")
    m.add_argument("--quiet", action="store_true")
    add_overwrite(m)
    m.set_defaults(func=_ict_multi)
