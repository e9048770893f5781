"""The articulated sets of ``data anny``: generation speed per part, where their detail lies, prepare on the body.

Records (parts given by ``--parts``; needs the ``[anny]`` extra):
- ``build``: the part's rig and detail template in this process (anny's own caches warm: a few
  seconds; the first build on a machine takes minutes and is not what this measures);
- ``generate``: :func:`~spectralmesh.data.articulated.build_anny_dataset` of ``--n`` meshes into a
  temporary folder (sampling, skinning, creases, pores, PLY and manifest writing), meshes/s;
- ``band energy``: on the generated set, aligned and split as ``prepare`` does (the ``datagen``
  benchmark's :func:`~spectralmesh.bench.datagen._split_stats`), for each k of ``--ks``: the share
  of the crease and of the pore displacements' energy above k, the high band's share of the total
  deformation energy, and the creases' share of the high band;
- ``prepare``: ``prepare`` of the ``--prepare-part`` set at k = ``--prepare-k`` (total and basis seconds).
"""
from __future__ import annotations

import tempfile
import time
from pathlib import Path

from .common import record

#: ``--quick``: 16 hands, two ks, no prepare
QUICK = {"parts": "hand", "n": 16, "ks": "20,60", "prepare_part": "none"}
OUTPUTS = ()


def add_arguments(p) -> None:
    p.add_argument("--parts", default="hand,head,body", help="comma list of hand, body, head")
    p.add_argument("--n", type=int, default=300, help="meshes generated per part")
    p.add_argument("--ks", default="60,127,300", help="band cuts for the energy figures")
    p.add_argument("--prepare-part", default="body", help="part whose set is prepared (none: skip)")
    p.add_argument("--prepare-k", type=int, default=300)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--tmp", default=None, help="folder for the temporary sets (default: the system's)")


def run(args) -> list[dict]:
    from ..data import articulated as art
    from ..data.anny_rig import rig
    from ..data.creases import part_detail
    from .datagen import _split_stats

    recs: list[dict] = []
    parts = [p for p in str(args.parts).split(",") if p]
    ks = [int(k) for k in str(args.ks).split(",") if k]
    with tempfile.TemporaryDirectory(dir=args.tmp) as tmp:
        for part in parts:
            t = time.perf_counter()
            r = rig(part)
            part_detail(part)
            N = r.n_vertices
            recs.append(record("build", f"anny {part} rig + crease layout + pore filter", N, time.perf_counter() - t, 1))
            out = Path(tmp) / part
            t = time.perf_counter()
            art.build_anny_dataset(out, part=part, n=args.n, seed=args.seed, progress=False)
            sec = time.perf_counter() - t
            mb = sum(p.stat().st_size for p in out.iterdir()) / 2**20
            recs.append(record("generate", f"data anny --part {part} --n {args.n}", N, sec, 1, meshes=args.n,
                               meshes_per_s=round(args.n / sec, 1), mb_written=round(mb, 1)))
            f = art.sample_factors(part, args.n, seed=args.seed)
            B, C, P, F = art.synthesize_parts(f)
            for k in ks:
                if k >= N:
                    continue
                sc = _split_stats(B + C + P, F, k, C)
                sp = _split_stats(B + C + P, F, k, P)
                recs.append(record("band energy", f"anny {part}", N, None, 1, k=k, meshes=args.n,
                                   crease_share_above_k=round(sc["detail_above"], 4),
                                   pore_share_above_k=round(sp["detail_above"], 4),
                                   high_share_of_total=sc["high_share"],
                                   crease_share_of_high=round(sc["detail_of_high"], 5),
                                   pore_share_of_high=round(sp["detail_of_high"], 5),
                                   mean_abs_high_cube=sc["mean_abs_high"], mean_abs_crease_cube=sc["detail_mean_abs"]))
            if part == args.prepare_part:
                from ..prepare import prepare

                t = time.perf_counter()
                prepare(out, Path(tmp) / f"{part}_prep", k=args.prepare_k, progress=False, cache_dir=Path(tmp) / "cache")
                sec = time.perf_counter() - t
                from ..prepared import read_prepared_meta

                meta = read_prepared_meta(Path(tmp) / f"{part}_prep")
                recs.append(record("prepare", f"prepare anny {part} (k {args.prepare_k}, fresh cache)", N, sec, 1,
                                   k=args.prepare_k, meshes=args.n, basis_s=round(float(meta["basis_seconds"]), 2)))
    return recs
