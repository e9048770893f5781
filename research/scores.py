"""Scores of one trained model on its prepared directory: the test split, the band swaps of the test
pairs against a generator's truth, and the per-band L1 of eq. 7 beside the mean predictor's.

Shared by the detail ablation (:mod:`research.ablation`) and the learning curve
(:mod:`research.learning_curve`), so both score a model the same way.
"""
from __future__ import annotations

from pathlib import Path


def band_l1(run: str | Path, prepared: str | Path, batch: int = 32) -> dict:
    """Per split (train, val) and band: the model's L1 of eq. 7 in physical units (codes = the
    posterior means) beside the L1 of predicting every mesh by the training mean features."""
    import torch

    from spectralmesh.train.artefact import load_model
    from spectralmesh.train.data import read_prepared
    from spectralmesh.train.loop import band_losses

    net = load_model(run).module.eval()
    d = read_prepared(prepared)
    mean = {b: t.float().mean(0) for b, t in d.features["train"].items()}
    out = {}
    for split in ("train", "val"):
        err = {b: 0.0 for b in mean}
        base = {b: 0.0 for b in mean}
        n = d.n(split)
        for i in range(0, n, batch):
            f = {b: t[i:i + batch].float() for b, t in d.features[split].items()}
            with torch.no_grad():
                losses = band_losses(net(f, sample=False), f, d.scale, 0.0)  # eq. 7's L1, as in training
            for b in f:
                err[b] += float(losses[b]["l1"]) * len(f[b])
                base[b] += float((d.scale[b] * (mean[b] - f[b])).abs().mean()) * len(f[b])
        out[split] = {b: {"model": err[b] / n, "mean_predictor": base[b] / n} for b in mean}
    return out


def score_model(run: str | Path, prep: str | Path, data: str | Path) -> dict:
    """Test split, band swaps of the test pairs (truth from ``data``'s manifest) and per-band L1 of
    the model ``run`` trained on the prepared directory ``prep``."""
    from spectralmesh.apps.model import MeshModel
    from spectralmesh.eval.swap import band_swap_scores
    from spectralmesh.metrics.scoring import score_reconstructions
    from spectralmesh.prepared import load_aligned, split_names

    model = MeshModel.load(run)
    test = load_aligned(prep, "test")
    rec = score_reconstructions(model.reconstruct(test), test, model.faces)
    sw = band_swap_scores(model, data, split_names(prep, "test"))
    return {"test": {m: rec[m] for m in ("l1_x1e3", "dame_x1e2", "dihedral_x1e2")},
            "swap": {k2: sw[k2] for k2 in ("detail_transferred", "leak_high_to_low", "leak_low_to_high",
                                           "leak_high_to_low_median", "leak_low_to_high_median", "n")},
            "tau_per_pair": sw["detail_transferred_per_pair"], "band_l1": band_l1(run, prep)}
