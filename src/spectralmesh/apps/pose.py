"""The bands of new poses: a map from the skeleton's pose (and the phenotype) to each band's code.

The paper's section 8 proposes to learn "the relationships between these parts and the movements
of the skeleton" and to "synthesise mean, low- and high-frequency parts of new poses". A
:class:`PoseMap` is fitted on the training split of a model trained on a ``data anny`` set
(:mod:`spectralmesh.data.articulated`, whose manifest holds every mesh's pose and phenotype):

    z_band = f_band((x - mu_x) / sigma_x)                   (P1)

with one of two feature sets x (:data:`FEATURE_SETS`):

* ``local``: x = [vec(R_j - I) for every posed bone j, phi], the bones' own rotations (SMPL's
  pose-blend-shape feature, Loper et al. 2015; phi the phenotype);
* ``world``: x = [g, phi, g (x) (phi - phi_mid)], g = the posed bones' world
  transforms (3 x 4, from the rig's forward kinematics) minus the rest pose's
  (:meth:`spectralmesh.data.anny_rig.Rig.bone_motion`), and their products with the phenotype
  about the middle of its drawn range. A skinned vertex is linear in its bones' world
  transforms for one rest mesh (x = sum_j w_j T_j [rest x; 1]) and bilinear with the phenotype
  through the rest mesh, where it is a product of the rotations along its chain in the local
  angles; so on a model whose frame keeps the rig's (``prepare --align fixed``) an affine map
  of ``world`` holds the skinned shape. It needs the rig (the ``anny`` extra) to compute.

``auto`` (the default) takes ``world`` on a fixed frame and ``local`` on a rigid one
(:func:`auto_features`).

the codes ``z`` being the model's own codes of the training meshes (``MeshModel.encode``), so a
synthesis decodes through the same band decoders as a reconstruction:

* ``ridge``: ``f`` affine, fitted by ridge regression on the centred, standardised features,
  ``W = (X^T X + alpha I)^-1 X^T (Z - mean Z)``, with ``alpha`` the value of :data:`ALPHAS`
  with the lowest validation error of the standardised codes;
* ``mlp``: the ridge map plus a small network (two hidden layers of :data:`HIDDEN` units, SiLU)
  whose last layer starts at zero, so that it starts from its closed form; trained with Adam
  for :data:`MLP_STEPS` steps of batch :data:`MLP_BATCH` whatever the set's size; the state with
  the lowest validation error (checked about 120 times, the start included) is kept, so it is
  never worse than its ridge start on validation. Its targets (and that ridge's) are the codes
  weighted as the decoder weighs them, y = (z - mean z) V S / g, from the decoder's Jacobian at
  the mean code J = U S V^T (:func:`decoder_metric`), so that its squared error is the decoded
  mesh's (exact for a linear decoder): the codes of ``train --preset pca`` are whitened, and an
  error on a direction that moves the mesh by a thousandth counted as much as one on the largest
  direction. The inverse is folded into the last layer, so the stored map predicts z.

Files (``--out``): ``pose_map.json`` (format, kind, part table, the model it maps into, features,
alpha or the network's shape, the fit's scores) and ``pose_map.safetensors`` (every array);
loading reads JSON and safetensors only.
"""
from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import SpectralMeshError

FORMAT = "spectralmesh-pose-map"
VERSION = 1
JSON_NAME = "pose_map.json"
TENSORS_NAME = "pose_map.safetensors"
KINDS = ("ridge", "mlp")
FEATURE_SETS = ("world", "local")


def auto_features(model) -> str:
    """The feature set for ``--features auto``: ``world`` on a model whose frame keeps the rig's
    (``prepare --align fixed``), ``local`` on a rigidly aligned one: each pairing was the better at
    255, 850 and 2,550 training hands (docs/data_anny.md, "The bands of new poses")."""
    return "world" if model.frame.motion == "fixed" else "local"
