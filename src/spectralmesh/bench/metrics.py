"""Metrics and rendering on the ICT head: DAME / L1 per mesh (target DAME <= 20 ms) and render time."""
from __future__ import annotations

import numpy as np

from .common import record, time_it


#: ``--quick``: batch 2, one timed run, 64 x 64 renders
QUICK = {"batch": 2, "repeats": 1, "size": 64}


def add_arguments(p) -> None:
    p.add_argument("--batch", type=int, default=16, help="meshes per batched metric call")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--size", type=int, default=512, help="render width = height in pixels")
    p.add_argument("--no-render", action="store_true", help="skip the rendering records")


def run(args) -> list[dict]:
    from ..data.ict import load_template
    from ..metrics import dame, edge_topology, l1_error
    from ..metrics.dame import clear_topology_cache

    V, F = load_template()
    n = len(V)
    rng = np.random.default_rng(0)
    P = V[None] + rng.normal(scale=0.02, size=(args.batch, n, 3))
    edge_topology(F, n)  # built once and cached, like in an evaluation loop
    recs = []
    sec, _ = time_it(lambda: dame(P[0], V, F), repeats=args.repeats)
    recs.append(record("dame", "numpy, 1 mesh", n, sec, args.repeats, per_mesh_ms=1e3 * sec, batch=1))
    sec, _ = time_it(lambda: dame(P, V, F), repeats=args.repeats)
    recs.append(record("dame", f"numpy, batch {args.batch}", n, sec, args.repeats,
                       per_mesh_ms=1e3 * sec / args.batch, batch=args.batch))

    def fresh_topology():
        clear_topology_cache()
        edge_topology(F, n)

    sec, _ = time_it(fresh_topology, repeats=args.repeats)
    recs.append(record("dame_topology", "interior-edge table (uncached)", n, sec, args.repeats))
    edge_topology(F, n)
    sec, _ = time_it(lambda: l1_error(P, V), repeats=args.repeats)
    recs.append(record("l1", f"numpy, batch {args.batch}", n, sec, args.repeats,
                       per_mesh_ms=1e3 * sec / args.batch, batch=args.batch))
    if not args.no_render:
        from ..render import Framing, pyrender_available, render_mesh

        size = (args.size, args.size)
        fr = Framing.from_meshes(V, "front")
        backends = ["numpy"] + (["pyrender"] if pyrender_available() else [])
        for be in backends:
            sec, _ = time_it(lambda: render_mesh(V, F, framing=fr, size=size, backend=be),
                             repeats=args.repeats)
            recs.append(record("render", be, n, sec, args.repeats, pixels=f"{size[0]}x{size[1]}",
                               per_image_ms=1e3 * sec))
    return recs
