"""The learning curve of issue 27: each model against the number of training meshes, on one set of test pairs.

For every ``n`` of ``--ns`` the first ``n`` meshes of the data set's training split (its
``split.json``, or the seeded default) are taken with the **same** validation and test meshes: a
folder of links to those meshes and a ``split.json`` (:func:`subset_folder`), prepared as the
ablation prepares (k = 500, both bands standardised Euclidean). Each configuration of
:data:`CONFIGS` is trained on it and scored exactly as :func:`research.scores.score_model`
scores the ablation: test L1 / DAME* / |Δθ|, the band swaps of the test pairs against the
generator's truth (τ, both leaks; the pairs come from the full data set's manifest, so every ``n``
is scored on the same pairs), the per-band L1 of train and validation, the wall time, and the
epoch that model selection kept (:mod:`spectralmesh.train.selection`). One JSON file per
``(n, configuration)``: ``<results>/n<n>_<config>.json``; :func:`table` writes the markdown table
and :func:`figure` the plot (quality and τ against n, every model).

    python -m research.learning_curve run --data runs/multi3000 --ns 255,1000,2550 \\
        --configs pca,pca128,pca512 --work runs/lc --results docs/evaluation/learning_curve
    python -m research.learning_curve table docs/evaluation/learning_curve
    python -m research.learning_curve figure docs/evaluation/learning_curve

Heavy (a prepared set per n, a training per configuration); never run by the tests.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

from spectralmesh.errors import SpectralMeshError
from spectralmesh.metrics.scoring import METRICS, heading
from spectralmesh.prepared import META
from spectralmesh.spectral.bands import DEFAULT_K
from spectralmesh.train.selection import VAL_L1

#: name -> (what it is, preset, overrides of train()); the code size is 8 latent vertices x channels per band
CONFIGS: dict[str, tuple[str, str, dict]] = {
    "pca": ("spectral PCA, 32 + 32 numbers (the closed form of the default)", "pca", {}),
    "pca128": ("spectral PCA, 128 + 128 numbers", "pca", {"latent_channels": 16}),
    "pca512": ("spectral PCA, 512 + 512 numbers (the linear ceiling)", "pca", {"latent_channels": 64}),
    "quick": ("the default network (preset quick, 32 + 32, model selection)", "quick", {}),
}
K = DEFAULT_K
#: the score columns every learning-curve table shares (test split, then the band swaps)
SCORE_COLUMNS = [f"test {heading(m, markdown=True)}" for m in METRICS] + ["τ", "leak high→low", "leak low→high"]


def subset_folder(data: str | Path, n_train: int, out: str | Path) -> Path:
    """A folder holding links to the first ``n_train`` training meshes of ``data`` and all its
    validation and test meshes, with a ``split.json`` saying so (the same val/test for every n)."""
    from spectralmesh.data.meshset import MeshSet
    from spectralmesh.data.splits import dataset_split
    from spectralmesh.io.files import write_json

    data, out = Path(data), Path(out)
    ms = MeshSet.from_folder(data)
    split, _ = dataset_split(ms.names, data)
    files = dict(zip(ms.names, ms.files))
    if not 2 <= n_train <= len(split["train"]):
        raise SpectralMeshError(f"--ns {n_train}: must be in 2..{len(split['train'])} (the training meshes of {data})")
    keep = {"train": split["train"][:n_train], "val": split["val"], "test": split["test"]}
    out.mkdir(parents=True, exist_ok=True)
    for names_ in keep.values():
        for name in names_:
            src = Path(files[name])
            link = out / src.name
            if not link.exists():
                os.symlink(src.resolve(), link)
    write_json(out / "split.json", keep)
    return out


def training_record(run: str | Path) -> dict:
    """What model selection saw in ``run``: its ``selection`` (config.json) and the validation L1 per
    band of every epoch (losses.csv)."""
    import csv

    from spectralmesh.train.artefact import read_config

    run = Path(run)
    doc = read_config(run)
    rows = list(csv.DictReader((run / "losses.csv").open())) if (run / "losses.csv").is_file() else []
    val = [{k[len(VAL_L1):]: float(v) for k, v in r.items() if k.startswith(VAL_L1) and v} for r in rows]
    return {"selection": doc.get("selection"), "val_l1_per_epoch": val}


def result_name(config: str, epochs: int | None) -> str:
    """The name a result goes by: the configuration, with ``_e<epochs>`` when its epoch count was
    set (``--epochs``: a step budget that grows with n) instead of its preset's schedule."""
    return config if epochs is None else f"{config}_e{epochs}"


