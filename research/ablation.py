"""The detail ablation of issue 20: one factor at a time, scored on the test split and the band swaps.

Each configuration is a prepared directory (the high band's representation) and a training run
(a preset and its overrides) on one ``ict-multi`` data set; it is scored on the test split
(L1 x1e-3, DAME* x1e-2, |Δθ| x1e-2) and on the band swaps of the test pairs
(:func:`spectralmesh.eval.swap.band_swap_scores`: tau, both leaks as ratios of means), and the
result is written as ``<results>/<name>.json`` (with the wall time of preparing and training,
the machine and the exact settings). :func:`~.ablation_results.table` and
:func:`~.ablation_results.band_table` write the markdown tables of README.md and docs/evaluation.md
from those files, through the generated blocks of
:mod:`tools.docs.doc_tables` (``write-docs`` rewrites those whose source is the results
folder); tests/workflows/test_doc_tables.py checks that the docs hold exactly what they write.

    python -m research.ablation run --data runs/multi300 --work runs/abl \\
        --results docs/evaluation/ablation base fp32 hv lin
    python -m research.ablation table docs/evaluation/ablation
    python -m research.ablation write-docs docs/evaluation/ablation docs/evaluation.md README.md

Heavy (each run trains a model: minutes on 2 cores); never run by the tests.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from spectralmesh.errors import SpectralMeshError
from spectralmesh.spectral.bands import DEFAULT_K
from research.scores import band_l1, score_model  # noqa: F401  (scored as the learning curve scores)
from research.ablation_results import COLUMNS, CONFIGS, band_table, table  # noqa: F401  (CONFIGS and the tables live there)


def _prepared(data: Path, work: Path, high: str, k: int, seed: int) -> Path:
    from spectralmesh.features import BandSpec
    from spectralmesh.prepare import prepare

    bands = [BandSpec("high", high, k, None), BandSpec("low", "euclidean_std", 0, k)]
    return prepare(data, work / "prepared" / high, k=k, bands=bands, seed=seed, progress=False, overwrite=True,
                   say=lambda m: print(f"[ablation] prepare: {m}", flush=True))


def score_run(name: str, data: str | Path, work: str | Path) -> dict:
    """:func:`score_model` of configuration ``name``'s run."""
    what, high, _, _ = CONFIGS[name]
    work = Path(work)
    return score_model(work / "runs" / name, work / "prepared" / high, data)


def rescore(name: str, data: str | Path, work: str | Path, results: str | Path) -> dict:
    """Score an existing run again (no training) and update ``<results>/<name>.json`` (its training
    settings and time are kept)."""
    from spectralmesh.io.files import read_json, write_json

    path = Path(results) / f"{name}.json"
    doc = read_json(path, "ablation result")
    doc.update(score_run(name, data, work))
    write_json(path, doc)
    return doc


def run_config(name: str, data: str | Path, work: str | Path, results: str | Path, k: int = DEFAULT_K) -> dict:
    """Prepare (cached), train and score configuration ``name``; writes ``<results>/<name>.json``."""
    from spectralmesh.apps.model import MeshModel
    from spectralmesh.io.files import write_json
    from spectralmesh.train.distributed import machine_line
    from spectralmesh.train.loop import train

    if name not in CONFIGS:
        raise SpectralMeshError(f"ablation: unknown configuration {name!r} (choose from {', '.join(CONFIGS)})")
    what, high, preset, over = CONFIGS[name]
    data, work, results = Path(data), Path(work), Path(results)
    over = dict(over)
    seed = int(over.pop("seed", 0))
    gamma = float(over.pop("gamma", 1.0))
    precision = over.pop("precision", None)
    prep = _prepared(data, work, high, k, 0)
    t0 = time.perf_counter()
    train(prep, work / "runs" / name, preset=preset, gamma=gamma, seed=seed, precision=precision, progress=False,
          overwrite=True, **over)
    t_train = time.perf_counter() - t0
    model = MeshModel.load(work / "runs" / name)
    doc = {"name": name, "what": what, "high": high, "preset": model.net.config.get("preset_description", preset),
           "gamma": gamma, "seed": seed, "precision": model.net.config.get("training", {}).get("precision"),
           "epochs": model.net.config.get("training", {}).get("epochs"),
           "selected_epoch": model.net.config.get("training", {}).get("selected_epoch"),
           "train_seconds": t_train, "machine": machine_line(),
           **score_run(name, data, work)}
    results.mkdir(parents=True, exist_ok=True)
    write_json(results / f"{name}.json", doc)
    t, sw = doc["test"], doc["swap"]
    print(f"[ablation] {name}: test L1 {t['l1_x1e3']:.3f} DAME* {t['dame_x1e2']:.3f} tau "
          f"{sw['detail_transferred']:.3f} leak h->l {sw['leak_high_to_low']:.4f} l->h {sw['leak_low_to_high']:.3f} "
          f"({t_train:.0f} s)", flush=True)
    return doc


