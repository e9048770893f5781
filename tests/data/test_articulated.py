"""``data anny`` (spectralmesh.data.articulated, anny_rig, creases): writer, factors, creases, switches."""
from __future__ import annotations

import json
import sys

import numpy as np
import pytest

from conftest import requires_anny
from spectralmesh.errors import SpectralMeshError

pytestmark = requires_anny


def _build(path, **kw):
    from spectralmesh.data.articulated import build_anny_dataset

    kw.setdefault("n", 12)
    return build_anny_dataset(path, progress=False, **kw)


def test_same_seed_gives_byte_identical_files(tmp_path):
    a, b = _build(tmp_path / "a", seed=3), _build(tmp_path / "b", seed=3)
    files = sorted(p.name for p in a.iterdir())
    assert files == sorted(p.name for p in b.iterdir()) and "manifest.json" in files and "split.json" in files
    for f in files:
        if f != "manifest.json":  # the manifest names its own folder nowhere but anny_cache (same here)
            assert (a / f).read_bytes() == (b / f).read_bytes(), f
    assert (a / "manifest.json").read_bytes() == (b / "manifest.json").read_bytes()
    c = _build(tmp_path / "c", seed=4)
    assert (a / "anny_hand_0000.ply").read_bytes() != (c / "anny_hand_0000.ply").read_bytes()


def test_factors_are_written_and_read_back(tmp_path):
    from spectralmesh.data.articulated import load_factors, read_manifest, sample_factors, synthesize
    from spectralmesh.data.meshset import MeshSet

    out = _build(tmp_path / "h", seed=1)
    man = read_manifest(out)
    f = load_factors(out)
    ref = sample_factors("hand", 12, seed=1)
    for k in ("phenotype", "pose_deg", "crease_gain", "pore_seed", "pore_amplitude"):
        np.testing.assert_array_equal(getattr(f, k), getattr(ref, k))
    assert man["units"].startswith("m ") and man["part_table"]["dofs"][0]["range_deg"] == [-50.0, 60.0]
    V, F = synthesize(f)
    ms = MeshSet.from_folder(out)
    np.testing.assert_allclose(ms.vertices, V, atol=1e-15, rtol=0)
    np.testing.assert_array_equal(ms.faces, F)
    # phenotype, pose and detail are each in the manifest by name
    assert set(man["factors"]["pose_deg"]) == {d["name"] for d in man["part_table"]["dofs"]}
    assert set(man["factors"]["phenotype"]) == {"gender", "age", "muscle", "weight", "height", "proportions"}


def test_overwrite_rules(tmp_path):
    out = _build(tmp_path / "h", n=10)
    with pytest.raises(SpectralMeshError, match="not empty"):
        _build(out, n=10)
    _build(out, n=10, overwrite=True)
    (out / "mine.txt").write_text("x")
    with pytest.raises(SpectralMeshError, match="did not write"):
        _build(out, n=10, overwrite=True)


def test_switches_leave_each_detail_out():
    from spectralmesh.data.articulated import sample_factors, synthesize, synthesize_parts

    f = sample_factors("hand", 6, seed=2)
    B, C, P, _ = synthesize_parts(f)
    V, _ = synthesize(f)
    np.testing.assert_allclose(B + C + P, V, atol=1e-14)
    assert np.abs(C).max() > 2e-4 and np.abs(P).max() > 2e-5  # creases up to ~1 mm, pores ~0.05 mm
    nc = sample_factors("hand", 6, seed=2, creases=False)
    np_ = sample_factors("hand", 6, seed=2, pores=False)
    _, C2, P2, _ = synthesize_parts(nc)
    _, C3, P3, _ = synthesize_parts(np_)
    assert np.abs(C2).max() == 0 and np.allclose(P2, P, atol=1e-12)  # switching one leaves the other as it was
    assert np.abs(P3).max() == 0 and np.allclose(C3, C, atol=1e-15)
    np.testing.assert_array_equal(nc.pose_deg, f.pose_deg)