def run_point(data: str | Path, n_train: int, configs: list[str], work: str | Path, results: str | Path,
              epochs: int | None = None, device: str = "auto") -> list[dict]:
    """Prepare the ``n_train`` subset (cached in ``work``) and train and score each configuration
    (``epochs``: the networks' epoch count instead of their preset's schedule; the closed form has none)."""
    from spectralmesh.apps.model import MeshModel
    from spectralmesh.features import BandSpec
    from spectralmesh.io.files import write_json
    from spectralmesh.prepare import prepare
    from spectralmesh.train.loop import train
    from spectralmesh.train.distributed import machine_line
    from research.scores import score_model

    bad = [c for c in configs if c not in CONFIGS]
    if bad:
        raise SpectralMeshError(f"--configs: unknown configuration {bad[0]!r} (choose from {', '.join(CONFIGS)})")
    data, work, results = Path(data), Path(work), Path(results)
    folder = subset_folder(data, n_train, work / f"n{n_train}" / "data")
    prep = work / f"n{n_train}" / "prepared"
    t0 = time.perf_counter()
    if not (prep / META).is_file():
        bands = [BandSpec("high", "euclidean_std", K, None), BandSpec("low", "euclidean_std", 0, K)]
        prepare(folder, prep, k=K, bands=bands, seed=0, progress=False, overwrite=True,
                say=lambda m: print(f"[learning curve] n={n_train} prepare: {m}", flush=True))
    t_prep = time.perf_counter() - t0
    docs = []
    for config in configs:
        what, preset, over = CONFIGS[config]
        ep = epochs if preset != "pca" else None
        name = result_name(config, ep)
        if ep is not None:
            what = f"{what}, {ep} epochs (steps grow with n)"
        run = work / f"n{n_train}" / "runs" / name
        t0 = time.perf_counter()
        train(prep, run, preset=preset, seed=0, progress=False, overwrite=True, epochs=ep, device=device, **over)
        t_train = time.perf_counter() - t0
        cfg = MeshModel.load(run).net.config
        tr = cfg.get("training", {})
        doc = {"n_train": n_train, "config": name, "what": what, "preset": cfg.get("preset_description", preset),
               "epochs": tr.get("epochs"), "steps": tr.get("steps"), "selected_epoch": tr.get("selected_epoch"),
               "precision": tr.get("precision"), "train_seconds": t_train, "prepare_seconds": t_prep,
               "machine": machine_line(), **training_record(run), **score_model(run, prep, data)}
        results.mkdir(parents=True, exist_ok=True)
        write_json(results / f"n{n_train}_{name}.json", doc)
        t, sw = doc["test"], doc["swap"]
        print(f"[learning curve] n={n_train} {name}: test L1 {t['l1_x1e3']:.3f} DAME* {t['dame_x1e2']:.3f} "
              f"tau {sw['detail_transferred']:.3f} ({t_train:.0f} s, epoch {doc['selected_epoch']})", flush=True)
        docs.append(doc)
    return docs


def load(results: str | Path) -> list[dict]:
    """Every ``n<n>_<config>.json`` of ``results``, sorted by configuration order then n."""
    results = Path(results)
    docs = [json.loads(p.read_text()) for p in sorted(results.glob("n*_*.json"))]
    order = {c: i for i, c in enumerate(CONFIGS)}

    def key(d):
        base, _, ep = d["config"].partition("_e")
        return order.get(base, len(order)), int(ep) if ep.isdigit() else 0, d["n_train"]
    return sorted(docs, key=key)


