"""``evaluate``: the paper's reconstruction comparison on one dataset (7.1, Tables 3-4, Figure 3).

Variants, all trained with the same preset on the same split:
  ours            two bands (k = 500): normalised DR high band (per channel, sec. 4.1.2) + standardised
                  Euclidean low band, γ = 1
  ours_g04        the same with γ = 0.4 (section 6's partial conditioning)
  ours_e          this package's default model (issue 20): both bands standardised Euclidean, the
                  PCA-started linear path of the preset (``quick``), γ = 1
  ours_e_g04      the same with γ = 0.4
  ours_hv         ours (γ = 1) with the high band's DR normalised per vertex (beyond the paper: on data
                  whose detail touches a few patches, it lets the high code carry the detail)
  dr_norm         one vcConv VAE (Z = 64) on DR normalised per channel   ("DR" in Table 3)
  dr_norm_vertex  the same, DR normalised per vertex and channel         (this package's former default)
  euclidean_std   one VAE on standardised Euclidean coordinates           ("Euclidean Std.")
  euclidean       one VAE on raw Euclidean coordinates                    ("Euclidean")
  dr              one VAE on DR without normalisation                     (Table 4 ablation)
  spectral_pca    the linear reference of the two-band model (issue 20): PCA per band with ours' code
                  sizes (32 + 32), fitted in closed form on the train split's bands (preset ``pca``,
                  architecture ``linear``, spectralmesh.nn.linear_path); scored like the networks,
                  swaps and leaks included
  pca64           a PCA morphable model with up to 64 components (beyond the paper; the true
                  count, min(64, training meshes - 1), is reported)
Each variant's reconstructions of train / val / test are scored with L1 (x1e-3), DAME* and the
unmasked |Δθ| (x1e-2; :mod:`spectralmesh.metrics.scoring`).

Resumable variant by variant: each finished variant is stored as ``variants/<v>.json`` with the
provenance of what made it (prepared directory, trained run, scoring); a rerun reuses it only
when everything matches, else retrains/rescores and says why. An interrupted training resumes.
"""
from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..data.splits import SPLITS
from ..errors import SpectralMeshError
from ..features import BandSpec
from ..spectral.bands import DEFAULT_K

LABELS = {
    "ours": "Ours (spectral, γ=1)",
    "ours_g04": "Ours (spectral, γ=0.4)",
    "ours_hv": "Ours (γ=1, high band DR per vertex)",
    "ours_e": "Ours, default bands (high std. Euclidean, γ=1)",
    "ours_e_g04": "Ours, default bands (high std. Euclidean, γ=0.4)",
    "dr_norm": "DR (normalised per channel)",
    "dr_norm_vertex": "DR (normalised per vertex)",
    "euclidean_std": "Euclidean Std.",
    "euclidean": "Euclidean",
    "dr": "DR without normalisation",
    "spiralnet": "SpiralNet++ (Eucl. Std.)",
    "neural3dmm": "Neural 3DMM (Eucl. Std.)",
    "feastnet": "FeaStNet (Eucl. Std.)",
    "pca64": "PCA-64",
    "spectral_pca": "Spectral PCA (32 + 32, closed form)",
}
#: variant -> (representation of its single band, or None for the two-band model; architecture)
SPECS = {"ours": (None, "vcconv"), "ours_g04": (None, "vcconv"), "ours_hv": (None, "vcconv"),
         "spectral_pca": (None, "linear"), "ours_e": (None, "vcconv"), "ours_e_g04": (None, "vcconv"),
         "dr_norm": ("dr_norm", "vcconv"),
         "dr_norm_vertex": ("dr_norm_vertex", "vcconv"), "euclidean_std": ("euclidean_std", "vcconv"),
         "euclidean": ("euclidean", "vcconv"), "dr": ("dr", "vcconv"), "spiralnet": ("euclidean_std", "spiralnet"),
         "neural3dmm": ("euclidean_std", "neural3dmm"), "feastnet": ("euclidean_std", "feastnet")}
