"""``spectralmesh studio --model RUN [MESH ...]``: the interactive editor in the browser.

Binds 127.0.0.1 unless ``--host`` names another address (then a warning is printed: anyone who
can reach the port can drive the model and write exports). Meshes are OBJ/PLY files registered
to the model's template (vertex count and face table checked), or codes files (.json/.npz)
written by ``spectralmesh encode`` or by the studio's own export.

``--pose-map POSEMAP`` (a folder of ``spectralmesh pose fit``) adds the pose panel: joint and
phenotype sliders whose moves synthesise the pose through the pose map. It names its model, so
``--model`` may be left out; a ``--model`` that is another folder is refused (exit 2).
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from .options import add_threads


def _port(text: str) -> int:
    try:
        v = int(text)
    except (TypeError, ValueError):
        raise argparse.ArgumentTypeError(f"must be a port number 0..65535, got {text!r}") from None
    if not 0 <= v <= 65535:
        raise argparse.ArgumentTypeError(f"must be a port number 0..65535, got {text!r}")
    return v


def read_inputs(paths, model) -> tuple[list[tuple[str, np.ndarray]], list[tuple[str, dict]]]:
    """(name, vertices) of mesh files and (name, {band: (d,)}) of codes files, checked against
    the model (one-line errors)."""
    from ..apps.codes_io import load_codes
    from ..errors import SpectralMeshError
    from ..io import read_mesh
    from ..io.files import unique_names

    meshes, codes = [], []
    stems = unique_names([Path(p).stem for p in paths])
    for p, name in zip(paths, stems):
        suffix = Path(p).suffix.lower()
        if suffix in (".json", ".npz"):
            c, names = load_codes(p, model.code_sizes())  # every band of the model, its lengths, finite
            count = len(c[model.bands[0]])
            for i in range(count):
                label = names[i] if names and i < len(names) else (name if count == 1 else f"{name}[{i}]")
                codes.append((str(label), {b: np.atleast_2d(c[b])[i] for b in model.bands}))
            continue
        m = read_mesh(p)
        if len(m.vertices) != model.n_vertices:
            raise SpectralMeshError(f"{p}: {len(m.vertices)} vertices, the model expects {model.n_vertices}")
        if m.faces.shape != model.faces.shape or not np.array_equal(m.faces, model.faces):
            raise SpectralMeshError(f"{p}: face table differs from the model's template")
        meshes.append((name, np.asarray(m.vertices, np.float64)))
    return meshes, codes


def pose_model_dir(pose_map, pose_map_arg, model_arg) -> str:
    """The model folder of ``studio --pose-map``: the pose map's own (``pose_map.json: model``);
    a ``--model`` given beside it must be that folder once both paths are resolved (one line
    naming both, else)."""
    from ..errors import SpectralMeshError

    where = pose_map.meta.get("model")
    if not isinstance(where, str) or not where:
        raise SpectralMeshError(f"--pose-map {pose_map_arg}: pose_map.json names no model")
    if model_arg is not None and Path(model_arg).resolve() != Path(where).resolve():
        raise SpectralMeshError(f"--model {model_arg}: the pose map {pose_map_arg} maps into the model {where}, "
                                "not this one (pass that model, or leave --model out)")
    return where


def run(args: argparse.Namespace) -> int:
    import logging
    import sys

    from ..apps.model import MeshModel
    from ..errors import SpectralMeshError
    from ..studio.server import run_studio
    from ..studio.state import StudioState

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise SpectralMeshError(f"--out {out}: exists and is not a directory")
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("%(message)s"))
    lg = logging.getLogger("spectralmesh.studio")
    lg.addHandler(handler)
    lg.setLevel(logging.INFO)
    if args.threads:
        import torch

        torch.set_num_threads(args.threads)
    pose_map, model_dir = None, args.model
    if args.pose_map is not None:
        from ..apps.pose import PoseMap

        pose_map = PoseMap.load(args.pose_map)
        model_dir = pose_model_dir(pose_map, args.pose_map, args.model)
    elif args.model is None:
        raise SpectralMeshError("studio: give --model (or --pose-map, whose model it opens)")
    model = pose_map.load_model() if pose_map is not None else MeshModel.load(model_dir)
    meshes, codes = read_inputs(args.meshes, model)
    print(f"spectralmesh studio: loading {model_dir} ({model.n_vertices} vertices, bands "
          f"{', '.join(model.bands)}, gamma {model.gamma})", flush=True)
    state = StudioState(model, meshes, codes, out=out, overwrite=args.overwrite, seed=args.seed, pose_map=pose_map)
    if pose_map is not None:
        spec = pose_map.spec
        print(f"spectralmesh studio: pose panel from {args.pose_map} ({pose_map.kind} pose map of part {spec.name}: "
              f"{len(spec.dofs)} joint angles in {len(spec.groups)} groups, {len(spec.phenotypes)} phenotype values)",
              flush=True)
    for note in state.notes:
        print(f"spectralmesh studio: {note}", flush=True)
    studio = run_studio(state, host=args.host, port=args.port, heatmap=args.heatmap,
                        announce=lambda s: print(s, flush=True))
    studio.serve_forever()
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "studio", help="interactive editor in the browser: band sliders, blends, detail transfer, export",
        description="Start a local web app over a trained model: a 3D view of the current mesh (optional heat "
                    "map of the change), band sliders (paper 7.3), two-face blend (eq. 10) beside the vertex "
                    "lerp (eq. 11), detail transfer, and export of meshes (OBJ/PLY) and codes (JSON, read by "
                    "`spectralmesh decode`); with --pose-map, a Pose panel of joint and phenotype sliders that "
                    "synthesise the pose's mesh. Open the printed address in a browser.")
    p.add_argument("--model", help="trained model directory (spectralmesh train --out); may be left out with "
                                   "--pose-map (its model)")
    p.add_argument("--pose-map", help="a pose map of the model (spectralmesh pose fit --out): adds a Pose panel, joint "
                                      "and phenotype sliders that synthesise the pose's mesh")
    p.add_argument("meshes", nargs="*", metavar="MESH",
                   help="OBJ/PLY files registered to the model's template, or codes files (.json/.npz)")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to bind (default 127.0.0.1: this machine only; another address prints a warning)")
    p.add_argument("--port", type=_port, default=8080, help="port (default 8080; 0 = any free port)")
    p.add_argument("--out", default="studio_exports", help="folder for exports (default studio_exports/)")
    p.add_argument("--overwrite", action="store_true",
                   help="an export may replace a file of the same name (default: a new name _2, _3, ...)")
    p.add_argument("--heatmap", action="store_true", help="start with the heat map of the change on")
    p.add_argument("--seed", type=int, default=0, help="seed of samples and band resampling (default 0)")
    add_threads(p, default=1, help="torch threads for the decoder (default 1: on a shared 2-core machine two threads made "
                        "a decode 2-10x slower whenever another process was busy; see `spectralmesh bench studio`)")
    p.set_defaults(func=run)
