"""``spectralmesh export``: a model as a blend-shape rig file, and how far the rig is from the model.

:func:`export_model` checks everything first (the format and its library, the model, ``--out``,
the codes, the bands), builds the rig (:func:`spectralmesh.apps.export.build_rig`), measures it
(:func:`measure_rig`) and writes one file whose metadata holds the measurement.

:func:`measure_rig` scores, on the training and test meshes of the model's prepared directory
(``config.json: training.prepared``), the rig at the weights of each mesh's code against the
model's own reconstruction of it (``decode(encode(A))``): L1 (x1e-3, the [-1, 1] model frame) and
DAME* (x1e-2), the scores of every table of the package (``metrics.scoring``). For the closed-form
model they are at float32 rounding (the rig *is* the model); for a network model they are the
graph residual the rig leaves out. Beside them: the model's and the rig's scores against the
meshes themselves.
"""
from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np

from ..errors import SpectralMeshError

FORMAT = "spectralmesh-rig"
#: the prepared splits the rig is measured on (its fit on the training meshes, then unseen ones;
#: a prepared directory's validation split is not scored)
MEASURED_SPLITS = ("train", "test")


def measure_rig(model, rig, splits=MEASURED_SPLITS) -> dict:
    """Per split {"n", "rig_vs_model", "model_vs_meshes", "rig_vs_meshes"} (each L1 x1e3, DAME* x1e2),
    or {"skipped": why} when the model's prepared directory is not where it was trained."""
    from ..metrics.scoring import score_reconstructions
    from ..prepared import load_prepared_split, prepared_dir_of

    prep = prepared_dir_of(model)
    if prep is None or not (prep / "features.safetensors").is_file():
        return {"skipped": f"the model's training meshes are not at {prep} (config.json: training.prepared); "
                           "the rig's distance from the model was not measured"}
    s = model.frame.scale
    out: dict = {"prepared": str(prep)}

    def score(R, A):
        r = score_reconstructions(R * s, A * s, model.faces)
        return {"l1_x1e3": r["l1_x1e3"], "dame_x1e2": r["dame_x1e2"]}

    for split in splits:
        try:
            A = load_prepared_split(prep, split)
        except SpectralMeshError:
            continue
        codes = model.encode(A)
        truth = model.to_data_units(A)
        mine = model.to_data_units(model.decode(codes))
        W = rig.weights_of(codes)
        R = rig.evaluate(W)
        out[split] = {"n": int(len(A)), "rig_vs_model": score(R, mine), "model_vs_meshes": score(mine, truth),
                      "rig_vs_meshes": score(R, truth)}
    return out


def _inputs(model_dir: Path, codes: str | Path | None, model) -> list[Path]:
    """Every file the command reads: never its output."""
    from ..prepared import prepared_dir_of

    files = [p for p in Path(model_dir).rglob("*") if p.is_file()]
    prep = prepared_dir_of(model)
    if prep is not None:
        files.append(prep / "features.safetensors")
    return files + ([Path(codes)] if codes is not None else [])


def describe(rig, measured: dict) -> list[str]:
    """What the rig is and how far it is from the model, in lines for the terminal."""
    info = rig.info
    per_band = ", ".join(f"{b} {r['shapes']}" for b, r in info["bands"].items())
    n_codes = rig.band_of.count("codes")
    src = {"linear-path": "the linear path of each band (mean + W_d z)",
           "decoder": "the whole decoder, linearised at the training codes' mean"}[info["source"]]
    lines = [f"rig: {rig.n_targets} shapes ({per_band}{f', {n_codes} of given codes' if n_codes else ''}); "
             f"{info['weight_unit']}; from {src}"]
    for b, r in info["bands"].items():
        zero = f", {r['zero_shapes']} zero (elements the training codes do not use)" if r["zero_shapes"] else ""
        how = "exact (affine in its code)" if r["exact"] else "linearised at the mean (not affine in its code)"
        lines.append(f"  band {b} ({r['representation']}): {how}; largest deviation from what it linearises at "
                     f"{info['probes_per_band']} random weight sets {r['probe_relative']:.2e} of the mesh size{zero}")
    if info["exact"]:
        lines.append("  the rig is the model: at any weights it equals `spectralmesh decode` of the codes mean + the sum "
                     "of weight x sigma x principal direction (float32 rounding)")
    elif not info["closed_form"] and info["source"] == "linear-path":
        lines.append("  the graph networks' residual is not in the rig (not linear in the code)")
    if "skipped" in measured:
        lines.append(f"  {measured['skipped']}")
    for split in MEASURED_SPLITS:
        m = measured.get(split)
        if m:
            r, mm = m["rig_vs_model"], m["model_vs_meshes"]
            lines.append(f"  {split} ({m['n']} mesh{'es' * (m['n'] != 1)}): rig vs the model's reconstructions L1 {r['l1_x1e3']:.3g} x1e-3, "
                         f"DAME* {r['dame_x1e2']:.3g} x1e-2 (the model vs the meshes: L1 {mm['l1_x1e3']:.4g} x1e-3, "
                         f"DAME* {mm['dame_x1e2']:.4g} x1e-2)")
    return lines


