"""Blender on an exported rig (importable as ``blender_kit``): the system ``blender``, headless,
runs ``blender_rig.py`` on a .glb with some shape keys set and returns its evaluated mesh in the
rig's frame. Shared by test_export_blender.py and ``python -m tools.docs.blender_picture``."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np

BLENDER = shutil.which("blender")
SCRIPT = Path(__file__).with_name("blender_rig.py")
#: why Blender cannot run here, where it cannot
MISSING = "Blender not found: apt-get install blender python3-numpy (.ci/run does this in CI)"


def blender_frame_to_gltf(V: np.ndarray) -> np.ndarray:
    """Blender's importer turns glTF's Y up into Blender's Z up: glTF (x, y, z) is Blender (x, -z, y)."""
    return np.stack([V[:, 0], V[:, 2], -V[:, 1]], axis=1)


def run_blender(glb: Path, weights: dict, out: Path, render: Path | None = None, blender: str | None = None) -> dict:
    """Blender's evaluated mesh of ``glb`` with the shape keys ``weights`` ({name: value}) set, its
    base mesh, key names and object matrix (``out``: its .npz; with ``render``, a Workbench render
    to that PNG). A failed run raises RuntimeError with the end of Blender's output."""
    wf = out.with_suffix(".json")
    wf.write_text(json.dumps(weights))
    cmd = [blender or BLENDER, "-b", "--factory-startup", "--python-exit-code", "3", "--python", str(SCRIPT), "--",
           str(glb), str(wf), str(out)] + ([str(render)] if render else [])
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON")}  # Blender's own Python
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=180, env=env)
    if r.returncode != 0 or not out.is_file():
        raise RuntimeError(f"blender failed ({r.returncode}): {r.stdout[-2000:]} {r.stderr[-2000:]}")
    z = np.load(out)
    return {"vertices": blender_frame_to_gltf(z["vertices"]), "base": blender_frame_to_gltf(z["base"]),
            "names": [str(n) for n in z["names"]], "world": z["world"]}


def model_mesh(model, rig, weights: dict) -> np.ndarray:
    """What Blender's mesh must be: the model's decode of the codes the rig's ``weights`` stand for,
    in the training data's units."""
    W = np.array([weights.get(n, 0.0) for n in rig.names])
    return model.to_data_units(model.decode(rig.codes_of(W[None])))[0]