def swap_figure(name: str, data: str | Path, work: str | Path, out: str | Path, rows: int = 2,
                zoom: bool = True) -> Path:
    """The swap rows (:func:`spectralmesh.workflows.figures.swap_figures`) of configuration ``name``'s
    model on the test pairs, written to ``out``."""
    import shutil
    import tempfile

    from spectralmesh.apps.model import MeshModel
    from spectralmesh.prepared import split_names
    from spectralmesh.workflows.figures import swap_figures

    what, high, _, _ = CONFIGS[name]
    work = Path(work)
    names = split_names(work / "prepared" / high, "test")
    with tempfile.TemporaryDirectory() as tmp:
        (p, _), = swap_figures({name: MeshModel.load(work / "runs" / name)}, data, names, Path(tmp), n_rows=rows,
                               tile=(340, 260), zoom=zoom)
        out = Path(out)
        out.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(p, out)
    return out


def dr_linear_diagnostic(data: str | Path, work: str | Path, results: str | Path) -> dict:
    """Why a linear code moves less detail through DR than through Euclidean coordinates.

    On the closed-form ``pca`` run (high band DR, code = whitened principal coefficients of the
    Euclidean high band, :func:`~spectralmesh.nn.linear_path.pca_start`): tau of its swaps; tau when
    its DR decoder gets the *true* Euclidean codes of A and B (the decoder's share of the loss);
    tau of the Euclidean linear model itself; how well the DR encoder predicts the Euclidean codes
    (R², train and test); and encoders ridge-regressed from the DR features onto the Euclidean codes
    (relative validation error of the codes, tau). Writes ``<results>/dr_linear.json``.
    """
    import numpy as np
    import torch

    from spectralmesh.apps.model import MeshModel
    from spectralmesh.eval.swap import detail_transferred, swap_pairs, swap_truth
    from spectralmesh.io.files import write_json
    from spectralmesh.prepared import load_aligned, split_names
    from spectralmesh.train.data import read_prepared
    from spectralmesh.nn.linear_path import principal_components
    from spectralmesh.train.loop import band_displacements

    work = Path(work)
    prep = work / "prepared" / "dr_norm"
    m = MeshModel.load(work / "runs" / "pca")
    pipe = m.pipeline
    A, B, T = swap_truth(data, swap_pairs(split_names(prep, "test")))
    Aa, Ba, Ta = (m.frame.align(X)[0] for X in (A, B, T))
    E = band_displacements(prep, "train")["high"].reshape(-1, pipe.n_vertices * 3)
    n = len(E)
    mu = E.mean(0)
    V, sig = principal_components(E - mu, m.code_size("high"))

    def ecodes(X):  # whitened Euclidean principal coefficients of the meshes' high band
        h = torch.from_numpy(pipe.split(X)["high"] - pipe.mean).reshape(len(X), -1)
        return ((h - mu) @ V / sig).numpy()

    def r2(pred, ref):
        return float(1 - ((pred - ref) ** 2).sum() / ((ref - ref.mean(0)) ** 2).sum())

    Atr = load_aligned(prep, "train")
    ctr, etr = m.encode(Atr)["high"], ecodes(Atr)
    W, *_ = np.linalg.lstsq(etr, ctr, rcond=None)  # the model's code axes against the Euclidean ones
    cA, cB = m.encode(Aa), m.encode(Ba)

    def tau(hA, hB):
        S_ = m.decode({"low": cA["low"], "high": hB})
        R_ = m.decode({"low": cA["low"], "high": hA})
        return float(np.nanmean(detail_transferred(S_, R_, Aa, Ta)))

    out = {"tau_model": tau(cA["high"], cB["high"]),
           "tau_true_codes_dr_decoder": tau(ecodes(Aa) @ W, ecodes(Ba) @ W),
           "encoder_r2_train": r2(ctr, etr @ W), "encoder_r2_test": r2(cB["high"], ecodes(Ba) @ W)}
    R = m.decode(cA)
    d = ((ecodes(Ba) - ecodes(Aa)) * sig.numpy()) @ V.numpy().T
    filt = pipe.split(d.reshape(Aa.shape) + pipe.mean)["high"] - pipe.mean
    out["tau_euclidean_linear"] = float(np.nanmean(detail_transferred(R + filt, R, Aa, Ta)))
    dd = read_prepared(prep)
    s = torch.broadcast_to(dd.scale["high"].double(), (pipe.n_vertices, dd.scale["high"].shape[-1])).reshape(-1)
    X = dd.features["train"]["high"].double().reshape(n, -1)
    fmean = X.mean(0)
    Y = (X - fmean) * s
    G = Y @ Y.T
    Zv = ecodes(load_aligned(prep, "val"))
    Yv = (dd.features["val"]["high"].double().reshape(dd.n("val"), -1) - fmean) * s

    def feats(Xm):
        return (torch.from_numpy(pipe.encode(Xm)["high"]).double().reshape(len(Xm), -1) - fmean) * s

    ridge = []
    for rho in (1e-4, 1e-3, 1e-2, 1e-1, 1.0, 10.0):
        We = torch.linalg.solve(G + rho * G.diagonal().mean() * torch.eye(n, dtype=G.dtype), torch.from_numpy(etr)).T @ Y
        verr = float((((Yv @ We.T).numpy() - Zv) ** 2).mean() / (Zv ** 2).mean())
        ridge.append({"rho": rho, "val_code_rel_error": verr,
                      "tau": tau((feats(Aa) @ We.T).numpy() @ W, (feats(Ba) @ We.T).numpy() @ W)})
    out["ridge_encoders"] = ridge
    Path(results).mkdir(parents=True, exist_ok=True)
    write_json(Path(results) / "dr_linear.json", out)
    return out


