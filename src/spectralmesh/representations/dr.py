"""Deformation representation (DR) of a mesh relative to a template (paper sec. 4.1.2 and 4.5).

Forward (eq. 6). For every vertex i the deformation gradient T_i from the template (the mean
P-bar) to the deformed mesh P' minimises

    E(T_i) = sum_j w_ij |(p'_i - p'_j) - T_i (p_i - p_j)|^2      over the one-ring j in N_i,

i.e. T_i A_i = B_i with A_i = sum_j w_ij e_ij e_ij^T, B_i = sum_j w_ij e'_ij e_ij^T. T_i = R_i S_i
(polar decomposition, R_i proper) gives 9 features per vertex, in this order (:data:`CHANNELS`):

    [ log R_i (axis * angle, 3) | S_i - I upper triangle: xx, xy, xz, yy, yz, zz (6) ].

Inverse (sec. 4.5, as in Gao et al. [10] / Tan et al. [12]). T_i = exp(log R_i) S_i, then the
positions minimise sum_i sum_j w_ij |(p'_i - p'_j) - (T_i + T_j)/2 (p_i - p_j)|^2, i.e. L p' = b with
L the graph Laplacian of the weights and b_i = sum_j w_ij (T_i + T_j)/2 e_ij. L is factorised once
per template; many meshes are solved as many right-hand sides.

Weights. c_ij are the cotangent weights of the template (eq. 4 via
:func:`spectralmesh.geometry.laplacian.cotangent_weights`). They are negative across edges whose
opposite angles sum to more than pi (about 17 % of the ICT head's edges), which can make both the
per-vertex 3x3 systems and L indefinite. Both systems therefore use w_ij = max(|c_ij|, 1e-6 m)
(``weights="abs"``, default; m = median |c|) or max(c_ij, 1e-3 m) (``"clamp"``): every mesh edge
keeps a positive weight, so L is the Laplacian of a graph with the mesh's connectivity, SPD once
one vertex per component is fixed, and every A_i is positive semi-definite. (On the ICT high band
"abs" and "clamp" give the same round-trip error within 10 %.)

Conditioning guard (three tiers). A one-ring is nearly planar, so A_i has a small third
eigenvalue: with kappa_i = lambda_min(A_i) / tr(A_i) (median 2e-3 on the ICT head), T_i's normal
column rests on the ring's small out-of-plane offsets.
  1. kappa_i >= ``flat_tol`` (default 1e-4, a ring within about 1.4 % of its edge length of a
     plane; 401 of the ICT head's 11,248 vertices are below): plain T_i = B_i A_i^-1.
  2. kappa_i < flat_tol: the fit also takes the two-ring (vertices k at graph distance 2), each
     pair weighted tr(A_i) (1 - kappa_i/flat_tol)^2 / (n2_i |p_i - p_k|^2) (n2_i = two-ring size;
     continuous, zero at flat_tol). It is still a least-squares fit of T_i to undistorted
     difference vectors, so every affine map stays exact, and the wider stencil has ~4x larger
     out-of-plane offsets (ICT head: kappa afterwards >= 2.0e-5, median 9e-5 on those vertices).
  3. If the augmented system is still flatter than ``normal_tol`` (default 1e-6; no ICT vertex,
     every vertex of a planar patch), a "normal edge" (deformation transfer, Sumner & Popovic
     2004) is added with weight nu_i = normal_tol tr (1 - kappa/normal_tol)^2: template edge n_i
     (unit area-weighted normal), deformed edge d'_i = a'_i / sqrt(|a'_i| |a_i|), a and a' the
     area-weighted normal sums of the ring. d'_i = G n_i for every similarity G = s Q, so
     rotations and uniform scalings stay exact there, and a truly planar ring (where G n_i is
     determined by no stencil) gets a defined normal column, which the inverse cannot see
     (e_ij . n_i = 0).
Vertices still singular (no area at all, e.g. unreferenced) use the pseudo-inverse, T = I along
its null space. ``degenerate`` lists tier-3 and singular vertices: everywhere else affine maps are
reproduced exactly (tested on the ICT head: 1e-12).

What the normal column holds. For a non-affine deformation, eq. 6 has no information along the
normal other than the change of the ring's out-of-plane offsets, so n^T T_i n is roughly the ratio
of the deformed to the template curvature of the ring: unbounded, and negative where the
curvature changes sign. On ICT heads (whole, or a high band) det T_i <= 0 at ~5 % of the
vertices, with |S - I| entries up to ~20. That is the paper's representation (and Gao et al.'s);
the normal column does carry information the inverse uses: a stronger normal edge everywhere
(``normal_tol=1e-2``: det <= 0 at 0.8 %, ``1e-1``: 0.03 %) bounds the features but raises the
inverse's round-trip error by 40 % and 70 %. Where det T_i < 0 the polar decomposition flips the
singular direction closest to the template normal (:func:`~.rotations.polar_soa`), so log R_i
stays the ring's in-plane rotation instead of a half-turn.

Translation rule (inverse). Positions are defined up to one translation per connected component;
the output's mass-weighted centroid (Voronoi areas M of the template) equals the template's, or a
given ``centroid``. For a high band P_high = (I - X) P-hat + P-bar (eq. 5), 1^T M (I - X) = 0 when
the constant eigenvector is in the low band, so this rule returns P_high's own translation.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..errors import SpectralMeshError
from ..geometry.laplacian import cotangent_weights, voronoi_areas
from ..geometry.topology import connected_components
from .base import Representation, _batch, register
from .normalize import MinMaxNormalizer
from .rotations import BLOCK, exp_soa, log_soa, polar_rs_soa

__all__ = ["CHANNELS", "DRSolver", "FactorizedSPD", "DRRepresentation", "DRNormRepresentation",
           "features_from_gradients", "gradients_from_features"]

#: the 9 DR channels, in order: log R (axis-angle), then S - I (upper triangle, row-major)
CHANNELS = ("logR_x", "logR_y", "logR_z", "S_xx", "S_xy", "S_xz", "S_yy", "S_yz", "S_zz")
_SYM = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))


# ----------------------------------------------------------------------------- T <-> features

def _features_soa(T: np.ndarray, axis: np.ndarray | None = None) -> np.ndarray:
    """(3, 3, M) gradients -> (9, M) features, blockwise; ``axis`` (3, M) see :func:`polar_soa`."""
    M = T.shape[-1]
    out = np.empty((9, M))
    for a in range(0, M, BLOCK):
        R, S = polar_rs_soa(T[:, :, a:a + BLOCK], None if axis is None else axis[:, a:a + BLOCK])
        log_soa(R, out=out[0:3, a:a + BLOCK])
        for k, (r, c) in enumerate(_SYM):
            out[3 + k, a:a + BLOCK] = S[r, c] - (1.0 if r == c else 0.0)
    return out


def _gradients_block(f: np.ndarray) -> np.ndarray:
    """(9, m) features -> (3, 3, m) gradients T = exp(log R) (I + sym) for one block."""
    R = exp_soa(f[0:3])
    S = np.empty((3, 3, f.shape[1]))
    for k, (r, c) in enumerate(_SYM):
        S[r, c] = f[3 + k]
        if r != c:
            S[c, r] = S[r, c]
        else:
            S[r, r] += 1.0
    T = np.empty_like(S)
    for r in range(3):
        for c in range(3):
            t = T[r, c]
            np.multiply(R[r, 0], S[0, c], out=t)
            t += R[r, 1] * S[1, c]
            t += R[r, 2] * S[2, c]
    return T


def _gradients_soa(Fm: np.ndarray) -> np.ndarray:
    """(9, M) features -> (3, 3, M) gradients, blockwise."""
    M = Fm.shape[-1]
    T = np.empty((3, 3, M))
    for a in range(0, M, BLOCK):
        T[:, :, a:a + BLOCK] = _gradients_block(Fm[:, a:a + BLOCK])
    return T


def features_from_gradients(T: np.ndarray, axis: np.ndarray | None = None) -> np.ndarray:
    """DR features (..., 9) of deformation gradients T (..., 3, 3): [log R | S - I upper] (sec. 4.1.2).

    ``axis`` (..., 3): where det T < 0, the singular direction flipped by the polar decomposition
    is the one closest to ``axis`` (:func:`~.rotations.polar_soa`); default the smallest one.
    """
    T = np.asarray(T, dtype=np.float64)
    lead = T.shape[:-2]
    X = np.ascontiguousarray(np.moveaxis(T.reshape(-1, 3, 3), 0, -1))
    ax = None if axis is None else np.ascontiguousarray(
        np.broadcast_to(np.asarray(axis, dtype=np.float64), lead + (3,)).reshape(-1, 3).T)
    return np.ascontiguousarray(_features_soa(X, ax).T).reshape(lead + (9,))


def gradients_from_features(F: np.ndarray) -> np.ndarray:
    """Deformation gradients T = exp(log R) S (..., 3, 3) of DR features (..., 9); inverse of the above."""
    F = np.asarray(F, dtype=np.float64)
    lead = F.shape[:-1]
    X = np.ascontiguousarray(F.reshape(-1, 9).T)
    return np.ascontiguousarray(np.moveaxis(_gradients_soa(X), -1, 0)).reshape(lead + (3, 3))


# ----------------------------------------------------------------------------- solver

def _as_batch(P: np.ndarray, n: int, c: int, what: str) -> tuple[np.ndarray, bool]:
    P = np.asarray(P, dtype=np.float64)
    single = P.ndim == 2
    if single:
        P = P[None]
    if P.ndim != 3 or P.shape[1:] != (n, c):
        raise SpectralMeshError(f"{what}: expected shape (B, {n}, {c}) or ({n}, {c}), got {P.shape}")
    return P, single


class _LevelTriangular:
    """Triangular solve with many right-hand sides, level-scheduled.

    Rows are grouped into levels (a row depends only on rows of earlier levels, via the strict
    triangle), so each level is one sparse-times-dense product over all right-hand sides. For a
    factor of the ICT head's Laplacian that is ~480 levels, 10-30x faster than SuperLU's own
    column-by-column multi-RHS solve.
    """

    def __init__(self, T: sp.spmatrix, unit_diagonal: bool):
        T = sp.csr_matrix(T)
        d = T.diagonal()
        strict = (T - sp.diags(d)).tocsr()
        strict.eliminate_zeros()
        n = T.shape[0]
        csc = strict.tocsc()
        remaining = np.diff(strict.indptr).astype(np.int64)
        frontier = np.flatnonzero(remaining == 0)
        levels = []
        while frontier.size:
            levels.append(frontier)
            st, ln = csc.indptr[frontier], np.diff(csc.indptr)[frontier]
            tot = int(ln.sum())
            if tot == 0:
                break
            off = np.repeat(st - np.concatenate([[0], np.cumsum(ln)[:-1]]), ln) + np.arange(tot)
            cnt = np.bincount(csc.indices[off], minlength=n)
            remaining -= cnt
            frontier = np.flatnonzero((remaining == 0) & (cnt > 0))
        if sum(len(lv) for lv in levels) != n:
            raise SpectralMeshError("triangular factor has a dependency cycle (not triangular)")
        # rows reordered level by level once; each level is then a contiguous row slice
        order = np.concatenate(levels)
        Sp = strict[order]
        bounds = np.concatenate([[0], np.cumsum([len(lv) for lv in levels])])
        self.levels: list[tuple[np.ndarray, sp.csr_matrix | None, np.ndarray | None]] = []
        for k, rows in enumerate(levels):
            a, b = bounds[k], bounds[k + 1]
            sub = Sp[a:b] if Sp.indptr[b] > Sp.indptr[a] else None
            self.levels.append((rows, sub, None if unit_diagonal else 1.0 / d[rows]))

    def solve_inplace(self, x: np.ndarray) -> np.ndarray:
        for rows, sub, dinv in self.levels:
            if sub is not None:
                x[rows] -= sub @ x
            if dinv is not None:
                x[rows] *= dinv[:, None]
        return x


class FactorizedSPD:
    """A sparse SPD matrix factorised once (SuperLU, symmetric mode, minimum-degree ordering on
    A + A^T, no pivoting: P A P^T = L U), solved for many right-hand sides with level-scheduled
    triangular solves (:class:`_LevelTriangular`). ``solve(b)`` takes b (n,) or (n, k).
    """

    def __init__(self, A: sp.spmatrix):
        lu = spla.splu(sp.csc_matrix(A), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                       options={"SymmetricMode": True})
        self.perm_r, self.perm_c = lu.perm_r, lu.perm_c
        self.n = A.shape[0]
        self.nnz_factor = int(lu.L.nnz + lu.U.nnz)
        self._L = _LevelTriangular(lu.L, unit_diagonal=True)
        self._U = _LevelTriangular(lu.U, unit_diagonal=False)
        self.n_levels = (len(self._L.levels), len(self._U.levels))

    def solve(self, b: np.ndarray) -> np.ndarray:
        b = np.asarray(b, dtype=np.float64)
        vec = b.ndim == 1
        y = np.empty((self.n, 1 if vec else b.shape[1]))
        y[self.perm_r] = b[:, None] if vec else b
        self._L.solve_inplace(y)
        self._U.solve_inplace(y)
        x = y[self.perm_c]
        return x[:, 0] if vec else x


def _flatness(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(kappa = lambda_min / trace, trace) of PSD 3x3 matrices (N, 3, 3); kappa = 0 where trace = 0."""
    tr = np.trace(A, axis1=1, axis2=2)
    lam = np.linalg.eigvalsh(A)[:, 0]
    return np.where(tr > 0, lam / np.where(tr > 0, tr, 1.0), 0.0), tr


