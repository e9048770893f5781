"""Eigen solvers for the first k pairs of  K u = lambda M u  (eq. 1, K = -L, M diagonal).

All solvers return eigenvalues in ascending order and M-orthonormal vectors (U^T M U = I).
They work on the equivalent standard problem  Kt v = lambda v  with
Kt = M^{-1/2} K M^{-1/2}, v = M^{1/2} u (M is diagonal, so this is exact and cheap).

Solvers, by name (see :data:`SOLVERS`):

``eigsh``
    The reference: ARPACK shift-invert Lanczos (``scipy.sparse.linalg.eigsh``) with a shift
    slightly below 0 and a sparse LU, as the paper uses ARPACK (Sec. 6).
``rational``
    Multi-shift rational block Krylov (default for meshes above a few hundred vertices).
    Six poles sigma_j spread evenly over (0, sigma_top], sigma_top placed by Sylvester inertia
    counts of K - sigma M (read off a symmetric sparse LU) at about lambda_{k+8}. Each pole
    builds a block Krylov sequence of (K - sigma_j M)^{-1} M of depth 9 from one common random
    block of b >= 16 columns, in parallel threads; the per-component constants (the exact null
    space) are added, everything is orthonormalised (block CGS2) and one Rayleigh-Ritz step on
    about 1.7 k vectors gives the pairs. A last factorisation at the cut sigma_c (between
    theta_k and theta_{k+1}) checks (a) by inertia that exactly k eigenvalues lie below it and
    (b) the sine of the largest principal angle to the exact k-space: for each Ritz vector,
    ||e_i|| <= ||P_perp A x_i - h_i x_i|| / |h_i| with A = (K - sigma_c M)^{-1} M, h_i =
    1/(theta_i - sigma_c), estimated from 12 random probes (one solve each). If a check fails,
    the subspace is refined (A applied to the Ritz vectors plus fresh directions) and checked
    again; after ``max_refine`` rounds a :class:`SolverError` sends 'auto' to eigsh.
``dense``
    ``scipy.linalg.eigh`` on the dense matrix, for small meshes (N up to ~1000) and tests.

A solver is a function ``fn(K, mass, k, **options) -> SolverResult``; add one with
:func:`register_solver`.
"""
from __future__ import annotations

import math
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
import scipy.linalg as la
import scipy.sparse as sp
import scipy.sparse.linalg as sla

from ..cpus import core_count
from ..errors import SpectralMeshError
from .threads import blas_threads


class SolverError(SpectralMeshError):
    """A solver's own checks failed (no convergence): 'auto' then falls back to eigsh."""


@dataclass
class SolverResult:
    """First k eigenpairs: ascending ``eigenvalues`` (k,), M-orthonormal ``U`` (N,k), solver ``info``.

    ``info`` holds at least ``method``, ``seconds`` and ``next_eigenvalues`` (estimates of
    lambda_{k+1}, ..., used to detect a cluster split by the cut).
    """

    eigenvalues: np.ndarray
    U: np.ndarray
    info: dict[str, Any] = field(default_factory=dict)


SolverFn = Callable[..., SolverResult]
SOLVERS: dict[str, SolverFn] = {}


def register_solver(name: str) -> Callable[[SolverFn], SolverFn]:
    """Decorator: make ``fn(K, mass, k, **options) -> SolverResult`` available by ``name``."""

    def deco(fn: SolverFn) -> SolverFn:
        SOLVERS[name] = fn
        return fn

    return deco


def get_solver(name: str) -> SolverFn:
    try:
        return SOLVERS[name]
    except KeyError:
        raise SpectralMeshError(f"unknown eigen solver {name!r}; choose one of {sorted(SOLVERS) + ['auto']}") from None


# --------------------------------------------------------------------------------------------
# helpers


