"""The ``validated`` k criterion of ``prepare --k auto``.

``validated`` (``prepare --k auto --k-criterion validated``) answers the paper's open question
(section 8: "an objective function relating the quality of generated meshes to parameter k") by
measurement: for each k of a small sweep it prepares the **train and validation meshes only**
with the band cut at k (the same prepare, a scratch copy of the data set whose split.json has an
empty test split), fits a cheap model (default the closed-form ``pca`` preset:
:mod:`spectralmesh.nn.linear_path`, seconds per k) and scores its reconstructions of the
validation split with L1 and DAME* (:mod:`spectralmesh.metrics.scoring`). Both scores are put on
one scale by the mean predictor's (every validation mesh predicted by the training mean P_bar),

    J(k) = L1(k) / L1(P_bar) + DAME*(k) / DAME*(P_bar)

and the chosen k is the smallest of the sweep with J(k) <= (1 + TOLERANCE) min J: of ks that
score alike, the smaller basis. The test split is never read.

Options: ``sweep`` (default: ``k_max`` x {1/20, 1/10, 1/4, 1/2, 1}, rounded: 50, 100, 250, 500,
1000 for the default k_max of 1000), ``preset`` (default ``pca``; a network preset such as
``quick`` with ``steps`` is the budgeted variant), ``steps`` (optimiser steps of a network
preset; None: the preset's own).

The measurement of every criterion against the others is a study apart from the package:
``python -m research.choose_k`` (research/README.md).
"""
from __future__ import annotations

import shutil
import time
from pathlib import Path

from ..errors import SpectralMeshError
from ..spectral.k_criteria import KChoice, KContext, KCriterion, option_flag, register_k_criterion

#: the sweep without ``sweep``: these fractions of k_max
SWEEP_FRACTIONS = (0.05, 0.1, 0.25, 0.5, 1.0)
#: ks whose objective is within this fraction of the best count as equally good (the smallest wins)
TOLERANCE = 0.01


def default_sweep(k_max: int) -> list[int]:
    """``k_max`` x :data:`SWEEP_FRACTIONS`, rounded, distinct, at least 1."""
    return sorted({max(1, int(round(k_max * f))) for f in SWEEP_FRACTIONS})


def objective(l1: float, dame: float, l1_mean: float, dame_mean: float) -> float:
    """J(k) of the module docstring: each score as a fraction of the mean predictor's, summed."""
    return l1 / max(l1_mean, 1e-300) + dame / max(dame_mean, 1e-300)


def pick(sweep: list[int], J: list[float], tolerance: float = TOLERANCE) -> int:
    """The smallest k of ``sweep`` whose objective is within ``tolerance`` of the best."""
    best = min(J)
    return min(k for k, j in zip(sweep, J) if j <= best * (1 + tolerance))


def _link_or_copy(src: Path, dst: Path) -> None:
    try:
        dst.symlink_to(src.resolve())
    except OSError:  # no symlinks here: a copy
        shutil.copyfile(src, dst)


def _train_val_copy(ctx: KContext, folder: Path) -> Path:
    """A data set of the train and validation meshes only (links to their files) and a split.json
    with them and an empty test split: what the sweep prepares."""
    from ..data.splits import save_split

    folder.mkdir(parents=True, exist_ok=True)
    for name in ctx.split["train"] + ctx.split["val"]:
        src = ctx.files[name]
        _link_or_copy(src, folder / src.name)
    save_split(folder / "split.json", {"train": ctx.split["train"], "val": ctx.split["val"], "test": []}, ctx.seed)
    return folder


def score_k(ctx: KContext, data: Path, k: int, preset: str, steps: int | None) -> dict:
    """Prepare ``data`` with the cut at ``k``, fit ``preset``, score the validation split (L1, DAME*),
    and score the training mean P_bar as the prediction of every validation mesh."""
    import numpy as np

    from ..apps.model import MeshModel
    from ..metrics.scoring import score_reconstructions
    from ..prepare import prepare
    from ..prepared import load_aligned
    from ..train.loop import train

    work = Path(ctx.work)
    prep, run = work / f"prepared-k{k}", work / f"run-k{k}"
    t0 = time.perf_counter()
    try:
        prepare(data, prep, k=k, bands=ctx.bands_at(k), seed=ctx.seed, solver=ctx.solver, cache_dir=ctx.cache_dir,
                progress=False, overwrite=True, say=lambda m: None)
        over = {} if steps is None else {"steps": int(steps)}
        train(prep, run, preset=preset, seed=0, progress=False, cache_dir=ctx.cache_dir, log=lambda m: None,
              overwrite=True, **over)
        A = load_aligned(prep, "val")
        model = MeshModel.load(run)
        s = score_reconstructions(model.reconstruct(A), A, model.faces)
        m = score_reconstructions(np.broadcast_to(ctx.mean, A.shape), A, model.faces)  # the training mean P_bar
    finally:
        shutil.rmtree(prep, ignore_errors=True)
        shutil.rmtree(run, ignore_errors=True)
    return {"k": int(k), "val_l1_x1e3": s["l1_x1e3"], "val_dame_x1e2": s["dame_x1e2"],
            "val_dihedral_x1e2": s["dihedral_x1e2"], "seconds": time.perf_counter() - t0, "n_val": len(A),
            "mean_predictor": {"l1_x1e3": m["l1_x1e3"], "dame_x1e2": m["dame_x1e2"]}}