#: the shipped default and its closed form first (issue 27), then the paper's configuration (DR high band)
DEFAULT_VARIANTS = ("ours_e", "spectral_pca", "ours", "ours_g04", "dr_norm", "dr_norm_vertex", "euclidean_std", "euclidean", "dr", "pca64")
#: the paper's Table 2: ours and four architectures (Mesh Autoencoder = vcConv on Euclidean coordinates)
TABLE2_VARIANTS = ("ours", "euclidean", "spiralnet", "neural3dmm", "feastnet")
#: the two-band variants: γ, the high band's representation, and their name in the applications' tables
GAMMA = {"ours": 1.0, "ours_g04": 0.4, "ours_hv": 1.0, "spectral_pca": 1.0, "ours_e": 1.0, "ours_e_g04": 0.4}
HIGH_REP = {"ours": "dr_norm", "ours_g04": "dr_norm", "ours_hv": "dr_norm_vertex", "spectral_pca": "euclidean_std",
            "ours_e": "euclidean_std", "ours_e_g04": "euclidean_std"}
APP_LABELS = {"ours": "ours γ=1", "ours_g04": "ours γ=0.4", "ours_hv": "ours γ=1, high per vertex",
              "spectral_pca": "spectral PCA", "ours_e": "default γ=1", "ours_e_g04": "default γ=0.4"}
#: variants trained with their own preset whatever --preset says (the closed-form linear reference)
FIXED_PRESET = {"spectral_pca": "pca"}
#: bump when the scoring of a variant changes (part of each variant's provenance)
SCORING_VERSION = 2


@dataclass
class EvalConfig:
    dataset: Path
    out: Path
    preset: str = "quick"
    epochs: int | None = None
    k: int = DEFAULT_K
    seed: int = 0
    device: str = "auto"
    variants: tuple[str, ...] = DEFAULT_VARIANTS
    progress: bool = True
    overwrite: bool = False
    precision: str | None = None  # override of the preset's precision (e.g. bf16 for the paper preset on a CPU)
    threads: int | None = None
    figure_steps: int = 5  # steps of the eq. 10 interpolation figures (steps x steps renders per model)
    edit_columns: int = 4  # edits shown per band and model (Figure 10)
    tile_scale: float = 1.0  # size of every figure tile against the default (0.5: a quarter of the pixels)


def _say(msg: str) -> None:
    print(f"[evaluate] {msg}", flush=True)


def _single_rep(variant: str) -> str:
    """The representation of a single-band variant (PCA reads the aligned Euclidean meshes)."""
    return "euclidean" if variant == "pca64" else SPECS[variant][0]


def prepared_dir(out: Path, variant: str) -> Path:
    """Where a variant's prepared directory lives under ``out`` (variants with equal inputs share one)."""
    if variant in GAMMA:
        return Path(out) / "prepared" / ("ours" if HIGH_REP[variant] == "dr_norm" else f"ours_{HIGH_REP[variant]}")
    return Path(out) / "prepared" / _single_rep(variant)


def _prepared_for(cfg: EvalConfig, variant: str) -> Path:
    from ..prepare import prepare

    say = lambda m: _say(f"prepare: {m}")  # noqa: E731
    if variant in GAMMA:
        bands = [BandSpec("high", HIGH_REP[variant], cfg.k, None), BandSpec("low", "euclidean_std", 0, cfg.k)]
        return prepare(cfg.dataset, prepared_dir(cfg.out, variant), k=cfg.k, bands=bands, seed=cfg.seed,
                       progress=cfg.progress, overwrite=True, say=say)
    return prepare(cfg.dataset, prepared_dir(cfg.out, variant), bands=BandSpec.single(_single_rep(variant)), seed=cfg.seed,
                   progress=cfg.progress, overwrite=True, say=say)


def _score_splits(reconstruct, prep: Path, F: np.ndarray) -> dict:
    from ..metrics.scoring import score_reconstructions
    from ..prepared import load_aligned

    return {s: score_reconstructions(reconstruct(A), A, F) for s in SPLITS for A in [load_aligned(prep, s)]}


def _run_network_variant(cfg: EvalConfig, variant: str) -> dict:
    from ..apps.model import MeshModel
    from ..train.runs import ensure_trained

    prep = _prepared_for(cfg, variant)
    run = cfg.out / "runs" / variant
    t0 = time.perf_counter()
    arch = SPECS[variant][1]
    preset = FIXED_PRESET.get(variant, cfg.preset)
    epochs = None if variant in FIXED_PRESET else cfg.epochs
    done = ensure_trained(prep, run, preset=preset, gamma=GAMMA.get(variant, 1.0), epochs=epochs,
                          seed=cfg.seed, device=cfg.device, progress=cfg.progress, say=lambda m: _say(f"train: {m}"),
                          precision=cfg.precision, threads=cfg.threads,
                          **({"architecture": arch} if arch != "vcconv" else {}))
    t_train = time.perf_counter() - t0
    model = MeshModel.load(run)
    conf = model.net.config
    hist = conf.get("training", {})
    secs = _epoch_seconds(run)
    return {"variant": variant, "label": LABELS[variant], "run": str(run), "train_seconds": t_train,
            "training": done, "preset": conf.get("preset_description", preset), "architecture": arch,
            "parameters": conf.get("parameters", {}).get("total"), "seconds_per_epoch": secs,
            "epochs": hist.get("epochs"), "steps": hist.get("steps"), "gamma": model.gamma,
            "selected_epoch": hist.get("selected_epoch"),
            "splits": _score_splits(model.reconstruct, prep, model.faces)}


