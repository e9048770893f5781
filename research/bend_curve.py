"""Networks against closed forms on shapes that bend: a learning curve on posed hands, by code size.

For every ``n`` of ``--ns``, the first ``n`` training meshes of a ``data anny`` set with the same
validation and test meshes (:func:`research.learning_curve.subset_folder`) are prepared twice at
the band cut ``--k``: both bands as standardised Euclidean coordinates, and both as the paper's
normalised DR (sec. 4.1.2: rotation-aware; its decode includes the DR inverse). Each configuration
of :data:`CONFIGS` is trained on one of them and scored on the test split:

* L1, DAME*, |Δθ| of the reconstructions, the band swaps of the test pairs against the
  generator's factors (τ: the share of B's skin detail moved by the high code; both leaks) and
  the per-band L1 (:func:`research.scores.score_model`);
* the **crease share** (P2 of :mod:`spectralmesh.eval.pose`) of the reconstruction, over the
  whole mesh and in the highest band alone;
* the **crease share of the low code alone** (the Conditioning Factor's job, paper sec. 5): each
  test mesh's low code with the high code at the training codes' mean, decoded. A closed form
  (or γ = 0) has nothing but the low band to put creases with; a network at γ > 0 lets the high
  decoder read the low code.

One JSON file per ``(n, configuration)``: ``<results>/n<n>_<config>.json``.

    python -m research.bend_curve run --data runs/hand4000 --ns 300,1000,3400 --k 128 \\
        --configs pca8,pca16,pca32,drpca8,drpca16,quick8,quick16 --work runs/bend --results docs/evaluation/bend_curve
    python -m research.bend_curve table docs/evaluation/bend_curve
    python -m research.bend_curve figure docs/evaluation/bend_curve    # bend_curve.png beside the results

The networks train for ``--epochs`` (default 15: the ``quick`` preset's steps at n = 255, so the
step budget grows with n). Heavy; never run by the tests.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from spectralmesh.errors import SpectralMeshError
from spectralmesh.metrics.scoring import METRICS, heading
from spectralmesh.prepared import META

#: name -> (what it is, representation of both bands, preset, overrides of train()); the code is
#: 8 latent vertices x ``latent_channels`` numbers per band
CONFIGS: dict[str, tuple[str, str, str, dict]] = {
    "pca8": ("Euclidean PCA, 8 + 8", "euclidean_std", "pca", {"latent_channels": 1}),
    "pca16": ("Euclidean PCA, 16 + 16", "euclidean_std", "pca", {"latent_channels": 2}),
    "pca32": ("Euclidean PCA, 32 + 32", "euclidean_std", "pca", {"latent_channels": 4}),
    "drpca8": ("PCA of the normalised DR, 8 + 8", "dr_norm", "pca", {"latent_channels": 1}),
    "drpca16": ("PCA of the normalised DR, 16 + 16", "dr_norm", "pca", {"latent_channels": 2}),
    "drpca32": ("PCA of the normalised DR, 32 + 32", "dr_norm", "pca", {"latent_channels": 4}),
    "quick8": ("default network (quick), 8 + 8, γ = 1", "euclidean_std", "quick", {"latent_channels": 1}),
    "quick16": ("default network (quick), 16 + 16, γ = 1", "euclidean_std", "quick", {"latent_channels": 2}),
    "quick16_g04": ("default network (quick), 16 + 16, γ = 0.4", "euclidean_std", "quick",
                    {"latent_channels": 2, "gamma": 0.4}),
    "quick16_g0": ("default network (quick), 16 + 16, γ = 0", "euclidean_std", "quick",
                   {"latent_channels": 2, "gamma": 0.0}),
    "quick16_s1": ("default network (quick), 16 + 16, γ = 1, seed 1", "euclidean_std", "quick",
                   {"latent_channels": 2, "seed": 1}),
    "quick8_s1": ("default network (quick), 8 + 8, γ = 1, seed 1", "euclidean_std", "quick",
                  {"latent_channels": 1, "seed": 1}),
    "paper8": ("paper preset on the normalised DR, 8 + 8", "dr_norm", "paper", {"latent_channels": 1}),
    "paper16": ("paper preset on the normalised DR, 16 + 16", "dr_norm", "paper", {"latent_channels": 2}),
}


def paired_crease_share(XT: np.ndarray, XT0: np.ndarray, T: np.ndarray, T0: np.ndarray) -> float:
    """<X(T) - X(T0), d> / ||d||^2 with d = T - T0, over all meshes: (P2) of
    :func:`spectralmesh.eval.pose.crease_share` applied to X's change between the pair."""
    from spectralmesh.eval.pose import crease_share

    return crease_share(XT - XT0 + T0, T0, T)


