"""The main job (``make demo``): ICT heads -> prepare -> the closed-form model and its report (a
usable result within minutes: ``report_closed_form.html`` and the studio command) -> train γ=1 and
γ=0.4 -> applications -> report (the closed-form model beside the networks).

Every step caches its output under the run folder and is reused only when it was made from the
same inputs (each records its provenance: :mod:`spectralmesh.provenance`): the data set (its
manifest's generator settings), the prepared features, the trained models; otherwise the step
reruns and says why in one line. The figures are recomputed (cheap).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

from ..io.files import write_json
from ..spectral.bands import DEFAULT_K


@dataclass
class DemoConfig:
    out: Path = Path("runs/demo")
    n: int = 300
    data: str = "ict-multi"  # "ict-multi" (identity + expressions + detail, issue 12) or "ict" (identities)
    seed: int = 0
    region: str = "head"
    k: int = DEFAULT_K
    preset: str = "quick"
    gammas: tuple[float, ...] = (1.0, 0.4)
    single_reference: str = "euclidean_std"
    epochs: int | None = None
    src: str | None = None
    device: str = "auto"
    n_edits: int = 8
    grid_steps: int = 5  # α × β interpolation grid size (eq. 10)
    edit_columns: int = 4  # edits shown per band and model
    tile_scale: float = 1.0  # size of every figure tile against the default (0.5: a quarter of the pixels)
    progress: bool = True
    timings: dict = field(default_factory=dict)


def _say(msg: str) -> None:
    print(f"[demo] {msg}", flush=True)


def _timed(cfg: DemoConfig, name: str, fn):
    t0 = time.perf_counter()
    out = fn()
    cfg.timings[name] = time.perf_counter() - t0
    _say(f"{name}: {cfg.timings[name]:.1f} s")
    return out


def _dataset(cfg: DemoConfig) -> Path:
    from ..data.ict import default_source
    from ..data.ict_dataset import build_ict_dataset
    from ..data.ict_multi import FORMAT as MULTI
    from ..data.ict_multi import build_ict_multi_dataset
    from ..data.meshset import read_manifest

    if cfg.data not in ("ict", "ict-multi"):
        raise ValueError(f"unknown demo data {cfg.data!r}")
    d = cfg.out / "data"
    man = read_manifest(d) if (d / "manifest.json").is_file() else None
    src = Path(cfg.src) if cfg.src is not None else default_source()
    from ..provenance import package_version

    if cfg.data == "ict-multi":
        want = {"format": MULTI, "n": cfg.n, "seed": cfg.seed, "region": cfg.region}
        if man and all(man.get(k) == v for k, v in want.items()):
            _say(f"dataset: reusing {d}")
            return d
        _say(f"dataset: generating {cfg.n} multi-frequency ICT {cfg.region} meshes (seed {cfg.seed})")
        return build_ict_multi_dataset(d, n=cfg.n, seed=cfg.seed, region=cfg.region, src=src,
                                       progress=cfg.progress, overwrite=True)
    want = {"n": cfg.n, "seed": cfg.seed, "region": cfg.region, "source_path": str(src),
            "generator": f"spectralmesh {package_version()}"}
    if man:
        diff = [k for k, v in want.items() if man.get(k) != v]
        if not diff:
            _say(f"dataset: reusing {d}")
            return d
        _say(f"dataset: made with {diff[0]}={man.get(diff[0])!r}, now {want[diff[0]]!r}, sampling again")
    else:
        _say(f"dataset: sampling {cfg.n} ICT {cfg.region} meshes (seed {cfg.seed})")
    return build_ict_dataset(d, n=cfg.n, seed=cfg.seed, region=cfg.region, src=cfg.src, progress=cfg.progress,
                             overwrite=True)


def _train(cfg: DemoConfig, prepared: Path, run: Path, gamma: float, preset: str | None = None) -> None:
    from ..train.runs import ensure_trained

    epochs = cfg.epochs if preset is None else None
    ensure_trained(prepared, run, preset or cfg.preset, gamma, epochs, cfg.seed, cfg.device, cfg.progress,
                   say=lambda m: _say(f"train: {m}"))


def run_demo(cfg: DemoConfig) -> Path:
    """Run every step; returns the path of report.html."""
    from ..features import BandSpec
    from ..prepare import prepare

    cfg.out = Path(cfg.out)
    cfg.out.mkdir(parents=True, exist_ok=True)
    t_all = time.perf_counter()
    from ..train.presets import get_preset

    _say(f"preset {get_preset(cfg.preset, epochs=cfg.epochs).describe()}, k = {cfg.k}, seed {cfg.seed}")
    data = _timed(cfg, "dataset", lambda: _dataset(cfg))
    sayp = lambda m: _say(f"prepare: {m}")  # noqa: E731
    prep = _timed(cfg, "prepare", lambda: prepare(data, cfg.out / "prepared", k=cfg.k, seed=cfg.seed,
                                                   progress=cfg.progress, overwrite=True, say=sayp))
    prep1 = _timed(cfg, "prepare (single-band reference)",
                   lambda: prepare(data, cfg.out / "prepared_single", bands=BandSpec.single(cfg.single_reference),
                                   seed=cfg.seed, progress=cfg.progress, overwrite=True, say=sayp))
    closed = cfg.out / "model_pca"
    _timed(cfg, "closed-form model (train --preset pca)", lambda: _train(cfg, prep, closed, 1.0, preset="pca"))
    from .demo_report import write_closed_form_report

    early = _timed(cfg, "closed-form report", lambda: write_closed_form_report(cfg, prep, closed))
    cfg.timings["first result"] = time.perf_counter() - t_all
    _say(f"first result after {cfg.timings['first result'] / 60:.1f} min: the closed-form model {closed} "
         f"(report: {early}; explore it: spectralmesh studio --model {closed}); the networks follow")
    runs = {}
    for g in cfg.gammas:
        run = cfg.out / f"model_gamma{g:g}"
        _timed(cfg, f"train gamma={g:g}", lambda r=run, g=g: _train(cfg, prep, r, g))
        runs[g] = run
    single = cfg.out / "model_single"
    _timed(cfg, "train single-band reference", lambda: _train(cfg, prep1, single, 1.0))
    from .demo_report import write_demo_report

    report = _timed(cfg, "applications + report", lambda: write_demo_report(cfg, prep, runs, single, closed))
    cfg.timings["total"] = time.perf_counter() - t_all
    write_json(cfg.out / "timings.json", cfg.timings)
    _say(f"done in {cfg.timings['total'] / 60:.1f} min: {report}")
    return report

