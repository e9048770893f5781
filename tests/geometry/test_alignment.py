"""Alignment (paper 4.1): GPA on the training meshes, one Frame for every later mesh, similarity mode."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from spectralmesh.errors import SpectralMeshError
from spectralmesh.geometry.alignment import align_to_mean, fit_frame, kabsch


@pytest.fixture(scope="module")
def faces12(ict_root):
    from spectralmesh.data.ict import sample_faces

    V, F, _ = sample_faces(12, seed=5, n_modes=30, src=ict_root)
    return V, F


def _moved(V, seed=7, scale=1.0):
    R = Rotation.random(len(V), random_state=seed).as_matrix()
    t = np.random.default_rng(seed).normal(scale=20.0 * scale, size=(len(V), 3))
    return np.einsum("bnj,bij->bni", V, R) + t[:, None]


def test_kabsch_recovers_rotation():
    rng = np.random.default_rng(0)
    X = rng.standard_normal((50, 3))
    X -= X.mean(0)
    R = Rotation.random(random_state=3).as_matrix()
    assert np.allclose(kabsch(X, X @ R.T), R, atol=1e-12)
    assert np.isclose(np.linalg.det(kabsch(X, -X)), 1.0)  # never a reflection


def test_random_rigid_motions_are_recovered(faces12):
    V, _ = faces12
    ref = V.mean(0)
    A, fr, _ = align_to_mean(V, reference=ref)
    moved = _moved(V)
    B, fr2, pose = align_to_mean(moved, reference=ref)
    assert np.abs(A - B).max() <= 1e-6
    assert np.abs(B).max() <= 1 + 1e-12 and np.isclose(np.abs(B).max(), 1.0)
    assert np.abs(fr2.unalign(B, pose) - moved).max() <= 1e-9 * np.abs(moved).max()
    assert np.allclose(np.linalg.det(pose.rotations), 1.0)


def test_mean_is_a_fixed_point(faces12):
    V, _ = faces12
    A, fr, _ = align_to_mean(V)
    assert np.allclose(fr.mean, A.mean(0))
    # each aligned mesh is optimally rotated onto the mean: Kabsch gives the identity
    R = kabsch(A - A.mean(1, keepdims=True), fr.mean)
    assert np.allclose(R, np.eye(3), atol=1e-8)


def test_frame_from_train_only_aligns_held_out_meshes_like_gpa(faces12):
    """Val/test meshes are aligned to the training frame: the rigid Kabsch fit onto the training mean."""
    V, _ = faces12
    train, test = V[:9], _moved(V[9:], seed=3)
    fr = fit_frame(train)
    assert fr.fitted_on == "train"
    A, pose = fr.align(test)
    # independent check: centre, scale by s, rotate by scipy's Procrustes onto the mean
    from scipy.spatial.transform import Rotation as R

    for a, x in zip(A, test):
        y = (x - x.mean(0)) * fr.scale
        rot, _ = R.align_vectors(fr.mean, y)
        assert np.abs(rot.apply(y) - a).max() < 1e-9
    # training meshes: Frame.align reproduces GPA's alignment of the same meshes
    At, _ = fr.align(train)
    assert np.abs(At).max() == pytest.approx(1.0)
    assert np.allclose(At.mean(0), fr.mean, atol=1e-12)


def test_similarity_mode_maps_other_units_back(faces12):
    V, _ = faces12
    fr = fit_frame(V[:9])
    ref, _ = fr.align(V[9:10])
    for factor in (1000.0, 1e-3, 1e30, 1e-30, 1e200):
        X = _moved(V[9:10] * factor, seed=11, scale=factor)
        A, pose = fr.align(X, mode="auto")
        assert pose.similarity[0] and pose.relative_size[0] == pytest.approx(factor, rel=0.05)
        assert np.isfinite(A).all()
        # same model-frame mesh up to the mesh's natural size spread, and back to its own units
        assert np.abs(A - ref).max() < 0.05
        back = fr.unalign(A, pose)
        assert np.abs(back - X).max() <= 1e-9 * np.abs(X).max()
    # a mesh of the training size stays rigid in auto mode
    _, pose = fr.align(V[9:10], mode="auto")
    assert not pose.similarity[0]
    assert fr.size_note(pose, ["x"]) == []


def test_collapsed_mesh_is_an_error(faces12):
    V, _ = faces12
    fr = fit_frame(V[:9])
    with pytest.raises(SpectralMeshError, match="collapsed"):
        fr.align(np.zeros_like(V[:1]))


def test_fixed_frame_keeps_the_sets_own_frame(faces12):
    """motion="fixed": one centre, no rotation; a rigid motion of a mesh is kept (a rigid frame
    takes it out); the training set fills the cube; unalign inverts align; the record round-trips."""
    from spectralmesh.geometry.alignment import Frame

    V, _ = faces12
    fr = fit_frame(V[:9], motion="fixed")
    assert fr.motion == "fixed" and fr.iterations == 0
    np.testing.assert_allclose(fr.centre, V[:9].mean(axis=1).mean(axis=0), rtol=1e-12)
    A, pose = fr.align(V)
    np.testing.assert_allclose(A, (V - fr.centre) * fr.scale, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(fr.mean, A[:9].mean(axis=0), atol=1e-12)
    assert np.isclose(np.abs(A[:9]).max(), 1.0)
    assert np.abs(fr.unalign(A, pose) - V).max() <= 1e-12 * np.abs(V).max()
    moved = _moved(V[9:10], seed=2, scale=0.01)
    B_fixed, _ = fr.align(moved)
    B_rigid, _ = fit_frame(V[:9]).align(moved)
    A_rigid, _ = fit_frame(V[:9]).align(V[9:10])
    assert np.abs(B_fixed - A[9:10]).max() > 1e-2  # the motion stays in a fixed frame
    assert np.abs(B_rigid - A_rigid).max() < 1e-9  # and is taken out by a rigid one
    d = fr.to_dict()
    assert d["motion"] == "fixed" and len(d["centre"]) == 3 and "motion" not in fit_frame(V[:9]).to_dict()
    back = Frame(mean=fr.mean, scale=fr.scale, motion=d["motion"], centre=np.array(d["centre"]))
    np.testing.assert_array_equal(back.align(V)[0], A)


def test_frame_motion_is_checked(faces12):
    from spectralmesh.geometry.alignment import Frame

    V, _ = faces12
    with pytest.raises(SpectralMeshError, match="frame motion 'spin'"):
        fit_frame(V[:9], motion="spin")
    with pytest.raises(SpectralMeshError, match="needs a finite centre"):
        Frame(mean=V[0], scale=1.0, motion="fixed")


def test_fixed_frame_takes_other_units_and_a_shift_for_what_they_are(faces12):
    """On a fixed frame a mesh in millimetres aligns as the same mesh in metres (auto mode), and a
    mesh shifted in the same units is not taken for one in other units (rho about its own centroid)."""
    V, _ = faces12
    fr = fit_frame(V[:10], motion="fixed")
    A, pa = fr.align(V[10:], mode="similarity")
    B, pose = fr.align(V[10:] * 1000.0, mode="auto")
    assert pose.similarity.all() and np.allclose(pose.relative_size, 1000.0 * pa.relative_size, rtol=1e-12)
    assert np.abs(B - A).max() < 1e-9  # the same mesh, whatever its units
    assert not fr.align(V[10:], mode="auto")[1].similarity.any()
    np.testing.assert_allclose(fr.unalign(B, pose), V[10:] * 1000.0, rtol=1e-12, atol=1e-9)
    C, p2 = fr.align(V[10:] + np.array([0.05, 0.0, 0.0]) * np.abs(V).max(), mode="auto")
    assert not p2.similarity.any()