def crease_scores(model, data: str | Path) -> dict:
    """The crease shares of the test split, paired: with T the true meshes, T0 the same without
    creases and d = T - T0, the share <X(T) - X(T0), d> / ||d||^2 of the true crease change that a
    map X reproduces (the error X makes on both meshes alike cancels; for a linear model it is the
    part of d its code holds). X is the reconstruction, or the decode of the low code alone (the
    high code at the training codes' mean); each over the mesh and in the highest band."""
    from spectralmesh.apps.pose import highest_band, pose_data
    from spectralmesh.data.articulated import synthesize
    from spectralmesh.eval.pose import crease_share, to_frame

    pdata = pose_data(model, data, splits=("train", "test"))
    f = pdata.factors["test"]
    T_in, _ = synthesize(f)
    T0_in, _ = synthesize(f.replace(crease_gain=np.zeros(f.n)))
    fr = model.frame
    T, pose = fr.align(T_in, mode="rigid")
    T0 = to_frame(fr, pose, T0_in)
    top = highest_band(model)
    sizes = model.code_sizes()
    at = sum(sizes[b] for b in model.bands[:model.bands.index(top)])  # pose_data's codes: band order
    mean_top = pdata.codes["train"][:, at:at + sizes[top]].mean(axis=0)

    def maps(M):
        codes = model.encode(M)
        low = {b: (np.broadcast_to(mean_top, np.shape(c)).copy() if b == top else c) for b, c in codes.items()}
        return {"reconstruction": model.decode(codes), "low_code_alone": model.decode(low)}

    X, X0 = maps(T), maps(T0)
    hi = lambda A: model.pipeline.split(A)[top]  # noqa: E731
    d_hi = hi(T) - hi(T0)
    out = {}
    for name in X:
        out[name] = {"crease_share": paired_crease_share(X[name], X0[name], T, T0),
                     "crease_share_high": paired_crease_share(hi(X[name]), hi(X0[name]), hi(T0) + d_hi, hi(T0)),
                     "unpaired": crease_share(X[name], T0, T)}
    out["controls"] = {"truth": crease_share(T, T0, T), "no_crease": crease_share(T0, T0, T)}
    out["n"] = int(f.n)
    return out


def _prepared(folder: Path, prep: Path, rep: str, k: int, n_train: int) -> Path:
    from spectralmesh.features import BandSpec
    from spectralmesh.prepare import prepare

    if not (prep / META).is_file():
        bands = [BandSpec("high", rep, k, None), BandSpec("low", rep, 0, k)]
        prepare(folder, prep, k=k, bands=bands, seed=0, progress=False, overwrite=True,
                say=lambda m: print(f"[bend curve] n={n_train} prepare {rep}: {m}", flush=True))
    return prep


def run_point(data: str | Path, n_train: int, configs: list[str], work: str | Path, results: str | Path,
              k: int = 128, epochs: int = 15, device: str = "auto") -> list[dict]:
    """Prepare the ``n_train`` subset (both representations, cached in ``work``), then train and
    score each configuration; one JSON file each."""
    from research.learning_curve import subset_folder, training_record
    from research.scores import score_model
    from spectralmesh.apps.model import MeshModel
    from spectralmesh.io.files import write_json
    from spectralmesh.train.distributed import machine_line
    from spectralmesh.train.loop import train

    bad = [c for c in configs if c not in CONFIGS]
    if bad:
        raise SpectralMeshError(f"--configs: unknown configuration {bad[0]!r} (choose from {', '.join(CONFIGS)})")
    data, work, results = Path(data), Path(work), Path(results)
    folder = subset_folder(data, n_train, work / f"n{n_train}" / "data")
    docs = []
    for config in configs:
        what, rep, preset, over = CONFIGS[config]
        over = dict(over)
        seed = over.pop("seed", 0)
        t0 = time.perf_counter()
        prep = _prepared(folder, work / f"n{n_train}" / f"prepared_{rep}", rep, k, n_train)
        t_prep = time.perf_counter() - t0
        run = work / f"n{n_train}" / "runs" / config
        ep = None if preset == "pca" else epochs
        t0 = time.perf_counter()
        train(prep, run, preset=preset, seed=seed, progress=False, overwrite=True, epochs=ep, device=device, **over)
        t_train = time.perf_counter() - t0
        model = MeshModel.load(run)
        tr = model.net.config.get("training", {})
        doc = {"n_train": n_train, "config": config, "what": what, "representation": rep, "k": k,
               "code_size": {b: int(v) for b, v in model.code_sizes().items()}, "seed": seed,
               "epochs": tr.get("epochs"), "steps": tr.get("steps"), "selected_epoch": tr.get("selected_epoch"),
               "precision": tr.get("precision"), "train_seconds": t_train, "prepare_seconds": t_prep,
               "machine": machine_line(), **training_record(run), **score_model(run, prep, data),
               "creases": crease_scores(model, data)}
        results.mkdir(parents=True, exist_ok=True)
        write_json(results / f"n{n_train}_{config}.json", doc)
        t, c = doc["test"], doc["creases"]
        print(f"[bend curve] n={n_train} {config}: test L1 {t['l1_x1e3']:.3f} DAME* {t['dame_x1e2']:.3f} "
              f"tau {doc['swap']['detail_transferred']:.3f} crease share rec {c['reconstruction']['crease_share']:.3f} "
              f"low-code-alone high band {c['low_code_alone']['crease_share_high']:.3f} "
              f"({t_train:.0f} s, epoch {doc['selected_epoch']})", flush=True)
        docs.append(doc)
    return docs