#: ridge penalties tried (on standardised features; chosen on the validation split)
ALPHAS = tuple(10.0 ** e for e in range(-4, 5))
#: the network's hidden widths, and its training schedule
HIDDEN = (256, 256)
MLP_STEPS, MLP_LR, MLP_BATCH, MLP_CHECKS = 12000, 1e-3, 64, 120


def model_digest(model_path: str | Path) -> str:
    """A digest of a model's config.json and weights: a pose map refuses a model that changed."""
    from ..train.artefact import CODES, CONFIG, WEIGHTS

    p = Path(model_path)
    h = hashlib.sha256()
    for name in (CONFIG, WEIGHTS, CODES):
        f = p / name
        if f.is_file():
            h.update(name.encode())
            h.update(f.read_bytes())
    return h.hexdigest()[:20]


def features(spec, angles_deg: np.ndarray, phenotype: np.ndarray, feature_set: str = "local") -> np.ndarray:
    """The features x of (P1): ``local`` (n, 9 B + P) or ``world`` (n, 12 B (1 + P) + P)."""
    from ..data.poses import pose_features

    phenotype = np.asarray(phenotype, dtype=np.float64)
    if feature_set == "local":
        return np.concatenate([pose_features(spec, angles_deg), phenotype], axis=1)
    if feature_set != "world":
        raise SpectralMeshError(f"--features {feature_set}: choose from {', '.join(FEATURE_SETS)}")
    from ..data.anny_rig import rig

    g = rig(spec.name).bone_motion(phenotype, angles_deg)
    mid = np.array([(lo + hi) / 2 for _, lo, hi in spec.phenotypes])
    cross = (g[:, :, None] * (phenotype - mid)[:, None, :]).reshape(len(g), -1)
    return np.concatenate([g, phenotype, cross], axis=1)


def _ridge(Xs: np.ndarray, Y: np.ndarray, Xv: np.ndarray, Yv: np.ndarray):
    """(W, b, alpha, {alpha: validation MSE}) of the affine ridge map Xs -> Y, alpha of :data:`ALPHAS`
    chosen on the validation pair (Xv, Yv)."""
    xm = Xs.mean(axis=0)
    ym = Y.mean(axis=0)
    scores = {}
    for a in ALPHAS:
        W = ridge_solve(Xs - xm, Y - ym, a)
        scores[a] = float(np.mean(((Xv - xm) @ W + ym - Yv) ** 2))
    alpha = min(scores, key=scores.get)
    W = ridge_solve(Xs - xm, Y - ym, alpha)
    return W, ym - xm @ W, alpha, scores


def n_features(part: str, feature_set: str) -> int:
    """The length of :func:`features` for ``part``."""
    from ..data.poses import part_spec

    spec = part_spec(part)
    b, p = len(spec.posed_bones), len(spec.phenotypes)
    return 9 * b + p if feature_set == "local" else 12 * b * (1 + p) + p


def decoder_metric(model, z_mean: np.ndarray, step: np.ndarray | None = None) -> np.ndarray:
    """T (c, c) with ||(z - z') T|| = ||decode(z) - decode(z')|| to first order about ``z_mean``:
    T = V S from the SVD J = U S V^T of the decoder's Jacobian (3N, c) there, by central
    differences of ``step`` per code element (default 1; the fit passes each element's spread
    over the training codes; exact for a linear decoder whatever the step); S floored at 1e-6 of
    its largest value so that T is invertible."""
    sizes = model.code_sizes()
    c = len(z_mean)
    h = np.ones(c) if step is None else np.asarray(step, dtype=np.float64)
    E = np.concatenate([z_mean + np.diag(h), z_mean - np.diag(h)])
    codes, s = {}, 0
    for b in model.bands:
        codes[b] = E[:, s:s + sizes[b]]
        s += sizes[b]
    D = np.asarray(model.decode(codes), dtype=np.float64).reshape(2 * c, -1)
    J = ((D[:c] - D[c:]) / (2.0 * h)[:, None]).T
    _, S, Vt = np.linalg.svd(J, full_matrices=False)
    return Vt.T * np.maximum(S, S[0] * 1e-6)


