"""Spectral basis and band split: operator build, k=500 basis per solver, split/assembly per mesh.

On the ICT head (11,248 vertices) and the full ICT mesh (26,719 vertices, 56 components):
- ``operators``: cotangent Laplacian + Voronoi mass build (eq. 4, 1);
- ``basis``: time and peak memory of the rational Krylov solver and of scipy eigsh shift-invert
  (the paper's ARPACK, Sec. 6), and their agreement (largest principal-angle sine of the k-spaces,
  max relative eigenvalue difference);
- ``split+assemble``: eq. 5 then eq. 9 per mesh in the factored form U (U^T (M P)), float32 and
  float64, 1 and 100 meshes per call, and with the dense X = U U^T M (head only: 1 GB) as the
  paper does (Table 1);
- ``gemm``: a float64 matrix product's GFLOP/s in the same run, to judge how busy the machine was.

Peak memory is tracemalloc's (numpy buffers; SuperLU/ARPACK internals are not seen, so it is a
lower bound for the solvers).
"""
from __future__ import annotations

import time

import numpy as np

from ..spectral.bands import DEFAULT_K
from .common import peak_mb, record, time_it


#: ``--quick``: the head only, k = 30, one timed run, no dense X, 2 meshes per batched call, a 300^3 gauge
QUICK = {"k": 30, "meshes": "head", "repeats": 1, "no_dense": True, "batch": 2,
         "gauge_n": 300}


def add_arguments(p) -> None:
    p.add_argument("--k", type=int, default=DEFAULT_K)
    p.add_argument("--meshes", default="head,full", help="ICT regions to run (head, full, face, narrow)")
    p.add_argument("--solvers", default="rational,eigsh")
    p.add_argument("--repeats", type=int, default=3, help="timed runs of the fast parts (median)")
    p.add_argument("--basis-repeats", type=int, default=1, help="timed runs of each solver")
    p.add_argument("--no-dense", action="store_true", help="skip the dense X comparison")
    p.add_argument("--batch", type=int, default=100, help="meshes per call for the batched split")
    p.add_argument("--gauge-n", type=int, default=1500, help="size of the float64 matmul that gauges the machine")


def _gemm_gflops(n: int = 1500, repeats: int = 5) -> float:
    a = np.random.default_rng(0).standard_normal((n, n))
    a @ a
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        a @ a
        ts.append(time.perf_counter() - t)
    return 2 * n**3 / min(ts) / 1e9


def _subspace_sine(U: np.ndarray, U_ref: np.ndarray, mass: np.ndarray) -> float:
    E = U - U_ref @ (U_ref.T @ (mass[:, None] * U))
    return float(np.linalg.svd(np.sqrt(mass)[:, None] * E, compute_uv=False).max())