@register_k_criterion("validated")
class ValidatedCriterion(KCriterion):
    summary = ("a model per k of a sweep (default the closed-form pca preset), scored on the validation split with "
               "L1 and DAME*; the smallest k within 1 % of the best")

    def defaults(self) -> dict:
        return {"sweep": None, "preset": "pca", "steps": None}

    def check(self, options: dict, n_vertices: int) -> None:
        from ..train.presets import PRESETS

        k_max = options["k_max"]
        if options["sweep"] is None:
            options["sweep"] = default_sweep(k_max)
        sweep = options["sweep"]
        if (not isinstance(sweep, (list, tuple)) or not sweep
                or any(isinstance(k, bool) or not isinstance(k, int) or k < 1 for k in sweep)):
            raise SpectralMeshError(f"{option_flag('sweep')} {sweep!r}: must be a list of positive integers")
        if any(k > k_max for k in sweep):
            raise SpectralMeshError(f"{option_flag('sweep')}: {max(sweep)} is above --k-max {k_max}")
        options["sweep"] = sorted(set(int(k) for k in sweep))
        if options["preset"] not in PRESETS:
            raise SpectralMeshError(f"{option_flag('preset')} {options['preset']!r}: unknown preset "
                                    f"(choose from {', '.join(PRESETS)})")
        st = options["steps"]
        if st is not None and (isinstance(st, bool) or not isinstance(st, int) or st < 1):
            raise SpectralMeshError(f"{option_flag('steps')} {st!r}: must be a positive integer")
        if st is not None and PRESETS[options["preset"]].epochs == 0:  # a closed-form preset: no optimiser steps
            raise SpectralMeshError(f"{option_flag('steps')} {st}: the {options['preset']} {option_flag('preset')} is "
                                    f"fitted in closed form, it takes no optimiser steps (give a network "
                                    f"{option_flag('preset')} such as quick)")

    def choose(self, ctx: KContext, options: dict) -> KChoice:
        if not ctx.split["val"]:
            raise SpectralMeshError("--k-criterion validated: the validation split is empty; it scores each k on "
                                    "validation meshes (put some in split.json's val)")
        if ctx.work is None:
            raise SpectralMeshError("--k-criterion validated: needs a scratch folder (KContext.work)")
        sweep, preset = list(options["sweep"]), options["preset"]
        data = _train_val_copy(ctx, Path(ctx.work) / "data")
        rows = []
        for k in sweep:
            r = score_k(ctx, data, k, preset, options["steps"])
            base, n_val = r.pop("mean_predictor"), r.pop("n_val")  # the same for every k
            r["objective"] = objective(r["val_l1_x1e3"], r["val_dame_x1e2"], base["l1_x1e3"], base["dame_x1e2"])
            ctx.say(f"k criterion validated: k = {k}: val L1 {r['val_l1_x1e3']:.4f} x1e-3, DAME* "
                    f"{r['val_dame_x1e2']:.4f} x1e-2, J {r['objective']:.4f} ({r['seconds']:.0f} s)")
            rows.append(r)
        J = [r["objective"] for r in rows]
        k = pick(sweep, J)
        r = rows[sweep.index(k)]
        E = ctx.energy(int(options["k_max"]))
        curve = {"energy": E.tolist(), "sweep": sweep, "mean_predictor": base, "n_val": n_val,
                 **{key: [row[key] for row in rows] for key in ("val_l1_x1e3", "val_dame_x1e2", "val_dihedral_x1e2",
                                                               "objective", "seconds")}}
        return KChoice(k=k, reason=f"smallest k of the sweep {sweep} within {TOLERANCE:.0%} of the best validation "
                                   f"score of a {preset} model (val L1 {r['val_l1_x1e3']:.3f} x1e-3, DAME* "
                                   f"{r['val_dame_x1e2']:.3f} x1e-2, J = {r['objective']:.4f}; {n_val} val meshes)",
                       curve=curve)


# ----------------------------------------------------------------------------- the measurement
