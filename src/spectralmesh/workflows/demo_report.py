"""Figures, metrics and the self-contained HTML report of the demo (paper Figures 4-5, 9-10)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..apps.disentangle import single_band_reference
from ..apps.model import MeshModel
from ..io.files import write_json
from ..metrics import l1_error
from ..metrics.scoring import LABELS, METRICS, score_reconstructions
from ..metrics.scoring import NOTE as SCORE_NOTE
from ..prepared import load_aligned, read_prepared_meta
from ..report import HtmlReport, plot_loss_curves
from .figures import TILE, scaled


def split_metrics(model: MeshModel, prepared: Path) -> dict[str, dict]:
    """Mean L1 (x1e-3), DAME* and |Δθ| (x1e-2) of reconstructions of the train and test splits."""
    out = {}
    for split in ("train", "test"):
        A = load_aligned(prepared, split)
        s = score_reconstructions(model.reconstruct(A), A, model.faces)
        out[split] = {k: s[k] for k in (*METRICS, "n")}
    return out


CLOSED_FORM = "closed form (train --preset pca)"
_REC_HEAD = ["model"] + [f"{s} {LABELS[m]}" for s in ("train", "test") for m in METRICS]
_SWAP_NOTE = ("Test pairs (A, B): decode [Z_high(B) | Z_low(A)] and compare with the generator's mesh of A's identity "
              "and expression with B's wrinkles and pores; beside it the reconstruction error of that true mesh; "
              "leakage: the other band's change when one band's code is swapped, relative to swapping that band's "
              "own code (0 = none); detail transferred: the share of the true change T - A that the swap adds to A's "
              "reconstruction (1 = the detail moved exactly, 0 = not at all).")
_SWAP_HEAD = ["model", f"swap {LABELS['l1_x1e3']}", f"swap {LABELS['dame_x1e2']}", "rec. of truth L1", "rec. of truth DAME*",
              "detail transferred", "leak high→low", "leak low→high"]


def _rec_row(label: str, sm: dict) -> list:
    return [label] + [sm[s][k] for s in ("train", "test") for k in METRICS]


def _swap_rows(cfg, prepared: Path, labelled: dict[str, MeshModel]) -> tuple[list, dict]:
    """Band swaps of the test pairs against the generator's truth, one row per model."""
    from ..eval.swap import band_swap_scores
    from ..prepared import split_names

    names = split_names(prepared, "test")
    rows, swaps = [], {}
    for key, (label, m) in labelled.items():
        r = band_swap_scores(m, Path(cfg.out) / "data", names)
        swaps[key] = r
        rows.append([label, r["swap"]["l1_x1e3"], r["swap"]["dame_x1e2"],
                     r["reconstruct_truth"]["l1_x1e3"], r["reconstruct_truth"]["dame_x1e2"],
                     "—" if r["detail_transferred"] is None else r["detail_transferred"],
                     r["leak_high_to_low"], r["leak_low_to_high"]])
    return rows, swaps


def _header(cfg, prepared: Path, preset: str) -> tuple[HtmlReport, str]:
    from ..prepared import describe_bands

    """The report with its title and data line; and the high band's DR normalisation (per vertex or channel)."""
    meta = read_prepared_meta(prepared)
    high = next((b for b in meta["bands"] if b["name"] == "high"), None)
    norm = "per vertex" if high and high.get("options", {}).get("per_vertex") else "per channel"
    kind = "multi-frequency ICT-FaceKit" if getattr(cfg, "data", "ict") == "ict-multi" else "ICT-FaceKit"
    rep = HtmlReport(f"spectralmesh demo: Deep Spectral Meshes on {meta['n_meshes']} {kind} heads")
    rep.text(f"Dataset: {meta['n_meshes']} {kind} heads ({meta['n_vertices']} vertices, {meta['n_faces']} triangles), "
             f"split {', '.join(f'{s} {len(v)}' for s, v in meta['splits'].items())}; k = {meta['k']}; "
             f"training preset {preset}; bands: {describe_bands(meta)}. {SCORE_NOTE}")
    return rep, norm


