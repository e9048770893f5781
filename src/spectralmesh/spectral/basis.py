"""The spectral basis of a mesh (eq. 1): first k eigenpairs of K u = lambda M u, and its cache.

K = -L is the cotangent Laplacian (eq. 4, positive semi-definite here) and M the diagonal
Voronoi mass. The basis is computed once on the mean shape of a data set and reused by
preparation, training and inference: :func:`load_or_compute_basis` stores it as a safetensors
file named by a hash of the faces, the vertices, k and the solver settings.
"""
from __future__ import annotations

import hashlib
import json
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import SpectralMeshError
from ..geometry.laplacian import cotangent_laplacian, voronoi_areas
from .bands import DEFAULT_K
from .solvers import SOLVERS, SolverError, _check_inputs, get_solver, m_orthonormality_error

FORMAT = "spectralmesh-basis-1"
#: "auto" uses dense eigh up to this vertex count (or when k > N / 4), else the rational solver
DENSE_MAX_VERTICES = 800


class SpectralWarning(UserWarning):
    """The cut k splits a (near-)degenerate eigenspace: the k-th band edge is not unique."""


@dataclass(frozen=True, eq=False)
class SpectralBasis:
    """First k eigenpairs of the mesh Laplacian: U (N, k) M-orthonormal, ascending eigenvalues.

    ``mass`` is the diagonal of M (N,). ``info`` records the solver, its settings and checks,
    the time taken, the cache key and ``cut_gap`` (lambda_{k+1} - lambda_k over the mean spacing).
    """

    U: np.ndarray
    eigenvalues: np.ndarray
    mass: np.ndarray
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def k(self) -> int:
        return int(self.U.shape[1])

    @property
    def n_vertices(self) -> int:
        return int(self.U.shape[0])

    def truncate(self, k: int) -> "SpectralBasis":
        """The first k pairs (a view on the same arrays)."""
        if not 1 <= k <= self.k:
            raise SpectralMeshError(f"cannot truncate a basis of {self.k} vectors to {k}")
        return SpectralBasis(self.U[:, :k], self.eigenvalues[:k], self.mass, dict(self.info, k=k))

    def splitter(self, cuts=None, mean=None):
        """A :class:`~spectralmesh.spectral.bands.BandSplitter` on this basis."""
        from .bands import BandSplitter

        return BandSplitter(self, cuts=cuts, mean=mean)

    def save(self, path: str | Path) -> Path:
        """Write a safetensors file (U, eigenvalues, mass; info as JSON metadata), atomically. No pickle."""
        from ..io.tensors import save_numpy

        return save_numpy(path, {"U": np.asarray(self.U, dtype=np.float64),
                                 "eigenvalues": np.asarray(self.eigenvalues, dtype=np.float64),
                                 "mass": np.asarray(self.mass, dtype=np.float64)},
                          metadata={"format": FORMAT, "info": json.dumps(_jsonable(self.info))})

    @classmethod
    def load(cls, path: str | Path) -> "SpectralBasis":
        from ..io.tensors import open_tensors

        path = Path(path)
        with open_tensors(path) as f:
            meta = f.metadata
            arrays = {name: f.get(name) for name in ("U", "eigenvalues", "mass")}
        if meta.get("format") != FORMAT:
            raise SpectralMeshError(f"{path}: not a spectral basis file (format {meta.get('format')!r})")
        info = json.loads(meta.get("info", "{}"))
        U, lam, mass = arrays["U"], arrays["eigenvalues"], arrays["mass"]
        if U.ndim != 2 or lam.shape != (U.shape[1],) or mass.shape != (U.shape[0],):
            raise SpectralMeshError(f"{path}: inconsistent basis arrays {U.shape}, {lam.shape}, {mass.shape}")
        return cls(U, lam, mass, info)


