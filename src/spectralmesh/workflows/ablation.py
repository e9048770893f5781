"""The detail ablation of issue 20: one factor at a time, scored on the test split and the band swaps.

Each configuration is a prepared directory (the high band's representation) and a training run
(a preset and its overrides) on one ``ict-multi`` data set; it is scored on the test split
(L1 x1e-3, DAME* x1e-2, |Δθ| x1e-2) and on the band swaps of the test pairs
(:func:`spectralmesh.eval.swap.band_swap_scores`: tau, both leaks as ratios of means), and the
result is written as ``<results>/<name>.json`` (with the wall time of preparing and training,
the machine and the exact settings). ``table`` writes the markdown table of docs/evaluation.md
from those files; a test checks that the docs hold exactly what it writes.

    python -m spectralmesh.workflows.ablation run --data runs/multi300 --work runs/abl \\
        --results docs/evaluation/ablation base fp32 hv lin
    python -m spectralmesh.workflows.ablation table docs/evaluation/ablation

Heavy (each run trains a model: minutes on 2 cores); never run by the tests.
"""
from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

from ..errors import SpectralMeshError

#: name -> (what changes from the base, high-band representation, preset, overrides of train())
#: ``base`` is the `quick` preset as it was before issue 20 (no linear path), gamma = 1, seed 0.
_OLD = {"linear_path": False}
CONFIGS: dict[str, tuple[str, str, str, dict]] = {
    "base": ("quick before issue 20 (bf16, DR per channel, gamma 1, 240 steps)", "dr_norm", "quick", {**_OLD}),
    "base_g04": ("gamma 0.4", "dr_norm", "quick", {**_OLD, "gamma": 0.4}),
    "base_g0": ("gamma 0", "dr_norm", "quick", {**_OLD, "gamma": 0.0}),
    "fp32": ("fp32 instead of bf16", "dr_norm", "quick", {**_OLD, "precision": "fp32"}),
    "hv": ("high band DR normalised per vertex", "dr_norm_vertex", "quick", {**_OLD}),
    "steps960": ("4x the steps (960)", "dr_norm", "quick", {**_OLD, "steps": 960}),
    "lin": ("+ linear path started at PCA (the new default)", "dr_norm", "quick", {}),
    "lin_g04": ("linear path, gamma 0.4", "dr_norm", "quick", {"gamma": 0.4}),
    "lin_g0": ("linear path, gamma 0", "dr_norm", "quick", {"gamma": 0.0}),
    "lin_hv": ("linear path, high band DR per vertex", "dr_norm_vertex", "quick", {}),
    "lin_fp32": ("linear path, fp32", "dr_norm", "quick", {"precision": "fp32"}),
    "lin_s1": ("linear path, seed 1", "dr_norm", "quick", {"seed": 1}),
    "lin_g04_s1": ("linear path, gamma 0.4, seed 1", "dr_norm", "quick", {"gamma": 0.4, "seed": 1}),
    "pca": ("linear path alone, 0 steps (= spectral_pca)", "dr_norm", "pca", {}),
    "pca_feat": ("linear path alone, code = PCA of the DR features", "dr_norm", "pca", {"linear_basis": "features"}),
    "pca_eh": ("linear path alone, high band as std. Euclidean", "euclidean_std", "pca", {}),
}
COLUMNS = ("config", "what changes", "test L1", "test DAME*", "tau", "leak high→low", "leak low→high", "train s")


def _prepared(data: Path, work: Path, high: str, k: int, seed: int) -> Path:
    from ..features import BandSpec
    from ..prepare import prepare

    bands = [BandSpec("high", high, k, None), BandSpec("low", "euclidean_std", 0, k)]
    return prepare(data, work / "prepared" / high, k=k, bands=bands, seed=seed, progress=False, overwrite=True,
                   say=lambda m: print(f"[ablation] prepare: {m}", flush=True))


def run_config(name: str, data: str | Path, work: str | Path, results: str | Path, k: int = 500) -> dict:
    """Prepare (cached), train and score configuration ``name``; writes ``<results>/<name>.json``."""
    from ..apps.model import MeshModel
    from ..eval.swap import band_swap_scores
    from ..io.files import write_json
    from ..metrics.scoring import score_reconstructions
    from ..prepared import load_aligned, split_names
    from ..train.loop import train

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
    test = load_aligned(prep, "test")
    rec = score_reconstructions(model.reconstruct(test), test, model.faces)
    sw = band_swap_scores(model, data, split_names(prep, "test"))
    doc = {"name": name, "what": what, "high": high, "preset": model.net.config.get("preset_description", preset),
           "gamma": gamma, "seed": seed, "precision": model.net.config.get("training", {}).get("precision"),
           "train_seconds": t_train, "machine": f"{platform.machine()}, {_cores()} cores",
           "test": {m: rec[m] for m in ("l1_x1e3", "dame_x1e2", "dihedral_x1e2")},
           "swap": {k2: sw[k2] for k2 in ("detail_transferred", "leak_high_to_low", "leak_low_to_high",
                                           "leak_high_to_low_median", "leak_low_to_high_median", "n")},
           "tau_per_pair": sw["detail_transferred_per_pair"]}
    results.mkdir(parents=True, exist_ok=True)
    write_json(results / f"{name}.json", doc)
    print(f"[ablation] {name}: test L1 {rec['l1_x1e3']:.3f} DAME* {rec['dame_x1e2']:.3f} tau "
          f"{sw['detail_transferred']:.3f} leak h->l {sw['leak_high_to_low']:.4f} l->h {sw['leak_low_to_high']:.3f} "
          f"({t_train:.0f} s)", flush=True)
    return doc


def _cores() -> int:
    import os

    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def table(results: str | Path, names: list[str] | None = None) -> str:
    """The markdown table of the configurations found under ``results`` (in CONFIGS order)."""
    results = Path(results)
    order = names or [n for n in CONFIGS if (results / f"{n}.json").is_file()]
    rows = ["| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    for n in order:
        d = json.loads((results / f"{n}.json").read_text())
        s = d["swap"]
        tau = "—" if s["detail_transferred"] is None else f"{s['detail_transferred']:.3f}"
        rows.append("| " + " | ".join([
            f"`{n}`", d["what"], f"{d['test']['l1_x1e3']:.3f}", f"{d['test']['dame_x1e2']:.3f}", tau,
            f"{s['leak_high_to_low']:.4f}", f"{s['leak_low_to_high']:.3f}", f"{d['train_seconds']:.0f}"]) + " |")
    return "\n".join(rows) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m spectralmesh.workflows.ablation", description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="train and score configurations")
    r.add_argument("names", nargs="+", choices=sorted(CONFIGS))
    r.add_argument("--data", required=True)
    r.add_argument("--work", required=True)
    r.add_argument("--results", required=True)
    r.add_argument("--k", type=int, default=500)
    t = sub.add_parser("table", help="print the markdown table of the results")
    t.add_argument("results")
    a = ap.parse_args(argv)
    if a.cmd == "run":
        for n in a.names:
            run_config(n, a.data, a.work, a.results, k=a.k)
    else:
        print(table(a.results), end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