def _epoch_seconds(run: Path) -> float | None:
    """Median wall time of an epoch (train + validation) from the run's losses.csv."""
    import csv

    p = run / "losses.csv"
    if not p.is_file():
        return None
    vals = [float(r["seconds"]) for r in csv.DictReader(p.open()) if r.get("seconds")]
    return float(np.median(vals)) if vals else None


def _run_pca(cfg: EvalConfig) -> dict:
    from ..io.tensors import read_tensors
    from ..prepared import load_aligned
    from ..eval.pca import PCAModel

    prep = _prepared_for(cfg, "pca64")  # aligned meshes only
    F = read_tensors(prep / "template.safetensors", required=("faces",))["faces"]
    train = load_aligned(prep, "train")
    model = PCAModel.fit(train, n_components=64)
    label = f"PCA-{model.n_components}" + (" (= training meshes - 1: exact on train)" if model.n_components < 64 else "")
    return {"variant": "pca64", "label": label, "components": model.n_components,
            "splits": _score_splits(model.reconstruct, prep, F)}


def _dataset_digest(dataset: Path) -> str:
    from ..data.meshset import MeshSet
    from ..provenance import array_digest

    ms = MeshSet.load(dataset)
    split = Path(dataset) / "split.json"
    return array_digest([ms.vertices, ms.faces], extra=[ms.names, split.read_text() if split.is_file() else None])


def _variant_provenance(cfg: EvalConfig, variant: str, dataset_digest: str) -> dict:
    from ..provenance import record

    return record(dataset=dataset_digest, variant=variant, preset=cfg.preset, epochs=cfg.epochs, k=cfg.k,
                  seed=cfg.seed, precision=cfg.precision, scoring=SCORING_VERSION)


def cached_variant(cache: Path, want: dict, name: str, needs_run: bool = True, say=_say) -> dict | None:
    """The cached result ``cache`` (variants/NAME.json) if its provenance is ``want`` and (for a
    trained variant, ``needs_run``) its model directory still exists; else None, saying why."""
    from ..io.files import read_json
    from ..provenance import mismatch

    if not cache.is_file():
        return None
    try:
        doc = read_json(cache, "variant result")
    except SpectralMeshError:
        doc = {}
    why = mismatch(doc.get("provenance"), want)
    if why is None and (not needs_run or Path(doc.get("run", "")).is_dir()):
        say(f"{name}: reusing {cache}")
        return doc
    say(f"{name}: {why or 'its model directory is gone'}, recomputing")
    return None


