"""Data generation: ``data ict-multi`` time for 300 and 1,000 meshes, and the band structure of its set.

Records:
- ``gemm``: a float64 matrix product's GFLOP/s, to judge how busy the (shared) machine was;
- ``load``: first in-process read of the ICT files (neutral, 100 identities, 39 expressions), the
  low-pass basis of the neutral head (project cache) and the detail template (one-off costs);
- ``generate``: :func:`~spectralmesh.data.ict_multi.build_ict_multi_dataset` into a temporary
  folder, median of ``--repeats`` warm runs (sampling, synthesis, PLY + manifest writing);
- ``band energy`` on the default set (``--measure-n`` meshes, seed, rho 0, pores on), processed as
  ``prepare`` does (paper Section 4.1): generalised Procrustes alignment and cube scaling, mean
  P̄, basis of P̄ with k = 500, deformations P - P̄ split by eq. 5:
    * ``detail share above k``: the energy of the detail displacements h n(S) above k (M-norm,
      ``||D||_M^2 - ||U^T M D||^2``), in total and per wrinkle family and for the pores;
    * ``high band share of total``: ``sum ||(I - X)(P - P̄)||_M^2 / sum ||P - P̄||_M^2``;
    * ``mean |high|``: the mean over meshes and vertices of |(I - X)(P - P̄)| in cube units
      (``mean_abs_high_cube``: per-vertex Euclidean norm; ``mean_abs_high_coord``: per coordinate);
    * ``detail share of the high band``: ``||(I - X) D||^2 / ||(I - X)(P - P̄)||^2`` (D rotated and
      scaled like its mesh), how much of the high band is the detail;
  and the same figures for the shapes alone (no detail), for ``--shape-k 0`` (raw ICT shapes +
  detail) and for raw ICT shapes (no low-pass, no detail: the issue's baseline of 0.15 %);
- ``rho``: the sample correlation of the age factor with the detail level over 1,000 factor sets
  (expected rho sqrt(3/pi)) and with the families' mean relative amplitude.
"""
from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from ..spectral.bands import DEFAULT_K
from .common import record


#: ``--quick``: one set of 8 meshes, band figures on 4 of them with k = 30, a 300^3 gauge
QUICK = {"sizes": "8", "measure_n": 4, "k": 30, "gauge_n": 300}


#: options naming files this benchmark writes besides --json (checked before it runs: cli.bench.json_output)
OUTPUTS = ("figure",)


def add_arguments(p) -> None:
    p.add_argument("--sizes", default="300,1000", help="set sizes to generate (comma separated)")
    p.add_argument("--repeats", type=int, default=1, help="timed generations per size (median)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--k", type=int, default=DEFAULT_K)
    p.add_argument("--measure-n", type=int, default=300, help="meshes of the set measured for the band figures")
    p.add_argument("--no-energy", action="store_true", help="skip the band-energy figures")
    p.add_argument("--tmp", default=None, help="folder for the temporary sets (default: the system's)")
    p.add_argument("--figure", default=None, help="also write the with/without-detail render to this PNG")
    p.add_argument("--gauge-n", type=int, default=1500, help="size of the float64 matmul that gauges the machine")


def _folder_mb(path: Path) -> float:
    return sum(p.stat().st_size for p in path.iterdir()) / 2**20


