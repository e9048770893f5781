"""The pose tables of ``data anny`` (spectralmesh.data.poses): rotations (A1), sampling, pose files."""
from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from spectralmesh.data.poses import (AXES, PARTS, axis_rotations, bone_rotations, pose_features, pose_to_json,
                                     read_pose_file, sample_pose)
from spectralmesh.errors import SpectralMeshError


def test_axis_rotations_match_scipy():
    a = np.radians([-70.0, 0.0, 15.0, 123.0])
    for name, ax in AXES.items():
        ref = Rotation.from_euler(name, a[:, None]).as_matrix()
        np.testing.assert_allclose(axis_rotations(ax, a), ref, atol=1e-14)


def test_bone_rotations_compose_in_table_order():
    spec = PARTS["hand"]
    rng = np.random.default_rng(0)
    ang = sample_pose(spec, 5, rng)
    R = bone_rotations(spec, ang)
    assert R.shape == (5, len(spec.posed_bones), 3, 3)
    np.testing.assert_allclose(R @ R.transpose(0, 1, 3, 2), np.broadcast_to(np.eye(3), R.shape), atol=1e-12)
    b = spec.posed_bones.index("finger2-1.R")  # flex (x) then spread (z)
    k_flex, k_spread = spec.dof_names.index("finger2-1.R:flex"), spec.dof_names.index("finger2-1.R:spread")
    ref = Rotation.from_euler("XZ", np.radians(ang[:, [k_flex, k_spread]])).as_matrix()  # intrinsic: x then z
    np.testing.assert_allclose(R[:, b], ref, atol=1e-12)
    assert np.allclose(pose_features(spec, np.zeros((1, len(spec.dofs)))), 0.0)


@pytest.mark.parametrize("part", sorted(PARTS))
def test_sampled_poses_lie_in_their_ranges_and_fingers_bend_together(part):
    spec = PARTS[part]
    a = sample_pose(spec, 4000, np.random.default_rng(1))
    lo = np.array([d.lo for d in spec.dofs])
    hi = np.array([d.hi for d in spec.dofs])
    assert (a >= lo - 1e-12).all() and (a <= hi + 1e-12).all()
    assert (a.max(axis=0) - a.min(axis=0) > 0.9 * (hi - lo)).all()  # the whole range is drawn
    for g in spec.groups:
        ks = [k for k, d in enumerate(spec.dofs) if d.group == g and d.coupled]
        if len(ks) >= 2:  # coupled joints of one finger: strongly correlated
            c = np.corrcoef(a[:, ks].T)
            assert c[np.triu_indices(len(ks), 1)].min() > 0.7
    assert not any(d.motion == "twist" for d in spec.dofs)


def test_fingers_flex_spread_and_reach_a_fist():
    spec = PARTS["hand"]
    for d in spec.dofs:
        if d.group in ("index", "middle", "ring", "little"):
            assert d.motion in ("flex", "spread")
            if d.motion == "flex":
                assert d.lo == 0 and d.coupled and d.hi >= 80


def _pose_file(tmp_path, doc) -> str:
    p = tmp_path / "pose.json"
    p.write_text(doc if isinstance(doc, str) else json.dumps(doc))
    return str(p)


def test_pose_file_round_trip(tmp_path):
    spec = PARTS["hand"]
    a = sample_pose(spec, 1, np.random.default_rng(3))[0]
    ph = np.array([0.2, 0.7, 0.5, 0.5, 0.1, 0.9])
    angles, phen = read_pose_file(_pose_file(tmp_path, pose_to_json(spec, a, ph)), spec)
    np.testing.assert_array_equal(angles, a)
    np.testing.assert_array_equal(phen, ph)
    angles, phen = read_pose_file(_pose_file(tmp_path, {"pose": {"finger3-2.R": {"flex": 45}}}), spec)
    assert angles[spec.dof_names.index("finger3-2.R:flex")] == 45 and np.count_nonzero(angles) == 1
    np.testing.assert_allclose(phen, [(lo + hi) / 2 for _, lo, hi in spec.phenotypes])


@pytest.mark.parametrize("doc, says", [
    ({"pose": {"finger9-1.R": {"flex": 10}}}, "unknown bone 'finger9-1.R'"),
    ({"pose": {"finger2-1.R": {"twist": 10}}}, "has no motion 'twist'"),
    ({"pose": {"finger2-1.R": {"flex": 120}}}, "finger2-1.R:flex = 120 degrees is outside the range"),
    ({"pose": {"finger2-1.R": {"flex": -5}}}, "outside the range the model was fitted on [0, 90]"),
    ({"pose": {"finger2-1.R": {"flex": "ten"}}}, "must be a finite number of degrees"),
    ({"pose": {"finger2-1.R": 10}}, "must be an object"),
    ({"pose": [], "phenotype": {}}, "'pose' must map bone names"),
    ({"phenotype": {"age": 0.1}}, "phenotype age = 0.1 is outside the drawn range"),
    ({"phenotype": {"shoe_size": 1}}, "unknown phenotype 'shoe_size'"),
    ({"part": "body", "pose": {}}, "part 'body', but the model is of part 'hand'"),
    ({"pose": {}, "extra": 1}, "unknown key 'extra'"),
    ([1, 2], "a pose file is a JSON object"),
    ('{"pose": {"finger2-1.R": {"flex": NaN}}}', "not valid JSON"),
])
def test_bad_pose_files_are_one_line(tmp_path, doc, says):
    with pytest.raises(SpectralMeshError) as e:
        read_pose_file(_pose_file(tmp_path, doc), PARTS["hand"])
    assert says in str(e.value) and "pose.json" in str(e.value) and "\n" not in str(e.value)
