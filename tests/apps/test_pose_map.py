"""Pose maps (spectralmesh.apps.pose): the ridge fit, files, the mlp, the synth command."""
from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import requires_anny


def test_ridge_solve_matches_lstsq_of_the_augmented_system():
    from spectralmesh.apps.pose import ridge_solve

    rng = np.random.default_rng(0)
    X, Y = rng.normal(size=(40, 7)), rng.normal(size=(40, 3))
    for alpha in (1e-6, 0.3, 10.0):
        Xa = np.vstack([X, np.sqrt(alpha) * np.eye(7)])
        Ya = np.vstack([Y, np.zeros((7, 3))])
        ref = np.linalg.lstsq(Xa, Ya, rcond=None)[0]
        np.testing.assert_allclose(ridge_solve(X, Y, alpha), ref, rtol=1e-10, atol=1e-12)


@requires_anny
def test_pose_map_files_round_trip_and_predict_the_model_codes(anny_hands):
    from spectralmesh.apps.model import MeshModel
    from spectralmesh.apps.pose import PoseMap, pose_data

    pm = PoseMap.load(anny_hands["pose"])
    assert pm.kind == "ridge" and pm.part == "hand" and set(pm.bands) == {"high", "low"}
    model = pm.load_model()
    pd = pose_data(MeshModel.load(anny_hands["model"]), anny_hands["data"], splits=("train",))
    f = pd.factors["train"]
    pred = pm.predict(f.pose_deg, f.phenotype)
    Z = np.concatenate([pred[b] for b in model.bands], axis=1)
    r = 1 - np.sum((Z - pd.codes["train"]) ** 2) / np.sum((pd.codes["train"] - pd.codes["train"].mean(0)) ** 2)
    assert r > 0.8  # on its own training meshes the affine map explains most of the codes
    doc = json.loads((anny_hands["pose"] / "pose_map.json").read_text())
    assert doc["format"] == "spectralmesh-pose-map" and doc["alpha"] in [10.0 ** e for e in range(-4, 5)]


@requires_anny
def test_mlp_pose_map_fits_and_reloads(anny_hands, tmp_path):
    from spectralmesh.apps.model import MeshModel
    from spectralmesh.apps.pose import PoseMap, fit_pose_map, pose_data

    model = MeshModel.load(anny_hands["model"])
    pd = pose_data(model, anny_hands["data"])
    pm = fit_pose_map(model, pd, kind="mlp", seed=0, mlp_steps=100)
    pm.save(tmp_path)
    back = PoseMap.load(tmp_path)
    f = pd.factors["test"]
    a, b = pm.predict(f.pose_deg, f.phenotype), back.predict(f.pose_deg, f.phenotype)
    for band in a:
        np.testing.assert_array_equal(a[band], b[band])
    info = pm.meta["mlp"]
    assert info["val_weighted_mse"] <= info["val_weighted_mse_start"]  # never worse than its ridge start
    assert "W" in back.arrays and back.feature_set == "local"  # auto on a rigid frame


