"""A real client: Blender (Debian's package, headless) opens the exported .glb with its own glTF
importer, lists the shape keys, sets a few, and its evaluated mesh is `decode` of those codes.
Skipped where Blender is missing (.ci/run installs it). The README's picture of such a rig in Blender
(docs/export_blender.png) is written by ``python -m tools.docs.blender_picture``."""
from __future__ import annotations

import numpy as np
import pytest

from blender_kit import BLENDER, MISSING, model_mesh, run_blender

pytestmark = pytest.mark.skipif(BLENDER is None, reason=MISSING)


def test_blender_opens_the_rig(three_band, tmp_path):
    from spectralmesh.apps.export import build_rig, write_rig

    m = three_band["model"]
    rig = build_rig(m)
    glb = write_rig(rig, tmp_path / "rig.glb", {"rig": rig.info})
    weights = {"low_00": 1.0, "high_03": -0.7, "mid_02": 2.5}
    got = run_blender(glb, weights, tmp_path / "set.npz")
    assert got["names"] == ["Basis", *rig.names]
    assert np.allclose(got["world"], np.eye(4))
    want = model_mesh(m, rig, weights)
    size = np.ptp(want, axis=0).max()
    assert got["vertices"].shape == want.shape  # Blender kept every vertex, in order
    assert np.abs(got["base"] - rig.base).max() < 1e-6 * size
    assert np.abs(got["vertices"] - want).max() < 2e-6 * size  # float32 through glTF and Blender
    assert np.abs(got["vertices"] - got["base"]).max() > 1e-3 * size  # the keys moved the mesh
