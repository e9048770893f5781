"""Quality against the band partition: ``evaluate --ks`` and ``evaluate --bands`` (issue 22, item 3).

The paper fixes two bands and k = 500 and names both as open problems (section 8): "an objective
function relating the quality of generated meshes to parameter k" and "partitioning into more than
two frequency bands". This workflow measures both on one data set. Each *band set* is a list of
ascending edges (``[500]``: the two bands of k = 500; ``[60, 500]``: low [0, 60), mid [60, 500),
high [500, N), :meth:`~spectralmesh.features.BandSpec.at_edges`). For each band set it prepares the
data set (every band standardised Euclidean, this package's default), trains the network preset
(``--preset``, default ``quick``) and fits the closed-form ``pca`` preset beside it (the linear
reference, seconds), and scores on the test split:

* L1, DAME* and |Δθ| of the reconstructions (:func:`~spectralmesh.metrics.scoring.score_reconstructions`);
* on an ``ict-multi`` data set (known factors), the **band-swap matrix**
  (:func:`~spectralmesh.eval.swap.band_swap_matrix`): for each band b and factor group f
  (identity, expression, detail) the share of the true change "A with B's f" that swapping B's
  code of band b into A adds (all groups regressed at once), and the same for the oracle swap of
  the true band components (the best any model with that partition can do). ``tau_detail``, the
  projection of the high-band swap on the detail truth, is the ``tau`` of ``evaluate``.

``--ks 100,250,500,1000`` is the band sets [100], [250], [500], [1000]: the paper's Figure 3 with
the quality axis (``k_sweep.png``: L1, DAME* and tau against k). ``--bands 500 60,500`` compares a
two- and a three-band model on the same metrics.

Writes ``results.json`` (one row per band set and preset), ``report.md`` and the plot; each
trained variant is cached (``variants/NAME.json`` with its provenance) and reused by a rerun with
the same inputs. Results committed under ``docs/evaluation/bands/`` (docs/evaluation.md, "More than
two bands, and quality against k").
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence


from ..errors import SpectralMeshError
from ..metrics.scoring import METRICS, heading
from ..spectral.bands import DEFAULT_K

#: the linear reference fitted beside every network (closed form, seconds)
REFERENCE_PRESET = "pca"
#: bump when the scoring changes (part of each variant's provenance)
SCORING_VERSION = 1


@dataclass
class BandStudyConfig:
    dataset: Path
    out: Path
    band_sets: list[list[int]] = field(default_factory=lambda: [[DEFAULT_K]])
    preset: str = "quick"
    epochs: int | None = None
    gamma: float = 1.0
    seed: int = 0
    device: str = "auto"
    precision: str | None = None
    threads: int | None = None
    reference: bool = True  # also fit the pca preset per band set
    latent_channels: int | None = None  # code channels per band (None: the preset's, 4): a capacity control
    progress: bool = True
    overwrite: bool = False


def _say(msg: str) -> None:
    print(f"[evaluate] {msg}", flush=True)


def set_name(edges: Sequence[int], latent_channels: int | None = None) -> str:
    """``k500`` for two bands, ``bands60-500`` for more; ``_lc6`` with 6 code channels per band."""
    name = f"k{edges[0]}" if len(edges) == 1 else "bands" + "-".join(str(e) for e in edges)
    return name + (f"_lc{latent_channels}" if latent_channels else "")


def check_band_sets(band_sets: Sequence[Sequence[int]], flag: str = "--bands") -> list[list[int]]:
    """Each set's edges by :func:`spectralmesh.features.check_edges`, no set twice, at least one."""
    from ..features import check_edges

    out = []
    for s in band_sets:
        edges = check_edges(s, f"{flag} band edges")
        if edges in out:
            raise SpectralMeshError(f"{flag}: band set {','.join(map(str, edges))} given twice")
        out.append(edges)
    if not out:
        raise SpectralMeshError(f"{flag}: give at least one band set")
    return out


