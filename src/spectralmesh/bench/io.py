"""Mesh I/O: loading a registered set of ICT heads (target: 150 x 11k vertices <= 10 s)."""
from __future__ import annotations

import tempfile
from pathlib import Path

from .common import record, time_it


#: ``--quick``: 4 heads, one timed run
QUICK = {"n": 4, "repeats": 1}
#: options naming files this benchmark reads (never its --json output: cli.bench.json_output)
INPUTS = ("dataset",)


def add_arguments(p) -> None:
    p.add_argument("--dataset", default=None, help="folder of meshes (default: sample 150 ICT heads to a temp dir)")
    p.add_argument("--n", type=int, default=150)
    p.add_argument("--repeats", type=int, default=3)


def run(args) -> list[dict]:
    from ..data.ict_dataset import build_ict_dataset
    from ..data.meshset import MeshSet
    from ..io import read_mesh

    recs = []
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(args.dataset) if args.dataset else build_ict_dataset(Path(tmp) / "ict", n=args.n, progress=False)
        ms = MeshSet.from_folder(folder)
        sec, _ = time_it(lambda: MeshSet.from_folder(folder), repeats=args.repeats)
        recs.append(record("load_meshset", "plyfile+validation", ms.n_vertices, sec, args.repeats,
                           meshes=len(ms), per_mesh_ms=1e3 * sec / len(ms)))
        from ..data.ict import _model_dir

        obj = _model_dir(None) / "generic_neutral_mesh.obj"
        sec, _ = time_it(lambda: read_mesh(obj), repeats=args.repeats)
        recs.append(record("read_obj", "ict generic_neutral_mesh.obj (quads)", 26719, sec, args.repeats))
    return recs