def _check_inputs(K: sp.spmatrix, mass: np.ndarray, k: int) -> tuple[sp.csc_matrix, np.ndarray]:
    K = sp.csc_matrix(K, dtype=np.float64)
    mass = np.asarray(mass, dtype=np.float64).ravel()
    n = K.shape[0]
    if K.shape != (n, n) or mass.shape != (n,):
        raise SpectralMeshError(f"operator shapes disagree: K {K.shape}, mass {mass.shape}")
    if not np.all(np.isfinite(mass)) or np.any(mass <= 0):
        bad = np.flatnonzero(~(mass > 0))
        raise SpectralMeshError(
            f"{len(bad)} vertices have zero or invalid Voronoi area (e.g. vertex {bad[0]}): "
            "unreferenced vertices or degenerate triangles; remove them before computing a basis"
        )
    if not 1 <= k < n:
        raise SpectralMeshError(f"k={k} eigenpairs requested for a mesh of {n} vertices (need 1 <= k < N)")
    return K, mass


def _standard_form(K: sp.csc_matrix, mass: np.ndarray) -> tuple[sp.csc_matrix, np.ndarray]:
    """Kt = M^{-1/2} K M^{-1/2} (symmetric), and d = M^{1/2} as a vector."""
    d = np.sqrt(mass)
    Dinv = sp.diags(1.0 / d)
    Kt = (Dinv @ K @ Dinv).tocsc()
    Kt = ((Kt + Kt.T) * 0.5).tocsc()
    Kt.sort_indices()
    return Kt, d