def export_model(model_dir: str | Path, out: str | Path, fmt: str | None = None, codes: str | Path | None = None,
                 bands: list[str] | None = None, source: str = "auto", overwrite: bool = False,
                 json_out: str | Path | None = None, log: Callable[[str], None] = print) -> dict:
    """Write the rig of the model at ``model_dir`` to ``out`` (module docstring); returns the
    metadata written into the file (and, with ``json_out``, into that JSON file too). Bad input is
    refused before anything is written."""
    from ..apps.codes_io import load_codes_with_pose
    from ..apps.export import build_rig, check_bands, format_of, get_writer, rig_function, write_rig
    from ..apps.model import MeshModel
    from ..io.files import output_file

    from ..apps.export import EXPORT_FORMATS

    out = Path(out)
    if fmt is not None and fmt not in EXPORT_FORMATS:
        raise SpectralMeshError(f"--format {fmt}: unknown export format (choose from {', '.join(EXPORT_FORMATS.names())})")
    cls = get_writer(fmt) if fmt is not None else get_writer(format_of(out))
    cls.check_available()
    model = MeshModel.load(model_dir)
    inputs = _inputs(model_dir, codes, model)
    for option, target in (("--out", out), ("--json", json_out)):
        if target is not None and Path(target).resolve().is_relative_to(Path(model_dir).resolve()):
            raise SpectralMeshError(f"{option} {target}: inside the model folder {model_dir}, which this command reads; "
                                    "write the rig outside it")
    path = output_file(out, overwrite=overwrite, inputs=inputs)
    cls.check_path(path)
    if json_out is not None:
        json_out = output_file(json_out, overwrite=overwrite, option="--json", inputs=inputs)
        if json_out.suffix.lower() != ".json":
            raise SpectralMeshError(f"--json {json_out}: must end in .json")
        if Path(json_out).resolve() == path.resolve():
            raise SpectralMeshError(f"--json {json_out}: is --out as well; choose another name")
    given, names = None, None
    if codes is not None:
        given, names, _ = load_codes_with_pose(codes, model.code_sizes())
    bands = check_bands(model, bands)
    rig_function(model, source)  # a source the model cannot give is refused before the work
    rig = build_rig(model, bands=bands, source=source, codes=given, code_names=names)
    measured = measure_rig(model, rig)
    meta = {"format": FORMAT, "version": 1, "model": str(Path(model_dir)), "preset": model.preset,
            "model_bands": model.bands, "bands": bands, "targets": rig.names,
            "code_mean": {b: rig.mean[b] for b in model.bands}, "code_axes": {b: rig.axes[b] for b in model.bands},
            "code_sigma": {b: rig.sigma[b] for b in model.bands},
            "rig": rig.info, "measured": measured}
    if codes is not None:
        meta["codes_file"] = str(codes)
    for line in describe(rig, measured):
        log(line)
    write_rig(rig, path, meta, fmt=cls.name)
    log(f"wrote {path} ({cls.name}, {rig.n_targets} shapes, {len(rig.base)} vertices)")
    if json_out is not None:
        from ..io.files import write_json

        write_json(json_out, {**meta, "file": str(path)})
        log(f"wrote {json_out} (what the rig is and its measured distance from the model)")
    return meta