def evaluate(cfg: EvalConfig) -> dict:
    """Train/score every variant; write results.json, report.md and figures under ``cfg.out``."""
    from ..io.files import OutputDir, read_json, write_json
    from ..train.presets import get_preset

    cfg.out = Path(cfg.out)
    unknown = set(cfg.variants) - set(LABELS)
    if unknown:
        raise SpectralMeshError(f"--variants: unknown {sorted(unknown)}; choose from {', '.join(LABELS)}")
    od = OutputDir(cfg.out, overwrite=cfg.overwrite)
    if cfg.out.is_dir() and not (cfg.out / "results.json").is_file() and not (cfg.out / "variants").is_dir():
        od.check_empty()
    od.mkdir()
    preset_text = get_preset(cfg.preset, epochs=cfg.epochs, precision=cfg.precision).describe()
    _say(f"preset {preset_text}; k = {cfg.k}; seed {cfg.seed}; variants {', '.join(cfg.variants)}")
    results = {}
    reused = []
    data_digest = _dataset_digest(cfg.dataset)
    for v in cfg.variants:
        cache = cfg.out / "variants" / f"{v}.json"
        want = _variant_provenance(cfg, v, data_digest)
        doc = cached_variant(cache, want, v, needs_run=v != "pca64", say=_say)
        if doc is not None:
            results[v] = doc
            reused.append(v)
            continue
        _say(f"{v}: {'fitting' if v == 'pca64' else 'training'} ({LABELS[v]})")
        doc = _run_pca(cfg) if v == "pca64" else _run_network_variant(cfg, v)
        doc["provenance"] = want
        write_json(cache, doc)
        results[v] = doc
    from .evaluate_report import write_eval_report

    # the applications, figures and report follow from the variants: a rerun in which every variant was
    # reused, over a finished report of the same variants, reuses them too
    report_provenance = json.loads(json.dumps({v: results[v]["provenance"] for v in cfg.variants}))
    if len(reused) == len(cfg.variants) and (cfg.out / "report.md").is_file() and (cfg.out / "results.json").is_file():
        try:
            old = read_json(cfg.out / "results.json", "results")
        except SpectralMeshError:
            old = {}
        if old.get("provenance") == report_provenance:
            _say(f"every variant reused: keeping {cfg.out / 'report.md'} and its figures")
            return old
    apps = _applications(cfg, results)
    summary = {"dataset": str(cfg.dataset), "preset": preset_text, "epochs": cfg.epochs, "k": cfg.k, "seed": cfg.seed,
               "dr_normalisation": "per channel (ours, dr_norm); per vertex (dr_norm_vertex)",
               "metrics": "L1 x1e-3; DAME* x1e-2 (this package's masking); |Δθ| x1e-2 (unmasked)",
               "variants": {v: {"label": d["label"],
                                **{s: {m: d["splits"][s][m] for m in ("l1_x1e3", "dame_x1e2", "dihedral_x1e2", "n")}
                                   for s in SPLITS}} for v, d in results.items()}}
    if apps:
        summary["applications"] = {k: v for k, v in apps.items() if k != "figures"}
    summary["provenance"] = report_provenance
    write_json(cfg.out / "results.json", summary)
    write_eval_report(cfg, results, summary, apps, prepared_of=prepared_dir)
    return summary


def _applications(cfg: EvalConfig, results: dict) -> dict:
    """Figures 9-10, the measured disentanglement, sample variety and (on a data set with known
    factors) the band swaps, for the two-band models among the variants."""
    from ..apps.model import MeshModel
    from ..prepared import load_aligned, split_names
    from .figures import TILE, disentanglement_rows, diversity_rows, edit_figures, interpolation_figures, scaled

    two = [v for v in GAMMA if v in results]
    if not two:
        return {}
    models = {APP_LABELS[v]: MeshModel.load(results[v]["run"]) for v in two}
    prep = prepared_dir(cfg.out, two[0])  # the aligned meshes are the same in every prepared directory
    test = load_aligned(prep, "test")
    figs = cfg.out / "figures"
    figs.mkdir(parents=True, exist_ok=True)
    order = np.argsort(results[two[0]]["splits"]["test"]["per_mesh_l1_x1e3"])
    A, B = test[int(order[len(order) // 2])], test[int(order[-1])]
    tile = scaled(TILE, cfg.tile_scale)
    out = {"figures": interpolation_figures(models, A, B, cfg.figure_steps, figs, tile)
           + edit_figures(models, A, cfg.edit_columns, cfg.seed, figs, tile)}
    rows, raw = disentanglement_rows(models, test[: min(8, len(test))], n_edits=8, seed=cfg.seed)
    out["disentanglement_rows"], out["disentanglement"] = rows, raw
    rows, raw = diversity_rows(models, load_aligned(prep, "train"), seed=cfg.seed)
    out["diversity_rows"], out["diversity"] = rows, raw
    from ..data.factor_sets import has_factors

    if has_factors(cfg.dataset):
        from ..eval.swap import band_swap_scores

        names = split_names(prep, "test")
        if len(names) < 2:  # a tiny set: pair the test mesh with the validation meshes
            names = names + split_names(prep, "val")
        out["band_swap"] = {label: band_swap_scores(m, cfg.dataset, names) for label, m in models.items()}
        from .figures import swap_figures

        out["figures"] += swap_figures(models, cfg.dataset, names, figs, tile=scaled((260, 300), cfg.tile_scale))
        _say(f"band swaps on {len(names)} test pairs: " + "; ".join(
            f"{lab} swap L1 {r['swap']['l1_x1e3']:.3f}e-3, leak high->low {r['leak_high_to_low']:.3f}"
            for lab, r in out["band_swap"].items()))
    return out
