r"""Spiral sequences on a mesh hierarchy and the spiral convolution (SpiralNet++, Neural 3DMM).

**Spiral convolution.** A spiral ``S(v) = (s_0 = v, s_1, ..., s_{L-1})`` lists a vertex and its
neighbours ring by ring in a fixed rotational order. The layer is one linear map of the
concatenated features along the spiral (Gong et al. 2019, SpiralNet++, eq. 2; Bouritsas et al.
2019, Neural 3DMM, eq. 3):

.. math::  y_v = W \,[\,x_{s_0} \,\|\, x_{s_1} \,\|\, \cdots \,\|\, x_{s_{L-1}}\,] + b,
           \qquad W \in \mathbb{R}^{C_{out} \times L C_{in}}

Spirals shorter than ``L`` are padded with a *dummy vertex* whose features are zero (Neural
3DMM's padding), so a padded slot contributes nothing. Shapes: ``x`` (V, B, Cin) vertex-major
(as :mod:`spectralmesh.nn.vcconv`) -> ``y`` (V, B, Cout); gathers of ``V L`` rows and matmuls,
no loop over vertices (either one matmul over the concatenation, or, when ``Cout <= Cin``, the
sum over the ``L`` slots of ``x_{s_l} W_l^T``, which skips a transposed copy of the spirals).

**Spirals on the template mesh (level 0).** Ring 1 of ``v`` is its one-ring *in the order the
faces' orientation gives* (in a face ``(v, a, b)`` the neighbour ``b`` follows ``a``: counter-
clockwise about the normal of the right-hand rule). An interior vertex's ring is a cycle and
starts at a chosen *start neighbour* (the architectures' rule: lowest index for SpiralNet++, the
first step towards a reference vertex for Neural 3DMM); a boundary vertex's ring is an open fan
and runs from one boundary neighbour to the other (its start is fixed by the boundary). Ring
``k + 1`` walks ring ``k`` in order and, for every ``w`` of ring ``k``, takes ``w``'s own
rotational order starting right after its last neighbour in ring ``k - 1`` (the end of the first
run of such neighbours, cyclically) and appends the vertices not seen yet. On a regular
triangulation this is the outward spiral of Lim et al. (2018) that both papers use.

**Spirals on the coarse levels (deviation).** The hierarchy's coarse levels are graphs without
faces (:mod:`spectralmesh.nn.hierarchy`), so the orientation cannot come from faces there. Each
coarse vertex is a template vertex (compose the centre indices of the levels), so it has the
template's position ``p`` and area-weighted vertex normal ``n``. The rings are the hop-distance
rings of the coarse graph and every ring is ordered by the angle

.. math::  \theta(u) = \operatorname{atan2}\big(n \cdot (t_0 \times d_u),\; t_0 \cdot d_u\big) \bmod 2\pi,
           \qquad d_u = (I - n n^\top)(p_u - p_v)

counter-clockwise about ``n`` (the same sense as the faces' order at level 0) from the direction
``t_0 = d_{start}`` of the start neighbour, which is therefore first; ties by index. On a mesh
level this gives the face order back wherever the tangent projection is faithful.

**Dilation and length.** A dilated spiral keeps the centre and every ``d``-th vertex after it,
``(s_0, s_1, s_{1+d}, s_{1+2d}, ...)`` (Neural 3DMM's dilated spiral convolution; ``d = 1``: the
plain spiral), then is cut or padded to ``L``. Both are per-level options of the architectures.
"""
from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp
import torch
from scipy.sparse.csgraph import connected_components, dijkstra
from torch import nn

from ..geometry.normals import vertex_normals
from .vcconv import gather_rows

__all__ = ["SpiralConv", "vertex_fans", "mesh_spirals", "graph_spirals", "spiral_starts", "pad_spirals",
           "dilate", "mesh_edges", "level_vertex_ids", "hierarchy_spirals"]


# ----------------------------------------------------------------------------- mesh helpers

def mesh_edges(faces: np.ndarray) -> np.ndarray:
    """Unique undirected edges (E, 2) of a triangle list, ``i < j``, sorted."""
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    e = np.sort(e, axis=1)
    e = e[e[:, 0] != e[:, 1]]
    return np.unique(e, axis=0).reshape(-1, 2)


