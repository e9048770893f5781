"""``spectralmesh data check DIR`` and ``spectralmesh data ict ...``."""
from __future__ import annotations

import argparse
import json
import time

from .options import add_overwrite, nonneg_int, positive_int


def _check(args) -> int:
    """The files (:class:`~spectralmesh.data.meshset.MeshSet`), then what ``prepare`` would refuse
    in the set (:func:`spectralmesh.prepare.check_dataset`: the same functions, the same lines)."""
    from ..data.meshset import MeshSet
    from ..prepare import check_dataset

    t0 = time.perf_counter()
    ms = MeshSet.load(args.dir)
    split, split_file, _ = check_dataset(ms, args.dir, seed=args.seed)
    dt = time.perf_counter() - t0
    s = ms.summary()
    sizes = ", ".join(f"{k} {len(v)}" for k, v in split.items())
    where = split_file.name if split_file is not None else f"seeded default, --seed {args.seed}"
    if args.json:
        print(json.dumps({**s, "split": {k: len(v) for k, v in split.items()},
                          "split_file": None if split_file is None else str(split_file), "load_seconds": dt},
                         indent=1))
        return 0
    lo, hi = s["bbox_min"], s["bbox_max"]
    print(f"source    {s['source']}")
    print(f"meshes    {s['meshes']}")
    print(f"vertices  {s['vertices']}")
    print(f"faces     {s['faces']} triangles")
    print(f"split     {sizes} ({where})")
    print(f"bbox      [{lo[0]:.4g}, {lo[1]:.4g}, {lo[2]:.4g}] .. [{hi[0]:.4g}, {hi[1]:.4g}, {hi[2]:.4g}]")
    print(f"checked in {dt:.2f} s")
    for w in s["warnings"]:
        print(f"warning: {w}")
    if not s["warnings"]:
        print("ok: no warnings")
    return 0


def _ict(args) -> int:
    from ..data.ict_dataset import build_ict_dataset
    from ..data.meshset import MeshSet

    out = build_ict_dataset(args.out, n=args.n, seed=args.seed, region=args.region, n_modes=args.modes,
                            src=args.src, progress=not args.quiet, overwrite=args.overwrite)
    ms = MeshSet.from_folder(out)
    print(f"wrote {len(ms)} meshes ({ms.n_vertices} vertices, {len(ms.faces)} triangles) to {out}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("data", help="build and check registered mesh sets")
    dsub = p.add_subparsers(dest="data_cmd", metavar="ACTION")
    c = dsub.add_parser("check", help="validate a folder of registered meshes (every rule prepare applies) "
                                      "and print a summary")
    c.add_argument("dir", help="folder of .obj/.ply meshes (and its split.json, if any)")
    c.add_argument("--json", action="store_true", help="print the summary as JSON")
    c.add_argument("--seed", type=nonneg_int, default=0,
                   help="seed of the default split when the folder has no split.json (as prepare --seed)")
    c.set_defaults(func=_check)
    i = dsub.add_parser("ict", help="sample faces from the ICT-FaceKit identity model")
    i.add_argument("--src", default=None, help="ICT-FaceKit folder (default: $SPECTRALMESH_ICT or ../shared/ict-facekit)")
    i.add_argument("--region", default="head", choices=["face", "head", "narrow", "full"])
    i.add_argument("--n", type=positive_int, default=150, help="number of faces")
    i.add_argument("--seed", type=nonneg_int, default=0)
    i.add_argument("--modes", type=nonneg_int, default=100, help="identity modes used (0..100)")
    i.add_argument("--out", required=True, help="output folder (must be empty, or a data set with --overwrite)")
    i.add_argument("--quiet", action="store_true")
    add_overwrite(i)
    i.set_defaults(func=_ict)
    import importlib

    for name in ("data_multi", "data_anny"):
        try:
            mod = importlib.import_module(f"{__package__}.{name}")
        except ModuleNotFoundError as e:
            if e.name != f"{__package__}.{name}":
                raise
        else:
            mod.register(dsub)
    p.set_defaults(func=lambda a: (p.print_help(), 2)[1])