def write_closed_form_report(cfg, prepared: Path, closed: Path) -> Path:
    """The demo's first result (``report_closed_form.html``), written before any network trains: the
    closed-form model (``train --preset pca``, the reference every network is measured against):
    reconstruction metrics, test reconstructions, and on an ict-multi set the band swaps."""
    from ..render import Framing, figure_reconstruction_rows

    out = Path(cfg.out)
    figs = out / "figures"
    figs.mkdir(parents=True, exist_ok=True)
    model = MeshModel.load(closed)
    tile = scaled(TILE, cfg.tile_scale)
    rep, _ = _header(cfg, prepared, "pca (closed form, no training steps)")
    rep.text("The first result of the demo: the closed-form model of the prepared data. The networks are "
             f"training now; report.html shows them beside this model. Explore it: "
             f"spectralmesh studio --model {closed}", cls="note")
    sm = split_metrics(model, prepared)
    results = {"model": str(closed), "metrics": sm}
    rep.heading("Reconstruction (paper 7.1)")
    rep.table(_REC_HEAD, [_rec_row(CLOSED_FORM, sm)], fmt="{:.3f}")
    test = load_aligned(prepared, "test")
    R = model.reconstruct(test)
    order = np.argsort(l1_error(R, test))
    pick = [int(order[-1]), int(order[len(order) // 2]), int(order[0])]
    fr = Framing.from_meshes([test[i] for i in pick], view="three_quarter", aspect=tile[0] / tile[1])
    figure_reconstruction_rows(test[pick], {"closed form": R[pick]}, model.faces, framing=fr,
                               size=tile, row_labels=["worst", "median", "best"], title="test reconstructions",
                               path=figs / "reconstructions_closed_form.png")
    rep.heading("Test reconstructions")
    rep.image(figs / "reconstructions_closed_form.png", "Ground truth, reconstruction, per-vertex L1, per-vertex DAME.")
    if getattr(cfg, "data", "ict") == "ict-multi":
        rep.heading("Band swap against the truth (detail transfer)")
        rep.text(_SWAP_NOTE, cls="note")
        rows, swaps = _swap_rows(cfg, prepared, {"closed form": (CLOSED_FORM, model)})
        rep.table(_SWAP_HEAD, rows, fmt="{:.3f}")
        results["band_swap"] = swaps
    write_json(out / "results_closed_form.json", results)
    return rep.write(out / "report_closed_form.html")


def write_demo_report(cfg, prepared: Path, runs: dict[float, Path], single: Path, closed: Path | None = None) -> Path:
    from ..render import Framing, figure_reconstruction_rows

    out = Path(cfg.out)
    figs = out / "figures"
    figs.mkdir(parents=True, exist_ok=True)
    models = {g: MeshModel.load(r) for g, r in runs.items()}
    ref_model = MeshModel.load(single)
    closed_model = MeshModel.load(closed) if closed is not None else None
    tile = scaled(TILE, cfg.tile_scale)
    test = load_aligned(prepared, "test")
    F = next(iter(models.values())).faces
    preset = next(iter(models.values())).net.config.get("preset_description", cfg.preset)
    rep, norm = _header(cfg, prepared, preset)

    # ---- metrics
    results = {"timings": cfg.timings, "preset": preset, "dr_normalisation": norm, "models": {}}
    rows = []
    listed = [(f"spectral, gamma={g:g}", m, prepared) for g, m in models.items()]
    listed += [(CLOSED_FORM, closed_model, prepared)] if closed_model is not None else []
    listed += [(f"single-band VAE ({cfg.single_reference}, Z=64)", ref_model, Path(cfg.out) / "prepared_single")]
    for label, m, prep in listed:
        sm = split_metrics(m, prep)
        results["models"][label] = sm
        rows.append(_rec_row(label, sm))
    rep.heading("Reconstruction (paper 7.1)")
    rep.table(_REC_HEAD, rows, fmt="{:.3f}")

    # ---- loss curves
    csvs = {f"gamma={g:g}": r / "losses.csv" for g, r in runs.items() if (r / "losses.csv").is_file()}
    if (single / "losses.csv").is_file():
        csvs["single"] = single / "losses.csv"
    if csvs:
        p = plot_loss_curves(csvs, figs / "losses.png", title="training (solid) and validation (dashed) L1 per band")
        rep.image(p, "Per-epoch losses (L1 in physical feature units; log scale).")

    # ---- reconstructions of test meshes: worst, median, best by gamma=1 L1
    g0 = next(iter(models))
    R0 = models[g0].reconstruct(test)
    order = np.argsort(l1_error(R0, test))
    pick = [int(order[-1]), int(order[len(order) // 2]), int(order[0])]
    recs = {f"gamma={g:g}": m.reconstruct(test[pick]) for g, m in models.items()}
    recs["single"] = ref_model.reconstruct(test[pick])
    fr = Framing.from_meshes([test[i] for i in pick], view="three_quarter", aspect=tile[0] / tile[1])
    p = figure_reconstruction_rows(test[pick], recs, F, framing=fr, size=tile,
                                   row_labels=["worst", "median", "best"], title="test reconstructions",
                                   path=figs / "reconstructions.png")
    rep.heading("Test reconstructions (like Figures 4-5)")
    rep.image(figs / "reconstructions.png", "Ground truth, then per model: reconstruction, per-vertex L1, per-vertex DAME.")

    # ---- interpolation grids (eq. 10), eq. 11, band edits (Figure 10)
    from .figures import disentanglement_rows, diversity_rows, edit_figures, interpolation_figures

    labelled = {f"gamma = {g:g}": m for g, m in models.items()}
    rep.heading("Multi-frequency interpolation (eq. 10, Figure 9)")
    A, B = test[pick[1]], test[pick[0]]
    for path, caption in interpolation_figures(labelled, A, B, cfg.grid_steps, figs, tile):
        rep.image(path, caption)
    rep.heading("Band edits (Figure 10): one band's code resampled, the other kept")
    for path, caption in edit_figures(labelled, A, cfg.edit_columns, cfg.seed, figs, tile):
        rep.image(path, caption)

    # ---- disentanglement, measured
    rep.heading("Disentanglement, measured")
    rep.text("For random edits of one band's code (drawn anew), the share of the output change's "
             "M-norm energy that falls in the other spectral band (eq. 5 split at k). 0 = perfectly disentangled. "
             "The single-band VAE's 64-dim code is cut into two 32-dim halves as a reference.", cls="note")
    subset = test[: min(len(test), 8)]
    drows, dis = disentanglement_rows({f"spectral gamma={g:g}": m for g, m in models.items()}, subset,
                                      cfg.n_edits, cfg.seed)
    pipe = next(iter(models.values())).pipeline
    half = {b: next(iter(models.values())).code_size(b) for b in next(iter(models.values())).bands}
    d = single_band_reference(ref_model, subset, pipe, half, n_edits=cfg.n_edits, seed=cfg.seed)
    dis["single"] = d
    for b, r in d.items():
        drows.append(["single-band VAE", f"code half '{b}'", r["leak_mean"], r["share_std"][b], r["rms_change"]])
    rep.table(["model", "edited", "energy share in the other band", "std", "RMS change (cube units)"], drows, fmt="{:.4f}")
    results["disentanglement"] = dis

    if getattr(cfg, "data", "ict") == "ict-multi":
        rep.heading("Band swap against the truth (detail transfer)")
        rep.text(_SWAP_NOTE, cls="note")
        labelled_swaps = {f"gamma={g:g}": (f"spectral gamma={g:g}", m) for g, m in models.items()}
        if closed_model is not None:
            labelled_swaps["closed form"] = (CLOSED_FORM, closed_model)
        srows, swaps = _swap_rows(cfg, prepared, labelled_swaps)
        rep.table(_SWAP_HEAD, srows, fmt="{:.3f}")
        results["band_swap"] = swaps

    rep.heading("Samples: variety")
    vrows, div = diversity_rows({**labelled, "single-band VAE": ref_model}, load_aligned(prepared, "train"),
                                seed=cfg.seed)
    rep.text("Mean L1 (cube units x1e-3) from the training mean shape: real training meshes; samples with codes "
             "from the training codes' Gaussian (what `sample` draws); samples from the prior N(0, I); and the "
             "spread of the fitted samples around their own mean.", cls="note")
    rep.table(["model", "data", "samples (fitted)", "samples (prior)", "spread (fitted)"], vrows, fmt="{:.3f}")
    results["diversity"] = div

    rep.heading("Timings")
    rep.table(["step", "seconds"], [[k, v] for k, v in cfg.timings.items()], fmt="{:.1f}")
    write_json(out / "results.json", results)
    return rep.write(out / "report.html")