def _csr(edges: np.ndarray, n: int, weights: np.ndarray | None = None) -> sp.csr_matrix:
    e = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    w = np.ones(len(e)) if weights is None else np.asarray(weights, np.float64)
    A = sp.coo_matrix((np.r_[w, w], (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])), shape=(n, n)).tocsr()
    A.sum_duplicates()
    A.sort_indices()
    return A


def vertex_fans(faces: np.ndarray, n_vertices: int) -> tuple[list[np.ndarray], np.ndarray]:
    """Every vertex's neighbours in the rotational order of the faces' orientation.

    In a face ``(v, a, b)`` (any rotation of it), ``b`` follows ``a`` about ``v``. Returns
    ``fans`` (list of int64 arrays) and ``closed`` (N,) bool: the fan is one cycle through all
    neighbours (an interior manifold vertex). An open fan starts at a neighbour that follows no
    other (a boundary edge); non-manifold leftovers are appended fan by fan from their lowest
    index, so every neighbour appears exactly once.
    """
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    c = np.concatenate([f[:, 0], f[:, 1], f[:, 2]])
    a = np.concatenate([f[:, 1], f[:, 2], f[:, 0]])
    b = np.concatenate([f[:, 2], f[:, 0], f[:, 1]])
    order = np.lexsort((b, a, c))
    c, a, b = c[order], a[order], b[order]
    bounds = np.searchsorted(c, np.arange(n_vertices + 1))
    fans: list[np.ndarray] = []
    closed = np.zeros(n_vertices, bool)
    for v in range(n_vertices):  # one-off construction (cached with the artefacts)
        lo, hi = bounds[v], bounds[v + 1]
        succ: dict[int, int] = {}
        has_pred: set[int] = set()
        for x, y in zip(a[lo:hi].tolist(), b[lo:hi].tolist()):
            if x not in succ:
                succ[x] = y
                has_pred.add(y)
        nbrs = sorted(set(a[lo:hi].tolist()) | set(b[lo:hi].tolist()))
        starts = [u for u in nbrs if u not in has_pred] + nbrs
        seen: set[int] = set()
        fan: list[int] = []
        n_chains = 0
        for s in starts:
            if s in seen:
                continue
            n_chains += 1
            u = s
            while u is not None and u not in seen:
                fan.append(u)
                seen.add(u)
                u = succ.get(u)
        fans.append(np.asarray(fan, dtype=np.int64))
        closed[v] = bool(nbrs) and n_chains == 1 and len(has_pred) == len(nbrs) and all(u in succ for u in nbrs)
    return fans, closed


# ----------------------------------------------------------------------------- spiral orders

def _mesh_spiral(v: int, fans, closed, start: int, max_len: int, max_hops: int) -> list[int]:
    fan = fans[v]
    spiral = [v]
    if len(fan) == 0:
        return spiral
    fan = fan.tolist()
    if closed[v] and start >= 0 and start in fan:
        i = fan.index(start)
        fan = fan[i:] + fan[:i]
    ring_of = {v: 0}
    for u in fan:
        ring_of[u] = 1
    spiral += fan
    ring, k = fan, 1
    while ring and len(spiral) < max_len and k < max_hops:
        nxt = []
        for w in ring:
            fw = fans[w].tolist()
            m = len(fw)
            inner = [ring_of.get(u, k + 1) < k for u in fw]
            p = next((j for j in range(m) if inner[j] and not inner[(j + 1) % m]), -1)
            for t in range(m):
                u = fw[(p + 1 + t) % m]
                if u not in ring_of:
                    ring_of[u] = k + 1
                    nxt.append(u)
        spiral += nxt
        ring, k = nxt, k + 1
    return spiral


def mesh_spirals(faces: np.ndarray, n_vertices: int, starts: np.ndarray, max_len: int | list[int],
                 max_hops: int | None = None) -> list[list[int]]:
    """Level-0 spirals (face orientation, see the module docstring), one per vertex.

    Rings are added until the spiral holds ``max_len`` vertices (per vertex or for all) or
    ``max_hops`` rings (``None``: no limit); the last ring is kept whole (cut by
    :func:`pad_spirals`). ``starts`` (N,): start neighbour of each interior vertex (-1: the fan's
    own first neighbour).
    """
    fans, closed = vertex_fans(faces, n_vertices)
    hops = math.inf if max_hops is None else int(max_hops)
    lens = np.broadcast_to(np.asarray(max_len), (n_vertices,))
    return [_mesh_spiral(v, fans, closed, int(starts[v]), int(lens[v]), hops) for v in range(n_vertices)]