def ridge_solve(X: np.ndarray, Y: np.ndarray, alpha: float) -> np.ndarray:
    """W minimising ||X W - Y||^2 + alpha ||W||^2 (X, Y centred): (X^T X + alpha I)^-1 X^T Y."""
    G = X.T @ X
    G[np.diag_indices_from(G)] += alpha
    return np.linalg.solve(G, X.T @ Y)


@dataclass
class PoseMap:
    """A fitted map (P1); ``arrays`` holds every number (see :meth:`save`)."""

    kind: str
    part: str
    bands: list[str]
    code_sizes: dict[str, int]
    arrays: dict[str, np.ndarray]
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def feature_set(self) -> str:
        """The features x of (P1) this map reads (maps written before there was a choice: local)."""
        return self.meta.get("feature_set", "local")

    @property
    def spec(self):
        from ..data.poses import part_spec

        return part_spec(self.part)

    def _standardise(self, angles_deg, phenotype) -> np.ndarray:
        x = features(self.spec, np.atleast_2d(angles_deg), np.atleast_2d(phenotype), self.feature_set)
        return (x - self.arrays["x_mean"]) / self.arrays["x_std"]

    def predict(self, angles_deg: np.ndarray, phenotype: np.ndarray) -> dict[str, np.ndarray]:
        """Codes {band: (n, c)} of poses (n, D) (degrees) and phenotypes (n, P)."""
        X = self._standardise(angles_deg, phenotype)
        Zs = X @ self.arrays["W"] + self.arrays["b"] if "W" in self.arrays else 0.0
        if self.kind == "mlp":
            Zs = Zs + _mlp_forward(self.arrays, X)
        Z = Zs * self.arrays["z_std"] + self.arrays["z_mean"]
        out, s = {}, 0
        for b in self.bands:
            out[b] = Z[:, s:s + self.code_sizes[b]]
            s += self.code_sizes[b]
        return out

    # ------------------------------------------------------------------ files
    def save(self, folder: Path) -> None:
        from ..io.files import write_json
        from ..io.tensors import save_numpy

        save_numpy(folder / TENSORS_NAME, self.arrays)
        write_json(folder / JSON_NAME, {"format": FORMAT, "version": VERSION, "kind": self.kind, "part": self.part,
                                        "bands": self.bands, "code_sizes": self.code_sizes, **self.meta})

    @classmethod
    def load(cls, folder: str | Path) -> "PoseMap":
        from ..data.poses import PARTS
        from ..io.files import read_json
        from ..io.tensors import check_finite, read_tensors

        folder = Path(folder)
        if not folder.is_dir():
            raise SpectralMeshError(f"{folder}: no such pose-map folder (write one with `spectralmesh pose fit`)")
        jf = folder / JSON_NAME
        doc = read_json(jf, "pose map")
        if not isinstance(doc, dict) or doc.get("format") != FORMAT:
            raise SpectralMeshError(f"{jf}: not a pose map (format {doc.get('format') if isinstance(doc, dict) else None!r})")
        if doc.get("version") != VERSION:
            raise SpectralMeshError(f"{jf}: pose map version {doc.get('version')}, this code reads {VERSION}")
        kind, part = doc.get("kind"), doc.get("part")
        if kind not in KINDS or part not in PARTS:
            raise SpectralMeshError(f"{jf}: kind {kind!r} / part {part!r} unknown")
        if doc.get("feature_set", "local") not in FEATURE_SETS:
            raise SpectralMeshError(f"{jf}: feature_set {doc.get('feature_set')!r}: choose from {', '.join(FEATURE_SETS)}")
        bands, sizes = doc.get("bands"), doc.get("code_sizes")
        if (not isinstance(bands, list) or not isinstance(sizes, dict) or set(bands) != set(sizes)
                or not all(isinstance(v, int) and v > 0 for v in sizes.values())):
            raise SpectralMeshError(f"{jf}: 'bands' and 'code_sizes' disagree")
        need = ("x_mean", "x_std", "z_mean", "z_std") + (("W", "b") if kind == "ridge" else ())
        arrays = read_tensors(folder / TENSORS_NAME, required=need)
        check_finite(arrays, folder / TENSORS_NAME)
        arrays = {k: np.asarray(v, dtype=np.float64) for k, v in arrays.items()}
        d, c = len(arrays["x_mean"]), sum(sizes.values())
        if d != n_features(part, doc.get("feature_set", "local")):
            raise SpectralMeshError(f"{folder / TENSORS_NAME}: {d} features, the {doc.get('feature_set', 'local')} "
                                    f"features of a {part} are {n_features(part, doc.get('feature_set', 'local'))}")
        if len(arrays["z_mean"]) != c or ("W" in arrays) != ("b" in arrays) or (
                "W" in arrays and (arrays["W"].shape != (d, c) or arrays["b"].shape != (c,))):
            raise SpectralMeshError(f"{folder / TENSORS_NAME}: array shapes disagree with {jf}")
        if kind == "mlp":
            width, i = d, 0
            while f"mlp/w{i}" in arrays:
                w, b = arrays[f"mlp/w{i}"], arrays.get(f"mlp/b{i}")
                if w.ndim != 2 or w.shape[0] != width or b is None or b.shape != (w.shape[1],):
                    raise SpectralMeshError(f"{folder / TENSORS_NAME}: the network's layer {i} does not fit")
                width, i = w.shape[1], i + 1
            if i == 0 or width != c:
                raise SpectralMeshError(f"{folder / TENSORS_NAME}: the network does not map {d} features to {c} codes")
        meta = {k: v for k, v in doc.items() if k not in ("format", "version", "kind", "part", "bands", "code_sizes")}
        return cls(kind, part, list(bands), {b: int(sizes[b]) for b in bands}, arrays, meta)

    def load_model(self):
        """The model this map was fitted into (its folder recorded at the fit, digest checked)."""
        from .model import MeshModel

        where = self.meta.get("model")
        if not isinstance(where, str) or not Path(where).is_dir():
            raise SpectralMeshError(f"{JSON_NAME}: the model it maps into ({where}) is not there any more")
        if model_digest(where) != self.meta.get("model_digest"):
            raise SpectralMeshError(f"{where}: this model changed since the pose map was fitted; fit it again")
        model = MeshModel.load(where)
        if model.code_sizes() != self.code_sizes:
            raise SpectralMeshError(f"{where}: code sizes {model.code_sizes()} differ from the pose map's {self.code_sizes}")
        return model