@requires_anny
def test_synth_writes_the_decoded_pose_and_refuses_bad_poses(anny_hands, tmp_path, capsys):
    from spectralmesh.apps.pose import PoseMap
    from spectralmesh.cli import main
    from spectralmesh.io import read_mesh

    pose = tmp_path / "fist.json"
    pose.write_text(json.dumps({"pose": {f"finger{i}-{j}.R": {"flex": 60} for i in range(2, 6) for j in (1, 2)}}))
    out = tmp_path / "out"
    assert main(["pose", "synth", "--pose-map", str(anny_hands["pose"]), str(pose), "--out", str(out)]) == 0
    m = read_mesh(out / "fist.ply")
    pm = PoseMap.load(anny_hands["pose"])
    model = pm.load_model()
    from spectralmesh.data.poses import read_pose_file

    a, ph = read_pose_file(pose, pm.spec)
    ref = model.to_data_units(model.decode(pm.predict(a[None], ph[None])))[0]
    np.testing.assert_allclose(m.vertices, ref, atol=1e-12)
    capsys.readouterr()
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"pose": {"finger2-2.R": {"flex": 130}}}))
    assert main(["pose", "synth", "--pose-map", str(anny_hands["pose"]), str(bad), "--out", str(tmp_path / "o2")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "finger2-2.R:flex = 130 degrees is outside the range" in err
    assert not (tmp_path / "o2").exists()
    assert main(["pose", "synth", "--pose-map", str(anny_hands["pose"]), str(pose), "--out", str(out)]) == 2
    assert "exists already" in capsys.readouterr().err


@requires_anny
def test_skinned_like_carries_a_rest_mesh_as_the_rig_skins_it(anny_hands):
    """Positive control: the generator's rest mesh (no creases, no pores) in the model frame, carried
    to a pose, is the generator's mesh of that pose in the same frame; the crease view of the
    truth at that pose is then its creases alone."""
    from spectralmesh.apps.pose import PoseMap, similarity, skinned_like
    from spectralmesh.data.articulated import sample_factors, synthesize
    from spectralmesh.eval.pose import to_frame

    pm = PoseMap.load(anny_hands["pose"])
    model = pm.load_model()
    spec = pm.spec
    f = sample_factors("hand", 2, seed=9)
    rest = np.zeros(len(spec.dofs))
    bare = f.replace(crease_gain=np.zeros(2), pore_amplitude=np.zeros(2))
    R_in, _ = synthesize(bare.replace(pose_deg=np.stack([rest, rest])))
    P_in, _ = synthesize(bare)
    A, pose = model.frame.align(R_in[:1], mode="rigid")
    got = skinned_like(pm, A[0], rest, f.pose_deg[0], f.phenotype[0])
    want = to_frame(model.frame, pose, P_in[:1])[0]
    assert np.abs(got - want).max() < 1e-9 * np.ptp(want)
    T_in, _ = synthesize(f.subset([0]).replace(pore_amplitude=np.zeros(1)))  # with creases
    crease = np.linalg.norm(to_frame(model.frame, pose, T_in)[0] - got, axis=1)
    truth = np.linalg.norm(to_frame(model.frame, pose, T_in)[0] - to_frame(model.frame, pose, P_in[:1])[0], axis=1)
    np.testing.assert_allclose(crease, truth, atol=1e-9)
    s, Rm, t = similarity(A[0], R_in[0])  # the helper: an exact similarity is recovered
    np.testing.assert_allclose(s * A[0] @ Rm.T + t, R_in[0], atol=1e-10)


@requires_anny
def test_skinned_vertices_are_linear_in_the_world_features_not_in_the_local_ones():
    """The premise of the ``world`` features: for one rest mesh, LBS is affine in the posed bones'
    world motion (Rig.bone_motion) to round-off; in the local vec(R - I) it is not (a control)."""
    from spectralmesh.apps.pose import features, n_features
    from spectralmesh.data.anny_rig import rig
    from spectralmesh.data.poses import part_spec, sample_pose

    spec, r = part_spec("hand"), rig("hand")
    n = 80
    ph = np.tile([[0.3, 0.6, 0.5, 0.4, 0.7, 0.5][:len(spec.phenotypes)]], (n, 1))
    a = sample_pose(spec, n, np.random.default_rng(4))
    V, P = r.rest(ph[:1])
    Y = r.skin(np.repeat(V, n, 0), np.repeat(P, n, 0), a).reshape(n, -1)
    size = np.abs(Y).max()
    for name, tol in (("world", 1e-9), ("local", None)):
        X = features(spec, a, ph, name)
        assert X.shape == (n, n_features("hand", name))
        X1 = np.concatenate([np.ones((n, 1)), X], axis=1)
        res = np.abs(X1 @ np.linalg.lstsq(X1, Y, rcond=None)[0] - Y).max() / size
        if tol:
            assert res < tol, res
        else:
            assert res > 1e-3, res


@requires_anny
def test_decoder_metric_gives_the_decoded_distance(anny_hands):
    """||(z - z') T|| = ||decode(z) - decode(z')|| for the closed-form (linear) model."""
    from spectralmesh.apps.model import MeshModel
    from spectralmesh.apps.pose import decoder_metric

    model = MeshModel.load(anny_hands["model"])
    sizes = model.code_sizes()
    c = sum(sizes.values())
    z0 = np.zeros(c)
    T = decoder_metric(model, z0)
    rng = np.random.default_rng(1)
    Z = rng.normal(size=(6, c))

    def dec(z):
        out, s = {}, 0
        for b in model.bands:
            out[b] = z[:, s:s + sizes[b]]
            s += sizes[b]
        return np.asarray(model.decode(out), np.float64).reshape(len(z), -1)

    D = dec(Z)
    got = np.linalg.norm((Z[:3] - Z[3:]) @ T, axis=1)
    want = np.linalg.norm(D[:3] - D[3:], axis=1)
    np.testing.assert_allclose(got, want, rtol=1e-4)


@requires_anny
def test_pose_map_refuses_a_feature_set_it_does_not_know(anny_hands, tmp_path):
    import shutil

    from spectralmesh.apps.pose import PoseMap
    from spectralmesh.errors import SpectralMeshError

    d = tmp_path / "pm"
    shutil.copytree(anny_hands["pose"], d)
    doc = json.loads((d / "pose_map.json").read_text())
    assert doc["feature_set"] == "local"
    for bad, msg in (("spin", "feature_set 'spin'"), ("world", "features, the world features of a hand are")):
        (d / "pose_map.json").write_text(json.dumps({**doc, "feature_set": bad}))
        with pytest.raises(SpectralMeshError, match=msg):
            PoseMap.load(d)


@requires_anny
def test_a_fixed_frame_model_gets_the_world_features_by_default(anny_hands, tmp_path, capsys):
    """`prepare --align fixed` then `pose fit` (features auto): world; scored and stored with its frame."""
    from spectralmesh.cli import main

    prep, model, pose = tmp_path / "prep", tmp_path / "model", tmp_path / "pose"
    assert main(["prepare", str(anny_hands["data"]), "--k", "40", "--align", "fixed", "--out", str(prep), "--quiet",
                 "--no-cache"]) == 0
    assert main(["train", str(prep), "--preset", "pca", "--out", str(model)]) == 0
    assert main(["pose", "fit", "--model", str(model), "--out", str(pose)]) == 0
    assert "ridge, world features" in capsys.readouterr().out
    doc = json.loads((pose / "pose_map.json").read_text())
    assert doc["feature_set"] == "world" and doc["frame"] == "fixed" and doc["n_features"] == n_world("hand")
    from spectralmesh.apps.model import MeshModel
    from spectralmesh.data.meshset import MeshSet

    m = MeshModel.load(model)
    V = np.asarray(MeshSet.from_folder(anny_hands["data"]).vertices[:3], np.float64)
    np.testing.assert_allclose(m.to_data_units(m.align(V, mode="rigid")[0]), V, atol=1e-9)  # the rig's own frame
    assert main(["pose", "fit", "--model", str(model), "--features", "spin", "--out", str(tmp_path / "x")]) == 2
    assert "--features: invalid choice" in capsys.readouterr().err and not (tmp_path / "x").exists()


def n_world(part):
    from spectralmesh.apps.pose import n_features

    return n_features(part, "world")


@requires_anny
def test_an_mlp_map_with_mismatched_arrays_is_refused(anny_hands, tmp_path):
    from safetensors.numpy import load_file, save_file

    from spectralmesh.apps.model import MeshModel
    from spectralmesh.apps.pose import PoseMap, fit_pose_map, pose_data
    from spectralmesh.errors import SpectralMeshError

    model = MeshModel.load(anny_hands["model"])
    pm = fit_pose_map(model, pose_data(model, anny_hands["data"]), kind="mlp", mlp_steps=20)
    pm.save(tmp_path)
    arrays = load_file(tmp_path / "pose_map.safetensors")
    for drop, msg in (("b", "array shapes disagree"), ("mlp/b2", "layer 2 does not fit")):
        save_file({k: v for k, v in arrays.items() if k != drop}, tmp_path / "pose_map.safetensors")
        with pytest.raises(SpectralMeshError, match=msg):
            PoseMap.load(tmp_path)


def test_ridge_with_its_intercept_matches_lstsq_with_a_column_of_ones():
    """_ridge's affine map (W, b) at the smallest penalty is least squares with an intercept."""
    from spectralmesh.apps.pose import _ridge

    rng = np.random.default_rng(3)
    X = rng.normal(size=(200, 6)) + 2.0
    Y = X @ rng.normal(size=(6, 4)) + np.array([1.0, -2.0, 0.5, 3.0]) + 0.01 * rng.normal(size=(200, 4))
    W, b, alpha, scores = _ridge(X, Y, X[:20], Y[:20])
    X1 = np.concatenate([X, np.ones((200, 1))], axis=1)
    ref = np.linalg.lstsq(X1, Y, rcond=None)[0]
    assert alpha == min(scores, key=scores.get)
    W0, b0, _, _ = _ridge(X, Y, X, Y)  # validation = training: the smallest penalty wins
    np.testing.assert_allclose(X @ W0 + b0, X1 @ ref, atol=1e-5)