def graph_spirals(edges: np.ndarray, positions: np.ndarray, normals: np.ndarray, starts: np.ndarray,
                  max_len: int, max_hops: int | None = None) -> list[list[int]]:
    """Coarse-level spirals: hop rings ordered by tangent-plane angle from the start neighbour."""
    n = len(positions)
    A = _csr(edges, n)
    indptr, indices = A.indptr, A.indices
    P = np.asarray(positions, np.float64)
    N = np.asarray(normals, np.float64)
    hops = math.inf if max_hops is None else int(max_hops)
    out = []
    for v in range(n):  # one-off construction (cached with the artefacts)
        nrm = N[v]
        if not np.linalg.norm(nrm) > 0:  # no normal: best-fit plane of the neighbours
            nb = indices[indptr[v]:indptr[v + 1]]
            nrm = np.linalg.svd(P[nb] - P[v], full_matrices=True)[2][-1] if len(nb) >= 2 else np.array([0.0, 0.0, 1.0])
        nrm = nrm / np.linalg.norm(nrm)
        s = int(starts[v])
        t0 = (P[s] - P[v]) if s >= 0 else np.zeros(3)
        t0 = t0 - (t0 @ nrm) * nrm
        if not np.linalg.norm(t0) > 1e-12:  # degenerate start direction: any tangent
            t0 = np.cross(nrm, [1.0, 0.0, 0.0] if abs(nrm[0]) < 0.9 else [0.0, 1.0, 0.0])
        t0 = t0 / np.linalg.norm(t0)
        t1 = np.cross(nrm, t0)
        spiral = [v]
        seen = {v}
        ring, k = [v], 0
        while ring and len(spiral) < max_len and k < hops:
            cand = np.unique(np.concatenate([indices[indptr[w]:indptr[w + 1]] for w in ring]))
            cand = np.asarray([u for u in cand.tolist() if u not in seen], dtype=np.int64)
            if len(cand) == 0:
                break
            d = P[cand] - P[v]
            ang = np.mod(np.arctan2(d @ t1, d @ t0), 2 * np.pi)
            ang[cand == s] = 0.0  # the start neighbour is exactly at angle 0
            order = np.lexsort((cand, ang))
            ring = cand[order].tolist()
            seen.update(ring)
            spiral += ring
            k += 1
        out.append(spiral)
    return out


def spiral_starts(edges: np.ndarray, n: int, rule: str, positions: np.ndarray | None = None,
                  references: list[int] | None = None) -> np.ndarray:
    """Start neighbour of every vertex (-1 where it has none).

    ``"index"``: the lowest-index neighbour (SpiralNet++: a fixed, arbitrary first neighbour).
    ``"reference"`` (Neural 3DMM): the next vertex on the shortest path (Euclidean edge lengths)
    towards the nearest reference vertex; a reference vertex itself starts at its nearest
    neighbour. A connected component without a reference gets its lowest-index vertex as one.
    """
    edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    A = _csr(edges, n)
    first = np.full(n, -1, np.int64)
    deg = np.diff(A.indptr)
    first[deg > 0] = A.indices[A.indptr[:-1][deg > 0]]  # indices are sorted: lowest neighbour
    if rule == "index":
        return first
    if rule != "reference":
        raise ValueError(f"spiral start rule {rule!r} (index, reference)")
    if positions is None:
        raise ValueError("the 'reference' start rule needs vertex positions")
    P = np.asarray(positions, np.float64)
    length = np.linalg.norm(P[edges[:, 0]] - P[edges[:, 1]], axis=1)
    W = _csr(edges, n, np.maximum(length, 1e-12))
    refs = sorted({int(r) for r in (references or [])})
    _, labels = connected_components(A, directed=False)
    have = set(labels[refs].tolist()) if refs else set()
    for comp in range(labels.max() + 1):
        if comp not in have:
            refs.append(int(np.flatnonzero(labels == comp)[0]))
    refs = sorted(set(refs))
    _, pred, _ = dijkstra(W, directed=False, indices=refs, return_predecessors=True, min_only=True)
    out = np.where(pred >= 0, pred, first).astype(np.int64)
    for r in refs:  # a reference: its nearest neighbour (ties: lowest index)
        nb = A.indices[A.indptr[r]:A.indptr[r + 1]]
        if len(nb):
            d = np.linalg.norm(P[nb] - P[r], axis=1)
            out[r] = nb[np.lexsort((nb, d))[0]]
    return out


