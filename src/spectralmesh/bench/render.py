"""Render cost of a figure tile: alone, after an in-process training, and of a noisy reconstruction (issue 28).

One run, one process, in this order, so the ratios compare like with like on a shared machine:

1. ``alone``: the ICT head template, three-quarter view, a ``--tile`` of evaluate's render rows
   (200 x 240), each backend (numpy; pyrender where offscreen GL works), median of ``--repeats``
   after one warm-up, before anything else ran in the process;
2. ``after training``: a real in-process ``train()`` (``--heads`` ICT heads, k = 30, the tiny
   preset, 1 epoch, in a temporary folder, as ``evaluate`` and the tests train), then the same
   tiles again; the record gives the ratio to (1) and the torch / BLAS thread counts before and
   after the training (the training's core sharing puts them back);
3. ``noisy``: the template with every vertex moved by Gaussian noise of ``--noise`` x the head's
   size (what a barely trained model reconstructs), same framing; its overdraw (projected
   triangle area over the tile's pixels) is reported beside the time: the renderer's cost grows
   with the fragments drawn, so a crumpled mesh costs many times a face.
"""
from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from .common import record

#: ``--quick``: 1 timed render per case, 6 heads for the training
QUICK = {"repeats": 1, "heads": 6}


def add_arguments(p) -> None:
    p.add_argument("--tile", type=int, nargs=2, default=(200, 240), metavar=("W", "H"),
                   help="tile size in pixels (default: evaluate's render rows)")
    p.add_argument("--repeats", type=int, default=6, help="timed renders per case (median)")
    p.add_argument("--heads", type=int, default=10, help="ICT heads the in-process training trains on")
    p.add_argument("--noise", type=float, default=0.04,
                   help="vertex noise of the noisy case, as a fraction of the head's largest extent")


def overdraw(V: np.ndarray, F: np.ndarray, framing, size) -> float:
    """Projected triangle area (pixels, faces in front of the camera) over the tile's pixel count."""
    W, H = size
    px, depth = framing.project(np.asarray(V, dtype=np.float64), W, H)
    t = px[np.asarray(F)]
    area = 0.5 * np.abs((t[:, 1, 0] - t[:, 0, 0]) * (t[:, 2, 1] - t[:, 0, 1])
                        - (t[:, 2, 0] - t[:, 0, 0]) * (t[:, 1, 1] - t[:, 0, 1]))
    front = depth[np.asarray(F)].min(axis=1) > framing.znear
    return float(area[front].sum() / (W * H))


def _threads() -> str:
    import torch
    from threadpoolctl import threadpool_info

    pools = ",".join(str(p["num_threads"]) for p in threadpool_info())
    return f"torch {torch.get_num_threads()}, pools {pools}"


def _check(args) -> None:
    from ..errors import SpectralMeshError

    if min(args.tile) < 8:
        raise SpectralMeshError(f"--tile {args.tile[0]} {args.tile[1]}: both sides must be >= 8 pixels")
    if args.repeats < 1:
        raise SpectralMeshError(f"--repeats {args.repeats}: must be >= 1")
    if args.heads < 6:
        raise SpectralMeshError(f"--heads {args.heads}: must be >= 6 (train, validation and test splits; with 4 the tiny training wrote an infinite validation loss)")
    if not 0.0 < args.noise <= 1.0:
        raise SpectralMeshError(f"--noise {args.noise:g}: must be in (0, 1] (a fraction of the head's size)")


def run(args) -> list[dict]:
    from ..data.ict import load_template
    from ..render import Framing, pyrender_available, render_mesh

    _check(args)
    V, F = load_template()
    size = (int(args.tile[0]), int(args.tile[1]))
    fr = Framing.from_meshes([V], view="three_quarter", aspect=size[0] / size[1])
    backends = ["numpy"] + (["pyrender"] if pyrender_available() else [])

    def tiles(mesh) -> dict[str, float]:
        out = {}
        for be in backends:
            render_mesh(mesh, F, framing=fr, size=size, backend=be)  # warm-up (GL context, caches)
            ts = []
            for _ in range(max(1, args.repeats)):
                t = time.perf_counter()
                render_mesh(mesh, F, framing=fr, size=size, backend=be)
                ts.append(time.perf_counter() - t)
            out[be] = statistics.median(ts)
        return out

    n, pix = len(V), f"{size[0]}x{size[1]}"
    face_od = overdraw(V, F, fr, size)
    alone = tiles(V)
    recs = [record("render", f"{be}, face, alone", n, s, args.repeats, pixels=pix, per_tile_ms=round(1e3 * s, 1),
                   overdraw=round(face_od, 2), ratio_to_alone=1.0, threads_at_render=_threads())
            for be, s in alone.items()]

    before = _threads()
    t_train = _train_in_process(args.heads)
    after = tiles(V)
    recs += [record("render", f"{be}, face, after an in-process training", n, s, args.repeats, pixels=pix,
                    per_tile_ms=round(1e3 * s, 1), overdraw=round(face_od, 2), ratio_to_alone=round(s / alone[be], 2),
                    threads_before_training=before, threads_at_render=_threads(), training_s=round(t_train, 1),
                    heads=args.heads)
             for be, s in after.items()]

    rng = np.random.default_rng(0)
    noisy = V + rng.normal(scale=args.noise * float(np.ptp(V, axis=0).max()), size=V.shape)
    od = overdraw(noisy, F, fr, size)
    for be, s in tiles(noisy).items():
        recs.append(record("render", f"{be}, noisy reconstruction (noise {args.noise:g} x head size)", n, s,
                           args.repeats, pixels=pix, per_tile_ms=round(1e3 * s, 1), overdraw=round(od, 2),
                           ratio_to_alone=round(s / alone[be], 2), threads_at_render=_threads()))
    return recs


def _train_in_process(heads: int) -> float:
    """A tiny training in this process, as evaluate runs them: seconds (data and prepare excluded)."""
    from ..data.ict_dataset import build_ict_dataset
    from ..prepare import prepare
    from ..train import train

    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        data = build_ict_dataset(root / "data", n=heads, seed=1, n_modes=40, progress=False)
        prep = prepare(data, root / "prep", k=30, cache_dir=root / "cache", progress=False)
        t = time.perf_counter()
        train(prep, root / "model", preset="tiny", epochs=1, seed=0, device="cpu", progress=False, log=lambda s: None)
        return time.perf_counter() - t