def _split_stats(P: np.ndarray, F: np.ndarray, k: int, D: np.ndarray | None = None) -> dict:
    """Align + cube-scale P (n,N,3), basis of the mean, eq. 5 split; figures of the module docstring."""
    from ..data.ict_multi import energy_above_k
    from ..geometry.alignment import align_to_mean
    from ..spectral import load_or_compute_basis

    aligned, frame, pose = align_to_mean(P)  # rigid: a_b = s (x_b - c_b) R_b^T
    mean = aligned.mean(axis=0)
    basis = load_or_compute_basis(mean, F, k)
    dev = aligned - mean
    m = basis.mass
    n, N, _ = dev.shape
    coef = basis.U.T @ (m[:, None] * dev.transpose(1, 0, 2).reshape(N, -1))
    high = dev - (basis.U @ coef).reshape(N, n, 3).transpose(1, 0, 2)
    e_high = float(np.einsum("bnc,n,bnc->", high, m, high))
    e_tot = float(np.einsum("bnc,n,bnc->", dev, m, dev))
    out = {"high_share": e_high / e_tot, "mean_abs_high": float(np.linalg.norm(high, axis=2).mean()),
           "mean_abs_high_coord": float(np.abs(high).mean()),
           "cube_scale": float(frame.scale), "basis": basis}
    if D is not None:
        Dal = pose.scales[:, None, None] * np.einsum("bnj,bij->bni", D, pose.rotations)
        hi, tot = energy_above_k(Dal, basis)
        out["detail_above"] = hi / tot
        cD = basis.U.T @ (m[:, None] * Dal.transpose(1, 0, 2).reshape(N, -1))
        Dh = Dal - (basis.U @ cD).reshape(N, n, 3).transpose(1, 0, 2)
        out["detail_of_high"] = float(np.einsum("bnc,n,bnc->", Dh, m, Dh)) / e_high
        out["detail_mean_abs"] = float(np.linalg.norm(Dal, axis=2).mean())
    return out


