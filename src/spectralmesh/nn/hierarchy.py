"""Mesh hierarchy for the fully convolutional band VAEs (paper 4.3, after Zhou et al. [32]).

Built once from the template's faces (numpy/scipy only) and cached on disk by a hash of the
faces and the parameters. Level ``l`` maps the graph ``G_l`` (``sizes[l]`` vertices, ``G_0`` =
the mesh edges) to ``sizes[l+1]`` centres:

* **centres** (stride 2): greedy over a breadth-first order seeded in every connected
  component; a vertex becomes a centre when no centre lies within ``stride - 1`` hops. Every
  vertex thus has a centre within ``stride - 1`` hops (its *parent*). Centres (the vertices of
  ``G_{l+1}``) are numbered by neighbourhood size, then index.
* **pooling neighbourhoods**: every vertex within ``radius`` hops of a centre (centre first,
  then by hop distance, then by index). ``radius >= stride - 1`` so every vertex is in one.
* **unpooling lists**: the inverse relation, for each vertex of ``G_l`` the centres whose
  neighbourhood holds it (and its slot there).
* **coarse graph** ``G_{l+1}``: two centres are linked when their cells touch, i.e. some edge
  of ``G_l`` joins a vertex of parent ``c`` to one of parent ``c'``. Such centres lie within
  ``2 stride - 1`` hops (3), and components survive. Linking *every* pair within 3 hops makes
  the coarse graph denser (mean degree 9.1 instead of 5.9 on the ICT head) and the next greedy
  steps then keep only 1/5 - 1/6 of the vertices (11,248 -> 3,089 -> 631 -> 106 -> 16); the
  cell-adjacency subset stays mesh-like and keeps the ratio near 1/4 at every level.

The last level reaches the latent size (``n_latent`` vertices, 8 in the paper, 4.2) by
farthest-point sampling on the coarse graph (hop distance, first point farthest from vertex 0;
an unreached component is infinitely far, so every component gets a centre), with the larger
neighbourhood ``N(c) = {v : d(v, c) <= max(radius, d_min(v))}`` (``d_min`` = distance to the
nearest sampled centre), which covers every vertex. The same rule replaces the greedy step on
small meshes where it would give fewer than ``n_latent`` centres. On the ICT head (11,248
vertices) the sizes are 11,248 -> 3,089 -> 798 -> 194 -> 52 -> 8 (see ``Hierarchy.sizes``).
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import breadth_first_order, connected_components, shortest_path

from ..cache import cached
from ..errors import SpectralMeshError

HIERARCHY_VERSION = 2
_FIELDS = ("centres", "pool_idx", "pool_mask", "pool_dist", "unpool_idx", "unpool_slot",
           "unpool_mask", "parent", "coarse_edges")


@dataclass
class Level:
    """One stride step: ``n_in`` vertices of ``G_l`` to ``n_out`` centres.

    ``pool_idx`` (n_out, K) holds ``G_l`` indices (padding 0 where ``pool_mask`` is False),
    ``pool_dist`` the hop distance of each to its centre; ``unpool_idx`` (n_in, K') the centres
    holding each vertex, ``unpool_slot`` its column in that centre's ``pool_idx`` row; ``parent``
    (n_in,) the nearest such centre; ``coarse_edges`` (E, 2) the edges of ``G_{l+1}``.
    """

    n_in: int
    n_out: int
    rule: str
    centres: np.ndarray
    pool_idx: np.ndarray
    pool_mask: np.ndarray
    pool_dist: np.ndarray
    unpool_idx: np.ndarray
    unpool_slot: np.ndarray
    unpool_mask: np.ndarray
    parent: np.ndarray
    coarse_edges: np.ndarray

    @property
    def n_pairs(self) -> int:
        return int(self.pool_mask.sum())


@dataclass
class Hierarchy:
    """The levels from the mesh to the latent vertices and the parameters that made them."""

    levels: list[Level]
    params: dict = field(default_factory=dict)
    key: str = ""

    @property
    def sizes(self) -> list[int]:
        return [self.levels[0].n_in] + [lv.n_out for lv in self.levels]

    def summary(self) -> str:
        parts = [f"{lv.n_in}->{lv.n_out} ({lv.rule}, K={lv.pool_idx.shape[1]}, "
                 f"K'={lv.unpool_idx.shape[1]})" for lv in self.levels]
        return "; ".join(parts)


# ----------------------------------------------------------------------------- graph helpers

def _graph(edges: np.ndarray, n: int) -> sp.csr_matrix:
    """Symmetric 0/1 adjacency without diagonal."""
    edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    edges = edges[edges[:, 0] != edges[:, 1]]
    r = np.r_[edges[:, 0], edges[:, 1]]
    c = np.r_[edges[:, 1], edges[:, 0]]
    A = sp.csr_matrix((np.ones(len(r), np.int8), (r, c)), shape=(n, n))
    A.sum_duplicates()
    A.data[:] = 1
    return A


def _hop_distances(A: sp.csr_matrix, r: int) -> sp.csr_matrix:
    """Sparse (n, n) matrix holding hop distance + 1 for every pair within ``r`` hops."""
    n = A.shape[0]
    step = (A + sp.identity(n, dtype=np.int8, format="csr")).astype(bool).astype(np.int32)
    reach = sp.identity(n, dtype=np.int32, format="csr")
    dist = sp.identity(n, dtype=np.int32, format="csr")  # value 1 = distance 0
    for k in range(1, r + 1):
        new_reach = (reach @ step).astype(bool).astype(np.int32)
        fresh = new_reach - reach  # pattern of vertices first reached at k hops
        fresh.eliminate_zeros()
        dist = dist + fresh * (k + 1)
        reach = new_reach
    dist.sort_indices()
    return dist.tocsr()


def _bfs_order(A: sp.csr_matrix) -> np.ndarray:
    """Breadth-first order of all vertices, one traversal per component from its lowest index."""
    n_comp, labels = connected_components(A, directed=False)
    seeds = np.full(n_comp, -1, np.int64)
    seeds[labels[::-1]] = np.arange(len(labels))[::-1]  # lowest index per component
    parts = [breadth_first_order(A, int(s), directed=False, return_predecessors=False) for s in np.sort(seeds)]
    return np.concatenate(parts)


def _greedy_centres(A: sp.csr_matrix, stride: int) -> np.ndarray:
    """Vertices (in BFS order) with no earlier centre within ``stride - 1`` hops."""
    n = A.shape[0]
    ball = _hop_distances(A, stride - 1) if stride > 1 else sp.identity(n, format="csr")
    indptr, indices = ball.indptr, ball.indices
    covered = np.zeros(n, bool)
    centres = []
    for v in _bfs_order(A).tolist():  # one-off sequential rule, cached on disk
        if not covered[v]:
            centres.append(v)
            covered[indices[indptr[v]:indptr[v + 1]]] = True
    return np.sort(np.asarray(centres, dtype=np.int64))


def _pad(rows: np.ndarray, cols: np.ndarray, vals: np.ndarray, n_rows: int):
    """Group (row, col, val) triples, already sorted by row, into padded (n_rows, K) arrays."""
    counts = np.bincount(rows, minlength=n_rows)
    if counts.min() == 0:
        raise SpectralMeshError("hierarchy: a vertex has an empty neighbourhood (internal error)")
    K = int(counts.max())
    start = np.r_[0, np.cumsum(counts)[:-1]]
    slot = np.arange(len(rows)) - np.repeat(start, counts)
    idx = np.zeros((n_rows, K), np.int64)
    val = np.zeros((n_rows, K), np.int64)
    mask = np.zeros((n_rows, K), bool)
    idx[rows, slot] = cols
    val[rows, slot] = vals
    mask[rows, slot] = True
    return idx, val, mask, slot


def _make_level(A: sp.csr_matrix, centres: np.ndarray, within: tuple[np.ndarray, np.ndarray],
                dist_of: np.ndarray, rule: str) -> Level:
    """Assemble a level from centre-major pair lists (pair p: centre row ``within[0][p]``)."""
    n_in, n_out = A.shape[0], len(centres)
    crow, vert = within
    # number the centres by neighbourhood size (then index): the layers cut rows into K-buckets,
    # which are then contiguous row ranges (see spectralmesh.nn.vcconv.plan_buckets)
    rank = np.empty(n_out, np.int64)
    by_size = np.lexsort((centres, np.bincount(crow, minlength=n_out)))
    rank[by_size] = np.arange(n_out)
    centres, crow = centres[by_size], rank[crow]
    order = np.lexsort((vert, dist_of, crow))  # by centre, then distance, then index
    crow, vert, dist_of = crow[order], vert[order], dist_of[order]
    pool_idx, pool_dist, pool_mask, slot = _pad(crow, vert, dist_of, n_out)
    # inverse lists: by fine vertex, then distance, then centre
    inv = np.lexsort((crow, dist_of, vert))
    unpool_idx, unpool_slot, unpool_mask, _ = _pad(vert[inv], crow[inv], slot[inv], n_in)
    parent = unpool_idx[:, 0].copy()  # nearest centre (ties: lowest index)
    Ac = A.tocoo()
    e = np.stack([parent[Ac.row], parent[Ac.col]], 1)
    coarse_edges = np.unique(e[e[:, 0] < e[:, 1]], axis=0).reshape(-1, 2)
    return Level(n_in=n_in, n_out=n_out, rule=rule, centres=centres, pool_idx=pool_idx,
                 pool_mask=pool_mask, pool_dist=pool_dist, unpool_idx=unpool_idx,
                 unpool_slot=unpool_slot, unpool_mask=unpool_mask, parent=parent,
                 coarse_edges=coarse_edges)


def _greedy_level(A: sp.csr_matrix, stride: int, radius: int) -> Level:
    centres = _greedy_centres(A, stride)
    Dc = _hop_distances(A, radius)[centres].tocoo()
    within = (Dc.row.astype(np.int64), Dc.col.astype(np.int64))
    return _make_level(A, centres, within, (Dc.data - 1).astype(np.int64), f"greedy stride {stride}")


def _fps_level(A: sp.csr_matrix, m: int, radius: int) -> Level:
    """``m`` centres by farthest-point sampling (hops); neighbourhoods cover every vertex."""
    n = A.shape[0]
    if m > n:
        raise SpectralMeshError(f"hierarchy: cannot pick {m} latent vertices from a level of {n}")
    n_comp, _ = connected_components(A, directed=False)
    if n_comp > m:
        raise SpectralMeshError(
            f"hierarchy: the mesh has {n_comp} connected components, more than the {m} latent "
            "vertices; raise the latent vertex count")
    d0 = shortest_path(A, unweighted=True, directed=False, indices=0)
    centres = [int(np.argmax(d0))]
    dists = [shortest_path(A, unweighted=True, directed=False, indices=centres[0])]
    dmin = dists[0].copy()
    while len(centres) < m:
        c = int(np.argmax(dmin))
        centres.append(c)
        dists.append(shortest_path(A, unweighted=True, directed=False, indices=c))
        dmin = np.minimum(dmin, dists[-1])
    order = np.argsort(centres)
    centres_arr = np.asarray(centres, np.int64)[order]
    D = np.stack(dists)[order]  # (m, n)
    reach = D <= np.maximum(radius, dmin)[None]
    crow, vert = np.nonzero(reach)
    dist_of = D[crow, vert].astype(np.int64)
    return _make_level(A, centres_arr, (crow.astype(np.int64), vert.astype(np.int64)), dist_of,
                       "farthest-point")


# ----------------------------------------------------------------------------- build + cache

def build_hierarchy(faces: np.ndarray, n_vertices: int, n_levels: int = 5, n_latent: int = 8,
                    stride: int = 2, radius: int = 2) -> Hierarchy:
    """Levels from the mesh (faces, ``n_vertices``) down to ``n_latent`` vertices (uncached)."""
    if radius < stride - 1:
        raise SpectralMeshError(f"hierarchy: radius {radius} < stride - 1 leaves vertices without parent")
    if n_levels < 1:
        raise SpectralMeshError("hierarchy: need at least one level")
    faces = np.asarray(faces, dtype=np.int64)
    if faces.size and (faces.min() < 0 or faces.max() >= n_vertices):
        raise SpectralMeshError(f"hierarchy: face indices outside 0..{n_vertices - 1}")
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]) if faces.size else np.zeros((0, 2), np.int64)
    A = _graph(e, n_vertices)
    levels = []
    for l in range(n_levels):
        last = l == n_levels - 1
        lv = None if last else _greedy_level(A, stride, radius)
        if lv is None or lv.n_out < n_latent:
            lv = _fps_level(A, n_latent, radius)
        levels.append(lv)
        A = _graph(lv.coarse_edges, lv.n_out)
    params = dict(n_vertices=int(n_vertices), n_levels=n_levels, n_latent=n_latent, stride=stride,
                  radius=radius, version=HIERARCHY_VERSION)
    return Hierarchy(levels=levels, params=params, key=hierarchy_key(faces, **params))


def hierarchy_key(faces: np.ndarray, **params) -> str:
    """sha256 of the faces (int64, C order) and the build parameters."""
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(faces, dtype=np.int64).tobytes())
    h.update(json.dumps(params, sort_keys=True).encode())
    return h.hexdigest()


def default_cache_dir() -> Path:
    """:func:`spectralmesh.cache.cache_root` (hierarchies go to its ``hierarchy`` folder)."""
    from ..cache import cache_root

    return cache_root()


def save_hierarchy(h: Hierarchy, path: str | Path) -> None:
    """Write a hierarchy to one safetensors file (atomically, :func:`io.tensors.save_numpy`)."""
    from ..io.tensors import save_numpy

    tensors = {}
    meta = {"params": h.params, "key": h.key, "levels": []}
    for l, lv in enumerate(h.levels):
        for name in _FIELDS:
            a = getattr(lv, name)
            tensors[f"{l}/{name}"] = np.ascontiguousarray(a.astype(np.uint8) if a.dtype == bool else a)
        meta["levels"].append({"n_in": lv.n_in, "n_out": lv.n_out, "rule": lv.rule})
    save_numpy(path, tensors, metadata={"hierarchy": json.dumps(meta)})


def load_hierarchy(path: str | Path) -> Hierarchy:
    """Read a hierarchy written by :func:`save_hierarchy` (no pickle)."""
    from safetensors import safe_open

    path = Path(path)
    if not path.is_file():
        raise SpectralMeshError(f"{path}: hierarchy file missing")
    with safe_open(str(path), framework="numpy") as f:
        meta = json.loads(f.metadata()["hierarchy"])
        levels = []
        for l, info in enumerate(meta["levels"]):
            arrs = {name: f.get_tensor(f"{l}/{name}") for name in _FIELDS}
            for name in ("pool_mask", "unpool_mask"):
                arrs[name] = arrs[name].astype(bool)
            levels.append(Level(n_in=info["n_in"], n_out=info["n_out"], rule=info["rule"], **arrs))
    return Hierarchy(levels=levels, params=meta["params"], key=meta["key"])


def get_hierarchy(faces: np.ndarray, n_vertices: int, n_levels: int = 5, n_latent: int = 8,
                  stride: int = 2, radius: int = 2, cache_dir: str | Path | None = None,
                  use_cache: bool = True) -> Hierarchy:
    """:func:`build_hierarchy`, cached as ``<cache_dir>/hierarchy/<key>.safetensors``."""
    params = dict(n_vertices=int(n_vertices), n_levels=n_levels, n_latent=n_latent, stride=stride,
                  radius=radius, version=HIERARCHY_VERSION)
    key = hierarchy_key(np.asarray(faces), **params)
    path = Path(cache_dir or default_cache_dir()) / "hierarchy" / f"{key}.safetensors"
    return cached(path, build=lambda: build_hierarchy(faces, n_vertices, n_levels, n_latent, stride, radius),
                  load=load_hierarchy, save=save_hierarchy, valid=lambda h: h.key == key, use_cache=use_cache)