def _variant(cfg: BandStudyConfig, edges: list[int], preset: str, multi: bool) -> dict:
    from ..apps.model import MeshModel
    from ..features import BandSpec
    from ..metrics.scoring import score_reconstructions
    from ..prepare import prepare
    from ..prepared import load_aligned, split_names
    from ..train.runs import ensure_trained

    name = set_name(edges, cfg.latent_channels)
    prep = prepare(cfg.dataset, cfg.out / "prepared" / set_name(edges), k=edges[-1], bands=BandSpec.at_edges(edges),
                   seed=cfg.seed, progress=cfg.progress, overwrite=True, say=lambda m: _say(f"prepare: {m}"))
    run = cfg.out / "runs" / f"{preset}_{name}"
    t0 = time.perf_counter()
    reference = preset == REFERENCE_PRESET
    done = ensure_trained(prep, run, preset=preset, gamma=cfg.gamma, epochs=None if reference else cfg.epochs,
                          seed=cfg.seed, device=cfg.device, progress=cfg.progress,
                          say=lambda m: _say(f"train: {m}"), precision=None if reference else cfg.precision,
                          threads=cfg.threads,
                          **({"latent_channels": cfg.latent_channels} if cfg.latent_channels else {}))
    seconds = time.perf_counter() - t0
    model = MeshModel.load(run)
    test = load_aligned(prep, "test")
    sc = score_reconstructions(model.reconstruct(test), test, model.faces)
    row = {"band_set": edges, "name": name, "preset": preset, "bands": list(model.bands), "run": str(run),
           "code_sizes": model.code_sizes(),
           "training": done, "train_seconds": seconds, "gamma": model.gamma,
           "preset_description": model.net.config.get("preset_description", preset),
           "test": {k: sc[k] for k in ("l1_x1e3", "dame_x1e2", "dihedral_x1e2", "n")}}
    if multi:
        from ..eval.swap import band_swap_matrix

        names = split_names(prep, "test")
        if len(names) < 2:
            names = names + split_names(prep, "val")
        m = band_swap_matrix(model, cfg.dataset, names)
        row["swap"] = m
        row["tau_detail"] = m["tau"]["high"]["detail"]
        _say(f"{preset} {name}: test L1 {sc['l1_x1e3']:.3f}e-3, DAME* {sc['dame_x1e2']:.3f}e-2, "
             f"tau(high->detail) {row['tau_detail']:.3f} (oracle share {m['oracle_share']['high']['detail']:.3f})")
    else:
        _say(f"{preset} {name}: test L1 {sc['l1_x1e3']:.3f}e-3, DAME* {sc['dame_x1e2']:.3f}e-2")
    return row


def _provenance(cfg: BandStudyConfig, edges, preset: str, data_digest: str) -> dict:
    from ..provenance import record

    ref = preset == REFERENCE_PRESET
    lc = {"latent_channels": cfg.latent_channels} if cfg.latent_channels else {}
    return record(dataset=data_digest, band_set=list(edges), preset=preset, gamma=cfg.gamma, seed=cfg.seed, **lc,
                  epochs=None if ref else cfg.epochs, precision=None if ref else cfg.precision,
                  scoring=SCORING_VERSION)


def band_study(cfg: BandStudyConfig) -> dict:
    """Train and score every band set (module docstring); write results.json, report.md, k_sweep.png."""
    from ..io.files import OutputDir, atomic_write_text, refuse_inputs, write_json
    from ..train.presets import get_preset
    from .evaluate import _dataset_digest, cached_variant

    cfg.out, cfg.dataset = Path(cfg.out), Path(cfg.dataset)
    cfg.band_sets = check_band_sets(cfg.band_sets)
    if not cfg.dataset.is_dir():
        raise SpectralMeshError(f"{cfg.dataset}: no such data set folder")
    get_preset(cfg.preset, epochs=cfg.epochs, precision=cfg.precision)  # a bad preset fails before any work
    od = OutputDir(cfg.out, overwrite=cfg.overwrite)
    refuse_inputs([cfg.out], [cfg.dataset])
    if cfg.out.is_dir() and not (cfg.out / "variants").is_dir():
        od.check_empty()
    od.mkdir()
    presets = [cfg.preset] + ([REFERENCE_PRESET] if cfg.reference and cfg.preset != REFERENCE_PRESET else [])
    from ..data.factor_sets import has_factors

    multi = has_factors(cfg.dataset)
    digest = _dataset_digest(cfg.dataset)
    _say(f"band sets {'; '.join(','.join(map(str, s)) for s in cfg.band_sets)}; presets {', '.join(presets)}; "
         f"seed {cfg.seed}" + ("; band swaps against the generator's factors" if multi else ""))
    rows = []
    for edges in cfg.band_sets:
        for preset in presets:
            key = f"{preset}_{set_name(edges, cfg.latent_channels)}"
            cache = cfg.out / "variants" / f"{key}.json"
            want = _provenance(cfg, edges, preset, digest)
            doc = cached_variant(cache, want, key, say=_say)
            if doc is not None:
                if "code_sizes" not in doc:  # a result of before the code sizes were recorded
                    from ..apps.model import MeshModel

                    doc["code_sizes"] = MeshModel.load(doc["run"]).code_sizes()
                rows.append(doc)
                continue
            doc = _variant(cfg, edges, preset, multi)
            doc["provenance"] = want
            write_json(cache, doc)
            rows.append(doc)
    summary = {"dataset": str(cfg.dataset), "seed": cfg.seed, "gamma": cfg.gamma, "presets": presets,
               "latent_channels": cfg.latent_channels,
               "band_sets": cfg.band_sets, "multi_frequency": multi,
               "metrics": "test split; L1 x1e-3; DAME* x1e-2; |Δθ| x1e-2; tau: share of the true change moved by "
                          "a band swap (1: exact, 0: nothing)",
               "rows": [{k: v for k, v in r.items() if k != "provenance"} for r in rows]}
    figures = []
    if len([s for s in cfg.band_sets if len(s) == 1]) >= 2:
        figures.append(plot_k_sweep(summary, cfg.out / "k_sweep.png"))
    summary["figures"] = [p.name for p in figures]
    write_json(cfg.out / "results.json", summary)
    atomic_write_text(cfg.out / "report.md", report_markdown(summary))
    return summary