def _checked_template(mean: np.ndarray, faces: np.ndarray, weights: str, flat_tol: float, normal_tol: float
                      ) -> tuple[np.ndarray, np.ndarray]:
    """:class:`DRSolver`'s arguments checked: the template (N, 3) as float64 and its faces (F, 3)
    as int64 indices into it; ``weights`` one of ``abs``, ``clamp``, ``signed``; tolerances >= 0."""
    mean = np.asarray(mean, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    if mean.ndim != 2 or mean.shape[1] != 3:
        raise SpectralMeshError(f"mean must be (N, 3), got {mean.shape}")
    if faces.ndim != 2 or faces.shape[1] != 3 or (faces.size and (faces.min() < 0 or faces.max() >= len(mean))):
        raise SpectralMeshError("faces must be (F, 3) indices into the mean's vertices")
    if weights not in ("abs", "clamp", "signed"):
        raise SpectralMeshError(f"weights must be 'abs', 'clamp' or 'signed', got {weights!r}")
    if flat_tol < 0 or normal_tol < 0:
        raise SpectralMeshError("flat_tol and normal_tol must be >= 0")
    return mean, faces


class DRSolver:
    """DR forward (eq. 6) and inverse (sec. 4.5) for one template, with the factorised inverse system.

    ``mean`` (N, 3) is the template P-bar, ``faces`` (F, 3) the shared triangles. ``weights`` is
    ``"abs"`` (|c_ij|) or ``"clamp"``; ``flat_tol`` / ``normal_tol`` set the guard tiers (module
    docstring). ``chunk`` meshes are processed at a time in the forward pass (memory ~ 5 MB per
    mesh of 11k vertices). Building costs ~0.2-0.4 s for 11k vertices (sparse LU + level schedule).

    Attributes: ``W`` (positive weights, sparse), ``kappa`` / ``kappa_aug`` (ring flatness before
    / after tier 2), ``two_ring``, ``normal_edge``, ``singular``, ``degenerate`` (vertex ids of the
    tiers), ``normals`` (unit template normals), ``mass`` (Voronoi areas), ``ncomp``, ``labels``,
    ``centroids`` (template's mass-weighted centroid per component), ``factor`` (:class:`FactorizedSPD`).
    """

    def __init__(self, mean: np.ndarray, faces: np.ndarray, weights: str = "abs", flat_tol: float = 1e-4,
                 normal_tol: float = 1e-6, chunk: int = 16):
        mean, faces = _checked_template(mean, faces, weights, flat_tol, normal_tol)
        self.mean, self.faces, self.weights = mean, faces, weights
        self.flat_tol, self.normal_tol, self.chunk = float(flat_tol), float(normal_tol), max(1, int(chunk))
        self.n = len(mean)
        X = self._translation_rule()
        i, j, w, e, A, tr = self._one_ring(X)
        self._two_ring(X, i, j, w, A, tr)
        nu, anorm = self._normal_edge(A)
        self._ring_inverses(A, nu, anorm)
        self._inverse_system(i, j, w, e)

    def _translation_rule(self) -> np.ndarray:
        """The translation rule's pieces (module docstring): Voronoi areas ``mass``, the connected
        components (``ncomp``, ``labels``), the mass-weighted average per component and the
        template's ``centroids``. Returns the template centred per component (for precision)."""
        mean, n = self.mean, self.n
        self.mass = voronoi_areas(mean, self.faces)
        self.ncomp, self.labels = connected_components(self.faces, n)
        msum = np.bincount(self.labels, weights=self.mass, minlength=self.ncomp)
        cw = np.where(msum[self.labels] > 0, self.mass, 1.0)  # area-less components: plain average
        cw_sum = np.bincount(self.labels, weights=cw, minlength=self.ncomp)
        self._avg = sp.csr_matrix((cw / cw_sum[self.labels], (self.labels, np.arange(n))), shape=(self.ncomp, n))
        self.centroids = self._component_centroids(mean[None])[0]  # (ncomp, 3)
        return mean - self.centroids[self.labels]

    def _one_ring(self, X: np.ndarray):
        """The one-ring weights w_ij > 0 (symmetric, ``W``; from eq. 4's c_ij by ``weights``) and the
        per-vertex systems A_i = sum_j w_ij e_ij e_ij^T of eq. 6 on the centred template ``X``, with
        their flatness ``kappa``. Returns (i, j, w, e, A, trace of A) over the directed edges ij."""
        n = self.n
        C = cotangent_weights(self.mean, self.faces).tocoo()
        pos = np.abs(C.data[C.data != 0])
        med = np.median(pos) if pos.size else 1.0
        # a floor keeps every mesh edge (cot a + cot b = 0 happens, e.g. on right-angled grids)
        if self.weights == "abs":
            w = np.maximum(np.abs(C.data), 1e-6 * med)
        elif self.weights == "clamp":
            w = np.maximum(C.data, 1e-3 * med)
        else:  # "signed": eq. 6's c_ij as they are (measurement only: A_i and L may be indefinite)
            w = C.data.astype(np.float64)
        self.n_negative_weights = int(np.sum(C.data < 0) // 2)
        i, j = C.row.astype(np.int64), C.col.astype(np.int64)
        self.W = sp.csr_matrix((w, (i, j)), shape=(n, n))
        e = X[i] - X[j]
        A = np.zeros((n, 3, 3))
        np.add.at(A, i, w[:, None, None] * e[:, :, None] * e[:, None, :])
        self.kappa, tr = _flatness(A)
        return i, j, w, e, A, tr

    def _two_ring(self, X: np.ndarray, i: np.ndarray, j: np.ndarray, w: np.ndarray, A: np.ndarray,
                  tr: np.ndarray) -> None:
        """Guard tier 2 (module docstring): the two-ring pairs of the one-rings flatter than
        ``flat_tol`` (``two_ring``), added to their A_i in place; then the forward's pair operators
        over every pair (one-ring and two-ring): weighted template pair vectors ``_we``, pair
        differences ``_D`` (p_src - p_dst) and the sum over the pairs at each source ``_S``."""
        n = self.n
        src, dst, om = [i], [j], [w]
        ramp = np.clip(1.0 - self.kappa / self.flat_tol, 0.0, None) ** 2 if self.flat_tol > 0 else np.zeros(n)
        t2 = np.flatnonzero((ramp > 0) & (tr > 0))
        if t2.size:
            adj = sp.csr_matrix((np.ones(len(i)), (i, j)), shape=(n, n))
            sel = sp.csr_matrix((np.ones(t2.size), (t2, t2)), shape=(n, n))
            two = (sel @ adj @ adj).tocsr()
            two = (two - two.multiply(adj)).tocoo()  # drop one-ring
            m = (two.data > 0) & (two.row != two.col)
            ri, rk = two.row[m].astype(np.int64), two.col[m].astype(np.int64)
            e2 = X[ri] - X[rk]
            l2 = np.einsum("ij,ij->i", e2, e2)
            cnt = np.bincount(ri, minlength=n)
            ok = l2 > 0
            ri, rk, e2, l2 = ri[ok], rk[ok], e2[ok], l2[ok]
            o2 = (tr * ramp)[ri] / (np.maximum(cnt[ri], 1) * l2)
            np.add.at(A, ri, o2[:, None, None] * e2[:, :, None] * e2[:, None, :])
            src.append(ri), dst.append(rk), om.append(o2)
        self.two_ring = t2
        src, dst, om = np.concatenate(src), np.concatenate(dst), np.concatenate(om)
        ep = X[src] - X[dst]
        self._we = om[:, None] * ep  # (E, 3) weighted template pair vectors
        E = len(src)
        self._D = sp.csr_matrix((np.r_[np.ones(E), -np.ones(E)], (np.r_[np.arange(E), np.arange(E)], np.r_[src, dst])),
                                shape=(E, n))  # pair differences p_src - p_dst
        self._S = sp.csr_matrix((np.ones(E), (src, np.arange(E))), shape=(n, E))  # sum over pairs at src

    def _normal_edge(self, A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Guard tier 3 (module docstring): the normal edge nu_i n_i n_i^T added in place to the A_i
        still flatter than ``normal_tol`` after tier 2 (``kappa_aug``; vertices ``normal_edge``), with
        the template's unit area-weighted ``normals``. Returns nu (N,) (0 off the normal edge) and the
        length of each template vertex's area vector |a_i|."""
        kappa2, tr2 = _flatness(A)
        self.kappa_aug = kappa2  # flatness after tier 2
        avec = self._area_vectors(self.mean[None])[0]
        anorm = np.linalg.norm(avec, axis=1)
        nrm = avec / np.where(anorm > 0, anorm, 1.0)[:, None]
        self.normals = nrm  # unit area-weighted vertex normals of the template
        ramp3 = np.clip(1.0 - kappa2 / self.normal_tol, 0.0, None) ** 2 if self.normal_tol > 0 else np.zeros(self.n)
        nu = np.where(anorm > 0, self.normal_tol * tr2 * ramp3, 0.0)
        self.normal_edge = np.flatnonzero(nu > 0)
        A += nu[:, None, None] * nrm[:, :, None] * nrm[:, None, :]
        return nu, anorm

    def _ring_inverses(self, A: np.ndarray, nu: np.ndarray, anorm: np.ndarray) -> None:
        """The pseudo-inverses ``Ainv`` of the guarded A_i (T = I along a null space: ``singular``,
        which with the normal edge makes ``degenerate``), and what the forward needs at the
        normal-edge vertices g: T_i += d'_i m_i^T with m_i = nu_i A_i^+ n_i, the template's |a_i|
        (``anorm``) and unit normals there, and the faces around them with their incidence."""
        g, nrm, faces, n = self.normal_edge, self.normals, self.faces, self.n
        lam, U = np.linalg.eigh(A)
        good = (lam > 1e-12 * lam[:, 2:3]) & (lam[:, 2:3] > 0)
        inv_lam = np.where(good, 1.0 / np.where(good, lam, 1.0), 0.0)
        Ainv = np.einsum("nik,nk,njk->nij", U, inv_lam, U)
        self.singular = np.flatnonzero(~good.all(axis=1))
        self.degenerate = np.union1d(g, self.singular)
        self.Ainv = np.ascontiguousarray(Ainv.transpose(1, 2, 0))  # (3, 3, N)
        self._m = np.einsum("nij,nj->ni", Ainv[g], nrm[g]) * nu[g, None]  # T_i += d'_i m_i^T
        self._anorm_g = anorm[g]
        self._nrm_g = nrm[g]
        if g.size:
            fg = np.flatnonzero(np.isin(faces, g).any(axis=1))
            where = np.full(n, -1)
            where[g] = np.arange(g.size)
            r = where[faces[fg]].ravel()
            col = np.repeat(np.arange(fg.size), 3)
            ok = r >= 0
            self._gfaces = faces[fg]
            self._ginc = sp.csr_matrix((np.ones(ok.sum()), (r[ok], col[ok])), shape=(g.size, fg.size))

    def _inverse_system(self, i: np.ndarray, j: np.ndarray, w: np.ndarray, e: np.ndarray) -> None:
        """The inverse's system (sec. 4.5): right-hand side pieces ``delta`` (sum_j w_ij e_ij) and
        ``_Kh`` (sum_j w_ij T_j e_ij = Kh @ T stacked by column), and the graph Laplacian of w with
        one ``pinned`` vertex per component (the smallest index) factorised on the ``free`` ones."""
        n = self.n
        we1 = w[:, None] * e
        self.delta = np.zeros((n, 3))
        np.add.at(self.delta, i, we1)  # sum_j w_ij e_ij
        # Kh[i, c*N + j] = w_ij e_ij[c]:  sum_j w_ij T_j e_ij = Kh @ (T stacked by column c)
        cols = np.concatenate([j + c * n for c in range(3)])
        self._Kh = sp.csr_matrix((we1.T.ravel(), (np.tile(i, 3), cols)), shape=(n, 3 * n))
        deg = np.asarray(self.W.sum(axis=1)).ravel()
        L = (sp.diags(deg) - self.W).tocsc()
        first = np.full(self.ncomp, -1)
        order = np.arange(n)[::-1]
        first[self.labels[order]] = order  # smallest vertex index of each component
        self.pinned = first
        free = np.ones(n, dtype=bool)
        free[first] = False
        self.free = np.flatnonzero(free)
        self.factor = FactorizedSPD(L[self.free][:, self.free])

    # ------------------------------------------------------------------ helpers
    def _area_vectors(self, P: np.ndarray, faces: np.ndarray | None = None,
                      inc: sp.csr_matrix | None = None) -> np.ndarray:
        """Sum of face cross products around each vertex (twice the area-weighted normal), (B, N, 3)."""
        F = self.faces if faces is None else faces
        p0 = P[:, F[:, 0]]
        cr = np.cross(P[:, F[:, 1]] - p0, P[:, F[:, 2]] - p0)  # (B, F, 3)
        B = P.shape[0]
        if inc is None:
            out = np.zeros((B, P.shape[1], 3))
            for k in range(3):
                np.add.at(out, (slice(None), F[:, k]), cr)
            return out
        flat = np.ascontiguousarray(cr.transpose(1, 0, 2)).reshape(len(F), B * 3)
        return (inc @ flat).reshape(-1, B, 3).transpose(1, 0, 2)

    def _component_centroids(self, P: np.ndarray) -> np.ndarray:
        """Mass-weighted centroid of each component, (B, ncomp, 3)."""
        B = P.shape[0]
        flat = np.ascontiguousarray(P.transpose(1, 0, 2)).reshape(self.n, 3 * B)
        return (self._avg @ flat).reshape(self.ncomp, B, 3).transpose(1, 0, 2)

    # ------------------------------------------------------------------ forward
    def _gradients_nb(self, P: np.ndarray) -> np.ndarray:
        """Deformation gradients in layout (3, 3, N, B) for meshes P (B, N, 3) (one chunk).

        Computed as T = I + (B - A) A^+ with B - A = sum w (u_i - u_k) e^T, u = P - P-bar, which is the
        same as B A^+ (+ identity on a null space) but keeps relative precision for small
        deformations: the template maps to exactly T = I.
        """
        B, n = P.shape[0], self.n
        Un = np.ascontiguousarray((P - self.mean).transpose(1, 0, 2)).reshape(n, 3 * B)  # cols b*3 + r
        du = self._D @ Un  # (E, 3B): pair differences of the displacement, no cancellation
        Bm = np.empty((3, 3, n, B))  # Bm[c, r] = (B_i - A_i)[r, c] of mesh b, (N, B)
        for c in range(3):
            Bm[c] = (self._S @ (du * self._we[:, c, None])).reshape(n, B, 3).transpose(2, 0, 1)
        Ai = self.Ainv
        T = np.empty((3, 3, n, B))
        for r in range(3):
            for c in range(3):
                t = T[r, c]
                np.multiply(Bm[0, r], Ai[0, c, :, None], out=t)
                t += Bm[1, r] * Ai[1, c, :, None]
                t += Bm[2, r] * Ai[2, c, :, None]
            T[r, r] += 1.0
        g = self.normal_edge
        if g.size:
            av = self._area_vectors(P - P.mean(axis=1, keepdims=True), self._gfaces, self._ginc)  # (B, G, 3)
            an = np.linalg.norm(av, axis=2)
            d = av / np.sqrt(np.maximum(an * self._anorm_g[None], 1e-300))[:, :, None] - self._nrm_g[None]
            for r in range(3):
                for c in range(3):
                    T[r, c, g] += self._m[:, c, None] * d[:, :, r].T
        return T

    def gradients(self, P: np.ndarray) -> np.ndarray:
        """Deformation gradients T (B, N, 3, 3) (eq. 6 with the guard) of meshes P (B, N, 3) or (N, 3)."""
        P, single = _as_batch(P, self.n, 3, "gradients")
        out = np.empty((P.shape[0], self.n, 3, 3))
        for a in range(0, len(P), self.chunk):
            out[a:a + self.chunk] = self._gradients_nb(P[a:a + self.chunk]).transpose(3, 2, 0, 1)
        return out[0] if single else out

    def features(self, P: np.ndarray) -> np.ndarray:
        """DR features (B, N, 9) (channel order :data:`CHANNELS`) of meshes P (B, N, 3) or (N, 3)."""
        P, single = _as_batch(P, self.n, 3, "features")
        out = np.empty((P.shape[0], self.n, 9))
        for a in range(0, len(P), self.chunk):
            blk = P[a:a + self.chunk]
            Bc = len(blk)
            T = self._gradients_nb(blk).reshape(3, 3, self.n * Bc)  # vertex-major: index i*Bc + b
            step = max(1, BLOCK // Bc)
            for v in range(0, self.n, step):
                m = min(step, self.n - v)
                sl = slice(v * Bc, (v + m) * Bc)
                axis = np.repeat(self.normals[v:v + m].T, Bc, axis=1)
                f = np.empty((9, m * Bc))
                R, S = polar_rs_soa(T[:, :, sl], axis)
                log_soa(R, out=f[0:3])
                for k, (r, c) in enumerate(_SYM):
                    np.subtract(S[r, c], 1.0 if r == c else 0.0, out=f[3 + k])
                out[a:a + Bc, v:v + m] = f.reshape(9, m, Bc).transpose(2, 1, 0)
        return out[0] if single else out

    # ------------------------------------------------------------------ inverse
    def _positions_nb(self, Tc: np.ndarray, centroid: np.ndarray | None) -> np.ndarray:
        """Positions (B, N, 3) from gradients in layout Tc (3c, N, 3r, B) (= T[b, j, r, c])."""
        n, B = self.n, Tc.shape[-1]
        # b_i = 1/2 sum_j w_ij (T_i + T_j) e_ij = 1/2 (T_i delta_i + sum_j w_ij T_j e_ij)   (N, 3r, B)
        rhs = (self._Kh @ Tc.reshape(3 * n, 3 * B)).reshape(n, 3, B)
        for c in range(3):
            rhs += Tc[c] * self.delta[:, c, None, None]
        rhs *= 0.5
        x = np.zeros((n, 3 * B))
        x[self.free] = self.factor.solve(rhs.reshape(n, 3 * B)[self.free])
        P = x.reshape(n, 3, B).transpose(2, 0, 1)  # (B, N, 3)
        target = self.centroids[None] if centroid is None else self._centroid_arg(centroid, B)
        shift = target - self._component_centroids(P)  # (B, ncomp, 3)
        return np.ascontiguousarray(P + shift[:, self.labels])

    def _centroid_arg(self, centroid: np.ndarray, B: int) -> np.ndarray:
        c = np.asarray(centroid, dtype=np.float64)
        if c.shape == (3,):
            c = np.broadcast_to(c, (B, 3))
        if c.shape == (B, 3):
            if self.ncomp != 1:
                raise SpectralMeshError(
                    f"the template has {self.ncomp} components: pass centroid as (B, {self.ncomp}, 3)")
            return c[:, None, :]
        if c.shape == (B, self.ncomp, 3):
            return c
        raise SpectralMeshError(f"centroid must be (3,), (B, 3) or (B, {self.ncomp}, 3), got {c.shape}")

    def positions_from_gradients(self, T: np.ndarray, centroid: np.ndarray | None = None) -> np.ndarray:
        """Positions (B, N, 3) minimising the inverse energy (sec. 4.5) for gradients T (B, N, 3, 3).

        ``centroid``: target mass-weighted centroid, (3,) or (B, 3) (per component (B, ncomp, 3));
        default: the template's.
        """
        T = np.asarray(T, dtype=np.float64)
        single = T.ndim == 3
        if single:
            T = T[None]
        if T.ndim != 4 or T.shape[1:] != (self.n, 3, 3):
            raise SpectralMeshError(f"gradients: expected (B, {self.n}, 3, 3), got {T.shape}")
        P = self._positions_nb(np.ascontiguousarray(T.transpose(3, 1, 2, 0)), centroid)
        return P[0] if single else P

    def positions(self, F: np.ndarray, centroid: np.ndarray | None = None) -> np.ndarray:
        """Positions (B, N, 3) from DR features (B, N, 9) or (N, 9) (sec. 4.5); translation rule above."""
        F, single = _as_batch(F, self.n, 9, "positions")
        B, n = F.shape[0], self.n
        Tc = np.empty((3, n, 3, B))  # Tc[c, j, r, b] = T_j[r, c] of mesh b
        step = max(1, BLOCK // B)
        for a in range(0, n, step):
            f = F[:, a:a + step, :]
            m = f.shape[1]
            T = _gradients_block(np.ascontiguousarray(f.transpose(2, 1, 0)).reshape(9, m * B))
            Tc[:, a:a + m] = T.reshape(3, 3, m, B).transpose(1, 2, 0, 3)
        P = self._positions_nb(Tc, centroid)
        return P[0] if single else P

    def centroid_of(self, P: np.ndarray) -> np.ndarray:
        """Mass-weighted centroid(s) of meshes P (B, N, 3): (B, 3), or (B, ncomp, 3) for several components."""
        P, single = _as_batch(P, self.n, 3, "centroid_of")
        c = self._component_centroids(P)
        c = c[:, 0] if self.ncomp == 1 else c
        return c[0] if single else c


# ----------------------------------------------------------------------------- representations

@register("dr")
class DRRepresentation(Representation):
    """Raw DR features (sec. 4.1.2, "DR without normalisation" of Table 4); physical = network space.

    Config: ``weights``, ``flat_tol``, ``normal_tol`` of :class:`DRSolver`; ``refine`` Richardson steps of the
    inverse (default 1, 0 = the plain paper inverse). ``decode`` returns
    meshes whose mass-weighted centroid is the mean's (or ``centroid``).
    """

    channels = 9

    def __init__(self, weights: str = "abs", flat_tol: float = 1e-4, normal_tol: float = 1e-6, refine: int = 1):
        super().__init__(weights=weights, flat_tol=float(flat_tol), normal_tol=float(normal_tol), refine=int(refine))
        self.solver: DRSolver | None = None

    def _setup(self) -> None:
        c = self.config
        self.solver = DRSolver(self.mean, self.faces, weights=c["weights"], flat_tol=c["flat_tol"],
                               normal_tol=c["normal_tol"])

    def _stats_begin(self) -> None:  # raw DR: no statistics
        self._fitting = True

    def _stats_update(self, P: np.ndarray) -> None:
        pass

    def _stats_end(self) -> None:
        pass

    def _encode(self, P: np.ndarray) -> np.ndarray:
        return self.solver.features(P)

    def _decode(self, F: np.ndarray, centroid: np.ndarray | None = None) -> np.ndarray:
        return self._refined(F, centroid)

    def _refined(self, F_raw: np.ndarray, centroid: np.ndarray | None) -> np.ndarray:
        """Inverse of sec. 4.5, then ``refine`` steps of P <- P + G(T - D(P)).

        G (gradients -> positions, the sparse least squares) and D (positions -> gradients, eq. 6)
        are both linear, and G∘D reproduces ~94 % of a high-band field; the Richardson steps solve
        D(P) ≈ T instead of stopping at G(T), which cuts the round-trip error ~2.5x per step
        (tests/representations, docs/bench_dr.md). ``refine=0`` is the plain paper inverse.
        """
        P = self.solver.positions(F_raw, centroid=centroid)
        n_ref = int(self.config.get("refine", 0))
        if n_ref:
            T = gradients_from_features(F_raw)
            for _ in range(n_ref):
                P = P + self.solver.positions_from_gradients(T - self.solver.gradients(P), centroid=np.zeros(3)
                                                             if self.solver.ncomp == 1 else
                                                             np.zeros((len(P), self.solver.ncomp, 3)))
        return P

    def decode(self, F: np.ndarray, centroid: np.ndarray | None = None) -> np.ndarray:
        """Band meshes (B, N, 3) from features (B, N, 9); ``centroid`` as in :meth:`DRSolver.positions`."""
        self._check()
        F, single = _batch(F, self.n_vertices, self.channels, f"{self.name}.decode")
        P = self._decode(F, centroid)
        return P[0] if single else P

    def physical_affine(self) -> tuple[np.ndarray, np.ndarray]:
        self._check()
        return np.ones((1, 9)), np.zeros((1, 9))


@register("dr_norm")
class DRNormRepresentation(DRRepresentation):
    """Normalised DR (sec. 4.1.2, the paper's high band F_high): DR features min-max scaled to [-1, 1].

    As the paper writes it, "each channel is normalised to range [-1, 1]": one min/max per channel
    over all training meshes and vertices (``per_vertex=False``, the default). ``dr_norm_vertex``
    (:class:`DRNormVertexRepresentation`) keeps one min/max per vertex and channel instead.
    Config: :class:`DRRepresentation`'s plus ``per_vertex`` and ``floor`` of
    :class:`~spectralmesh.representations.normalize.MinMaxNormalizer`.
    """

    def __init__(self, weights: str = "abs", flat_tol: float = 1e-4, normal_tol: float = 1e-6,
                 per_vertex: bool = False, floor: float = 1e-3, refine: int = 1):
        super().__init__(weights=weights, flat_tol=flat_tol, normal_tol=normal_tol, refine=refine)
        self.config.update(per_vertex=bool(per_vertex), floor=float(floor))
        self.normalizer: MinMaxNormalizer | None = None
        self._keep_raw, self._raw = False, None

    def _fit_stats(self, P_train: np.ndarray) -> None:
        raw = self.solver.features(P_train)
        self.normalizer = MinMaxNormalizer(per_vertex=self.config["per_vertex"], floor=self.config["floor"])
        self.normalizer.fit(raw)
        self._raw = raw if self._keep_raw else None

    def _stats_begin(self) -> None:  # streaming: DR forward per chunk, min / max accumulated
        self._fitting = MinMaxNormalizer(per_vertex=self.config["per_vertex"], floor=self.config["floor"]).begin()
        self._raw_parts = [] if self._keep_raw else None

    def _stats_prepare(self, P: np.ndarray) -> np.ndarray:
        return self.solver.features(P)

    def _stats_update(self, raw: np.ndarray) -> None:
        self._fitting.partial_fit(raw)
        if self._raw_parts is not None:
            self._raw_parts.append(raw)

    def _stats_end(self) -> None:
        self.normalizer = self._fitting.finish()
        parts, self._raw_parts = self._raw_parts, None
        self._raw = (parts[0] if len(parts) == 1 else np.concatenate(parts)) if parts else None

    def fit_encode(self, P_train: np.ndarray, mean: np.ndarray, faces: np.ndarray) -> np.ndarray:
        """Fit and return the normalised training features (the DR forward runs once)."""
        self._keep_raw = True
        try:
            self.fit(P_train, mean, faces)
        finally:
            self._keep_raw = False
        raw, self._raw = self._raw, None
        return self.normalizer.norm(raw)

    def _encode(self, P: np.ndarray) -> np.ndarray:
        return self.normalizer.norm(self.solver.features(P))

    def _decode(self, F: np.ndarray, centroid: np.ndarray | None = None) -> np.ndarray:
        return self._refined(self.normalizer.denorm(F), centroid)

    def physical_affine(self) -> tuple[np.ndarray, np.ndarray]:
        self._check()
        return self.normalizer.physical_affine()

    def _extra_arrays(self) -> dict[str, np.ndarray]:
        a, _ = self.normalizer.state_dict()
        return {f"norm.{k}": v for k, v in a.items()}

    def _load_extra(self, arrays: dict[str, np.ndarray]) -> None:
        self.normalizer = MinMaxNormalizer.from_state(
            {"scale": arrays["norm.scale"], "offset": arrays["norm.offset"]},
            {"per_vertex": self.config["per_vertex"], "floor": self.config["floor"]})


@register("dr_norm_vertex")
class DRNormVertexRepresentation(DRNormRepresentation):
    """Normalised DR with statistics per vertex and channel (this package's former ``dr_norm``
    default; every vertex then uses the full [-1, 1] range whatever its amount of deformation)."""

    def __init__(self, weights: str = "abs", flat_tol: float = 1e-4, normal_tol: float = 1e-6,
                 per_vertex: bool = True, floor: float = 1e-3, refine: int = 1):
        super().__init__(weights=weights, flat_tol=flat_tol, normal_tol=normal_tol, per_vertex=per_vertex,
                         floor=floor, refine=refine)