def table(results: str | Path) -> str:
    """One row per (configuration, n): test L1 / DAME* / |Δθ|, τ, both leaks, the kept epoch, seconds."""
    docs = load(results)
    if not docs:
        raise SpectralMeshError(f"{results}: no learning-curve results (n<N>_<config>.json)")
    head = ["model", "n_train", *SCORE_COLUMNS, "kept epoch", "train s"]
    rows = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for d in docs:
        t, s = d["test"], d["swap"]
        kept = "—" if d.get("epochs") in (None, 0) else f"{d['selected_epoch']} of {d['epochs']}"
        rows.append("| " + " | ".join([
            f"`{d['config']}`", str(d["n_train"]), f"{t['l1_x1e3']:.3f}", f"{t['dame_x1e2']:.3f}",
            f"{t['dihedral_x1e2']:.3f}", f"{s['detail_transferred']:.3f}", f"{s['leak_high_to_low']:.4f}",
            f"{s['leak_low_to_high']:.3f}", kept, f"{d['train_seconds']:.0f}"]) + " |")
    return "\n".join(rows) + "\n"


def figure(results: str | Path, out: str | Path | None = None) -> Path:
    """Test DAME* and τ against n_train, one line per configuration (``learning_curve.png``)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    docs = load(results)
    if not docs:
        raise SpectralMeshError(f"{results}: no learning-curve results (n<N>_<config>.json)")
    out = Path(out) if out else Path(results) / "learning_curve.png"
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6))
    for cfg in dict.fromkeys(d["config"] for d in docs):
        ds = [d for d in docs if d["config"] == cfg]
        n = [d["n_train"] for d in ds]
        for ax, val in zip(axes, ([d["test"]["l1_x1e3"] for d in ds], [d["test"]["dame_x1e2"] for d in ds],
                                  [d["swap"]["detail_transferred"] for d in ds])):
            ax.plot(n, val, marker="o", label=cfg)
    ns = sorted({d["n_train"] for d in docs})
    for ax, title in zip(axes, (f"test {heading(METRICS[0])}", f"test {heading(METRICS[1])}", "detail transferred τ")):
        ax.set_xscale("log")
        ax.set_xticks(ns, [str(n) for n in ns])
        ax.minorticks_off()
        ax.set_xlabel("training meshes")
        ax.set_title(title)
        ax.grid(alpha=0.3)
    axes[2].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def oracle_table(folder: str | Path) -> str:
    """The markdown table of ``research/probes/detail_oracle.py``'s results (``oracle_*.json`` in
    ``folder``): per set of test pairs, tau of the exact wrinkle-only and pore-only swaps and the
    wrinkles' share of the true change's energy."""
    from spectralmesh.errors import SpectralMeshError
    from spectralmesh.io.files import read_json

    files = sorted(Path(folder).glob("oracle_*.json"))
    if not files:
        raise SpectralMeshError(f"{folder}: no oracle_*.json (research/probes/detail_oracle.py writes them)")
    lines = ["| test pairs | τ, wrinkles only (exact) | τ, pores only (exact) | share of ‖T − A‖² that is wrinkles |",
             "|---|---|---|---|"]
    for f in files:
        d = read_json(f)
        try:
            w, p = d["wrinkles"], d["pores"]
            lines.append(f"| {d['data']} (`{d['prepared']}`, {int(d['pairs'])} pairs) | {w['tau_mean']:.3f} "
                         f"(median {w['tau_median']:.3f}, sd {w['tau_sd']:.2f}) | {p['tau_mean']:.3f} | "
                         f"{d['energy_wrinkles']:.3f} |")
        except (KeyError, TypeError, ValueError) as e:
            raise SpectralMeshError(f"{f}: not a detail-oracle result ({e})") from None
    return "\n".join(lines) + "\n"


def epochs_table(results: str | Path, configs: list[str] | None = None) -> str:
    """Per trained network (``configs``, default every one with epochs): validation L1 of each band
    after every epoch against its start (``val_l1_per_epoch`` / ``selection.start``): the first and
    last epoch of the high band, the low band's best and last epoch."""
    docs = [d for d in load(results) if d.get("val_l1_per_epoch") and (configs is None or d["config"] in configs)]
    if not docs:
        raise SpectralMeshError(f"{results}: no trained network among the learning-curve results")
    lines = ["| model | n_train | steps | high band, epoch 1 → last | low band, best epoch | low band, last epoch |",
             "|---|---|---|---|---|---|"]
    for d in docs:
        try:
            st, val = d["selection"]["start"], d["val_l1_per_epoch"]
            rel = {b: [100 * (e[b] / st[b] - 1) for e in val] for b in ("high", "low")}
        except (KeyError, TypeError, ZeroDivisionError) as e:
            raise SpectralMeshError(f"{results}: n={d.get('n_train')} {d.get('config')}: no per-epoch validation ({e})") from None
        best = min(range(len(val)), key=lambda i: rel["low"][i])
        lines.append(f"| `{d['config']}` | {d['n_train']:,} | {d['steps']:,} | {rel['high'][0]:+.1f} % → "
                     f"{rel['high'][-1]:+.1f} % | {rel['low'][best]:+.2f} % (epoch {best + 1}) | {rel['low'][-1]:+.2f} % |")
    return "\n".join(lines) + "\n"