def dilate(spiral: list[int], dilation: int) -> list[int]:
    """``(s_0, s_1, s_{1+d}, s_{1+2d}, ...)``: the centre and every ``d``-th vertex after it."""
    return spiral[:1] + spiral[1::dilation] if dilation > 1 else list(spiral)


def pad_spirals(spirals: list[list[int]], length: int, pad: int) -> np.ndarray:
    """(N, length) int64 table: each spiral cut to ``length`` or padded with ``pad`` (the dummy vertex)."""
    table = np.full((len(spirals), length), pad, dtype=np.int64)
    for v, s in enumerate(spirals):
        s = s[:length]
        table[v, :len(s)] = s
    return table


# ----------------------------------------------------------------------------- layer

class SpiralConv(nn.Module):
    r"""``y_v = W [x_{s_0} | ... | x_{s_{L-1}}] + b`` over the fixed spirals (see the module docstring).

    ``spirals`` (V, L) int: vertex indices in ``[0, V]``, ``V`` = the dummy (zero) vertex.
    Shapes: ``x`` (V, B, Cin) -> (V, B, Cout). Parameters: ``weight`` (Cout, L Cin) laid out
    like ``nn.Linear`` over the concatenation (slot-major: column ``l Cin + c`` is channel ``c``
    of slot ``l``), ``bias`` (Cout,). Init: Xavier-uniform weight and zero bias (SpiralNet++'s
    ``reset_parameters``); ``zero_init`` starts the weight at zero (the decoder's last layer with
    a per-vertex output bias: the output is then the bias).
    """

    def __init__(self, spirals, c_in: int, c_out: int, zero_init: bool = False):
        super().__init__()
        spirals = np.asarray(spirals, dtype=np.int64)
        if spirals.ndim != 2 or spirals.shape[1] < 1:
            raise ValueError(f"spirals must be (V, L), got {spirals.shape}")
        self.n_vertices, self.length = spirals.shape
        if spirals.min() < 0 or spirals.max() > self.n_vertices:
            raise ValueError(f"spiral indices must lie in 0..{self.n_vertices} (the last one is the padding)")
        self.c_in, self.c_out, self.zero_init = int(c_in), int(c_out), bool(zero_init)
        self.n_padded = int((spirals == self.n_vertices).sum())
        #: contraction order: ``Cout <= Cin`` sums per-slot products (saves the transposed copy of
        #: the gathered spirals, costs L accumulations of the narrower output), else one matmul
        #: over the concatenation
        self.per_slot = self.c_out <= self.c_in
        self.register_buffer("index", torch.as_tensor(spirals.reshape(-1)), persistent=False)
        self.weight = nn.Parameter(torch.empty(self.c_out, self.length * self.c_in))
        self.bias = nn.Parameter(torch.empty(self.c_out))
        self.reset_parameters()

    @torch.no_grad()
    def reset_parameters(self, zero: bool | None = None) -> None:
        """Xavier-uniform weight, zero bias; ``zero`` (default: the ``zero_init`` option) zeroes the weight.

        The random draw happens either way, so the random stream does not depend on ``zero``.
        """
        zero = self.zero_init if zero is None else bool(zero)
        nn.init.xavier_uniform_(self.weight)
        if zero:
            self.weight.zero_()
        self.bias.zero_()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        V, L = self.n_vertices, self.length
        if x.dim() != 3 or x.shape[0] != V or x.shape[2] != self.c_in:
            raise ValueError(f"SpiralConv: expected ({V}, B, {self.c_in}), got {tuple(x.shape)}")
        B, Ci, Co = x.shape[1], self.c_in, self.c_out
        flat = x.reshape(V, B * Ci)
        if self.n_padded:
            flat = torch.cat([flat, flat.new_zeros(1, flat.shape[1])])  # the dummy vertex
        if self.per_slot:
            # sum over the slots of x_{s_l} W_l^T: no transposed copy of the gathered spirals
            index = self.index.view(V, L)
            y = None
            for l in range(L):  # loop over the L spiral slots, not over vertices
                t = gather_rows(flat, index[:, l]).view(V * B, Ci) @ self.weight[:, l * Ci:(l + 1) * Ci].t()
                y = t if y is None else y + t
        else:
            g = gather_rows(flat, self.index).view(V, L, B, Ci)
            g = g.transpose(1, 2).reshape(V * B, L * Ci)
            y = g @ self.weight.t()
        y = y.view(V, B, Co)
        return y + self.bias.to(y.dtype)

    def flops(self) -> int:
        """2 x multiply-adds per mesh (padded slots included)."""
        return 2 * self.n_vertices * self.length * self.c_in * self.c_out

    def extra_repr(self) -> str:
        return (f"{self.c_in}, {self.c_out}, vertices={self.n_vertices}, length={self.length}, "
                f"padded_slots={self.n_padded}, zero_init={self.zero_init}")