def _finish(lam: np.ndarray, V: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sort ascending and map standard-form vectors back: u = M^{-1/2} v, sign-normalised."""
    o = np.argsort(lam, kind="stable")
    lam = np.ascontiguousarray(lam[o])
    U = V[:, o] / d[:, None]
    # deterministic sign: the entry of largest magnitude is positive
    idx = np.argmax(np.abs(U), axis=0)
    s = np.sign(U[idx, np.arange(U.shape[1])])
    s[s == 0] = 1.0
    return lam, np.ascontiguousarray(U * s)


def weyl_estimate(mass: np.ndarray, k: int) -> float:
    """Weyl's law for surfaces: lambda_k ~ 4 pi k / area (an order-of-magnitude shift scale)."""
    return 4.0 * math.pi * max(k, 1) / float(np.sum(mass))


def m_orthonormality_error(U: np.ndarray, mass: np.ndarray) -> float:
    """max |U^T M U - I| (the check of the basis contract)."""
    G = U.T @ (U * mass[:, None])
    return float(np.abs(G - np.eye(U.shape[1])).max())


class _Shifted:
    """Sparse LU of  Kt - sigma I  with SuperLU, plus its inertia when it can be read off.

    With symmetric mode and no off-diagonal pivoting (perm_r == perm_c) the factor is
    P (Kt - sigma I) P^T = L U with U = D L^T, so by Sylvester's law of inertia the number of
    negative diagonal entries of U is the number of eigenvalues below sigma.
    """

    def __init__(self, Kt: sp.csc_matrix, sigma: float, order: np.ndarray | None = None):
        n = Kt.shape[0]
        self.sigma = float(sigma)
        A = (Kt - self.sigma * sp.identity(n, format="csc")).tocsc()
        self.order = order
        if order is not None:  # a fill-reducing order found once (the pattern is the same for every sigma)
            A = A[order][:, order].tocsc()
        self.lu = sla.splu(A, permc_spec="NATURAL" if order is not None else "MMD_AT_PLUS_A",
                           diag_pivot_thresh=0.0, options=dict(SymmetricMode=True))
        self.count_below: int | None = None
        if np.array_equal(self.lu.perm_r, self.lu.perm_c):
            self.count_below = int(np.count_nonzero(self.lu.U.diagonal() < 0))

    def fill_order(self) -> np.ndarray:
        """The symmetric order SuperLU chose (A[q][:, q] factors with no further reordering)."""
        if self.order is not None:
            return self.order
        return np.argsort(self.lu.perm_c)

    def solve(self, B: np.ndarray) -> np.ndarray:
        if self.order is None:
            return self.lu.solve(B)
        X = np.empty_like(B, dtype=np.float64)
        X[self.order] = self.lu.solve(np.ascontiguousarray(B[self.order]))
        return X


def _factor(Kt: sp.csc_matrix, sigma: float, scale: float, order: np.ndarray | None = None) -> _Shifted:
    """Factor Kt - sigma I; nudge sigma if it hits an eigenvalue exactly (singular pivot)."""
    for attempt in range(4):
        try:
            return _Shifted(Kt, sigma, order)
        except RuntimeError:  # "Factor is exactly singular"
            sigma += scale * 1e-7 * (attempt + 1)
    raise SpectralMeshError(f"could not factor K - sigma M near sigma={sigma:g}")


class _Workers:
    """Python threads for independent single-threaded pieces (BLAS and SuperLU release the GIL).

    Two-thread OpenBLAS was pathological here for Gram-type products (N x 128 -> 128 x 128:
    230 ms instead of 5 ms on a busy 2-core machine), so the solver keeps every BLAS pool at one
    thread and splits the big products itself: by rows for A @ B, by the inner dimension for A^T B.
    """

    def __init__(self, n: int):
        self.n = max(1, int(n))
        self._ex = ThreadPoolExecutor(self.n) if self.n > 1 else None

    def map(self, fn, items):
        items = list(items)
        if self._ex is None or len(items) < 2:
            return [fn(x) for x in items]
        return list(self._ex.map(fn, items))

    def _chunks(self, n: int, min_rows: int = 2048):
        p = min(self.n, max(1, n // min_rows))
        edges = np.linspace(0, n, p + 1).astype(int)
        return [slice(edges[i], edges[i + 1]) for i in range(p)]

    def mul(self, A: np.ndarray, B: np.ndarray) -> np.ndarray:
        """A @ B, rows of A split over the threads."""
        out = np.empty((A.shape[0], B.shape[1]))

        def part(sl):
            np.matmul(A[sl], B, out=out[sl])

        self.map(part, self._chunks(A.shape[0]))
        return out

    def tmul(self, A: np.ndarray, B: np.ndarray) -> np.ndarray:
        """A^T @ B over a long inner dimension, split over the threads and summed."""
        parts = self.map(lambda sl: A[sl].T @ B[sl], self._chunks(A.shape[0]))
        out = parts[0]
        for x in parts[1:]:
            out += x
        return out

    def close(self):
        if self._ex is not None:
            self._ex.shutdown()


_SERIAL = _Workers(1)


def _orthonormalize(W: np.ndarray, Q: np.ndarray | None, drop: float = 1e-15, pool: _Workers = _SERIAL
                    ) -> np.ndarray:
    """Orthonormal basis of the part of span(W) orthogonal to the orthonormal columns Q.

    Block classical Gram-Schmidt twice with an eigen-based then a Cholesky normalisation
    (BLAS-3 products). Directions whose new part is below sqrt(drop) of the largest
    (numerically already in span(Q), or dependent within W) are dropped, so the result may
    have fewer columns than W.
    """
    W = np.array(W, dtype=np.float64, copy=True)
    norms = np.linalg.norm(W, axis=0)
    W /= np.where(norms > 0, norms, 1.0)
    has_q = Q is not None and Q.shape[1] > 0
    if has_q:
        W -= pool.mul(Q, pool.tmul(Q, W))
    ev, Y = la.eigh(_sym(pool.tmul(W, W)), check_finite=False)
    keep = ev > drop * max(float(ev[-1]) if ev.size else 0.0, 1e-300)
    if not keep.any():
        return np.zeros((W.shape[0], 0))
    W = pool.mul(W, Y[:, keep] / np.sqrt(ev[keep]))
    for _ in range(2):
        if has_q:
            W -= pool.mul(Q, pool.tmul(Q, W))
            has_q = False  # the second pass only re-normalises
        W = pool.mul(W, _inv_chol_t(pool.tmul(W, W)))
    return W


def _inv_chol_t(G: np.ndarray) -> np.ndarray:
    """R^{-1} for the Cholesky factor G = R^T R, so that W R^{-1} has orthonormal columns.

    Small matrices go to scipy's LAPACK (single-threaded inside :func:`blas_threads`): numpy's
    threaded LAPACK was 10-100x slower on 20-200 sized problems on a busy 2-core machine.
    """
    R = la.cholesky(_sym(G), lower=False, check_finite=False)
    return la.solve_triangular(R, np.eye(len(R)), lower=False, check_finite=False)


def _local_orth(W: np.ndarray, G: np.ndarray | None) -> np.ndarray:
    """One Gram-Schmidt pass against the pole's own previous blocks and one Cholesky QR.

    Enough to keep a Krylov sequence well conditioned; the pole's whole group is then made
    orthonormal against the global basis by :func:`_orthonormalize`. Falls back to it when
    the Cholesky factorisation breaks down.
    """
    W = np.array(W, dtype=np.float64, copy=True)
    W /= np.maximum(np.linalg.norm(W, axis=0), 1e-300)
    if G is not None:
        W -= G @ (G.T @ W)
    try:
        return W @ _inv_chol_t(W.T @ W)
    except la.LinAlgError:
        return _orthonormalize(W, G)


def _null_space(Kt: sp.csc_matrix, d: np.ndarray) -> np.ndarray:
    """Orthonormal null vectors of Kt = M^{-1/2} K M^{-1/2}: d * 1_c / ||d * 1_c|| per component c."""
    from scipy.sparse.csgraph import connected_components

    A = Kt.copy()
    A.eliminate_zeros()  # components of the coupling K actually has
    n_comp, labels = connected_components(A, directed=False)
    Z = np.zeros((Kt.shape[0], n_comp))
    Z[np.arange(Kt.shape[0]), labels] = d
    Z /= np.linalg.norm(Z, axis=0)
    scale = abs(Kt).max()
    ok = np.linalg.norm(Kt @ Z, axis=0) <= 1e-10 * scale  # K 1 = 0 up to rounding
    return Z[:, ok]


def _sym(H: np.ndarray) -> np.ndarray:
    return (H + H.T) * 0.5


def _rayleigh_ritz(Q: np.ndarray, KtQ: np.ndarray, n: int, pool: _Workers = _SERIAL,
                   block: int = 256) -> tuple[np.ndarray, np.ndarray]:
    """Ritz pairs (n smallest) of Kt on the orthonormal basis Q; KtQ = Kt @ Q.

    H = Q^T Kt Q is symmetric: only its upper block triangle is multiplied (half the flops).
    """
    m = Q.shape[1]
    H = np.zeros((m, m))
    for j in range(0, m, block):
        jj = slice(j, min(j + block, m))
        H[: jj.stop, jj] = pool.tmul(Q[:, : jj.stop], KtQ[:, jj])
    H = np.triu(H)
    H = _sym(H + np.triu(H, 1).T)
    n = min(n, m)
    return la.eigh(H, subset_by_index=[0, n - 1], driver="evr", check_finite=False)


# --------------------------------------------------------------------------------------------
# solvers


@register_solver("dense")
def dense_solver(K: sp.spmatrix, mass: np.ndarray, k: int, n_extra: int = 8, **_: Any) -> SolverResult:
    """Dense generalised eigh (exact up to rounding); O(N^3), for N up to a few thousand."""
    t0 = time.perf_counter()
    K, mass = _check_inputs(K, mass, k)
    Kt, d = _standard_form(K, mass)
    n = Kt.shape[0]
    m = min(k + n_extra, n)
    lam, V = la.eigh(Kt.toarray(), subset_by_index=[0, m - 1])
    lam_k, U = _finish(lam[:k], V[:, :k], d)
    return SolverResult(lam_k, U, {"method": "dense", "seconds": time.perf_counter() - t0,
                                   "next_eigenvalues": lam[k:].tolist()})


@register_solver("eigsh")
def eigsh_solver(K: sp.spmatrix, mass: np.ndarray, k: int, n_extra: int = 8, sigma: float | None = None,
                 tol: float = 0.0, ncv: int | None = None, seed: int = 0, threads: int | None = None,
                 **_: Any) -> SolverResult:
    """Reference: ARPACK shift-invert Lanczos about ``sigma`` (default slightly below 0).

    ``tol=0`` asks ARPACK for machine precision; ``ncv`` defaults to ARPACK's 2 k + 1.
    threads: numpy BLAS threads (None: as set); scipy's BLAS (SuperLU, ARPACK) runs single-threaded,
    which made SuperLU's block solves 4x faster on 2 cores.
    """
    with blas_threads(threads):
        return _eigsh(K, mass, k, n_extra, sigma, tol, ncv, seed)


def _eigsh(K, mass, k, n_extra, sigma, tol, ncv, seed) -> SolverResult:
    t0 = time.perf_counter()
    K, mass = _check_inputs(K, mass, k)
    Kt, d = _standard_form(K, mass)
    n = Kt.shape[0]
    m = min(k + n_extra, n - 1)
    if sigma is None:
        sigma = -1e-2 * weyl_estimate(mass, 1)
    rng = np.random.default_rng(seed)
    v0 = rng.standard_normal(n)
    lam, V = sla.eigsh(Kt, k=m, sigma=sigma, which="LM", tol=tol, ncv=ncv, v0=v0)
    o = np.argsort(lam)
    lam, V = lam[o], V[:, o]
    lam_k, U = _finish(lam[:k], V[:, :k], d)
    return SolverResult(lam_k, U, {"method": "eigsh", "sigma": float(sigma), "tol": tol,
                                   "seconds": time.perf_counter() - t0,
                                   "next_eigenvalues": lam[k:].tolist()})


@register_solver("rational")
def rational_solver(K: sp.spmatrix, mass: np.ndarray, k: int, *, n_poles: int | None = None,
                    depth: int | None = None, oversample: float = 1.7, block: int | None = None, top: float = 1.0,
                    tol: float = 1e-6, n_probe: int = 12, max_refine: int = 3, n_extra: int = 8,
                    cluster_gap: float = 1e-2, seed: int = 0, threads: int | None = None,
                    **_: Any) -> SolverResult:
    """Multi-shift rational block Krylov with inertia and Davis-Kahan checks (see module doc).

    n_poles, depth: number of poles and Krylov steps per pole; block: block size (default so
    that n_poles * depth * block ~ oversample * k); top: the highest pole sits where about
    top * k eigenvalues lie below it; tol: bound on the sine of the largest principal angle
    between the computed and the exact k-space; cluster_gap: a gap at the cut smaller than this
    fraction of the mean eigenvalue spacing counts as a cluster (the check then moves to the
    cluster's end). Raises :class:`SolverError` if the checks still fail after ``max_refine`` rounds.
    threads: worker threads (default: the CPUs this process may use); every BLAS pool runs
    single-threaded meanwhile and the solver splits its own work (see :class:`_Workers`).
    """
    pool = _Workers(core_count() if threads is None else threads)
    try:
        with blas_threads(1):
            return _rational(K, mass, k, n_poles=n_poles, depth=depth, oversample=oversample, block=block,
                             top=top, tol=tol, n_probe=n_probe, max_refine=max_refine, n_extra=n_extra,
                             cluster_gap=cluster_gap, seed=seed, pool=pool)
    finally:
        pool.close()


def _rational(K, mass, k, *, n_poles, depth, oversample, block, top, tol, n_probe, max_refine, n_extra,
              cluster_gap, seed, pool) -> SolverResult:
    """:func:`rational_solver` on its worker ``pool``, step by step: the subspace's shape, the top
    pole placed by inertia, one Krylov group per pole, the global orthonormal basis, Rayleigh-Ritz,
    then the checks at the cut with refinement (module docstring)."""
    t0 = time.perf_counter()
    K, mass = _check_inputs(K, mass, k)
    Kt, d = _standard_form(K, mass)
    n = Kt.shape[0]
    rng = np.random.default_rng(seed)
    timings: dict[str, float] = {}
    n_want = min(k + n_extra, n - 1)
    n_poles, depth, b = _subspace_shape(k, n, n_want, n_poles, depth, oversample, block)

    t = time.perf_counter()
    scale = weyl_estimate(mass, n_want)
    fac_top, sig_top, n_fact = _place_top_pole(Kt, mass, top * n_want, scale)
    timings["place"] = time.perf_counter() - t
    order = fac_top.fill_order()  # the first factor's: every later factor reuses it

    # rational Krylov space from one common start block; the poles run in parallel
    V0 = rng.standard_normal((n, b))
    poles = sig_top * (np.arange(n_poles) + 0.5) / (n_poles - 0.5)
    t = time.perf_counter()
    groups = pool.map(lambda j: _pole_group(Kt, fac_top if j == n_poles - 1 else None, poles[j], V0, depth,
                                            scale, order), range(n_poles))
    n_fact += n_poles - 1
    timings["poles"] = time.perf_counter() - t
    for key in ("factor", "solve", "orth_local"):  # summed over threads
        timings[key] = sum(g[1][key] for g in groups)

    t = time.perf_counter()
    Q = _krylov_basis(Kt, d, [g[0] for g in groups], pool)
    del groups
    q = Q.shape[1]
    timings["orth_global"] = time.perf_counter() - t

    t = time.perf_counter()
    theta, Y = _rayleigh_ritz(Q, Kt @ Q, n_want + b, pool)
    X = pool.mul(Q, Y)
    del Q
    timings["rayleigh_ritz"] = time.perf_counter() - t

    theta, X, sine, history, n_cut = _check_at_cut(Kt, theta, X, k, n_want + b, b, scale, order, rng, tol=tol,
                                                   n_probe=n_probe, max_refine=max_refine, cluster_gap=cluster_gap,
                                                   pool=pool, timings=timings)
    n_fact += n_cut
    lam_k, U = _finish(theta[:k], X[:, :k], d)
    res = np.linalg.norm(Kt @ X[:, :k] - X[:, :k] * theta[:k], axis=0)
    info = {
        "method": "rational", "seconds": time.perf_counter() - t0, "block": b, "n_poles": n_poles,
        "depth": depth, "poles": poles.tolist(), "n_factorizations": n_fact,
        "subspace_dim": int(q), "sine_bound": sine, "tol": tol,
        "checks": history, "timings": timings, "max_residual": float(res.max()),
        "next_eigenvalues": theta[k:n_want].tolist(), "seed": seed,
    }
    return SolverResult(lam_k, U, info)


def _subspace_shape(k: int, n: int, n_want: int, n_poles: int | None, depth: int | None, oversample: float,
                    block: int | None) -> tuple[int, int, int]:
    """(poles, depth, block size b) of a subspace of about max(oversample * n_want, n_want + 10 b)
    vectors: n_poles x depth blocks of b columns. A block captures at most b vectors of a degenerate
    eigenspace (all poles share the start block), so b >= 16 (a sphere's multiplicities 2l+1 up to
    l = 7); small k: fewer poles. Refused when the subspace would not fit in N."""
    auto_poles, auto_depth = n_poles is None, depth is None
    n_poles = 6 if auto_poles else int(n_poles)
    depth = 9 if auto_depth else int(depth)
    b = block or max(16, int(math.ceil(oversample * n_want / (n_poles * depth))))
    target = max(int(math.ceil(oversample * n_want)), n_want + 10 * b)
    if auto_poles:
        n_poles = max(2, min(n_poles, int(round(target / (b * depth)))))
    if auto_depth:
        depth = max(2, int(math.ceil(target / (b * n_poles))))
    if b * n_poles * depth + n_want >= n:
        raise SpectralMeshError(f"rational solver: k={k} is too large for N={n} vertices; use method='dense'")
    return n_poles, depth, b


def _place_top_pole(Kt: sp.csc_matrix, mass: np.ndarray, target: float, scale: float
                    ) -> tuple[_Shifted, float, int]:
    """(factor, sigma_top, factorisations made): the top pole, with about ``target`` eigenvalues
    below it by Sylvester inertia counts, started at Weyl's law and rescaled up to 6 times."""
    fac_top = _factor(Kt, weyl_estimate(mass, int(target)), scale)
    order = fac_top.fill_order()
    sig_top = fac_top.sigma
    n_fact = 1
    for _ in range(6):
        c = fac_top.count_below
        if c is None or 0.9 * target <= c <= 1.25 * target:
            break
        ratio = target / max(c, 1)
        sig_top = sig_top * min(max(ratio, 0.25), 4.0)
        fac_top = _factor(Kt, sig_top, scale, order)
        n_fact += 1
    return fac_top, sig_top, n_fact


def _pole_group(Kt: sp.csc_matrix, fac: _Shifted | None, sigma: float, V0: np.ndarray, depth: int, scale: float,
                order: np.ndarray) -> tuple[np.ndarray, dict[str, float]]:
    """One pole's block Krylov sequence of (Kt - sigma I)^{-1} from the start block ``V0``, ``depth``
    blocks, each orthonormalised against the pole's earlier ones (:func:`_local_orth`); ``fac``: the
    pole's factor when there is one already (the top pole), else it is factored here. Returns the
    group and its seconds (factor, solve, orth_local)."""
    n, b = V0.shape
    tt = {"factor": 0.0, "solve": 0.0, "orth_local": 0.0}
    t1 = time.perf_counter()
    fac = fac if fac is not None else _factor(Kt, sigma, scale, order)
    tt["factor"] += time.perf_counter() - t1
    group = np.empty((n, b * depth), order="F")
    X, g = V0, 0
    for _ in range(depth):
        t1 = time.perf_counter()
        X = fac.solve(X)
        tt["solve"] += time.perf_counter() - t1
        t1 = time.perf_counter()
        X = _local_orth(X, group[:, :g] if g else None)
        group[:, g:g + X.shape[1]] = X
        g += X.shape[1]
        tt["orth_local"] += time.perf_counter() - t1
    return group[:, :g], tt


def _krylov_basis(Kt: sp.csc_matrix, d: np.ndarray, groups: list[np.ndarray], pool: _Workers) -> np.ndarray:
    """The orthonormal basis of the null space and every pole's group (:func:`_orthonormalize`, group
    by group). The constants of each connected component span the null space exactly (K 1_c = 0);
    they go in first: a block of b columns could not find a null space of dimension > b (56 on the
    full ICT mesh)."""
    n = Kt.shape[0]
    null = _null_space(Kt, d)
    Q = np.empty((n, null.shape[1] + sum(g.shape[1] for g in groups)), order="F")
    Q[:, : null.shape[1]] = null
    q = null.shape[1]
    for group in groups:
        W = _orthonormalize(group, Q[:, :q] if q else None, pool=pool)
        Q[:, q:q + W.shape[1]] = W
        q += W.shape[1]
    return Q[:, :q]


def _check_at_cut(Kt: sp.csc_matrix, theta: np.ndarray, X: np.ndarray, k: int, n_ritz: int, b: int, scale: float,
                  order: np.ndarray, rng: np.random.Generator, *, tol: float, n_probe: int, max_refine: int,
                  cluster_gap: float, pool: _Workers, timings: dict[str, float]):
    """The checks at the cut (module docstring) on the Ritz pairs (``theta``, ``X``), refined
    (:func:`_refine`, ``n_ritz`` pairs kept, ``b`` fresh directions at least) until they pass:
    (theta, X, sine bound, history, factorisations made). Raises :class:`SolverError` when they still
    fail after ``max_refine`` rounds; refinement time goes to ``timings["refine"]``."""
    spacing = max(theta[k - 1] - theta[0], scale * 1e-12) / max(k - 1, 1)
    history = []
    fac_cut = None
    n_fact = 0
    sine = math.inf
    for rnd in range(max_refine + 1):
        t = time.perf_counter()
        kc = k  # check index: move past a cluster that the cut splits
        while kc < len(theta) - 1 and theta[kc] - theta[kc - 1] < cluster_gap * spacing:
            kc += 1
        sigma_c = 0.5 * (theta[kc - 1] + theta[kc])
        if fac_cut is None or not (theta[kc - 1] < fac_cut.sigma < theta[kc]):
            fac_cut = _factor(Kt, sigma_c, scale, order)
            n_fact += 1
        count = fac_cut.count_below
        sine = _sine_bound(fac_cut, theta[:kc], X[:, :kc], rng, n_probe)
        history.append({"round": rnd, "check_index": kc, "sigma_cut": fac_cut.sigma, "count_below": count,
                        "sine_bound": sine, "seconds": time.perf_counter() - t})
        count_ok = count is None or count == kc
        if count_ok and sine <= tol:
            break
        if rnd == max_refine:
            raise SolverError(
                f"rational solver did not converge: count below cut {count} (want {kc}), "
                f"sine bound {sine:.2e} (want <= {tol:.0e}); use method='eigsh'")
        t = time.perf_counter()
        n_new = b + (2 * (count - kc) if count is not None and count > kc else 0)
        theta, X = _refine(Kt, fac_cut, X, n_new, n_ritz, rng, pool)
        timings["refine"] = timings.get("refine", 0.0) + time.perf_counter() - t
    return theta, X, sine, history, n_fact


def _sine_bound(fac_cut: _Shifted, theta: np.ndarray, X: np.ndarray, rng: np.random.Generator, n_probe: int) -> float:
    """Estimated sine of the largest principal angle between span ``X`` (the Ritz vectors below the
    cut) and the exact space below ``fac_cut.sigma`` = sigma_c, from ``n_probe`` random probes.

    Per Ritz vector x_i with h_i = 1/(theta_i - sigma_c) < 0 and A = (Kt - sigma_c)^{-1}: its part
    e_i outside the exact k-space obeys (A_unwanted - h_i) e_i = P (A x_i - h_i x_i), and
    A_unwanted > 0, so ||e_i|| <= ||P (A x_i - h_i x_i)|| / |h_i|, and sin(Theta) <= ||E||_F.
    E||S g||^2 = ||S||_F^2 estimates it with p probes g, where S = P_perp A X diag(sigma_c - theta_i)
    (span X projected out); the estimate is doubled for safety.
    """
    w = fac_cut.sigma - theta
    G = rng.standard_normal((len(theta), n_probe))
    Z = fac_cut.solve(X @ (w[:, None] * G))
    S = Z - X @ (X.T @ Z)
    return 2.0 * float(np.sqrt(np.mean(np.sum(S * S, axis=0))))


def _refine(Kt: sp.csc_matrix, fac_cut: _Shifted, X: np.ndarray, n_new: int, n_ritz: int,
            rng: np.random.Generator, pool: _Workers) -> tuple[np.ndarray, np.ndarray]:
    """The ``n_ritz`` lowest Ritz pairs of span ``X`` widened by (K - sigma_c M)^{-1} M applied to
    ``X`` and by ``n_new`` fresh smoothed random directions (a degenerate eigenspace larger than
    the block needs new directions)."""
    W = np.hstack([fac_cut.solve(X), fac_cut.solve(fac_cut.solve(rng.standard_normal((Kt.shape[0], n_new))))])
    Qr = np.hstack([X, _orthonormalize(W, X, pool=pool)])
    theta, Y = _rayleigh_ritz(Qr, Kt @ Qr, n_ritz, pool)
    return theta, pool.mul(Qr, Y)
