"""The ``validated`` k criterion, and the measurement of every k criterion against the others.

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

Measurement (docs/evaluation.md, "Choosing k from the data")::

    python -m spectralmesh.workflows.choose_k measure --data runs/multi300 --work runs/choose_k \\
        --results docs/evaluation/choose_k/results.json
    python -m spectralmesh.workflows.choose_k measure --data runs/multi300 --work runs/choose_k_low \\
        --results docs/evaluation/choose_k/results_below50.json --sweep 10,20,30,40,50 --criteria validated
    python -m spectralmesh.workflows.doc_tables write     # docs/evaluation.md's tables from both files

runs ``prepare --k auto`` with each criterion (energy, knee, validated with the sweep above and the
pca preset) one after the other and writes the k each chose, the validation L1 / DAME* per k of the
sweep and the wall time of each run. Heavy (minutes on 2 cores); never run by the tests.
"""
from __future__ import annotations

import argparse
import shutil
import sys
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

CRITERIA = ("energy", "knee", "validated")


def measure(data: str | Path, work: str | Path, results: str | Path, sweep: list[int] | None = None,
            k_max: int = 1000, energy: float = 0.99, criteria: tuple[str, ...] = CRITERIA) -> dict:
    """``prepare --k auto`` with each of ``criteria`` (default :data:`CRITERIA`) on ``data`` (one after
    the other, into ``work/<criterion>``); the k each chose, the validated sweep's scores, E(k) at the
    sweep's ks and the wall times, written to ``results`` (JSON). Every prepare recomputes (``force``);
    bases come from the basis cache ($SPECTRALMESH_CACHE) when an earlier run left them there."""
    from ..io.files import write_json
    from ..prepare import prepare
    from ..train.distributed import machine_line
    from ..prepared import read_prepared_meta

    data, work = Path(data), Path(work)
    doc: dict = {"data": str(data), "k_max": k_max, "energy_share": energy,
                 "machine": machine_line(), "criteria": {},
                 "command": " ".join(["python -m spectralmesh.workflows.choose_k measure --data", str(data),
                                      "--work", str(work), "--results", str(results)]
                                     + (["--sweep", ",".join(map(str, sweep))] if sweep else [])
                                     + (["--criteria", ",".join(criteria)] if tuple(criteria) != CRITERIA else []))}
    for name in criteria:
        opts = {"k_max": k_max, **({"energy": energy} if name == "energy" else {}),
                **({"sweep": list(sweep)} if name == "validated" and sweep else {})}
        t0 = time.perf_counter()
        out = prepare(data, work / name, k="auto", k_criterion=name, k_options=opts, progress=False, overwrite=True,
                      force=True, say=lambda m: print(f"[choose_k] {m}", flush=True))  # measured: never reused
        seconds = time.perf_counter() - t0
        meta = read_prepared_meta(out)
        ch = meta["k_choice"]
        print(f"[choose_k] {ch['line']} ({seconds:.0f} s)", flush=True)
        doc["criteria"][name] = {"k": ch["k"], "line": ch["line"], "options": ch["options"], "seconds": seconds}
        doc.setdefault("splits", {s: len(v) for s, v in meta["splits"].items()})
        E = ch["curve"]["energy"]
        if name == "validated":
            c = ch["curve"]
            doc["sweep"] = [{"k": k, "energy_below_k": E[k - 1], **{key: c[key][i] for key in (
                "val_l1_x1e3", "val_dame_x1e2", "val_dihedral_x1e2", "objective", "seconds")}}
                for i, k in enumerate(c["sweep"])]
            doc["mean_predictor"] = c["mean_predictor"]
        doc["criteria"][name]["energy_below_k"] = E[ch["k"] - 1]
    Path(results).parent.mkdir(parents=True, exist_ok=True)
    write_json(results, doc)
    return doc