# ----------------------------------------------------------------------------- whole hierarchy

def level_vertex_ids(hierarchy) -> list[np.ndarray]:
    """Template index of every vertex of every level: ``ids[l+1] = ids[l][centres_l]``."""
    ids = [np.arange(hierarchy.sizes[0], dtype=np.int64)]
    for lv in hierarchy.levels[:-1]:
        ids.append(ids[-1][lv.centres])
    return ids


def hierarchy_spirals(hierarchy, faces: np.ndarray, edges: list[np.ndarray], vertices: np.ndarray, start: str,
                      lengths: list[int | None], hops: list[int | None], dilations: list[int],
                      n_std: float = 2.0, references: list[int] | None = None) -> list[np.ndarray]:
    """Spiral tables (sizes[l], L_l) of the graphs ``G_0 .. G_{n-1}`` a five-level network convolves on.

    Level 0 walks the template's faces, the coarse levels order hop rings by tangent-plane angle
    (module docstring). Per level: ``lengths[l]`` = ``L`` (``None``: ``int(mean + n_std std)`` of
    the dilated spiral lengths, Neural 3DMM's rule), ``hops[l]`` rings at most (``None``: as
    many as ``L`` needs), ``dilations[l]``. ``start``: :func:`spiral_starts` rule; ``references``
    (template vertex ids) for the ``"reference"`` rule, moved to each coarse level as the
    nearest coarse vertex (Euclidean, as Neural 3DMM does for its down-sampled meshes).
    """
    P0 = np.asarray(vertices, np.float64)
    N0 = vertex_normals(P0, faces)
    ids = level_vertex_ids(hierarchy)
    refs0 = None
    if start == "reference":
        if references:
            refs0 = sorted({int(r) for r in references})
        else:  # the lowest index of every connected component of the template
            _, labels = connected_components(_csr(edges[0], len(P0)), directed=False)
            refs0 = sorted(int(np.flatnonzero(labels == c)[0]) for c in range(labels.max() + 1))
        if min(refs0) < 0 or max(refs0) >= len(P0):
            raise ValueError(f"spiral reference vertices must lie in 0..{len(P0) - 1}")
    tables = []
    for l, idl in enumerate(ids):
        n = len(idl)
        P = P0[idl]
        refs = None
        if refs0 is not None:
            refs = sorted({int(np.argmin(np.linalg.norm(P - P0[r], axis=1))) for r in refs0})
        starts = spiral_starts(edges[l], n, start, P, refs)
        L, d = lengths[l], int(dilations[l])
        if L is not None and (int(L) < 1):
            raise ValueError("spiral length must be at least 1")
        need = n + 1 if L is None else 1 + (int(L) - 1) * d  # vertices before dilation
        if l == 0:
            raw = mesh_spirals(faces, n, starts, need, hops[l])
        else:
            raw = graph_spirals(edges[l], P, N0[idl], starts, need, hops[l])
        sp_ = [dilate(s, d) for s in raw]
        if L is None:
            lens = np.asarray([len(s) for s in sp_], np.float64)
            L = max(1, int(lens.mean() + n_std * lens.std()))
        tables.append(pad_spirals(sp_, int(L), pad=n))
    return tables
