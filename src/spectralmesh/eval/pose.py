"""How well a pose map synthesises unseen poses (:mod:`spectralmesh.apps.pose`), against the truth.

For the meshes of one split of a ``data anny`` set, with every factor known
(:mod:`spectralmesh.data.articulated`), all in the model frame (the truth T aligned by the
model's frame, rigid, as any mesh):

* **synthesis** S: the pose map's codes of the mesh's pose and phenotype, decoded;
* **ceiling** C: the band model's reconstruction of T (what the best code would give);
* **floor**: the generator's mesh of the training phenotypes' mean at the same pose without
  creases or pores (the mean shape, skinned), aligned as T;

each scored against T with L1, DAME* and |Δθ| (:func:`spectralmesh.metrics.scoring.score_reconstructions`),
and the **crease share**: with T0 the truth without creases (same alignment as T) and
d = T - T0 the true pose-driven crease change,

    crease share = sum_b <X_b - T0_b, d_b> / sum_b ||d_b||^2                           (P2)

the share of the true crease change that X reproduces, along it. Controls: X = T gives 1, X = T0
gives 0 exactly (tests/eval/test_pose_scores.py). X - T0 also holds X's shape error, which the
projection does not remove: where that error is large beside the creases (a few mm against
tenths of a mm) it can land along d too, so (P2) is also reported on the model's highest band
alone (``crease_share_high``: the same ratio of the band components of eq. 5, H(X - T0) and H d,
whose smooth part of the shape error is gone), and the floor's share (a mesh with no creases at
all, so ~0 up to that error) says how large the contamination is.
"""
from __future__ import annotations

import numpy as np

from ..errors import SpectralMeshError


def crease_share(X: np.ndarray, T0: np.ndarray, T: np.ndarray) -> float:
    """(P2) over all meshes; NaN when the truth has no crease change."""
    d = (T - T0).reshape(len(T), -1)
    den = float(np.einsum("bi,bi->", d, d))
    if den <= 0:
        return float("nan")
    return float(np.einsum("bi,bi->", (X - T0).reshape(len(X), -1), d)) / den


def to_frame(frame, pose, X: np.ndarray) -> np.ndarray:
    """Input-space meshes X (B, N, 3) into the model frame with the poses of other meshes (those
    ``frame.align`` returned): a = s (x - c) R^T, the inverse of ``Frame.unalign``."""
    return np.einsum("bnj,bij->bni", X - pose.centroids[:, None], pose.rotations) * pose.scales[:, None, None]


def score_pose_map(pm, model, data, split: str = "test") -> dict:
    """Scores of the pose map ``pm`` on ``split`` of :class:`~spectralmesh.apps.pose.PoseData`."""
    from ..apps.pose import code_r2, highest_band
    from ..data.articulated import synthesize
    from ..metrics.scoring import score_reconstructions

    f = data.factors[split]
    if f.n == 0:
        raise SpectralMeshError(f"pose map scores: the {split} split is empty")
    T_in, F = synthesize(f)
    T0_in, _ = synthesize(f.replace(crease_gain=np.zeros(f.n)))
    fr = model.frame
    T, pose = fr.align(T_in, mode="rigid")
    T0 = to_frame(fr, pose, T0_in)
    S = model.decode(pm.predict(f.pose_deg, f.phenotype))
    C = model.reconstruct(T)
    mean_ph = np.broadcast_to(data.factors["train"].phenotype.mean(axis=0), f.phenotype.shape).copy()
    floor_in, _ = synthesize(f.replace(phenotype=mean_ph, crease_gain=np.zeros(f.n), pore_amplitude=np.zeros(f.n)))
    floor, _ = fr.align(floor_in, mode="rigid")
    keys = ("l1_x1e3", "dame_x1e2", "dihedral_x1e2")
    out = {"split": split, "n": int(f.n), "kind": pm.kind}
    top = highest_band(model)
    H = {k: model.pipeline.split(v)[top] for k, v in (("T", T), ("T0", T0))}
    for name, X in (("synthesis", S), ("ceiling", C), ("floor", floor)):
        sc = score_reconstructions(X, T, model.faces)
        out[name] = {**{k: sc[k] for k in keys}, "crease_share": crease_share(X, T0, T),
                     "crease_share_high": crease_share(model.pipeline.split(X)[top], H["T0"], H["T"])}
    out["controls"] = {"truth": crease_share(T, T0, T), "no_crease": crease_share(T0, T0, T)}
    out["high_band"] = top
    out["code_r2"] = code_r2(pm, data, split)
    return out
