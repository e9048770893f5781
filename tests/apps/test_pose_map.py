"""Pose maps (spectralmesh.apps.pose): the ridge fit, files, the mlp, the synth command."""
from __future__ import annotations

import json

import numpy as np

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
    assert pm.meta["mlp"]["best_epoch"] > 0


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
