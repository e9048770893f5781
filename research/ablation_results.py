"""The detail ablation's configurations (issue 20) and the markdown tables of their results files.

Light on purpose (no torch): :mod:`research.ablation` runs and scores the
configurations, :mod:`tools.docs.doc_tables` writes these tables into the docs.
"""
from __future__ import annotations

import json
from pathlib import Path

#: name -> (what changes from the base, high-band representation, preset, overrides of train())
#: ``base`` is the `quick` preset as it was before issue 20 (no linear path, the paper's two-way
#: conditioning, the high band as DR), gamma = 1, seed 0. The ``lin*`` rows before ``lin_c`` ran with
#: two-way conditioning (``conditioning`` "all"), the ``*_c*`` rows with "coarser" (the new default).
_OLD = {"linear_path": False, "conditioning": "all"}
_ALL = {"conditioning": "all"}
CONFIGS: dict[str, tuple[str, str, str, dict]] = {
    "base": ("quick before issue 20 (high band DR per channel, no linear path, two-way conditioning)", "dr_norm", "quick", {**_OLD}),
    "base_g04": ("gamma 0.4", "dr_norm", "quick", {**_OLD, "gamma": 0.4}),
    "base_g0": ("gamma 0", "dr_norm", "quick", {**_OLD, "gamma": 0.0}),
    "fp32": ("fp32 instead of bf16", "dr_norm", "quick", {**_OLD, "precision": "fp32"}),
    "hv": ("high band DR normalised per vertex", "dr_norm_vertex", "quick", {**_OLD}),
    "steps960": ("4x the steps (960)", "dr_norm", "quick", {**_OLD, "steps": 960}),
    "lin": ("+ linear path started at PCA (frozen), high band DR", "dr_norm", "quick", {**_ALL}),
    "lin_g04": ("linear path, gamma 0.4", "dr_norm", "quick", {**_ALL, "gamma": 0.4}),
    "lin_g0": ("linear path, gamma 0", "dr_norm", "quick", {**_ALL, "gamma": 0.0}),
    "lin_hv": ("linear path, high band DR per vertex", "dr_norm_vertex", "quick", {**_ALL}),
    "lin_feat": ("linear path, code = PCA of the DR features", "dr_norm", "quick", {**_ALL, "linear_basis": "features"}),
    "lin_eh": ("linear path, high band as std. Euclidean", "euclidean_std", "quick", {**_ALL}),
    "lin_eh_g04": ("linear path, high band std. Euclidean, gamma 0.4", "euclidean_std", "quick", {**_ALL, "gamma": 0.4}),
    "lin_eh_s1": ("linear path, high band std. Euclidean, seed 1", "euclidean_std", "quick", {**_ALL, "seed": 1}),
    "lin_eh_g04_s1": ("linear path, high band std. Euclidean, gamma 0.4, seed 1", "euclidean_std", "quick",
                      {**_ALL, "gamma": 0.4, "seed": 1}),
    "lin_fp32": ("linear path, fp32", "dr_norm", "quick", {**_ALL, "precision": "fp32"}),
    "lin_s1": ("linear path, seed 1", "dr_norm", "quick", {**_ALL, "seed": 1}),
    "lin_g04_s1": ("linear path, gamma 0.4, seed 1", "dr_norm", "quick", {**_ALL, "gamma": 0.4, "seed": 1}),
    "lin_c": ("linear path, coarser conditioning (low decoder never sees the high code)", "dr_norm", "quick",
              {"conditioning": "coarser"}),
    "lin_c_g04": ("linear path, coarser conditioning, gamma 0.4", "dr_norm", "quick",
                  {"conditioning": "coarser", "gamma": 0.4}),
    "lin_c_s1": ("linear path, coarser conditioning, seed 1", "dr_norm", "quick", {"conditioning": "coarser", "seed": 1}),
    "lin_c_g04_s1": ("linear path, coarser conditioning, gamma 0.4, seed 1", "dr_norm", "quick",
                     {"conditioning": "coarser", "gamma": 0.4, "seed": 1}),
    "lin_eh_c": ("linear path, high band std. Euclidean, coarser conditioning", "euclidean_std", "quick",
                 {"conditioning": "coarser"}),
    "lin_eh_c_g04": ("linear path, high band std. Euclidean, coarser conditioning, gamma 0.4", "euclidean_std",
                     "quick", {"conditioning": "coarser", "gamma": 0.4}),
    "lin_eh_c_s1": ("linear path, high band std. Euclidean, coarser conditioning, seed 1", "euclidean_std", "quick",
                    {"conditioning": "coarser", "seed": 1}),
    "lin_eh_c_g04_s1": ("linear path, high band std. Euclidean, coarser conditioning, gamma 0.4, seed 1",
                        "euclidean_std", "quick", {"conditioning": "coarser", "gamma": 0.4, "seed": 1}),
    "lin_eh_c_sel": ("the default since issue 27: lin_eh_c with model selection (best validation epoch, start included)",
                     "euclidean_std", "quick", {"conditioning": "coarser"}),
    "lin_eh_c_sel_s1": ("the default since issue 27, seed 1", "euclidean_std", "quick",
                        {"conditioning": "coarser", "seed": 1}),
    "pca": ("linear path alone (closed form), high band DR", "dr_norm", "pca", {}),
    "pca_feat": ("linear path alone (closed form), high band DR, code = PCA of the DR features", "dr_norm", "pca",
                 {"linear_basis": "features"}),
    "pca_eh": ("linear path alone (closed form), high band std. Euclidean (= spectral_pca)", "euclidean_std", "pca",
               {}),
}
COLUMNS = ("config", "what changes", "test L1", "test DAME*", "tau", "leak high→low", "leak low→high", "train s")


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
            f"`{n}`", CONFIGS[n][0] if n in CONFIGS else d["what"], f"{d['test']['l1_x1e3']:.3f}", f"{d['test']['dame_x1e2']:.3f}", tau,
            f"{s['leak_high_to_low']:.4f}", f"{s['leak_low_to_high']:.3f}", f"{d['train_seconds']:.0f}"]) + " |")
    return "\n".join(rows) + "\n"


def band_table(results: str | Path, names: list[str]) -> str:
    """Per configuration and band: L1 (x1e-3, physical units of eq. 7) on train and validation,
    beside the mean predictor's (what fitting the band achieved, and what generalised)."""
    results = Path(results)
    head = ["config", "band", "train L1", "train L1, mean", "val L1", "val L1, mean"]
    rows = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for n in names:
        d = json.loads((results / f"{n}.json").read_text())
        for b, tr in d["band_l1"]["train"].items():
            va = d["band_l1"]["val"][b]
            rows.append("| " + " | ".join([f"`{n}`", b] + [f"{1e3 * x:.3f}" for x in (
                tr["model"], tr["mean_predictor"], va["model"], va["mean_predictor"])]) + " |")
    return "\n".join(rows) + "\n"
