"""``spectralmesh export --model M --out FILE``: the model as blend shapes for Blender, Maya, Unreal,
three.js (glTF 2.0 ``.glb``/``.gltf``, or USD with the ``[usd]`` extra). Thin over
:func:`spectralmesh.workflows.export.export_model`."""
from __future__ import annotations

import argparse

from .options import add_overwrite


def _export(args) -> int:
    from ..workflows.export import export_model

    export_model(args.model, args.out, fmt=args.format, codes=args.codes, bands=args.bands, source=args.source,
                 overwrite=args.overwrite, json_out=args.json)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    from .apps import band_list  # (the formats' registry is checked when the command runs: no torch import here)

    p = sub.add_parser("export", help="the model as a blend-shape rig: glTF 2.0 (.glb/.gltf) or USD (UsdSkel)")
    p.add_argument("--model", required=True, help="trained model directory (spectralmesh train --out)")
    p.add_argument("--out", required=True, help="the rig file: .glb (binary glTF, the default of --format gltf), "
                                                 ".gltf, or .usdc/.usda/.usd (--format usd)")
    p.add_argument("--format", default=None, help="file format: gltf or usd (default: from the --out suffix)")
    p.add_argument("--codes", default=None, metavar="FILE",
                   help="codes file (spectralmesh encode): one more shape per code, the model's decode of it")
    p.add_argument("--bands", type=band_list, default=None, metavar="NAMES",
                   help="give shapes to these bands only, comma separated (default: every band)")
    p.add_argument("--source", default="auto", choices=["auto", "linear-path", "decoder"],
                   help="what the shapes linearise: the linear path of each band (auto, where the model has one) "
                        "or the whole decoder at the training codes' mean")
    p.add_argument("--json", default=None, metavar="FILE",
                   help="also write what the rig is and its measured distance from the model to this JSON file "
                        "(the same as the rig file's metadata)")
    add_overwrite(p)
    p.set_defaults(func=_export)