def laplace_operators(V: np.ndarray, F: np.ndarray) -> tuple[Any, np.ndarray]:
    """K = -L (eq. 4, positive semi-definite, sparse CSC) and the Voronoi mass diagonal (N,)."""
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    if V.ndim != 2 or V.shape[1] != 3 or F.ndim != 2 or F.shape[1] != 3:
        raise SpectralMeshError(f"need vertices (N,3) and triangles (F,3), got {V.shape} and {F.shape}")
    if F.size and (F.min() < 0 or F.max() >= len(V)):
        raise SpectralMeshError("face indices out of range")
    K = (-cotangent_laplacian(V, F)).tocsc()
    return K, voronoi_areas(V, F)


def resolve_method(method: str, n_vertices: int, k: int) -> str:
    """'auto' -> 'dense' for small meshes or large k / N, else 'rational' (falls back to 'eigsh')."""
    if method == "auto":
        return "dense" if n_vertices <= DENSE_MAX_VERTICES or 4 * k > n_vertices else "rational"
    get_solver(method)
    return method


def compute_basis(V: np.ndarray, F: np.ndarray, k: int = DEFAULT_K, method: str = "auto",
                  cache_dir: str | Path | None = None, *, on_cluster: str = "warn",
                  cluster_gap: float = 1e-2, threads: int | None = None, seed: int = 0,
                  **solver_options: Any) -> SpectralBasis:
    """First k eigenpairs of K u = lambda M u on the mesh (V, F) (eq. 1, 4).

    method: 'auto' (rational Krylov, or dense eigh for N <= 800 or k > N/4; on a failed check it falls
    back to 'eigsh'), 'rational', 'eigsh', 'dense' or any registered solver.
    cache_dir: if given, reuse / store the basis there (see :func:`load_or_compute_basis`).
    on_cluster: what to do when lambda_{k+1} - lambda_k < cluster_gap * mean spacing, i.e. the
    cut splits a degenerate eigenspace (e.g. a sphere's 2l+1 multiplicities): 'warn' (default,
    :class:`SpectralWarning`), 'extend' (raise k to the end of the cluster), 'error' or 'ignore'.
    threads: numpy BLAS threads for the solver (None: as set).
    """
    if cache_dir is not None:
        return load_or_compute_basis(V, F, k, cache_dir, method=method, on_cluster=on_cluster,
                                     cluster_gap=cluster_gap, threads=threads, seed=seed, **solver_options)
    if on_cluster not in ("warn", "extend", "error", "ignore"):
        raise SpectralMeshError(f"on_cluster must be warn, extend, error or ignore, not {on_cluster!r}")
    t0 = time.perf_counter()
    K, mass = laplace_operators(V, F)
    t_ops = time.perf_counter() - t0
    n = K.shape[0]
    _check_inputs(K, mass, k)  # user errors are raised here, not retried with another solver
    opts = dict(solver_options, seed=seed, threads=threads, cluster_gap=cluster_gap)

    def solve(kk: int):
        name = resolve_method(method, n, kk)
        try:
            return name, get_solver(name)(K, mass, kk, **opts)
        except SolverError as e:
            if method != "auto" or name == "eigsh":
                raise
            warnings.warn(f"{name} solver failed ({e}); falling back to eigsh", RuntimeWarning, stacklevel=3)
            return "eigsh", get_solver("eigsh")(K, mass, kk, **opts)

    name, res = solve(k)
    gap, spacing = _cut_gap(res.eigenvalues, res.info.get("next_eigenvalues", []))
    if gap is not None and gap < cluster_gap and on_cluster != "ignore":
        nxt = np.asarray(res.info.get("next_eigenvalues", []))
        msg = (f"k={k} cuts through a cluster of eigenvalues (lambda_k={res.eigenvalues[-1]:.6g}, "
               f"lambda_k+1={nxt[0]:.6g}, gap {gap:.2g} of the mean spacing): the first k eigenvectors "
               "are not unique there")
        if on_cluster == "error":
            raise SpectralMeshError(msg)
        if on_cluster == "warn":
            warnings.warn(msg + "; pass on_cluster='extend' or choose another k", SpectralWarning, stacklevel=2)
        else:  # extend to the end of the cluster
            vals = np.concatenate([res.eigenvalues[-1:], nxt])
            j = 0
            while j + 1 < len(vals) and vals[j + 1] - vals[j] < cluster_gap * spacing:
                j += 1
            k_new = k + j
            if j == len(vals) - 1:
                k_new += 8  # the cluster may go on past the eigenvalues we have: look further
            warnings.warn(msg + f"; extending k to {k_new}", SpectralWarning, stacklevel=2)
            return compute_basis(V, F, k_new, method, None, on_cluster="warn", cluster_gap=cluster_gap,
                                 threads=threads, seed=seed, **solver_options)

    info = dict(res.info)
    info.update(
        method=name, requested_method=method, k=k, n_vertices=n, operators_seconds=t_ops,
        total_seconds=time.perf_counter() - t0, cut_gap=gap,
        m_orthonormality_error=m_orthonormality_error(res.U, mass),
    )
    return SpectralBasis(res.U, res.eigenvalues, mass, info)