def _mlp_forward(arrays: dict[str, np.ndarray], X: np.ndarray) -> np.ndarray:
    h = X
    n_layers = sum(1 for k in arrays if k.startswith("mlp/w"))
    for i in range(n_layers):
        h = h @ arrays[f"mlp/w{i}"] + arrays[f"mlp/b{i}"]
        if i < n_layers - 1:
            h = h / (1.0 + np.exp(-h))  # SiLU
    return h


def _fit_mlp(X: np.ndarray, Y: np.ndarray, Xv: np.ndarray, Yv: np.ndarray, seed: int,
             steps: int = MLP_STEPS, log=None) -> tuple[dict[str, np.ndarray], dict]:
    import math

    import torch

    epochs = max(1, round(steps / math.ceil(len(X) / MLP_BATCH)))
    every = max(1, epochs // MLP_CHECKS)
    g = torch.Generator().manual_seed(seed)
    torch.manual_seed(seed)
    sizes = (X.shape[1],) + HIDDEN + (Y.shape[1],)
    layers = [torch.nn.Linear(a, b, dtype=torch.float64) for a, b in zip(sizes[:-1], sizes[1:])]
    net = torch.nn.Sequential(*[m for lin in layers for m in (lin, torch.nn.SiLU())][:-1])
    with torch.no_grad():  # the network starts at zero: epoch 0 is what it adds to (the ridge map)
        layers[-1].weight.zero_()
        layers[-1].bias.zero_()
    opt = torch.optim.Adam(net.parameters(), lr=MLP_LR, weight_decay=1e-5)
    Xt, Yt = torch.from_numpy(X), torch.from_numpy(Y)
    Xvt, Yvt = torch.from_numpy(Xv), torch.from_numpy(Yv)
    best = float(torch.mean(Yvt ** 2))
    best_state = [(lin.weight.detach().numpy().T.copy(), lin.bias.detach().numpy().copy()) for lin in layers]
    best_epoch, start = 0, best
    n = len(X)
    for ep in range(1, epochs + 1):
        perm = torch.randperm(n, generator=g)
        for s in range(0, n, MLP_BATCH):
            i = perm[s:s + MLP_BATCH]
            opt.zero_grad()
            loss = torch.mean((net(Xt[i]) - Yt[i]) ** 2)
            loss.backward()
            opt.step()
        if ep % every == 0 or ep == epochs:
            with torch.no_grad():
                v = float(torch.mean((net(Xvt) - Yvt) ** 2))
            if v < best:
                best, best_epoch = v, ep
                best_state = [(lin.weight.detach().numpy().T.copy(), lin.bias.detach().numpy().copy()) for lin in layers]
            if log is not None and ep % (every * 20) == 0:
                log(f"mlp epoch {ep}: validation MSE {v:.4f} (best {best:.4f} at {best_epoch})")
    arrays = {}
    for i, (w, b) in enumerate(best_state):
        arrays[f"mlp/w{i}"], arrays[f"mlp/b{i}"] = w, b
    return arrays, {"hidden": list(HIDDEN), "steps": steps, "epochs": epochs, "best_epoch": best_epoch,
                    "val_weighted_mse": best, "val_weighted_mse_start": start, "lr": MLP_LR, "batch": MLP_BATCH}


@dataclass
class PoseData:
    """A model's splits of an anny set: factors, standardised features and the model's codes."""

    names: dict[str, list[str]]
    factors: dict[str, Any]  # split -> AnnyFactors
    codes: dict[str, np.ndarray]  # split -> (n, sum c) codes in band order


def pose_data(model, dataset: str | Path, splits=("train", "val", "test")) -> PoseData:
    """The factors of the model's split meshes (from the data set's manifest) and the model's
    codes of those meshes (read from the data set's files, aligned into the model frame)."""
    from ..data.articulated import load_factors, read_manifest
    from ..data.meshset import MeshSet

    dataset = Path(dataset)
    man = read_manifest(dataset)
    factors = load_factors(dataset)
    rows = {Path(m).stem: i for i, m in enumerate(man["meshes"])}
    from ..prepared import split_names

    names, fac, codes = {}, {}, {}
    for s in splits:
        nm = split_names(model.net.prepared_dir, s)
        missing = [x for x in nm if x not in rows]
        if missing:
            raise SpectralMeshError(f"{dataset}/manifest.json: the model's {s} mesh {missing[0]!r} is not in this data set "
                                    "(fit the pose map on the set the model was trained on)")
        if not nm:
            raise SpectralMeshError(f"{model.path}: its {s} split is empty")
        idx = np.array([rows[x] for x in nm], dtype=np.int64)
        ms = MeshSet.from_files([dataset / man["meshes"][i] for i in idx])
        A, _ = model.align(ms.vertices, mode="rigid", labels=nm)
        c = model.encode(A)
        names[s], fac[s] = nm, factors.subset(idx)
        codes[s] = np.concatenate([c[b] for b in model.bands], axis=1)
    return PoseData(names, fac, codes)


def fit_pose_map(model, data: PoseData, kind: str = "ridge", seed: int = 0, log=None,
                 mlp_steps: int = MLP_STEPS, feature_set: str = "auto") -> PoseMap:
    """Fit (P1) on ``data``'s train split, choosing alpha (ridge) or the epoch (mlp) on val."""
    if kind not in KINDS:
        raise SpectralMeshError(f"--kind {kind}: choose from {', '.join(KINDS)}")
    if feature_set == "auto":
        feature_set = auto_features(model)
    if feature_set not in FEATURE_SETS:
        raise SpectralMeshError(f"--features {feature_set}: choose from auto, {', '.join(FEATURE_SETS)}")
    tr, va = data.factors["train"], data.factors["val"]
    spec = tr.spec
    X = features(spec, tr.pose_deg, tr.phenotype, feature_set)
    x_mean, x_std = X.mean(axis=0), X.std(axis=0)
    x_std = np.where(x_std > 1e-12, x_std, 1.0)
    Z = data.codes["train"]
    z_mean, z_std = Z.mean(axis=0), Z.std(axis=0)
    z_std = np.where(z_std > 1e-12, z_std, 1.0)
    Xs, Zs = (X - x_mean) / x_std, (Z - z_mean) / z_std
    Xv = (features(spec, va.pose_deg, va.phenotype, feature_set) - x_mean) / x_std
    Zv = (data.codes["val"] - z_mean) / z_std
    arrays: dict[str, np.ndarray] = {"x_mean": x_mean, "x_std": x_std, "z_mean": z_mean, "z_std": z_std}
    described = {"local": "vec(R_bone - I) of the posed bones (table order) then the phenotype",
                 "world": "the posed bones' LBS transforms minus the rest pose's (3x4, table order), the phenotype, "
                          "then their products with the phenotype about its range's middle"}
    meta: dict[str, Any] = {"feature_set": feature_set, "features": described[feature_set],
                            "n_features": int(X.shape[1]), "seed": seed,
                            "splits": {s: len(v) for s, v in data.names.items()}}
    if kind == "ridge":
        W, b, alpha, scores = _ridge(Xs, Zs, Xv, Zv)
        arrays["W"], arrays["b"] = W, b
        meta.update(alpha=alpha, val_code_mse={f"{a:g}": v for a, v in scores.items()})
        if log:
            log(f"ridge: alpha {alpha:g} (validation code MSE {scores[alpha]:.4f})")
    else:
        T = decoder_metric(model, z_mean, step=z_std)
        T = T / float(((Z - z_mean) @ T).std())
        Y, Yv = (Z - z_mean) @ T, (data.codes["val"] - z_mean) @ T
        W, b, alpha, _ = _ridge(Xs, Y, Xv, Yv)
        mlp, info = _fit_mlp(Xs, Y - (Xs @ W + b), Xv, Yv - (Xv @ W + b), seed, steps=mlp_steps, log=log)
        last = len(HIDDEN)
        Ti = np.linalg.inv(T)
        mlp[f"mlp/w{last}"], mlp[f"mlp/b{last}"] = mlp[f"mlp/w{last}"] @ Ti, mlp[f"mlp/b{last}"] @ Ti
        arrays.update(mlp, W=W @ Ti, b=b @ Ti, z_std=np.ones_like(z_mean))
        meta["mlp"] = {**info, "ridge_alpha": alpha,
                       "targets": "decoder-weighted codes (decoder_metric); the network adds to the ridge map "
                                  "fitted on them, from zero; folded into the stored arrays"}
    sizes = model.code_sizes()
    return PoseMap(kind, spec.name, list(model.bands), {b: sizes[b] for b in model.bands}, arrays,
                   {**meta, "model": str(Path(model.path).resolve()), "model_digest": model_digest(model.path)})


def code_r2(pm: PoseMap, data: PoseData, split: str = "test") -> dict[str, float]:
    """Per band, the share of the variance of the model's codes on ``split`` that the pose map
    predicts: 1 - sum (z - z_hat)^2 / sum (z - mean_train z)^2 (how much of each band's code the
    pose and phenotype explain)."""
    f = data.factors[split]
    pred = pm.predict(f.pose_deg, f.phenotype)
    out, s = {}, 0
    Ztr = data.codes["train"]
    for b in pm.bands:
        c = pm.code_sizes[b]
        Z = data.codes[split][:, s:s + c]
        mu = Ztr[:, s:s + c].mean(axis=0)
        den = float(np.sum((Z - mu) ** 2))
        out[b] = 1.0 - float(np.sum((Z - pred[b]) ** 2)) / den if den > 0 else float("nan")
        s += c
    return out



def similarity(A: np.ndarray, G: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """(s, R, t) minimising ||s A R^T + t - G|| over a scale, a rotation and a shift (Umeyama 1991;
    the rotation by :func:`spectralmesh.geometry.alignment.kabsch`)."""
    from ..geometry.alignment import kabsch

    ca, cg = A.mean(axis=0), G.mean(axis=0)
    A0, G0 = A - ca, G - cg
    R = kabsch(A0, G0)
    s = float(np.sum((A0 @ R.T) * G0) / np.sum(A0 * A0))
    return s, R, cg - s * ca @ R.T


def skinned_like(pm: PoseMap, rest_mesh: np.ndarray, rest_deg: np.ndarray, angles_deg: np.ndarray,
                 phenotype: np.ndarray, fit_to: np.ndarray | None = None) -> np.ndarray:
    """A model-frame mesh of the rest pose (N, 3) carried to ``angles_deg`` by the rig's linear
    blend skinning alone, in the model frame: the pose as skinning would make it. A synthesis
    minus this is what the band model adds beyond skinning (the creases, the pose's correctives),
    not the motion of the bones: the studio's crease view.

    The mesh is taken into the data frame by the similarity that best maps it onto the rig's rest
    mesh of ``phenotype`` (:func:`similarity`), into anny's frame by the part's output rotation,
    then each vertex by ``M_v(angles) M_v(rest)^-1`` (``M_v`` its blended LBS transform), and back.
    ``fit_to``: a model-frame mesh of the pose (the synthesis); the result is then moved rigidly
    onto it. On a rigid frame every mesh was aligned by its own rotation (section 4.1), so a bent
    finger also turns the whole hand a little in that frame; on a fixed frame
    (``prepare --align fixed``) the reference is already in place, and the move takes out only
    whatever rigid offset remains between the synthesis and it."""
    from ..data.anny_rig import rig

    r = rig(pm.part)
    Q = np.asarray(r.spec.to_output, dtype=np.float64)
    V, P = r.rest(np.asarray(phenotype, np.float64)[None])
    rest_deg = np.asarray(rest_deg, np.float64)[None]
    G = r.skin(V, P, rest_deg)[0] @ Q.T
    s, R, t = similarity(np.asarray(rest_mesh, np.float64), G)
    Y = (s * rest_mesh @ R.T + t) @ Q  # anny's frame
    M = r.vertex_transforms(np.concatenate([P, P]), np.concatenate([rest_deg, np.asarray(angles_deg, np.float64)[None]]))
    Yh = np.concatenate([Y, np.ones((len(Y), 1))], axis=1)
    Z = np.einsum("vij,vj->vi", M[1] @ np.linalg.inv(M[0]), Yh)[:, :3] @ Q.T
    out = ((Z - t) @ R) / s
    if fit_to is not None:
        _, R2, _ = similarity(out, np.asarray(fit_to, np.float64))
        out = (out - out.mean(axis=0)) @ R2.T + np.asarray(fit_to, np.float64).mean(axis=0)
    return out


def highest_band(model) -> str:
    """The name of the model's band of the highest eigenvectors (the one that starts last)."""
    return max(model.pipeline.bands, key=lambda b: b.k_start).name


def fine_reference(model, X: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """The mesh ``X - H(X - ref)`` (N, 3), with H the model's highest band of eq. 5 (the
    projection on its eigenvectors, :meth:`~spectralmesh.features.FeaturePipeline.split`):
    a heat map of ``X`` against it shows only the fine part of ``X - ref``. With ``ref`` the
    rest pose skinned to this pose (:func:`skinned_like`) that is the creases without the
    smooth part of the synthesis' own error (docs/data_anny.md, "In the studio")."""
    top = highest_band(model)
    X = np.asarray(X, np.float64)
    parts = model.pipeline.split(np.stack([X, np.asarray(ref, np.float64)]))
    return X - (np.asarray(parts[top][0]) - np.asarray(parts[top][1]))
