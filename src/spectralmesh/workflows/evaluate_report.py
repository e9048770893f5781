"""report.md for ``evaluate``: Table-3-like and Table-4-like tables, Pareto plot, render rows.

Every table says which preset, DR normalisation and DAME variant produced it.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..eval.pareto import pareto_front, scatter_pareto
from ..metrics.scoring import METRICS, cell, heading
from ..metrics.scoring import NOTE as SCORE_NOTE

SHORT = {"ours": "Ours", "ours_g04": "Ours γ0.4", "dr_norm": "DR", "dr_norm_vertex": "DR per-vertex",
         "euclidean_std": "Eucl. Std.", "euclidean": "Eucl.", "dr": "DR raw", "pca64": "PCA",
         "spiralnet": "SpiralNet++", "neural3dmm": "Neural 3DMM", "feastnet": "FeaStNet"}
ARCHS = ("spiralnet", "neural3dmm", "feastnet")
#: the paper's Table 2 (different data: for reference only): train L1, train DAME, test L1, test DAME
PAPER_TABLE2 = {
    "FaceWarehouse": {"Ours": (0.91, 1.10, 6.27, 1.29), "Mesh Autoencoder": (2.54, 5.27, 5.33, 5.50),
                      "SpiralNet++": (1.21, 6.06, 4.69, 5.63), "Neural 3DMM": (1.58, 4.84, 4.02, 4.46),
                      "FeaStNet": (1.92, 6.81, 8.17, 6.30)},
    "Facsimile": {"Ours": (1.61, 2.76, 6.42, 3.17), "Mesh Autoencoder": (2.60, 6.04, 8.32, 5.81),
                  "SpiralNet++": (1.35, 5.35, 6.38, 4.87), "Neural 3DMM": (1.71, 3.84, 5.95, 3.81),
                  "FeaStNet": (2.02, 5.30, 9.07, 5.35)},
}


def swap_words(dataset) -> str:
    """What "A with B's detail" is for the data set's generator (its factor set's words)."""
    from ..data.factor_sets import factor_set

    fs = factor_set(dataset)
    return fs.swap_words if fs is not None else "A with B's detail"


def _table(rows: list[list[str]], header: list[str]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def _cells(d: dict, splits: tuple[str, ...]) -> list[str]:
    return [cell(d["splits"][s].get(m, float("nan"))) for s in splits for m in METRICS]


def _header(first: str, splits: tuple[str, ...]) -> list[str]:
    return [first] + [f"{s} {heading(m, markdown=True)}" for s in splits for m in METRICS]


def write_eval_report(cfg, results: dict, summary: dict, apps: dict | None = None, *, prepared_of) -> Path:
    # prepared_of(out, variant): where a variant's prepared directory is (evaluate.prepared_dir)
    from ..io.files import atomic_write_text

    out = Path(cfg.out)
    labels = [d["label"] for d in results.values()]
    t3 = [[d["label"]] + _cells(d, ("train", "test")) for d in results.values()]
    nets = {v: d for v, d in results.items() if v != "pca64"}
    sched = sorted({f"{d.get('epochs')} epochs / {d.get('steps')} steps" for d in nets.values()})
    from ..prepared import META, describe_bands, read_prepared_meta

    bands = sorted({describe_bands(read_prepared_meta(prepared_of(out, v))) for v in results
                    if (Path(prepared_of(out, v)) / META).is_file()})
    md = [f"# Reconstruction comparison on `{Path(cfg.dataset).name}`", "",
          f"Preset **{summary['preset']}** ({', '.join(sched) or 'no networks'}); k = {cfg.k}; seed {cfg.seed}; "
          f"bands of the variants: {' | '.join(bands) or 'none'}. {SCORE_NOTE} "
          "Means over the meshes of each split.", "",
          "## Table 3 (train / test)", "", _table(t3, _header("method", ("train", "test"))), ""]
    chosen = [f"{d['label']}: epoch {d['selected_epoch']} of {d.get('epochs')}" for d in nets.values()
              if d.get("selected_epoch") is not None]
    if chosen:
        md += ["Each network is the state of its best validation epoch, its start (epoch 0) included "
               "(`spectralmesh.train.selection`): " + "; ".join(chosen) + ".", ""]
    if "pca64" in results:
        c = results["pca64"].get("components")
        md += [f"PCA has {c} components" + (" (the training set has fewer than 65 meshes, so it reproduces every "
                                            "training mesh exactly)" if c is not None and c < 64 else "") + ".", ""]
    if any(v in results for v in ARCHS):
        md += _table2_md(results)
    groups = [("dr", "dr_norm", "dr_norm_vertex"), ("euclidean", "euclidean_std")]
    t4 = [[results[v]["label"]] + _cells(results[v], ("train", "val")) for g in groups for v in g if v in results]
    if t4:
        md += ["## Table 4 ablation (train / validation)", "", _table(t4, _header("representation", ("train", "val"))), ""]
    l1 = [d["splits"]["test"]["l1_x1e3"] for d in results.values()]
    dm = [d["splits"]["test"]["dame_x1e2"] for d in results.values()]
    is_net = [v != "pca64" for v in results]
    short = [SHORT.get(v, v) for v in results]
    scatter_pareto(short, l1, dm, out / "pareto_test.png", title=f"test: L1 vs DAME* ({summary['preset']})",
                   subset=is_net, subset_label="front of the networks (paper's comparison)")
    l1t = [d["splits"]["train"]["l1_x1e3"] for d in results.values()]
    dmt = [d["splits"]["train"]["dame_x1e2"] for d in results.values()]
    scatter_pareto(short, l1t, dmt, out / "pareto_train.png", title=f"train: L1 vs DAME* ({summary['preset']})",
                   subset=is_net, subset_label="front of the networks (paper's comparison)")
    front = [labels[i] for i in pareto_front(np.stack([l1, dm], 1))]
    idx = np.nonzero(is_net)[0]
    net_front = [labels[idx[i]] for i in pareto_front(np.stack([l1, dm], 1)[idx])] if len(idx) else []
    md += ["## Pareto front (test, L1 vs DAME*)", "", "![test](pareto_test.png) ![train](pareto_train.png)", "",
           "On the test front: " + ", ".join(front) + ".",
           "Among the networks alone (the paper's comparison): " + ", ".join(net_front) + ".", ""]
    # No try/except: the renderer never fails for want of OpenGL (render_mesh falls back to the numpy
    # rasteriser, render/backends.py), so an error here is a bug and must be seen (one once hid a NameError).
    md += _render_rows(cfg, results, prepared_of)
    if apps:
        md += _applications_md(out, apps, cfg.dataset)
    p = out / "report.md"
    atomic_write_text(p, "\n".join(md) + "\n")
    return p


def _render_rows(cfg, results: dict, prepared_of) -> list[str]:
    from ..apps.model import MeshModel
    from ..eval.pca import PCAModel
    from ..prepared import load_aligned
    from ..render import Framing, figure_reconstruction_rows

    out = Path(cfg.out)
    ref = "ours" if "ours" in results else next(iter(results))
    per = np.asarray(results[ref]["splits"]["test"]["per_mesh_l1_x1e3"])
    if per.size == 0:
        return ["(no render rows: the test split is empty)", ""]
    order = np.argsort(per)
    pick = [int(order[-1]), int(order[len(order) // 2])]
    prep = prepared_of(out, ref)
    A = load_aligned(prep, "test")[pick]
    recs, F = {}, None
    for v, d in results.items():
        if v == "pca64":
            train = load_aligned(out / "prepared" / "euclidean", "train")
            recs[SHORT["pca64"]] = PCAModel.fit(train, 64).reconstruct(A)
            continue
        m = MeshModel.load(d["run"])
        F = m.faces
        recs[SHORT.get(v, v)] = m.reconstruct(A)
    if F is None:
        return []
    from .figures import scaled

    tile = scaled((200, 240), cfg.tile_scale)
    fr = Framing.from_meshes(list(A), view="three_quarter", aspect=tile[0] / tile[1])
    figure_reconstruction_rows(A, recs, F, framing=fr, size=tile, show_l1=False, show_dame=True,
                               row_labels=["worst test", "median test"], title="test reconstructions and DAME*",
                               path=out / "render_rows.png")
    return ["## Worst and median test meshes (by our L1)", "", "![renders](render_rows.png)", ""]


def _fmt(v) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def _tau(r: dict) -> str:
    t = r.get("detail_transferred")  # absent in results written before it existed
    return "—" if t is None else f"{t:.3f}"


def _applications_md(out: Path, apps: dict, dataset) -> list[str]:
    md = []
    if "band_swap" in apps:
        rows = []
        for label, r in apps["band_swap"].items():
            rows.append([label] + [cell(r["swap"][m]) for m in METRICS]
                        + [cell(r["reconstruct_truth"][m]) for m in METRICS]
                        + [cell(r["reconstruct_A"]["l1_x1e3"]), _tau(r), f"{r['leak_high_to_low']:.3f}",
                           f"{r['leak_low_to_high']:.3f}"])
        n = next(iter(apps["band_swap"].values()))["n"]
        md += ["## Band swap against the truth (issue 12)", "",
               f"{n} test pairs (A, B): decode [Z_high(B) | Z_low(A)] and compare with the generator's mesh of "
               f"{swap_words(dataset)}. Next to it: the reconstruction error of that "
               "true mesh itself (what a perfect swap would still cost) and of A. Leakage: the other band's change "
               "(M-norm) when one band's code is swapped, relative to swapping the other band's own code (0 = none). "
               "Detail transferred: the share of the true change T - A that the swap adds to A's reconstruction, "
               "along that change (1 = the detail moved exactly, 0 = not at all; eval/swap.py).", "",
               _table(rows, ["model"] + [f"swap {heading(m, markdown=True)}" for m in METRICS]
                      + [f"rec. of truth {heading(m, markdown=True)}" for m in METRICS]
                      + [f"rec. of A {heading('l1_x1e3')}", "detail transferred", "leak high→low", "leak low→high"]), ""]
    if apps.get("disentanglement_rows"):
        md += ["## Disentanglement, energy shares", "",
               "Random edits of one band's code: the share of the change's M-norm energy in the other band.", "",
               _table([[r[0], r[1]] + [_fmt(x) for x in r[2:]] for r in apps["disentanglement_rows"]],
                      ["model", "edited", "share in the other band", "std", "RMS change (cube)"]), ""]
    if apps.get("diversity_rows"):
        md += ["## Samples: variety", "",
               "Mean L1 (cube units x1e-3) from the training mean shape: real training meshes; samples with codes from "
               "the training codes' Gaussian (`sample`'s default); samples from N(0, I); spread of the fitted samples.", "",
               _table([[r[0]] + [f"{x:.3f}" for x in r[1:]] for r in apps["diversity_rows"]],
                      ["model", "data", "samples (fitted)", "samples (prior)", "spread (fitted)"]), ""]
    if apps.get("figures"):
        md += ["## Interpolation (eq. 10, Figure 9) and band edits (Figure 10)", ""]
        for path, caption in apps["figures"]:
            md += [f"![{Path(path).stem}](figures/{Path(path).name})", "", caption, ""]
    return md


def _table2_md(results: dict) -> list[str]:
    names = {"ours": "Ours (vcConv bands, γ=1)", "euclidean": "Mesh Autoencoder (vcConv, Euclidean)"}
    rows = []
    for v in ("ours", "euclidean") + ARCHS:
        if v not in results:
            continue
        d = results[v]
        spe = d.get("seconds_per_epoch")
        rows.append([names.get(v, d["label"]), d.get("architecture", "vcconv"),
                     f"{d['parameters']:,}" if d.get("parameters") else "?", f"{spe:.1f}" if spe else "?"]
                    + _cells(d, ("train", "test")))
    ref = []
    for ds, tab in PAPER_TABLE2.items():
        for m, (a, b, c, e) in tab.items():
            ref.append([ds, m, f"{a:.2f}", f"{b:.2f}", f"{c:.2f}", f"{e:.2f}"])
    return ["## Table 2: architectures (same data, preset, latent size Z = 64)", "",
            "Every network down/up-samples on this package's mesh hierarchy (the originals use quadric edge "
            "collapse, which needs psbody-mesh); SpiralNet++, Neural 3DMM and FeaStNet read standardised "
            "Euclidean coordinates, the Mesh Autoencoder raw Euclidean ones (as the paper's Table 2 row, equal "
            "to its Table 3 'Euclidean'). Parameters and the median seconds per epoch (training + validation) "
            "on this machine.", "",
            _table(rows, ["method", "architecture", "parameters", "s / epoch"] + _header("", ("train", "test"))[1:]), "",
            "The paper's Table 2 for reference (FaceWarehouse and Facsimile, not available here; their DAME "
            "uses the original masking, so only the ranking compares):", "",
            _table(ref, ["data set", "method", "train L1 x1e-3", "train DAME x1e-2", "test L1 x1e-3",
                         "test DAME x1e-2"]), ""]