def run(args) -> list[dict]:
    from ..data.ict import load_template
    from ..spectral import BandSplitter, compute_basis, laplace_operators

    recs: list[dict] = []
    k = args.k
    recs.append(record("gemm", f"numpy f64 {args.gauge_n}^3", None, None, 5,
                       gflops=round(_gemm_gflops(args.gauge_n), 1)))
    for region in [r.strip() for r in args.meshes.split(",") if r.strip()]:
        V, F = load_template(region=region)
        n = len(V)
        t_ops, _ = time_it(lambda: laplace_operators(V, F), repeats=args.repeats)
        recs.append(record("operators", "cotan L + Voronoi M", n, t_ops, args.repeats, mesh=region))

        bases = {}
        runs = []
        for solver in [s.strip() for s in args.solvers.split(",") if s.strip()]:
            runs.append((solver, args.threads))
            if solver == "rational" and args.threads > 1:
                runs.append((solver, 1))  # one core: what a busy shared machine gives
        for solver, threads in runs:
            times = []
            peak = None
            for rep in range(args.basis_repeats):
                t = time.perf_counter()
                if rep == 0:
                    b, peak = peak_mb(lambda: compute_basis(V, F, k=k, method=solver, on_cluster="ignore",
                                                            threads=threads))
                else:
                    b = compute_basis(V, F, k=k, method=solver, on_cluster="ignore", threads=threads)
                times.append(time.perf_counter() - t)
            bases.setdefault(solver, b)
            extra = {"mesh": region, "solver_threads": threads,
                     "solver_seconds": round(b.info.get("seconds", float("nan")), 3),
                     "m_orth_err": b.info.get("m_orthonormality_error")}
            if solver == "rational":
                extra.update(sine_bound=b.info.get("sine_bound"), subspace_dim=b.info.get("subspace_dim"),
                             factorizations=b.info.get("n_factorizations"),
                             phases={k_: round(v, 3) for k_, v in b.info.get("timings", {}).items()})
            # with repeats the first run is under tracemalloc (slower): report the fastest run
            recs.append(record("basis", solver if threads == args.threads else f"{solver} ({threads} thread)",
                               n, min(times), len(times), k=k, peak=peak, **extra))
        if "rational" in bases and "eigsh" in bases:
            a, r = bases["rational"], bases["eigsh"]
            lam, lam_ref = a.eigenvalues, r.eigenvalues
            nz = np.abs(lam_ref) > 1e-9 * lam_ref[-1]
            recs.append(record("basis agreement", "rational vs eigsh", n, None, 1, k=k, mesh=region,
                               sine=_subspace_sine(a.U, r.U, r.mass),
                               eig_rel_err=float(np.max(np.abs(lam - lam_ref)[nz] / np.abs(lam_ref[nz]))),
                               zero_eigs=int(np.sum(~nz)),
                               gap_at_k=r.info.get("cut_gap")))

        basis = next(iter(bases.values())) if bases else compute_basis(V, F, k=k)
        rng = np.random.default_rng(0)
        for dtype in (np.float32, np.float64):
            bs = BandSplitter(basis, [k], V)
            for B in (1, args.batch):
                P = (V[None] + 0.01 * rng.standard_normal((B, n, 3))).astype(dtype)
                if B == 1:
                    P = P[0]

                def work(P=P, bs=bs):
                    low, high = bs.split(P)
                    return bs.assemble([low, high])

                out = work()
                err = float(np.abs(out - P).max())
                sec, _ = time_it(work, repeats=args.repeats)
                _, peak = peak_mb(work)
                recs.append(record("split+assemble", f"factored {np.dtype(dtype).name}", n, sec, args.repeats,
                                   k=k, peak=peak, mesh=region, meshes_per_call=B,
                                   ms_per_mesh=round(sec / B * 1e3, 3), round_trip_err=err,
                                   u_mb=round(basis.U.nbytes / 2**20 * (0.5 if dtype == np.float32 else 1), 1)))
        if not args.no_dense and region == "head":
            recs.extend(_dense(basis, V, k, args))
    return recs


def _dense(basis, V, k, args) -> list[dict]:
    """The paper's way (Table 1): X = U U^T M as a dense N x N float64 matrix, then X P."""
    n = len(V)
    t = time.perf_counter()
    X, peak = peak_mb(lambda: basis.U @ (basis.U.T * basis.mass[None, :]))
    t_x = time.perf_counter() - t
    recs = [record("dense X build", "U U^T M (float64)", n, t_x, 1, k=k, peak=peak, x_gb=round(X.nbytes / 2**30, 3))]
    rng = np.random.default_rng(0)
    for B in (1, args.batch):
        P = V[None] + 0.01 * rng.standard_normal((B, n, 3))
        Phat = P - V

        def work(Phat=Phat):
            cols = Phat.transpose(1, 0, 2).reshape(n, -1)
            low = X @ cols
            high = cols - low
            out = high + X @ (low - high)  # eq. 9: (I - X) high + X low = high + X (low - high)
            return out

        sec, _ = time_it(work, repeats=max(1, min(args.repeats, 3)))
        recs.append(record("split+assemble", "dense X float64", n, sec, max(1, min(args.repeats, 3)), k=k,
                           mesh="head", meshes_per_call=B, ms_per_mesh=round(sec / B * 1e3, 3)))
    del X
    return recs
