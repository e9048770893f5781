"""DR forward + inverse (eq. 6, sec. 4.5): 150 ICT heads of 11,248 vertices (target: <= 5 s on 2 cores).

Records: ``dr_factorize`` (DRSolver build: weights, guard, sparse LU, level schedule),
``dr_forward`` (features of all meshes), ``dr_inverse`` (positions from the features), each for
the whole batch with ``per_mesh_ms``; plus ``dr_forward_inverse`` (the sum) with the target.
The meshes are random ICT heads (``sample_faces``) relative to their mean, or with ``--band high``
their high band after an implicit Laplacian smoothing (the real split costs an eigensolve).
"""
from __future__ import annotations

import numpy as np

from .common import peak_mb, record, time_it

TARGET_S = 5.0


#: ``--quick``: 4 heads, one timed run
QUICK = {"n": 4, "repeats": 1}


def add_arguments(p) -> None:
    p.add_argument("--n", type=int, default=150, help="number of meshes (default 150)")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--band", choices=["whole", "high"], default="whole",
                   help="whole meshes vs their mean (default) or a simulated high band")
    p.add_argument("--seed", type=int, default=0)


def _high_band(P: np.ndarray, F: np.ndarray, t: float = 4.0) -> np.ndarray:
    from ..geometry.laplacian import cotangent_laplacian, mass_matrix
    from ..representations.dr import FactorizedSPD

    Pbar = P.mean(0)
    M = mass_matrix(Pbar, F)
    smooth = FactorizedSPD(M - t * cotangent_laplacian(Pbar, F))
    n, B = P.shape[1], P.shape[0]
    H = np.ascontiguousarray((P - Pbar).transpose(1, 0, 2)).reshape(n, 3 * B)
    low = smooth.solve(M @ H)
    return (H - low).reshape(n, B, 3).transpose(1, 0, 2) + Pbar


def run(args) -> list[dict]:
    from ..data.ict import sample_faces
    from ..representations.dr import DRSolver

    P, F, _ = sample_faces(args.n, seed=args.seed)
    if args.band == "high":
        P = _high_band(P, F)
    mean = P.mean(0)
    B, n = P.shape[:2]
    method = f"scipy SuperLU + level-scheduled solves, {args.band} meshes"

    solver, peak_f = peak_mb(lambda: DRSolver(mean, F))
    sec_f, _ = time_it(lambda: DRSolver(mean, F), repeats=args.repeats)
    feats, peak_fw = peak_mb(lambda: solver.features(P))
    sec_fw, _ = time_it(lambda: solver.features(P), repeats=args.repeats)
    back, peak_inv = peak_mb(lambda: solver.positions(feats))
    sec_inv, _ = time_it(lambda: solver.positions(feats), repeats=args.repeats)

    disp = float(np.sqrt(((P - mean) ** 2).sum(2).mean()))
    back = solver.positions(feats, centroid=solver.centroid_of(P))  # translation as the input's
    err = np.linalg.norm(back - P, axis=2)
    recs = [
        record("dr_factorize", method, n, sec_f, args.repeats, peak=peak_f,
               two_ring_vertices=int(solver.two_ring.size), degenerate_vertices=int(solver.degenerate.size),
               factor_nnz=solver.factor.nnz_factor, levels=solver.factor.n_levels[0]),
        record("dr_forward", method, n, sec_fw, args.repeats, peak=peak_fw, meshes=B, per_mesh_ms=1e3 * sec_fw / B),
        record("dr_inverse", method, n, sec_inv, args.repeats, peak=peak_inv, meshes=B, per_mesh_ms=1e3 * sec_inv / B,
               roundtrip_err_mean=float(err.mean()), roundtrip_err_max=float(err.max()), rms_displacement=disp),
        record("dr_forward_inverse", method, n, sec_fw + sec_inv, args.repeats, meshes=B,
               per_mesh_ms=1e3 * (sec_fw + sec_inv) / B, target_s=TARGET_S * B / 150,
               within_target=bool(sec_fw + sec_inv <= TARGET_S * B / 150)),
    ]
    return recs