def test_creases_follow_the_joint_angle_and_stay_on_their_finger():
    from spectralmesh.data.anny_rig import rig
    from spectralmesh.data.articulated import sample_factors, synthesize_parts
    from spectralmesh.data.creases import drive, part_detail

    spec = rig("hand").spec
    det = part_detail("hand")
    k = spec.dof_names.index("finger3-2.R:flex")
    pose = np.zeros((3, len(spec.dofs)))
    pose[:, k] = [0.0, 50.0, 100.0]
    f = sample_factors("hand", 3, seed=0).replace(pose_deg=pose, crease_gain=np.ones(3))
    D = det.creases.depths(f.pose_deg, f.crease_gain)
    c_pal = [c.name for c in spec.creases].index("middle_pip_palmar")
    c_knu = [c.name for c in spec.creases].index("middle_pip_knuckle")
    cr = spec.creases[c_pal]
    np.testing.assert_allclose(D[:, c_pal], cr.depth * drive(spec, cr, pose[:, k]))
    assert D[0, c_pal] == 0 and D[2, c_pal] == pytest.approx(cr.depth)  # flex side deepens (C3)
    assert D[0, c_knu] == pytest.approx(spec.creases[c_knu].depth) and D[2, c_knu] == 0  # knuckle folds flatten
    _, C, _, _ = synthesize_parts(f)
    mag = np.linalg.norm(C, axis=2)
    r = rig("hand")
    middle = [r.bones.index(b) for b in ("finger3-1.R", "finger3-2.R", "finger3-3.R")]
    on_finger = r.weights[:, middle].sum(axis=1) > 0.5
    changed = np.abs(mag[2] - mag[0]) > 1e-7
    assert changed.any() and on_finger[changed].all()  # bending one finger changes creases on it alone


def test_palmar_creases_lie_on_the_palm_side():
    from spectralmesh.data.creases import part_detail
    from spectralmesh.geometry.normals import vertex_normals

    det = part_detail("hand")
    n = vertex_normals(det.template, det.faces)
    palm = np.array([-1.0, 0.0, 0.0])  # anny's right hand: fingers +y, thumb +z, palm facing -x
    for cr, ids, g in zip(det.creases.spec.creases, det.creases.support, det.creases.profiles):
        side = n[ids] @ palm
        w = np.abs(g)
        if cr.name.endswith("palmar") and not cr.name.startswith("thumb"):
            assert np.average(side, weights=w) > 0.3, cr.name
        if cr.name.endswith("knuckle"):
            assert np.average(side, weights=w) < -0.3, cr.name


def test_swap_group_takes_one_factor_group():
    from spectralmesh.data.articulated import sample_factors, swap_group

    f = sample_factors("hand", 4, seed=5)
    a, b = [0, 1], [2, 3]
    for g in ("phenotype", "pose", "detail"):
        s = swap_group(f, a, b, g)
        np.testing.assert_array_equal(s.phenotype, f.phenotype[b if g == "phenotype" else a])
        np.testing.assert_array_equal(s.pose_deg, f.pose_deg[b if g == "pose" else a])
        np.testing.assert_array_equal(s.pore_seed, f.pore_seed[b if g == "detail" else a])
    with pytest.raises(SpectralMeshError, match="unknown factor group"):
        swap_group(f, a, b, "identity")


def test_factor_set_registry_serves_both_generators(tmp_path):
    from spectralmesh.data.factor_sets import factor_set, has_factors

    out = _build(tmp_path / "h", n=10)
    fs = factor_set(out)
    assert fs is not None and fs.groups == ("phenotype", "pose", "detail")
    T = fs.truth(fs.index(["anny_hand_0001"]), fs.index(["anny_hand_0002"]), "pose")
    assert T.shape == (1, 1609, 3)
    assert not has_factors(tmp_path) and factor_set(tmp_path) is None


def test_missing_extra_is_one_line(monkeypatch):
    from spectralmesh.data import anny_rig

    monkeypatch.setitem(sys.modules, "anny", None)  # import anny -> ImportError
    with pytest.raises(SpectralMeshError, match=r"pip install 'spectralmesh\[anny\]'"):
        anny_rig.import_anny()


def test_caches_go_to_the_project_cache(monkeypatch, tmp_path):
    from spectralmesh.data.anny_rig import anny_cache_dir

    monkeypatch.delenv("ANNY_CACHE_DIR", raising=False)
    monkeypatch.setenv("SPECTRALMESH_CACHE", str(tmp_path / "c"))
    assert anny_cache_dir() == tmp_path / "c" / "anny"
    monkeypatch.setenv("ANNY_CACHE_DIR", str(tmp_path / "elsewhere"))
    assert anny_cache_dir() == tmp_path / "elsewhere"


def test_cli_writes_and_data_check_passes(tmp_path, capsys):
    from spectralmesh.cli import main

    out = tmp_path / "b"
    assert main(["data", "anny", "--part", "head", "--n", "10", "--seed", "1", "--no-pores", "--quiet",
                 "--out", str(out)]) == 0
    assert "wrote 10 head meshes (4538 vertices" in capsys.readouterr().out
    man = json.loads((out / "manifest.json").read_text())
    assert man["pores"] is False and set(man["factors"]["pores"]["amplitude"]) == {0.0}
    assert main(["data", "check", str(out)]) == 0
    assert "ok: no warnings" in capsys.readouterr().out
