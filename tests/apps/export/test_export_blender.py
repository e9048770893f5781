"""A real client: Blender (Debian's package, headless) opens the exported .glb with its own glTF
importer, lists the shape keys, sets a few, and its evaluated mesh is `decode` of those codes.
Skipped where Blender is missing (.ci/run installs it)."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

BLENDER = shutil.which("blender")
SCRIPT = Path(__file__).with_name("blender_rig.py")
pytestmark = pytest.mark.skipif(BLENDER is None, reason="Blender not found: apt-get install blender python3-numpy "
                                                        "(.ci/run does this in CI)")


def blender_frame_to_gltf(V: np.ndarray) -> np.ndarray:
    """Blender's importer turns glTF's Y up into Blender's Z up: glTF (x, y, z) is Blender (x, -z, y)."""
    return np.stack([V[:, 0], V[:, 2], -V[:, 1]], axis=1)


def run_blender(glb: Path, weights: dict, out: Path, render: Path | None = None) -> dict:
    wf = out.with_suffix(".json")
    wf.write_text(json.dumps(weights))
    cmd = [BLENDER, "-b", "--factory-startup", "--python-exit-code", "3", "--python", str(SCRIPT), "--",
           str(glb), str(wf), str(out)] + ([str(render)] if render else [])
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON")}  # Blender's own Python
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=180, env=env)
    assert r.returncode == 0 and out.is_file(), f"blender failed ({r.returncode}): {r.stdout[-2000:]} {r.stderr[-2000:]}"
    z = np.load(out)
    return {"vertices": blender_frame_to_gltf(z["vertices"]), "base": blender_frame_to_gltf(z["base"]),
            "names": [str(n) for n in z["names"]], "world": z["world"]}


def test_blender_opens_the_rig(three_band, tmp_path):
    from spectralmesh.apps.export import build_rig, write_rig

    m = three_band["model"]
    rig = build_rig(m)
    glb = write_rig(rig, tmp_path / "rig.glb", {"rig": rig.info})
    weights = {"low_00": 1.0, "high_03": -0.7, "mid_02": 2.5}
    got = run_blender(glb, weights, tmp_path / "set.npz")
    assert got["names"] == ["Basis", *rig.names]
    assert np.allclose(got["world"], np.eye(4))
    W = np.array([weights.get(n, 0.0) for n in rig.names])
    want = m.to_data_units(m.decode(rig.codes_of(W[None])))[0]
    size = np.ptp(want, axis=0).max()
    assert got["vertices"].shape == want.shape  # Blender kept every vertex, in order
    assert np.abs(got["base"] - rig.base).max() < 1e-6 * size
    assert np.abs(got["vertices"] - want).max() < 2e-6 * size  # float32 through glTF and Blender
    assert np.abs(got["vertices"] - got["base"]).max() > 1e-3 * size  # the keys moved the mesh


PICTURE_MODEL = os.environ.get("SPECTRALMESH_EXPORT_MODEL")
PICTURE = os.environ.get("SPECTRALMESH_EXPORT_PICTURE")


@pytest.mark.skipif(not (PICTURE_MODEL and PICTURE), reason="writes the README's picture only when "
                    "SPECTRALMESH_EXPORT_MODEL (a model) and SPECTRALMESH_EXPORT_PICTURE (the png) are set")
def test_picture(tmp_path):
    """docs/export_blender.png: the exported rig rendered by Blender (Workbench), its mean, a low key
    at +2 sigma, then a high key at +3 sigma on top, with the forehead enlarged; each render's mesh
    is checked against `decode` as above."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from spectralmesh.apps.export import build_rig, write_rig
    from spectralmesh.apps.model import MeshModel

    m = MeshModel.load(PICTURE_MODEL)
    rig = build_rig(m)
    glb = write_rig(rig, tmp_path / "rig.glb", {"rig": rig.info})
    low, high = "low_00", "high_02"
    sets = [("Basis (the mean)", {}), (f"{low} = 2", {low: 2.0}), (f"{low} = 2, {high} = 3", {low: 2.0, high: 3.0})]
    images = []
    for i, (title, w) in enumerate(sets):
        got = run_blender(glb, w, tmp_path / f"{i}.npz", render=tmp_path / f"{i}.png")
        W = np.array([w.get(n, 0.0) for n in rig.names])
        want = m.to_data_units(m.decode(rig.codes_of(W[None])))[0]
        assert np.abs(got["vertices"] - want).max() < 2e-6 * np.ptp(want, axis=0).max()
        images.append(plt.imread(tmp_path / f"{i}.png"))
    h, w_ = images[0].shape[:2]
    crop = (slice(int(0.17 * h), int(0.42 * h)), slice(int(0.30 * w_), int(0.70 * w_)))  # the forehead
    fig, axes = plt.subplots(1, 5, figsize=(20, 4.7), gridspec_kw={"width_ratios": [1, 1, 1, 1.45, 1.45]})
    for ax, img, (title, _) in zip(axes, images, sets):
        ax.imshow(img)
        ax.set_title(title, fontsize=12)
    for ax, img, (title, _) in zip(axes[3:], images[1:], sets[1:]):
        ax.imshow(img[crop])
        ax.set_title(f"forehead: {title}", fontsize=12)
    for ax in axes:
        ax.axis("off")
    version = subprocess.run([BLENDER, "--version"], capture_output=True, text=True).stdout.split("\n")[0].strip()
    fig.suptitle(f"spectralmesh export --model {Path(PICTURE_MODEL).name} --out rig.glb, opened in {version} "
                 "(Workbench render): shape keys in sigma units of the training codes", fontsize=13)
    fig.tight_layout()
    fig.savefig(PICTURE, dpi=80)