def hybrid_table(folder: str | Path) -> str:
    """The markdown table of ``research/probes/band_hybrid.py``'s results (``hybrid_n<N>_*.json`` in
    ``folder``): each hybrid beside the closed form of the same n (``<folder>/../n<N>_pca.json``),
    test L1 / DAME* / |Δθ|, τ, both leaks and the validation L1 per band."""
    from spectralmesh.io.files import read_json

    files = sorted(Path(folder).glob("hybrid_n*_*.json"))
    if not files:
        raise SpectralMeshError(f"{folder}: no hybrid_n<N>_*.json (research/probes/band_hybrid.py writes them)")
    head = ["model", "n_train", *SCORE_COLUMNS, "val L1 low x1e-3", "val L1 high x1e-3"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for f in files:
        try:
            d = read_json(f)
            n = int(d["n_train"])
            ref_file = Path(folder).parent / f"n{n}_pca.json"
            if not ref_file.is_file():
                raise SpectralMeshError(f"{f}: its closed form {ref_file} is missing")
            ref = read_json(ref_file)
            label = (f"hybrid: {', '.join(d['trained_bands'])} trained (epoch {d['from_epoch']}), "
                     "the rest at the start")
            for name, r in (("`pca` (closed form)", ref), (label, d)):
                t, sw, v = r["test"], r["swap"], r["band_l1"]["val"]
                lines.append("| " + " | ".join([
                    name, str(n), f"{t['l1_x1e3']:.4f}", f"{t['dame_x1e2']:.4f}", f"{t['dihedral_x1e2']:.4f}",
                    f"{sw['detail_transferred']:.4f}", f"{sw['leak_high_to_low']:.4f}", f"{sw['leak_low_to_high']:.3f}",
                    f"{v['low']['model'] * 1e3:.5f}", f"{v['high']['model'] * 1e3:.5f}"]) + " |")
        except (KeyError, TypeError, ValueError) as e:
            raise SpectralMeshError(f"{f}: not a band-hybrid result ({e})") from None
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m research.learning_curve", description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="prepare, train and score every (n, configuration)")
    r.add_argument("--data", required=True, help="an ict-multi data set (its manifest gives the swap truth)")
    r.add_argument("--ns", required=True, help="training set sizes, comma-separated (e.g. 255,1000,2550)")
    r.add_argument("--configs", default="pca,pca128,pca512", help=f"comma-separated, of {', '.join(CONFIGS)}")
    r.add_argument("--work", required=True, help="scratch folder (subsets, prepared sets, runs)")
    r.add_argument("--results", required=True, help="where the JSON results go")
    r.add_argument("--epochs", type=int, default=None, help="the networks' epochs (default: their preset's steps)")
    r.add_argument("--device", default="auto", help="auto, cpu or cuda")
    for name in ("table", "figure"):
        sub.add_parser(name).add_argument("results")
    a = p.parse_args(argv)
    try:
        if a.cmd == "run":
            try:
                ns = [int(x) for x in a.ns.split(",")]
            except ValueError:
                raise SpectralMeshError(f"--ns {a.ns!r}: expected comma-separated integers") from None
            for n in ns:
                run_point(a.data, n, a.configs.split(","), a.work, a.results, epochs=a.epochs, device=a.device)
        elif a.cmd == "table":
            sys.stdout.write(table(a.results))
        else:
            print(figure(a.results))
    except SpectralMeshError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