def tables(results: list[str | Path]) -> dict[str, str]:
    """The markdown tables of :func:`measure` results files (docs/evaluation.md's generated blocks,
    :mod:`spectralmesh.workflows.doc_tables` kind ``choose-k``): ``criteria`` (the k each criterion
    chose, one row per criterion and file) and ``sweep`` (the validated sweeps merged by k; a k
    measured in two files must have the same scores, the wall times are given as a range)."""
    from ..io.files import read_json

    docs = [(Path(r), read_json(r, "choose_k results")) for r in results]
    crit = ["| criterion | chosen k | E(k) | wall time (prepare --k auto, all of it) |", "|---|---:|---:|---:|"]
    rows: dict[int, list[dict]] = {}
    chosen: dict[int, str] = {}
    mean = None
    for path, doc in docs:
        for name, c in doc["criteria"].items():
            o = c["options"]
            what = {"energy": f"energy ({o.get('energy', 0):.0%})", "knee": f"knee (k <= {o['k_max']})"}.get(name, name)
            if name == "validated":
                sw = o.get("sweep") or [r["k"] for r in doc.get("sweep", [])]
                what = f"validated (sweep {min(sw)}...{max(sw)}, {o.get('preset', 'pca')})"
                chosen[int(c["k"])] = f"sweep {min(sw)}...{max(sw)}"
            crit.append(f"| {what} | {c['k']} | {c['energy_below_k']:.4f} | {c['seconds']:.0f} s |")
        for r in doc.get("sweep", []):
            rows.setdefault(int(r["k"]), []).append(r)
        if doc.get("mean_predictor"):
            mp = doc["mean_predictor"]
            if mean is not None and (f"{mean['l1_x1e3']:.3f}", f"{mean['dame_x1e2']:.3f}") != (
                    f"{mp['l1_x1e3']:.3f}", f"{mp['dame_x1e2']:.3f}"):
                raise SpectralMeshError(f"{path}: another mean predictor than the other results files "
                                        "(another data set?)")
            mean = mp
    keys = ("val_l1_x1e3", "val_dame_x1e2", "val_dihedral_x1e2")
    sweep = ["| k | E(k) | val L1 x1e-3 | val DAME* x1e-2 | val \\|Δθ\\| x1e-2 | J | prepare + fit + score |",
             "|---:|---:|---:|---:|---:|---:|---:|"]
    for k in sorted(rows):
        rs = rows[k]
        cells = [f"{rs[0][key]:.3f}" for key in keys]
        if any([f"{r[key]:.3f}" for key in keys] != cells for r in rs[1:]):
            raise SpectralMeshError(f"k = {k}: the results files disagree on its scores")
        sec = sorted({round(r["seconds"]) for r in rs})
        secs = f"{sec[0]} s" if len(sec) == 1 else f"{sec[0]}-{sec[-1]} s"
        mark = f" (chosen: {chosen[k]})" if k in chosen else ""
        sweep.append(f"| {k}{mark} | {rs[0]['energy_below_k']:.5f} | {' | '.join(cells)} | {rs[0]['objective']:.4f} "
                     f"| {secs} |")
    if mean is not None:
        sweep.append(f"| mean predictor P̄ | | {mean['l1_x1e3']:.3f} | {mean['dame_x1e2']:.3f} | | 2 | |")
    return {"criteria": "\n".join(crit) + "\n", "sweep": "\n".join(sweep) + "\n"}


def doc_table(folder: str | Path, part: str) -> str:
    """One of :func:`tables` of every ``results*.json`` in ``folder`` (in name order)."""
    files = sorted(Path(folder).glob("results*.json"))
    if not files:
        raise SpectralMeshError(f"{folder}: no results*.json")
    t = tables(files)
    if part not in t:
        raise SpectralMeshError(f"part: {part!r} is not one of {', '.join(t)}")
    return t[part]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m spectralmesh.workflows.choose_k", description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    m = sub.add_parser("measure", help="run prepare --k auto with each criterion and write the results JSON")
    m.add_argument("--data", required=True)
    m.add_argument("--work", required=True, help="scratch folder for the prepared directories")
    m.add_argument("--results", required=True, help="results JSON to write")
    m.add_argument("--sweep", default=None, help="validated sweep, e.g. 50,100,250,500,1000 (default from --k-max)")
    m.add_argument("--k-max", type=int, default=1000)
    m.add_argument("--energy", type=float, default=0.99)
    m.add_argument("--criteria", default=",".join(CRITERIA), help="which criteria to run (default: all)")
    t = sub.add_parser("table", help="print the markdown tables of results JSON files")
    t.add_argument("results", nargs="+")
    a = ap.parse_args(argv)
    try:
        if a.cmd == "measure":
            sweep = [int(x) for x in a.sweep.split(",")] if a.sweep else None
            measure(a.data, a.work, a.results, sweep=sweep, k_max=a.k_max, energy=a.energy,
                    criteria=tuple(a.criteria.split(",")))
        t = tables(a.results if a.cmd == "table" else [a.results])
        print(t["criteria"] + "\n" + t["sweep"], end="")
    except SpectralMeshError as e:
        print(f"choose_k: error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
