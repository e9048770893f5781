"""The USD rig read with usd-core's own API (UsdSkel's blend-shape queries and skeleton binding), and
the one line a user without usd-core gets."""
from __future__ import annotations

import sys

import numpy as np
import pytest


@pytest.fixture(scope="module")
def pca3(three_band):
    from spectralmesh.apps.export import build_rig

    return {"model": three_band["model"], "rig": build_rig(three_band["model"]), "run": three_band["root"] / "m"}


def _deformed(path, weights: dict[str, float]) -> tuple[np.ndarray, list[str]]:
    """Points of /Rig/Mesh with the named blend-shape weights, computed by UsdSkel itself."""
    from pxr import Usd, UsdGeom, UsdSkel, Vt

    stage = Usd.Stage.Open(str(path))
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.y
    mesh = stage.GetPrimAtPath("/Rig/Mesh")
    binding = UsdSkel.BindingAPI(mesh)
    names = list(binding.GetBlendShapesAttr().Get())
    assert [str(t) for t in binding.GetBlendShapeTargetsRel().GetTargets()] == [f"/Rig/Mesh/{n}" for n in names]
    cache = UsdSkel.Cache()
    root = UsdSkel.Root(stage.GetPrimAtPath("/Rig"))
    cache.Populate(root, Usd.PrimDefaultPredicate)
    skinning = cache.GetSkinningQuery(mesh)
    assert skinning and skinning.HasBlendShapes()
    anim = UsdSkel.Animation(stage.GetPrimAtPath("/Rig/Skel/Anim"))
    assert list(anim.GetBlendShapesAttr().Get()) == names
    assert all(w == 0 for w in anim.GetBlendShapeWeightsAttr().Get())
    q = UsdSkel.BlendShapeQuery(binding)
    w = Vt.FloatArray([float(weights.get(n, 0.0)) for n in names])
    sub_w, bs_idx, sub_idx = q.ComputeSubShapeWeights(w)
    points = Vt.Vec3fArray(UsdGeom.Mesh(mesh).GetPointsAttr().Get())
    assert q.ComputeDeformedPoints(sub_w, bs_idx, sub_idx, q.ComputeBlendShapePointIndices(),
                                   q.ComputeSubShapePointOffsets(), points)
    return np.asarray(points, dtype=np.float64), names


def test_usd_rig_deforms_as_decode(pca3, tmp_path, capsys):
    pytest.importorskip("pxr", reason="usd-core is not installed (pip install 'spectralmesh[usd]')")
    from spectralmesh.apps.export import write_rig
    from spectralmesh.apps.export.usd import read_metadata
    from spectralmesh.cli import main

    m, rig = pca3["model"], pca3["rig"]
    assert main(["export", "--model", str(pca3["run"]), "--format", "usd", "--out", str(tmp_path / "rig.usda")]) == 0
    write_rig(rig, tmp_path / "rig.usdc", {"rig": rig.info, "targets": rig.names})  # the binary crate, by the API
    for suffix in (".usda", ".usdc"):
        out = tmp_path / f"rig{suffix}"
        weights = {"low_00": 1.0, "high_03": -0.7, "mid_01": 2.0}
        P, names = _deformed(out, weights)
        assert names == rig.names
        W = np.array([weights.get(n, 0.0) for n in rig.names])
        want = m.to_data_units(m.decode(rig.codes_of(W[None])))[0]
        assert np.abs(P - want).max() < 2e-6 * np.ptp(want, 0).max()  # float32 points and offsets
        base, _ = _deformed(out, {})
        assert np.abs(base - rig.base).max() < 1e-5
        meta = read_metadata(out)
        assert meta["rig"]["exact"] and meta["targets"] == rig.names
    assert (tmp_path / "rig.usda").read_text().startswith("#usda")
    assert "the rig is the model" in capsys.readouterr().out


def test_usd_missing_is_one_line(pca3, tmp_path, monkeypatch, capsys):
    """Without usd-core: one line saying how to install it, exit 2, nothing written."""
    from spectralmesh.cli import main

    monkeypatch.setitem(sys.modules, "pxr", None)  # import pxr now raises ImportError
    out = tmp_path / "rig.usdc"
    assert main(["export", "--model", str(pca3["run"]), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pip install 'spectralmesh[usd]'" in err[0] and "usd-core" in err[0]
    assert not out.exists() and not any(tmp_path.iterdir())


def test_usd_names_are_identifiers():
    pytest.importorskip("pxr", reason="usd-core is not installed (pip install 'spectralmesh[usd]')")
    from spectralmesh.apps.export.usd import usd_names

    assert usd_names(["low_00", "2 faces", "a-b", "a_b"]) == ["low_00", "__faces", "a_b", "a_b_2"]
