"""The jobs behind ``spectralmesh pose fit`` and ``spectralmesh pose synth`` (:mod:`spectralmesh.apps.pose`).

``fit``: a pose map on the model's training split of a ``data anny`` set, scored on its test
split (:func:`spectralmesh.eval.pose.score_pose_map`: synthesis beside the ceiling and the floor,
the crease share, how much of each band's code the pose explains), written with its scores.
``synth``: meshes of the poses of pose files (bones by name, angles in degrees), in the training
data's units and the model's orientation.
"""
from __future__ import annotations

import time
from pathlib import Path
from typing import Callable

import numpy as np

from ..errors import SpectralMeshError
from ..metrics.scoring import LABELS, METRICS

SCORE_KEYS = (*((m, LABELS[m]) for m in METRICS),
              ("crease_share", "crease share"), ("crease_share_high", "(high band)"))


def dataset_of(model, data: str | Path | None) -> Path:
    """``data``, else the data set the model's prepared directory was made from."""
    if data is not None:
        return Path(data)
    from ..prepared import read_prepared_meta

    meta = read_prepared_meta(model.net.prepared_dir)
    d = meta.get("dataset")
    if not isinstance(d, str) or not Path(d).is_dir():
        raise SpectralMeshError(f"{model.path}: the data set it was prepared from ({d}) is not here; pass --data")
    return Path(d)


def fit(model_path: str | Path, out: str | Path, data: str | Path | None = None, kind: str = "ridge",
        seed: int = 0, overwrite: bool = False, log: Callable[[str], None] = print, feature_set: str = "auto") -> dict:
    """Fit, score and write a pose map; returns its pose_map.json content."""
    from ..apps.model import MeshModel
    from ..apps.pose import FEATURE_SETS, JSON_NAME, KINDS, TENSORS_NAME, auto_features, fit_pose_map, pose_data
    from ..eval.pose import score_pose_map
    from ..io.files import OutputDir

    if kind not in KINDS:
        raise SpectralMeshError(f"--kind {kind}: choose from {', '.join(KINDS)}")
    if feature_set != "auto" and feature_set not in FEATURE_SETS:
        raise SpectralMeshError(f"--features {feature_set}: choose from auto, {', '.join(FEATURE_SETS)}")
    model = MeshModel.load(model_path)
    if feature_set == "auto":
        feature_set = auto_features(model)
    dataset = dataset_of(model, data)
    od = OutputDir(out, overwrite=overwrite, inputs=[model_path, dataset])
    od.check([JSON_NAME, TENSORS_NAME])
    if Path(out).resolve() in {Path(model_path).resolve(), dataset.resolve()}:
        raise SpectralMeshError(f"--out {out}: is an input of this command; choose another folder")
    t0 = time.perf_counter()
    pd = pose_data(model, dataset)
    log(f"pose map ({kind}, {feature_set} features) of part {pd.factors['train'].part}: {len(pd.names['train'])} train, "
        f"{len(pd.names['val'])} val, {len(pd.names['test'])} test meshes; codes {model.code_sizes()}")
    pm = fit_pose_map(model, pd, kind=kind, seed=seed, log=log, feature_set=feature_set)
    fit_s = time.perf_counter() - t0
    scores = score_pose_map(pm, model, pd, "test")
    pm.meta.update(dataset=str(dataset.resolve()), fit_seconds=fit_s, scores=scores, frame=model.frame.motion)
    od.mkdir()
    pm.save(od.path)
    for line in score_lines(scores):
        log(line)
    log(f"wrote {od.path / JSON_NAME} and {TENSORS_NAME} ({fit_s:.1f} s)")
    return pm.meta


def score_lines(scores: dict) -> list[str]:
    """The scores as a small aligned table (the command's output)."""
    head = f"{'test (' + str(scores['n']) + ' unseen poses)':<28}" + "".join(f"{lab:>15}" for _, lab in SCORE_KEYS)
    lines = [head]
    for row, label in (("synthesis", f"synthesis ({scores['kind']})"), ("ceiling", "ceiling (reconstruction)"),
                       ("floor", "floor (mean shape, skinned)")):
        lines.append(f"{label:<28}" + "".join(f"{scores[row][k]:>15.4f}" for k, _ in SCORE_KEYS))
    lines.append("code explained by pose + phenotype (test R^2): "
                 + ", ".join(f"{b} {v:.3f}" for b, v in scores["code_r2"].items()))
    return lines


def synth(pose_map: str | Path, pose_files: list[str | Path], out: str | Path, fmt: str = "ply",
          overwrite: bool = False, log: Callable[[str], None] = print) -> list[Path]:
    """One mesh per pose file, in the training data's units (model orientation), named by its stem."""
    from ..apps.pose import PoseMap
    from ..data.poses import read_pose_file
    from ..io import write_mesh
    from ..io.files import OutputDir, unique_names

    if fmt not in ("ply", "obj"):
        raise SpectralMeshError(f"--format {fmt}: choose ply or obj")
    if not pose_files:
        raise SpectralMeshError("pose synth: give at least one pose file")
    pm = PoseMap.load(pose_map)
    spec = pm.spec
    angles, phen = zip(*(read_pose_file(p, spec) for p in pose_files))
    names = unique_names([Path(p).stem for p in pose_files])
    od = OutputDir(out, overwrite=overwrite, inputs=[pose_map, *pose_files])
    paths = od.plan([f"{n}.{fmt}" for n in names])
    model = pm.load_model()
    A = model.decode(pm.predict(np.stack(angles), np.stack(phen)))
    V = model.to_data_units(A)
    od.mkdir()
    for p, v in zip(paths, V):
        write_mesh(p, v, model.faces)
    log(f"wrote {len(paths)} mesh{'es' if len(paths) != 1 else ''} of part {spec.name} ({pm.kind} pose map) to {od.path}"
        " (training data's units, model orientation)")
    return paths
