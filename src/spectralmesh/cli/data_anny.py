"""``spectralmesh data anny``: posed hands, bodies and heads with creases, pores and every factor.

``register(dsub)`` adds the action to the ``data`` command's subparsers (called from
:mod:`spectralmesh.cli.data`); the generator is :mod:`spectralmesh.data.articulated`.
"""
from __future__ import annotations

import argparse

from .options import add_overwrite, nonneg_int, positive_int


def _anny(args) -> int:
    from ..data.articulated import build_anny_dataset, read_manifest

    out = build_anny_dataset(args.out, part=args.part, n=args.n, seed=args.seed, creases=not args.no_creases,
                             pores=not args.no_pores, overwrite=args.overwrite, progress=not args.quiet)
    man = read_manifest(out)
    detail = [w for w, on in (("creases", man["creases"]), ("pores", man["pores"])) if on]
    print(f"wrote {man['n']} {args.part} meshes ({man['vertices']} vertices, {man['triangles']} triangles, metres; "
          f"phenotype + pose{''.join(' + ' + d for d in detail)}) to {out}")
    return 0


def register(dsub: argparse._SubParsersAction) -> None:
    from ..data.poses import PARTS

    m = dsub.add_parser("anny", help="posed hands, bodies or heads from the anny rigged human model, with pose-driven "
                                     "creases and pores, every factor in the manifest (needs spectralmesh[anny])")
    m.add_argument("--part", default="hand", choices=list(PARTS), help="which model (default hand)")
    m.add_argument("--n", type=positive_int, default=300, help="number of meshes (default 300)")
    m.add_argument("--seed", type=nonneg_int, default=0)
    m.add_argument("--no-creases", action="store_true", help="leave the pose-driven creases out")
    m.add_argument("--no-pores", action="store_true", help="leave the per-subject pore field out")
    m.add_argument("--out", required=True, help="output folder (must be empty, or a data set with --overwrite)")
    m.add_argument("--quiet", action="store_true")
    add_overwrite(m)
    m.set_defaults(func=_anny)
