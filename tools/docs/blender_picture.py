"""The README's picture of an exported rig in Blender, docs/export_blender.png (docs tooling, not the product).

    python -m tools.docs.blender_picture --model runs/abl/runs/pca_eh --out docs/export_blender.png

Reads a model folder (the README's picture: the ablation's closed-form ``pca_eh`` on multi300),
exports its blend-shape rig (``spectralmesh.apps.export``, glTF) into a scratch folder and has
Debian's ``blender`` (headless, ``tests/apps/export/blender_rig.py`` through the export tests' kit
``tests/apps/export/blender_kit.py``) open it three times and render it (Workbench): the mean,
``low_00`` at +2 sigma, then ``high_02`` at +3 sigma on top. Each render's evaluated mesh is checked
against the model's decode of those codes, as tests/apps/export/test_export_blender.py does.
Writes ``--out``: the three renders and two close-ups of the forehead in one PNG (replaced if there).
Without ``blender`` on the PATH, or without the model folder, one line and exit 2.
"""
from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from spectralmesh.errors import SpectralMeshError

ROOT = Path(__file__).resolve().parents[2]
PROG = "python -m tools.docs.blender_picture"
#: the shape keys set in the picture: (title, {key: weight}), each render on top of the mean
LOW, HIGH = "low_00", "high_02"
SETS = (("Basis (the mean)", {}), (f"{LOW} = 2", {LOW: 2.0}), (f"{LOW} = 2, {HIGH} = 3", {LOW: 2.0, HIGH: 3.0}))


def _kit():
    """tests/apps/export/blender_kit.py: how the export tests run Blender on a rig."""
    where = str(ROOT / "tests" / "apps" / "export")
    if where not in sys.path:
        sys.path.insert(0, where)
    import blender_kit

    return blender_kit


def picture(model_dir: str | Path, out: str | Path, blender: str) -> Path:
    """Render the rig of ``model_dir`` in ``blender`` with each of :data:`SETS` and write the figure to
    ``out``; a render whose mesh is not the model's decode raises RuntimeError."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from spectralmesh.apps.export import build_rig, write_rig
    from spectralmesh.apps.model import MeshModel

    kit = _kit()
    m = MeshModel.load(model_dir)
    rig = build_rig(m)
    missing = [k for _, w in SETS for k in w if k not in rig.names]
    if missing:
        raise SpectralMeshError(f"--model {model_dir}: its rig has no shape key {missing[0]}")
    images = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        glb = write_rig(rig, tmp / "rig.glb", {"rig": rig.info})
        for i, (title, w) in enumerate(SETS):
            got = kit.run_blender(glb, w, tmp / f"{i}.npz", render=tmp / f"{i}.png", blender=blender)
            want = kit.model_mesh(m, rig, w)
            err = float(np.abs(got["vertices"] - want).max() / np.ptp(want, axis=0).max())
            if err >= 2e-6:  # float32 through glTF and Blender
                raise RuntimeError(f"{title}: Blender's mesh is {err:.2g} (of the mesh's size) from the model's decode")
            images.append(plt.imread(tmp / f"{i}.png"))
    h, w_ = images[0].shape[:2]
    crop = (slice(int(0.17 * h), int(0.42 * h)), slice(int(0.30 * w_), int(0.70 * w_)))  # the forehead
    fig, axes = plt.subplots(1, 5, figsize=(20, 4.7), gridspec_kw={"width_ratios": [1, 1, 1, 1.45, 1.45]})
    for ax, img, (title, _) in zip(axes, images, SETS):
        ax.imshow(img)
        ax.set_title(title, fontsize=12)
    for ax, img, (title, _) in zip(axes[3:], images[1:], SETS[1:]):
        ax.imshow(img[crop])
        ax.set_title(f"forehead: {title}", fontsize=12)
    for ax in axes:
        ax.axis("off")
    version = subprocess.run([blender, "--version"], capture_output=True, text=True).stdout.split("\n")[0].strip()
    fig.suptitle(f"spectralmesh export --model {Path(model_dir).name} --out rig.glb, opened in {version} "
                 "(Workbench render): shape keys in sigma units of the training codes", fontsize=13)
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=80)
    plt.close(fig)
    return out


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n")[0])
    ap.add_argument("--model", required=True, help="the model folder whose rig is rendered")
    ap.add_argument("--out", required=True, help="the PNG to write (docs/export_blender.png)")
    return ap


def main(argv: list[str] | None = None) -> int:
    a = parser().parse_args(argv)
    blender = shutil.which("blender")
    try:
        if not Path(a.model).is_dir():
            raise SpectralMeshError(f"--model {a.model}: no such model folder")
        if blender is None:
            raise SpectralMeshError("blender not found on the PATH: apt-get install blender python3-numpy")
        print(f"wrote {picture(a.model, a.out, blender)}")
    except SpectralMeshError as e:
        print(f"spectralmesh: error: {e}", file=sys.stderr)
        return 2
    except RuntimeError as e:  # Blender failed (blender_kit.run_blender), or its mesh is not the model's
        print(f"spectralmesh: error: {str(e).splitlines()[0]}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