def write_docs(results: str | Path, files: list[str | Path], root: str | Path = ".") -> list[Path]:
    """Rewrite the generated tables of ``files`` whose source is ``results`` (the blocks
    ``<!-- table RESULTS ablation ... -->`` and ``... ablation-bands ...``;
    :mod:`tools.docs.doc_tables` writes every kind); returns the files that changed."""
    from tools.docs.doc_tables import write_docs as write_blocks

    return write_blocks(files, root=root, only=Path(results))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m research.ablation", description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="train and score configurations")
    r.add_argument("names", nargs="+", choices=sorted(CONFIGS))
    r.add_argument("--data", required=True)
    r.add_argument("--work", required=True)
    r.add_argument("--results", required=True)
    r.add_argument("--k", type=int, default=DEFAULT_K)
    t = sub.add_parser("table", help="print the markdown table of the results")
    t.add_argument("results")
    dg = sub.add_parser("dr-diagnostic", help="why a linear code moves less detail through DR (needs the pca run)")
    dg.add_argument("--data", required=True)
    dg.add_argument("--work", required=True)
    dg.add_argument("--results", required=True)
    rs = sub.add_parser("rescore", help="score existing runs again (no training), updating their JSON")
    rs.add_argument("names", nargs="+", choices=sorted(CONFIGS))
    rs.add_argument("--data", required=True)
    rs.add_argument("--work", required=True)
    rs.add_argument("--results", required=True)
    f = sub.add_parser("figure", help="the swap rows of a trained configuration (A, B, T, S, |S - R_A|, |T - A|)")
    f.add_argument("name", choices=sorted(CONFIGS))
    f.add_argument("--data", required=True)
    f.add_argument("--work", required=True)
    f.add_argument("--out", required=True, help="PNG to write")
    f.add_argument("--rows", type=int, default=2)
    w = sub.add_parser("write-docs", help="rewrite the generated tables of markdown files")
    w.add_argument("results")
    w.add_argument("files", nargs="+")
    a = ap.parse_args(argv)
    if a.cmd == "run":
        for n in a.names:
            run_config(n, a.data, a.work, a.results, k=a.k)
    elif a.cmd == "dr-diagnostic":
        print(json.dumps(dr_linear_diagnostic(a.data, a.work, a.results), indent=1))
    elif a.cmd == "rescore":
        for n in a.names:
            d = rescore(n, a.data, a.work, a.results)
            print(f"[ablation] {n} rescored: tau {d['swap']['detail_transferred']:.3f}", flush=True)
    elif a.cmd == "figure":
        print(swap_figure(a.name, a.data, a.work, a.out, a.rows))
    elif a.cmd == "table":
        print(table(a.results), end="")
    else:  # the blocks' sources are relative to the working directory (the repository root)
        try:
            changed = write_docs(a.results, a.files)
        except (SpectralMeshError, OSError) as e:
            print(f"spectralmesh: error: {e}", file=sys.stderr)
            return 2
        for f in changed:
            print(f"rewrote the tables of {f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