def table(results: str | Path) -> str:
    """One row per (n, configuration): test scores, τ, leaks, crease shares, kept epoch, seconds."""
    docs = [json.loads(p.read_text()) for p in sorted(Path(results).glob("n*_*.json"))]
    if not docs:
        raise SpectralMeshError(f"{results}: no bend-curve results (n*_*.json)")
    order = {c: i for i, c in enumerate(CONFIGS)}
    docs.sort(key=lambda d: (d["n_train"], order.get(d["config"], 99)))
    head = ["n train", "model", "code", *[f"test {heading(m, markdown=True)}" for m in METRICS], "τ",
            "leak high→low", "leak low→high", "crease share (rec.)", "crease share, high band (rec.)",
            "low code alone: crease share, high band", "kept epoch", "train s"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for d in docs:
        t, sw, c = d["test"], d["swap"], d["creases"]
        code = " + ".join(str(v) for v in d["code_size"].values())
        cells = [str(d["n_train"]), f"`{d['config']}` ({d['what']})", code, *[f"{t[m]:.3f}" for m in METRICS],
                 f"{sw['detail_transferred']:.3f}", f"{sw['leak_high_to_low']:.4f}", f"{sw['leak_low_to_high']:.4f}",
                 f"{c['reconstruction']['crease_share']:.3f}", f"{c['reconstruction']['crease_share_high']:.3f}",
                 f"{c['low_code_alone']['crease_share_high']:.3f}", str(d.get("selected_epoch", "-")),
                 f"{d['train_seconds']:.0f}"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def figure(results: str | Path, out: str | Path | None = None) -> Path:
    """Test L1 and DAME* against the number of training meshes, one line per configuration
    (``out`` default ``<results>/bend_curve.png``)."""
    from spectralmesh.report.plotting import pyplot, save_figure

    docs = [json.loads(p.read_text()) for p in sorted(Path(results).glob("n*_*.json"))]
    if not docs:
        raise SpectralMeshError(f"{results}: no bend-curve results (n*_*.json)")
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), dpi=120)
    for config in [c for c in CONFIGS if any(d["config"] == c for d in docs)]:
        rows = sorted((d["n_train"], d["test"]) for d in docs if d["config"] == config)
        style = "-" if CONFIGS[config][2] != "pca" else "--"
        for ax, m in zip(axes, METRICS[:2]):
            ax.plot([r[0] for r in rows], [r[1][m] for r in rows], style, marker="o", label=config)
    ns = sorted({d["n_train"] for d in docs})
    for ax, m in zip(axes, METRICS[:2]):
        ax.set_xscale("log")
        ax.set_xticks(ns, [f"{n:,}" for n in ns])
        ax.minorticks_off()
        ax.set_xlabel("training meshes")
        ax.set_ylabel(f"test {heading(m)}")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, ncol=2)
    fig.suptitle("posed hands: networks (solid) against closed forms (dashed), by code size")
    return save_figure(fig, Path(out) if out else Path(results) / "bend_curve.png")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m research.bend_curve", description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("--data", required=True, help="a data anny set (its manifest gives the truths)")
    r.add_argument("--ns", required=True, help="training set sizes, comma-separated")
    r.add_argument("--configs", required=True, help=f"comma-separated, of {', '.join(CONFIGS)}")
    r.add_argument("--work", required=True)
    r.add_argument("--results", required=True)
    r.add_argument("--k", type=int, default=128)
    r.add_argument("--epochs", type=int, default=15, help="the networks' epochs (steps grow with n)")
    r.add_argument("--device", default="auto")
    sub.add_parser("table").add_argument("results")
    sub.add_parser("figure").add_argument("results")
    a = ap.parse_args(argv)
    try:
        if a.cmd == "run":
            for n in [int(x) for x in a.ns.split(",")]:
                run_point(a.data, n, a.configs.split(","), a.work, a.results, k=a.k, epochs=a.epochs, device=a.device)
        elif a.cmd == "figure":
            print(f"wrote {figure(a.results)}")
        else:
            print(table(a.results), end="")
    except SpectralMeshError as e:
        print(f"bend curve: error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
