"""``spectralmesh pose fit`` and ``spectralmesh pose synth``: the bands of new poses (paper section 8).

Thin over :mod:`spectralmesh.workflows.pose`.
"""
from __future__ import annotations

import argparse

from .options import add_overwrite, nonneg_int


def _fit(args) -> int:
    from ..workflows.pose import fit

    fit(args.model, args.out, data=args.data, kind=args.kind, seed=args.seed, overwrite=args.overwrite,
        feature_set=args.features)
    return 0


def _synth(args) -> int:
    from ..workflows.pose import synth

    synth(args.pose_map, args.poses, args.out, fmt=args.format, overwrite=args.overwrite)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("pose", help="map skeleton poses to band codes and synthesise meshes of new poses "
                                    "(models of a data anny set)")
    psub = p.add_subparsers(dest="pose_cmd", metavar="ACTION")
    f = psub.add_parser("fit", help="fit a pose map (pose + phenotype -> each band's code) on the model's training "
                                    "split; scores the test split's unseen poses")
    f.add_argument("--model", required=True, help="model folder (trained on a data anny set)")
    f.add_argument("--data", default=None, help="the data anny folder (default: the one the model was prepared from)")
    f.add_argument("--kind", default="ridge", choices=["ridge", "mlp"],
                   help="ridge: closed-form ridge regression (default); mlp: a small network")
    f.add_argument("--features", default="auto", choices=["auto", "world", "local"],
                   help="world: the bones' world transforms from the rig's forward kinematics, and their "
                        "products with the phenotype (what skinning is linear in); local: each bone's own "
                        "rotation, vec(R - I) (SMPL's pose feature); auto (default): world for a model "
                        "prepared with --align fixed, local for a rigidly aligned one")
    f.add_argument("--seed", type=nonneg_int, default=0, help="seed of the mlp's initialisation and batches")
    f.add_argument("--out", required=True, help="output folder for pose_map.json and pose_map.safetensors")
    add_overwrite(f)
    f.set_defaults(func=_fit)
    s = psub.add_parser("synth", help="decode the meshes of pose files (JSON: {\"pose\": {bone: {motion: degrees}}, "
                                      "\"phenotype\": {name: value}})")
    s.add_argument("--pose-map", required=True, help="a folder written by `pose fit`")
    s.add_argument("poses", nargs="+", help="pose files")
    s.add_argument("--format", default="ply", choices=["ply", "obj"])
    s.add_argument("--out", required=True, help="output folder")
    add_overwrite(s)
    s.set_defaults(func=_synth)
    p.set_defaults(func=lambda a: (p.print_help(), 2)[1])