def plot_k_sweep(summary: dict, path: Path) -> Path:
    """L1, DAME* and (with factors) tau against k for the two-band sets, one line per preset."""
    from ..report.plotting import pyplot, save_figure

    plt = pyplot()
    panels = [(m, f"test {heading(m).replace(' x', ' (x')})") for m in METRICS[:2]]
    if summary["multi_frequency"]:
        panels.append(("tau", "detail transferred tau (high-band swap)"))
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.4))
    for preset in summary["presets"]:
        rows = sorted((r for r in summary["rows"] if r["preset"] == preset and len(r["band_set"]) == 1),
                      key=lambda r: r["band_set"][0])
        ks = [r["band_set"][0] for r in rows]
        for ax, (key, label) in zip(axes, panels):
            ys = [r["tau_detail"] if key == "tau" else r["test"][key] for r in rows]
            ax.plot(ks, ys, marker="o", label=preset)
            ax.set_xscale("log")
            ax.set_xlabel("k (eigenvectors in the low band)")
            ax.set_title(label, fontsize=9)
    if summary["multi_frequency"]:
        rows = sorted((r for r in summary["rows"] if r["preset"] == summary["presets"][0] and len(r["band_set"]) == 1),
                      key=lambda r: r["band_set"][0])
        axes[-1].plot([r["band_set"][0] for r in rows], [r["swap"]["oracle_share"]["high"]["detail"] for r in rows],
                      ls="--", color="gray", label="oracle (true bands)")
    axes[0].legend(fontsize=8)
    if summary["multi_frequency"]:
        axes[-1].legend(fontsize=8)
    fig.suptitle(f"quality against k ({Path(summary['dataset']).name}, test split)", fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path)


def _f(x, nd=3) -> str:
    return "–" if x is None else f"{x:.{nd}f}"


def _swap_header(groups: Sequence[str], lead: str, lead_cols: int) -> list[str]:
    """The header of a band-swap table (``lead``: the first columns, ``lead_cols`` of them)."""
    return [f"| {lead} | " + " | ".join(groups) + " | unexplained | oracle: " + " | ".join(groups) + " | unexplained |",
            "|" + "---|" * lead_cols + "---|" * (2 * len(groups) + 2)]


def _swap_cells(m: dict, band: str) -> str:
    """One band's shares of a band-swap matrix ``m`` (model, then oracle) as table cells."""
    gs = list(m["groups"]) + ["unexplained"]
    return (" | ".join(_f(m["share"][band][g]) for g in gs) + " | "
            + " | ".join(_f(m["oracle_share"][band][g]) for g in gs) + " |")


def report_markdown(summary: dict) -> str:
    lines = [f"# Band partitions on {summary['dataset']}", "", summary["metrics"], "",
             "| band set | bands | preset | L1 | DAME* | \\|Δθ\\| | tau (high → detail) |", "|---|---|---|---|---|---|---|"]
    for r in summary["rows"]:
        t = r["test"]
        lines.append(f"| {','.join(map(str, r['band_set']))} | {', '.join(r['bands'])} | {r['preset']} | "
                     f"{t['l1_x1e3']:.3f} | {t['dame_x1e2']:.3f} | {t['dihedral_x1e2']:.3f} | {_f(r.get('tau_detail'))} |")
    if summary["multi_frequency"]:
        lines += ["", "## Band swaps against the generator's factors", "",
                  "share[band][factor]: the swap of B's code of the band into A, regressed jointly on the true "
                  "changes 'A with B's identity / expression / detail' (1: all of that factor moved, 0: none); "
                  "oracle: the same for B's true band component; unexplained: the share of the swap's change "
                  "along none of them.", ""]
        for r in summary["rows"]:
            m = r["swap"]
            lines += [f"### {r['preset']} {r['name']} ({m['n']} test pairs)", "", *_swap_header(m["groups"], "band", 1)]
            for b in m["bands"]:
                lines.append(f"| {b} | " + _swap_cells(m, b))
            lines.append("")
    for f in summary.get("figures", []):
        lines += ["", f"![]({f})"]
    return "\n".join(lines) + "\n"