def run(args) -> list[dict]:
    from ..data import ict_multi as im
    from ..data.detail import FAMILIES
    from ..data.ict import load_template

    from .spectral import _gemm_gflops

    recs: list[dict] = [record("gemm", f"numpy f64 {args.gauge_n}^3 (load gauge)", None, None, 5,
                               gflops=round(_gemm_gflops(args.gauge_n), 1))]
    t = time.perf_counter()
    im.shape_deltas()
    tmpl = im.detail_template()
    tmpl.pore_mask  # noqa: B018 - builds the pore filters
    N = tmpl.n_vertices
    recs.append(record("load", "ICT files + low-pass basis + detail template", N, time.perf_counter() - t, 1))

    sizes = [int(s) for s in str(args.sizes).split(",") if s.strip()]
    for size in sizes:
        times = []
        mb = None
        for _ in range(max(1, args.repeats)):
            with tempfile.TemporaryDirectory(dir=args.tmp) as d:
                t = time.perf_counter()
                out = im.build_ict_multi_dataset(Path(d) / "set", n=size, seed=args.seed, progress=False)
                times.append(time.perf_counter() - t)
                mb = _folder_mb(out)
        sec = statistics.median(times)
        recs.append(record("generate", f"ict-multi n={size}", N, sec, len(times), meshes=size,
                           meshes_per_s=round(size / sec, 1), mb_written=round(mb, 1)))

    if not args.no_energy:
        k = args.k
        f = im.sample_factors(args.measure_n, seed=args.seed)
        S, D, F = im.synthesize_parts(f)
        st = _split_stats(S + D, F, k, D)
        basis = st["basis"]
        recs.append(record("band energy", "ict-multi (default)", N, None, 1, k=k, meshes=f.n,
                           detail_share_above_k=round(st["detail_above"], 5),
                           high_share_of_total=st["high_share"],
                           mean_abs_high_cube=st["mean_abs_high"], mean_abs_high_coord=st["mean_abs_high_coord"],
                           detail_share_of_high=round(st["detail_of_high"], 5),
                           mean_abs_detail_cube=st["detail_mean_abs"],
                           cube_scale=round(st["cube_scale"], 6)))
        # the detail's parts, on the same basis (scale and rotation do not change a share)
        Vn, Fn = load_template(region="head")
        parts = {}
        for fam in FAMILIES:
            p = f.families[fam.name]
            ids, h = tmpl.family_heights(fam, p["amplitude"], p["wavelength"], p["phase"],
                                         p["orientation_deg"], p["offset"])
            H = np.zeros((f.n, N))
            H[:, ids] = h
            parts[fam.name] = H
        parts["pores"] = tmpl.pore_heights(f.pore_seed, f.pore_amplitude)
        from ..geometry.normals import vertex_normals

        normals = vertex_normals(S, F)
        for name, H in parts.items():
            hi, tot = im.energy_above_k(H[..., None] * normals, basis)
            recs.append(record("detail part", name, N, None, 1, k=k, meshes=f.n, share_above_k=round(hi / tot, 5),
                               energy_fraction_of_detail=round(tot / im.energy_above_k(D, basis)[1], 5)))
        from ..spectral import load_or_compute_basis

        hi, tot = im.energy_above_k(D, load_or_compute_basis(Vn, Fn, k))
        recs.append(record("detail part", "all (neutral-head basis)", N, None, 1, k=k, meshes=f.n,
                           share_above_k=round(hi / tot, 5)))
        del S, D
        shapes = im.synthesize(f, detail=False)[0]
        st = _split_stats(shapes, F, k)
        recs.append(record("band energy", "shapes only (low-passed ICT, no detail)", N, None, 1, k=k, meshes=f.n,
                           high_share_of_total=st["high_share"], mean_abs_high_cube=st["mean_abs_high"],
                           mean_abs_high_coord=st["mean_abs_high_coord"]))
        raw = im.MultiFactors(f.identity, f.expression, f.expression_names, f.detail_latent, f.families,
                              f.pore_seed, f.pore_amplitude, f.age_direction, f.rho, f.seed, None)
        S, D, F = im.synthesize_parts(raw)
        st = _split_stats(S + D, F, k, D)
        recs.append(record("band energy", "ict-multi --shape-k 0 (raw ICT shapes + detail)", N, None, 1, k=k,
                           meshes=f.n, detail_share_above_k=round(st["detail_above"], 5),
                           high_share_of_total=st["high_share"], mean_abs_high_cube=st["mean_abs_high"],
                           mean_abs_high_coord=st["mean_abs_high_coord"],
                           detail_share_of_high=round(st["detail_of_high"], 5)))
        st = _split_stats(S, F, k)
        del D
        recs.append(record("band energy", "raw ICT shapes (no low-pass, no detail)", N, None, 1, k=k, meshes=f.n,
                           high_share_of_total=st["high_share"], mean_abs_high_cube=st["mean_abs_high"],
                           mean_abs_high_coord=st["mean_abs_high_coord"]))
        raw_id = im.MultiFactors(f.identity, np.zeros_like(f.expression), f.expression_names, f.detail_latent,
                                 f.families, f.pore_seed, f.pore_amplitude, f.age_direction, f.rho, f.seed, None)
        shapes = im.synthesize(raw_id, detail=False)[0]
        st = _split_stats(shapes, F, k)
        recs.append(record("band energy", "raw ICT identities only (the data ict set)", N, None, 1, k=k,
                           meshes=f.n, high_share_of_total=st["high_share"], mean_abs_high_cube=st["mean_abs_high"],
                           mean_abs_high_coord=st["mean_abs_high_coord"]))
        for rho in (0.0, 0.5, 0.9):
            g = im.sample_factors(1000, seed=args.seed, rho=rho)
            amp = np.mean([g.families[fam.name]["amplitude"] / fam.depth for fam in FAMILIES], axis=0)
            recs.append(record("rho", f"rho={rho}", None, None, 1, meshes=g.n,
                               corr_age_level=round(float(np.corrcoef(g.age, g.detail_level)[0, 1]), 4),
                               expected=round(rho * float(np.sqrt(3 / np.pi)), 4),
                               corr_age_mean_amplitude=round(float(np.corrcoef(g.age, amp)[0, 1]), 4)))
    if args.figure:
        t = time.perf_counter()
        from ..workflows.figures import render_detail_figure

        render_detail_figure(args.figure, seed=args.seed)
        recs.append(record("figure", str(args.figure), N, time.perf_counter() - t, 1))
    return recs
