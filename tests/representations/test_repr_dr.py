"""DR forward (eq. 6) and inverse (sec. 4.5): analytic cases, lstsq cross-checks, ICT round trips."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.spatial.transform import Rotation

from spectralmesh.errors import SpectralMeshError
from spectralmesh.geometry.laplacian import cotangent_laplacian, cotangent_weights, mass_matrix
from spectralmesh.representations.dr import (CHANNELS, DRSolver, FactorizedSPD, features_from_gradients,
                                             gradients_from_features)


def centred(s, P):
    return P - s.centroid_of(P)[..., None, :]


@pytest.fixture(scope="module")
def head_solver(ict_head):
    V, F = ict_head
    return DRSolver(V, F)


# ----------------------------------------------------------------------------- features <-> T

def test_channel_order_and_feature_roundtrip():
    assert CHANNELS[:3] == ("logR_x", "logR_y", "logR_z") and len(CHANNELS) == 9
    rng = np.random.default_rng(0)
    T = np.eye(3) + 0.3 * rng.standard_normal((200, 3, 3))
    T = T[np.linalg.det(T) > 0]
    f = features_from_gradients(T)
    np.testing.assert_allclose(gradients_from_features(f), T, atol=1e-13)
    # S - I upper triangle: xx, xy, xz, yy, yz, zz
    s = 1.3
    f = features_from_gradients(np.diag([s, 1.0, 1.0]))
    np.testing.assert_allclose(f, [0, 0, 0, s - 1, 0, 0, 0, 0, 0], atol=1e-15)
    S = np.array([[1.0, 0.1, 0.2], [0.1, 1.0, 0.3], [0.2, 0.3, 1.0]])
    np.testing.assert_allclose(features_from_gradients(S)[3:], [0, 0.1, 0.2, 0, 0.3, 0], atol=1e-14)


def test_gradients_match_lstsq_per_vertex(icosphere):
    """eq. 6 solved independently per vertex with numpy lstsq on the weighted one-ring."""
    V, F = icosphere(2)
    s = DRSolver(V, F)
    rng = np.random.default_rng(1)
    P = V + 0.05 * np.sin(3 * V[:, [1, 2, 0]]) + 0.01 * rng.standard_normal(V.shape)
    T = s.gradients(P)
    W = cotangent_weights(V, F).tocsr()
    plain = np.setdiff1d(np.arange(len(V)), s.two_ring)
    assert plain.size > 100
    for i in plain[::7]:
        js, w = W[i].indices, np.abs(W[i].data)
        sw = np.sqrt(w)[:, None]
        Tt, *_ = np.linalg.lstsq(sw * (V[i] - V[js]), sw * (P[i] - P[js]), rcond=None)
        np.testing.assert_allclose(T[i], Tt.T, atol=1e-10)


def test_template_maps_to_zero(head_solver):
    s = head_solver
    np.testing.assert_array_equal(s.features(s.mean), 0.0)
    np.testing.assert_allclose(s.positions(np.zeros((s.n, 9))), s.mean, atol=1e-12 * np.ptp(s.mean))


# ----------------------------------------------------------------------------- affine maps on the ICT head

def test_affine_exact_on_ict_head(head_solver, random_affine):
    s = head_solver
    V = s.mean
    ok = np.setdiff1d(np.arange(s.n), s.degenerate)
    assert ok.size == s.n  # the ICT head has no tier-3 or singular vertex
    assert 0 < s.two_ring.size < 0.1 * s.n
    Ps, Gs = [], []
    for seed in range(3):
        G, t = random_affine(seed)
        Ps.append(V @ G.T + 10 * t)
        Gs.append(G)
    P = np.stack(Ps)
    T = s.gradients(P)
    for b, G in enumerate(Gs):
        np.testing.assert_allclose(T[b, ok], np.broadcast_to(G, (ok.size, 3, 3)), atol=1e-9)
    # inverse reproduces the mesh; the translation rule puts the centroid at the template's
    Pr = s.positions(s.features(P))
    np.testing.assert_allclose(s.centroid_of(Pr), np.broadcast_to(s.centroid_of(V), (3, 3)), atol=1e-12)
    rel = np.abs(centred(s, Pr) - centred(s, P)).max() / np.abs(centred(s, P)).max()
    assert rel < 1e-8
    # with the centroid given, no translation is left
    Pr2 = s.positions(s.features(P), centroid=s.centroid_of(P))
    assert np.abs(Pr2 - P).max() / np.abs(P).max() < 1e-8


def test_rotation_and_uniform_scale_on_ict_head(head_solver):
    s = head_solver
    V = s.mean
    w = np.array([0.3, -1.1, 0.7])
    Q = Rotation.from_rotvec(w).as_matrix()
    f = s.features(V @ Q.T + 3.0)
    np.testing.assert_allclose(f[:, :3], np.broadcast_to(w, (s.n, 3)), atol=1e-9)
    np.testing.assert_allclose(f[:, 3:], 0.0, atol=1e-9)  # S = I
    sc = 1.7
    f = s.features(sc * V)
    np.testing.assert_allclose(f[:, :3], 0.0, atol=1e-9)
    np.testing.assert_allclose(f[:, 3:], np.broadcast_to([sc - 1, 0, 0, sc - 1, 0, sc - 1], (s.n, 6)), atol=1e-9)
    # both together
    f = s.features(sc * V @ Q.T)
    np.testing.assert_allclose(f[:, :3], np.broadcast_to(w, (s.n, 3)), atol=1e-9)


def test_negative_cotangent_weights_handled(head_solver):
    s = head_solver
    C = cotangent_weights(s.mean, s.faces)
    assert (C.data < 0).mean() > 0.05  # the ICT head has many obtuse configurations
    assert (s.W.data > 0).all()
    # the reduced Laplacian is SPD: smallest eigenvalue > 0
    L = (sp.diags(np.asarray(s.W.sum(1)).ravel()) - s.W).tocsc()
    Lff = L[s.free][:, s.free]
    lam = spla.eigsh(Lff, k=1, sigma=0, which="LM", return_eigenvectors=False)
    assert lam[0] > 0


# ----------------------------------------------------------------------------- guard tiers on small meshes

def test_planar_grid_normal_edge_tier(grid):
    """Every ring of a plane is flat: tier 3 everywhere; similarities exact, planar affine maps
    reconstructed exactly (the normal column is invisible to the inverse)."""
    V, F = grid()
    s = DRSolver(V, F)
    assert s.normal_edge.size == s.n and s.degenerate.size == s.n
    Q = Rotation.from_rotvec([0.4, 0.2, -0.9]).as_matrix()
    np.testing.assert_allclose(s.gradients(2.0 * V @ Q.T), np.broadcast_to(2.0 * Q, (s.n, 3, 3)), atol=1e-10)
    G = np.array([[1.3, 0.4, 0.0], [-0.2, 0.8, 0.0], [0.5, 0.1, 1.0]])  # shear + lift out of plane
    P = V @ G.T
    T = s.gradients(P)
    np.testing.assert_allclose(T[:, :, :2], np.broadcast_to(G[:, :2], (s.n, 3, 2)), atol=1e-10)  # in-plane exact
    Pr = s.positions(s.features(P), centroid=s.centroid_of(P))
    np.testing.assert_allclose(Pr, P, atol=1e-10)


def test_ellipsoid_affine_and_tiers(icosphere, random_affine):
    V, F = icosphere(3)
    s = DRSolver(V, F, flat_tol=5e-3)  # force two-ring vertices on this coarse mesh
    assert s.two_ring.size > 0 and s.degenerate.size == 0
    G, t = random_affine(5)
    P = V @ G.T + t
    np.testing.assert_allclose(s.gradients(P), np.broadcast_to(G, (s.n, 3, 3)), atol=1e-10)
    np.testing.assert_allclose(s.positions(s.features(P), centroid=s.centroid_of(P)), P, atol=1e-10)


def test_inverse_solves_the_least_squares_problem(icosphere):
    """positions() minimises sum_ij w_ij |p_i - p_j - (T_i + T_j)/2 e_ij|^2: compare with a dense lstsq."""
    V, F = icosphere(1)
    s = DRSolver(V, F)
    rng = np.random.default_rng(2)
    T = np.eye(3) + 0.2 * rng.standard_normal((s.n, 3, 3))
    W = s.W.tocoo()
    i, j, w = W.row, W.col, W.data
    rows = np.arange(len(i))
    D = sp.csr_matrix((np.r_[np.ones(len(i)), -np.ones(len(i))], (np.r_[rows, rows], np.r_[i, j])), shape=(len(i), s.n))
    A = (sp.diags(np.sqrt(w)) @ D).toarray()
    e = V[i] - V[j]
    rhs = np.sqrt(w)[:, None] * np.einsum("eab,eb->ea", 0.5 * (T[i] + T[j]), e)
    # fix the translation with the mass-weighted centroid as an extra heavy row
    m = mass_matrix(V, F).diagonal()
    A = np.vstack([A, 1e3 * m / m.sum()])
    rhs = np.vstack([rhs, 1e3 * s.centroid_of(V)])
    ref, *_ = np.linalg.lstsq(A, rhs, rcond=None)
    np.testing.assert_allclose(s.positions_from_gradients(T), ref, atol=1e-9)
    # and through the features
    np.testing.assert_allclose(s.positions(features_from_gradients(T)), ref, atol=1e-9)


def test_two_components_translation_per_component(icosphere):
    V1, F1 = icosphere(1)
    V = np.vstack([V1, V1 + [5.0, 0, 0]])
    F = np.vstack([F1, F1 + len(V1)])
    s = DRSolver(V, F)
    assert s.ncomp == 2
    P = V.copy()
    P[len(V1):] += [0, 1.0, 0]  # move the second sphere
    f = s.features(P)
    np.testing.assert_allclose(f, 0.0, atol=1e-12)  # a translation is no deformation
    np.testing.assert_allclose(s.positions(f), V, atol=1e-12)  # template centroids by default
    np.testing.assert_allclose(s.positions(f[None], centroid=s.centroid_of(P[None])), P[None], atol=1e-12)
    with pytest.raises(SpectralMeshError):
        s.positions(f[None], centroid=np.zeros((1, 3)))


def test_factorized_spd_matches_spsolve(icosphere):
    V, F = icosphere(3)
    K = -cotangent_laplacian(V, F) + mass_matrix(V, F)
    b = np.random.default_rng(3).standard_normal((len(V), 7))
    ref = spla.spsolve(K.tocsc(), b)
    x = FactorizedSPD(K).solve(b)
    np.testing.assert_allclose(x, ref, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(FactorizedSPD(K).solve(b[:, 0]), ref[:, 0], rtol=1e-10, atol=1e-12)


def test_bad_inputs(icosphere):
    V, F = icosphere(1)
    with pytest.raises(SpectralMeshError):
        DRSolver(V, F, weights="cot")
    with pytest.raises(SpectralMeshError):
        DRSolver(V[:, :2], F)
    s = DRSolver(V, F)
    with pytest.raises(SpectralMeshError):
        s.features(np.zeros((2, len(V) + 1, 3)))
    with pytest.raises(SpectralMeshError):
        s.positions(np.zeros((2, len(V), 8)))


# ----------------------------------------------------------------------------- real data

def _rel_report(name, err, ref_scale):
    print(f"\n{name}: mean {err.mean():.3e}, max {err.max():.3e} (units of data); "
          f"mean/ref {err.mean() / ref_scale:.3e}, max/ref {err.max() / ref_scale:.3e}")


def test_roundtrip_ict_whole_meshes(ict_head, ict_faces20):
    """Whole heads relative to the neutral: the LS gradients do not reproduce every edge, the
    inverse recovers the mesh to a fraction of a percent of the displacement."""
    V, F = ict_head
    P = ict_faces20[0]
    s = DRSolver(V, F)
    Pr = s.positions(s.features(P), centroid=s.centroid_of(P))
    err = np.linalg.norm(Pr - P, axis=2)
    disp = np.sqrt(((P - V) ** 2).sum(2).mean())
    diam = np.ptp(V, axis=0).max()
    _rel_report("whole ICT heads DR round trip (vs rms displacement)", err, disp)
    print(f"  max/diameter {err.max() / diam:.3e}")
    assert err.mean() < 0.02 * disp
    assert err.max() < 5e-3 * diam


def test_roundtrip_ict_high_band(ict_faces20):
    """Simulated P_high = (I - S) P-hat + P-bar, S an implicit Laplacian smoothing (the integrator
    measures with the real spectral split). Reports the raw error and the error left after
    removing its smooth part (what eq. 9's projection would remove)."""
    P, F, _ = ict_faces20
    Pbar = P.mean(0)
    K = -cotangent_laplacian(Pbar, F)
    M = mass_matrix(Pbar, F)
    smooth = FactorizedSPD(M + 4.0 * K)  # t = 4 cm^2: removes wavelengths above a few cm

    def S(X):  # (B, N, 3)
        B = X.shape[0]
        flat = np.ascontiguousarray(X.transpose(1, 0, 2)).reshape(len(Pbar), 3 * B)
        return smooth.solve(M @ flat).reshape(len(Pbar), B, 3).transpose(1, 0, 2)

    Ph = P - Pbar
    P_high = Ph - S(Ph) + Pbar
    s = DRSolver(Pbar, F)
    # the translation rule returns P_high's own centroid: smoothing keeps the M-weighted mean
    np.testing.assert_allclose(s.centroid_of(P_high), np.broadcast_to(s.centroid_of(Pbar), (len(P), 3)), atol=1e-10)
    Pr = s.positions(s.features(P_high))
    e = Pr - P_high
    err = np.linalg.norm(e, axis=2)
    err_hp = np.linalg.norm(e - S(e), axis=2)
    disp = np.sqrt(((P_high - Pbar) ** 2).sum(2).mean())
    diam = np.ptp(Pbar, axis=0).max()
    _rel_report("P_high DR round trip (vs rms high-band displacement)", err, disp)
    _rel_report("  same, smooth part of the error removed", err_hp, disp)
    print(f"  rms high-band displacement {disp:.3e}, max error / diameter {err.max() / diam:.3e}")
    assert err.mean() < 0.15 * disp
    assert err.max() < 5e-3 * diam


def test_unreferenced_vertex_and_right_angles(grid):
    """A perfect grid (cot weights exactly 0 on the diagonals) plus a vertex in no triangle."""
    V, F = grid(6, jitter=0.0)
    V = np.vstack([V, [[10.0, 10.0, 1.0]]])
    s = DRSolver(V, F)
    assert s.W.nnz == 2 * len(np.unique(np.sort(np.vstack([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), 1), axis=0))
    assert s.singular.tolist() == [len(V) - 1] and s.ncomp == 2
    P = V @ np.diag([1.5, 0.7, 1.0]).T
    f = s.features(P)
    # in-plane exact; the normal edge (tier 3) stretches the normal by sqrt(area ratio)
    zz = np.sqrt(1.5 * 0.7) - 1
    np.testing.assert_allclose(f[:-1, 3:], np.broadcast_to([0.5, 0, 0, -0.3, 0, zz], (len(V) - 1, 6)), atol=1e-10)
    np.testing.assert_array_equal(f[-1], 0.0)  # no information: identity
    Pr = s.positions(f)
    np.testing.assert_allclose(Pr[-1], V[-1])  # kept at the template (its own component)
    assert np.isfinite(Pr).all()


def test_dr_norm_on_ict_heads(ict_head, ict_faces20):
    """Normalised DR of real heads: training features in [-1, 1], denorm exact, decode = DR inverse."""
    from spectralmesh.representations import get_representation

    V, F = ict_head
    P = ict_faces20[0][:8]
    rep = get_representation("dr_norm", refine=0)
    Z = rep.fit_encode(P, V, F)
    assert Z.min() >= -1 - 1e-12 and Z.max() <= 1 + 1e-12
    raw = rep.solver.features(P)
    scale, offset = rep.physical_affine()
    np.testing.assert_allclose(Z * scale + offset, raw, rtol=0, atol=1e-14 * np.abs(raw).max())
    np.testing.assert_allclose(rep.decode(Z), rep.solver.positions(raw), atol=1e-10)


def test_refinement_reduces_round_trip_error(ict_head, ict_faces20):
    """The Richardson steps of the inverse (``refine``) reduce the whole-mesh round-trip error."""
    from spectralmesh.representations import get_representation

    V, F = ict_head
    P = ict_faces20[0][:4]
    errs = []
    for r in (0, 1, 2):
        rep = get_representation("dr", refine=r).fit(P, V, F)
        back = rep.decode(rep.encode(P), centroid=rep.solver.centroid_of(P))
        errs.append(np.abs(back - P).mean())
    assert errs[1] < 0.7 * errs[0] and errs[2] < errs[1]