def _cut_gap(lam: np.ndarray, nxt) -> tuple[float | None, float]:
    """(lambda_{k+1} - lambda_k) / mean spacing, and the mean spacing (lambda_k - lambda_1)/(k-1)."""
    lam = np.asarray(lam)
    spacing = float(lam[-1] - lam[0]) / max(len(lam) - 1, 1)
    if len(nxt) == 0 or spacing <= 0:
        return None, spacing
    return float((nxt[0] - lam[-1]) / spacing), spacing


#: compute_basis settings that change results, with their defaults (so that keys agree)
_DEFAULT_SETTINGS = {"on_cluster": "warn", "cluster_gap": 1e-2, "seed": 0}


def basis_key(V: np.ndarray, F: np.ndarray, k: int, method: str = "auto", **settings: Any) -> str:
    """sha256 over the faces, the vertices (float64), k, the method and the solver settings."""
    h = hashlib.sha256()
    h.update(FORMAT.encode())
    F = np.ascontiguousarray(F, dtype=np.int64)
    V = np.ascontiguousarray(V, dtype=np.float64)
    for a in (F, V):
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    settings = {key: val for key, val in settings.items() if key != "threads"}  # threads do not change results
    from ..provenance import package_version

    h.update(json.dumps({"k": int(k), "method": method, "settings": _jsonable(settings),
                         "package": package_version()}, sort_keys=True).encode())
    return h.hexdigest()


def default_cache_dir() -> Path:
    """The ``bases`` folder of :func:`spectralmesh.cache.cache_root`."""
    from ..cache import cache_root

    return cache_root() / "bases"


def load_or_compute_basis(V: np.ndarray, F: np.ndarray, k: int = DEFAULT_K, cache_dir: str | Path | None = None,
                          method: str = "auto", **options: Any) -> SpectralBasis:
    """The cached basis for (V, F, k, method, options), computing and storing it on a miss.

    The file is ``cache_dir/basis-N{N}-k{k}-{key[:16]}.safetensors``; ``info['cache']`` says
    'hit' or 'miss'. options are those of :func:`compute_basis`.
    """
    cache_dir = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    options = {**_DEFAULT_SETTINGS, **options}
    key = basis_key(V, F, k, method, **options)
    path = cache_dir / f"basis-N{len(V)}-k{k}-{key[:16]}.safetensors"
    if path.is_file():
        try:
            b = SpectralBasis.load(path)
        except SpectralMeshError:
            b = None
        if b is not None and b.info.get("cache_key") == key and b.n_vertices == len(V):
            b.info.update(cache="hit", cache_path=str(path))
            return b
    b = compute_basis(V, F, k, method, None, **options)
    b.info.update(cache_key=key, cache_path=str(path))
    from ..cache import store

    store(path, b.save)  # atomic; held back until the command succeeds (spectralmesh.cache)
    b.info["cache"] = "miss"
    return b


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, float) and not np.isfinite(x):
        return str(x)
    return x


__all__ = ["SpectralBasis", "SpectralWarning", "compute_basis", "load_or_compute_basis", "basis_key",
           "laplace_operators", "resolve_method", "default_cache_dir", "SOLVERS"]
