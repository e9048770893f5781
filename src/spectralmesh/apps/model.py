"""A trained model with its feature pipeline: meshes in, meshes out (paper sections 4.5, 7).

:class:`MeshModel` joins the network (:func:`spectralmesh.train.load_model`) and the
:class:`~spectralmesh.features.FeaturePipeline` stored in the model directory, so users work
with vertex arrays and per-band latent codes:

    model = MeshModel.load("runs/demo/gamma1.0")
    codes = model.encode(P_aligned)          # {band: (B, d_band)} latent means
    P = model.decode(codes)                  # (B, N, 3), eq. 9, cube units

New meshes in their own units and pose are brought into the model's frame with :meth:`align`
and back with :meth:`unalign`: the same :class:`~spectralmesh.geometry.alignment.Frame` that
``prepare`` used for the validation and test meshes (paper 4.1), so a test mesh reconstructed
here scores exactly as in ``evaluate``. ``mode="auto"`` (default) aligns a mesh of another size
(other units) by a similarity transform and maps results back to its own units; what no
alignment can fix (a mirror image, a stray vertex) is refused first (:meth:`MeshModel.check_inputs`).
:meth:`MeshModel.load` refuses a config.json whose bands are not the prepared pipeline's (in its
order) and a model directory whose files disagree (:func:`check_folder_agrees`: band edges of the
pipeline, prepared.json and config.json; code statistics of every band); ``load_model`` refuses
weights that do not fit the config, naming the first tensor.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from ..errors import SpectralMeshError
from ..features import PIPELINE, FeaturePipeline
from ..geometry.alignment import Pose

__all__ = ["MeshModel", "Pose", "STRAY_FACTOR"]

#: a mesh whose farthest vertex (over its median vertex distance from the median point) is this
#: many times the model mean shape's ratio holds a stray vertex (:meth:`MeshModel.check_inputs`);
#: real shapes of one registered family differ from their mean by far less (ICT heads: ~1.1x)
STRAY_FACTOR = 10.0


def _spread(P: np.ndarray) -> np.ndarray:
    """Per mesh (B,): max over median distance of the vertices from the coordinate-wise median point
    (overflow-safe for any units; robust to the outliers it is meant to reveal)."""
    big = np.abs(P).max(axis=(1, 2))
    Y = P / np.where(big > 0, big, 1.0)[:, None, None]
    d = np.linalg.norm(Y - np.median(Y, axis=1, keepdims=True), axis=2)
    med, top = np.median(d, axis=1), d.max(axis=1)
    ratio = np.where(med > 0, top / np.where(med > 0, med, 1.0), np.inf)
    return np.where(top > 0, ratio, 1.0)  # a collapsed mesh is left to the alignment's own error


def _check_bands_match(path: Path, net, pipe: FeaturePipeline) -> None:
    """The network's bands (config.json) must be the prepared pipeline's, in its order, with its
    representations and channel counts: each decoder reads the code Z = [Z_0 | Z_1 | ...] in that
    order (section 4.2), so swapped bands load but decode garbage."""
    from ..train.artefact import CONFIG

    cfg, pj = path / CONFIG, Path(net.prepared_dir) / PIPELINE
    mine, theirs = [b.name for b in net.band_specs], pipe.band_names
    if mine != theirs:
        raise SpectralMeshError(f"{cfg}: model bands {mine} do not match {theirs} of the model's prepared pipeline "
                                f"({pj}){' (the same bands in another order)' if sorted(mine) == sorted(theirs) else ''}")
    for b in net.band_specs:
        rep = pipe.reps.get(b.name)
        if rep is None:
            raise SpectralMeshError(f"{pj}: no representation for band {b.name!r}")
        if b.representation and b.representation != rep.name:
            raise SpectralMeshError(f"{cfg}: band {b.name!r} is {b.representation!r}, the prepared pipeline's is "
                                    f"{rep.name!r} ({pj})")
        if b.channels != rep.channels:
            raise SpectralMeshError(f"{cfg}: band {b.name!r} has {b.channels} channels, its representation "
                                    f"{rep.name!r} has {rep.channels} ({pj})")


def _band_words(table: list[tuple]) -> str:
    """``high [30, N), mid [10, 30), low [0, 10)`` of (name, representation, k_start, k_stop) rows."""
    return ", ".join(f"{n} [{a}, {'N' if b is None else b})" + (f" {r}" if r else "") for n, r, a, b in table)


def _table_of(docs: list, with_repr: bool = True) -> list[tuple] | None:
    """(name, representation, k_start, k_stop) of a JSON band list, None where it lacks the edges
    (models trained before they were recorded)."""
    if not all(isinstance(b, dict) and "k_start" in b and "name" in b for b in docs):
        return None
    return [(b["name"], b.get("representation") if with_repr else None, b["k_start"], b.get("k_stop")) for b in docs]


def check_folder_agrees(path: Path, net, pipe: FeaturePipeline) -> dict | None:
    """The files of a model directory describe one model (issue 29): the bands of its pipeline
    (``prepared/pipeline.json``: names, representations, eigenvector ranges) are those of its
    ``prepared/prepared.json`` and of the data the network was trained on (``config.json``'s
    ``data.bands``), and ``codes.safetensors`` (when there) holds the code statistics of every band
    and no other, each of the band's code size. A disagreement names both files. Returns the code
    statistics (None for a model from before them)."""
    from ..io.files import read_json
    from ..prepared import META
    from ..train.artefact import CODES, CONFIG, read_code_stats

    cfg, pdir = path / CONFIG, Path(net.prepared_dir)
    pj, meta = pdir / PIPELINE, pdir / META
    mine = [(b.name, b.representation, b.k_start, b.k_stop) for b in pipe.bands]
    others = []
    if meta.is_file():
        doc = read_json(meta, META)
        others.append((meta, _table_of(doc.get("bands", []) if isinstance(doc, dict) else [])))
    data = net.config.get("data")
    if isinstance(data, dict) and isinstance(data.get("bands"), list):
        others.append((cfg, _table_of(data["bands"])))
    for where, theirs in others:
        if theirs is not None and theirs != mine:
            raise SpectralMeshError(f"{pj}: bands {_band_words(mine)} disagree with {where}: {_band_words(theirs)} "
                                    "(a model directory holds one model: retrain, or restore the file)")
    codes = path / CODES
    stats = read_code_stats(path)
    if stats is None:
        return  # a model from before the code statistics: sample draws from the prior
    missing = [b for b in net.bands if b not in stats]
    if missing:
        raise SpectralMeshError(f"{codes}: no code statistics of band {missing[0]!r} of {cfg} (bands "
                                f"{', '.join(net.bands)}; has {', '.join(sorted(stats)) or 'none'})")
    extra = sorted(set(stats) - set(net.bands))
    if extra:
        raise SpectralMeshError(f"{codes}: code statistics of band {extra[0]!r}, which {cfg} does not have (bands "
                                f"{', '.join(net.bands)})")
    n_lat, _ = net.latent_shape
    for b, (mean, cov) in stats.items():
        sl = net.latent_slices[b]
        d = n_lat * (sl.stop - sl.start)
        if tuple(mean.shape) != (d,) or tuple(cov.shape) != (d, d):
            raise SpectralMeshError(f"{codes}: code statistics of band {b!r} are {tuple(mean.shape)} / "
                                    f"{tuple(cov.shape)}, its code in {cfg} has {d} dimensions")
    return stats


class MeshModel:
    """Network + feature pipeline. Codes are flattened per band: {band: (B, n_latent * c_band)}."""

    def __init__(self, net, pipeline: FeaturePipeline, path: Path | None = None):
        self.net = net
        self.pipeline = pipeline
        self.path = path
        n_lat, _ = net.latent_shape
        self._n_latent = n_lat
        self._slices = net.latent_slices
        self._code_stats = None

    @classmethod
    def load(cls, path: str | Path, device: str = "cpu") -> "MeshModel":
        from ..nn.inference import inference_cache
        from ..train import load_model

        path = Path(path)
        net = load_model(path, device=device)
        net.module.skip_idle()  # a model that kept its closed-form start runs its linear paths alone (exact)
        inference_cache(net.module)  # weight-only values once per weight state (never while training)
        pipe = FeaturePipeline.load(net.prepared_dir)
        _check_bands_match(path, net, pipe)
        stats = check_folder_agrees(path, net, pipe)
        model = cls(net, pipe, path)
        model._code_stats = stats or {}
        return model

    # ---------------------------------------------------------------- facts
    @property
    def bands(self) -> list[str]:
        return list(self.net.bands)

    @property
    def faces(self) -> np.ndarray:
        return self.pipeline.faces

    @property
    def n_vertices(self) -> int:
        return self.pipeline.n_vertices

    def code_size(self, band: str) -> int:
        s = self._slices[band]
        return self._n_latent * (s.stop - s.start)

    @property
    def gamma(self) -> float | None:
        return self.net.config.get("gamma", self.net.model_config.to_dict().get("gamma"))

    def sees(self, band: str) -> list[str]:
        """The other bands whose codes the decoder of ``band`` is conditioned on (section 5;
        ``ModelConfig.condition_on``: all others for the paper's model)."""
        return self.net.model_config.sees(band)

    @property
    def preset(self) -> str:
        """The preset (and overrides) the model was trained with, e.g. ``quick``."""
        cfg = self.net.config
        return cfg.get("preset_description") or cfg.get("preset", {}).get("name", "?")

    def code_distribution(self, band: str) -> tuple[np.ndarray, np.ndarray] | None:
        """(mean (d,), covariance (d, d)) of the training meshes' codes of ``band``, or None for
        models trained before they were stored (``sample`` then draws from the prior N(0, I));
        :meth:`load` has checked that every band has them or none does."""
        if self._code_stats is None:
            from ..train.artefact import read_code_stats

            self._code_stats = (read_code_stats(self.path) or {}) if self.path is not None else {}
        st = self._code_stats.get(band)
        if st is None:
            return None
        return st[0].numpy().astype(np.float64), st[1].numpy().astype(np.float64)

    # ---------------------------------------------------------------- frames
    @property
    def frame(self):
        """The model frame (:class:`~spectralmesh.geometry.alignment.Frame`)."""
        return self.pipeline.frame

    def align(self, P: np.ndarray, mode: str = "auto", labels: list | None = None) -> tuple[np.ndarray, Pose]:
        """Input-unit meshes (B,N,3) -> model frame (cube units) and their poses (after
        :meth:`check_inputs`; ``labels`` name the meshes in its errors)."""
        P = self.check_inputs(P, labels)
        return self.frame.align(P, mode=mode)

    def check_inputs(self, P: np.ndarray, labels: list | None = None) -> np.ndarray:
        """Refuse meshes the alignment cannot bring into the model frame, naming ``labels[b]``
        (file names; default "mesh b"); returns P as (B,N,3) float64. The checks every app runs
        on the meshes it reads:

        * the vertex count, finite coordinates (:meth:`_check_vertices`);
        * a stray vertex: the largest distance of a vertex from the mesh's median point over the
          median distance, against the same ratio of the model's mean shape; more than
          :data:`STRAY_FACTOR` times it is refused (one vertex at 1e30 would otherwise make the
          whole mesh look like one in other units: a similarity alignment would shrink it away);
        * a mirror image of the model's meshes (x -> -x): alignment is by rotations (det +1,
          paper 4.1) and cannot undo a reflection; detected as in ``data check``
          (:func:`spectralmesh.data.meshset.mirror_images`, against the model's mean shape).
        Meshes in other units or another pose pass (:meth:`align` handles them).
        """
        from ..data.meshset import mirror_images

        P = self._check_vertices(P)
        labels = [f"mesh {b}" for b in range(len(P))] if labels is None else [str(x) for x in labels]
        ratio, ref = _spread(P), float(_spread(self.frame.mean[None])[0])
        bad = np.flatnonzero(ratio > STRAY_FACTOR * ref)
        if bad.size:
            b = int(bad[0])
            raise SpectralMeshError(
                f"{labels[b]}: a vertex lies {ratio[b]:.3g}x farther from the mesh's centre than its median vertex "
                f"(the model's mean shape: {ref:.3g}x): a stray vertex, or mixed units within the mesh? Fix it or "
                "remove it")
        mirrored = np.flatnonzero(mirror_images(P, self.frame.mean))
        if mirrored.size:
            raise SpectralMeshError(
                f"{labels[int(mirrored[0])]}: mirror image of the model's meshes (x -> -x or another reflection): the "
                "alignment uses rotations and cannot undo a reflection; mirror it back (negate one coordinate)")
        return P

    def unalign(self, A: np.ndarray, pose: Pose) -> np.ndarray:
        """Model-frame meshes back to the input units and poses of :meth:`align`."""
        return self.frame.unalign(A, pose)

    def to_data_units(self, A: np.ndarray) -> np.ndarray:
        """Model-frame meshes in the training data's units, in the model's orientation (centred on
        the mean shape's centroid; on a fixed frame, ``prepare --align fixed``, in the data set's own
        frame: x = a / s + c0): where ``decode`` writes codes that carry no pose, ``sample`` writes
        by default and ``export`` puts its rig. An affine map (a shift and one scale)."""
        A = np.asarray(A, dtype=np.float64)
        if self.frame.motion == "fixed":
            return A / self.frame.scale + self.frame.centre
        return (A - self.frame.mean.mean(axis=0)) / self.frame.scale

    def _check_vertices(self, P: np.ndarray) -> np.ndarray:
        P = np.asarray(P, dtype=np.float64)
        if P.ndim == 2:
            P = P[None]
        if P.ndim != 3 or P.shape[1:] != (self.n_vertices, 3):
            raise SpectralMeshError(
                f"mesh has {P.shape[-2] if P.ndim >= 2 else '?'} vertices, the model expects {self.n_vertices}")
        if not np.isfinite(P).all():
            raise SpectralMeshError("mesh holds NaN or Inf coordinates")
        return P

    # ---------------------------------------------------------------- codes
    def _flat(self, z: torch.Tensor) -> dict[str, np.ndarray]:
        z = z.detach().cpu().numpy().astype(np.float64)
        return {b: z[:, :, s].reshape(len(z), -1) for b, s in self._slices.items()}

    def code_sizes(self) -> dict[str, int]:
        """{band: length of its flat code}, in the model's band order."""
        return {b: self.code_size(b) for b in self.bands}

    def _join(self, codes: dict[str, np.ndarray]) -> torch.Tensor:
        missing = [b for b in self.bands if b not in codes]
        if missing:
            raise SpectralMeshError(f"codes lack band(s) {missing}; model bands are {self.bands}")
        unknown = [b for b in codes if b not in self.bands]
        if unknown:
            raise SpectralMeshError(f"codes hold band(s) {unknown} the model does not have; model bands are {self.bands}")
        B = len(next(iter(codes.values())))
        _, C = self.net.latent_shape
        z = np.zeros((B, self._n_latent, C), np.float32)
        for b, s in self._slices.items():
            c = np.asarray(codes[b], dtype=np.float64)
            if not np.isfinite(c).all():
                raise SpectralMeshError(f"code of band {b!r} holds NaN or Inf")
            if np.abs(c).max(initial=0.0) > 1e6:
                raise SpectralMeshError(f"code of band {b!r} holds values beyond 1e6 (codes are O(1))")
            c = c.astype(np.float32)
            if c.shape != (B, self.code_size(b)):
                raise SpectralMeshError(f"code of band {b!r} must be ({B}, {self.code_size(b)}), got {c.shape}")
            z[:, :, s] = c.reshape(B, self._n_latent, s.stop - s.start)
        return torch.from_numpy(z)

    def encode(self, A: np.ndarray, batch: int = 32) -> dict[str, np.ndarray]:
        """Latent means per band of model-frame meshes A (B,N,3)."""
        A = self._check_vertices(A)
        out: dict[str, list[np.ndarray]] = {b: [] for b in self.bands}
        for i in range(0, len(A), batch):
            feats = self.pipeline.encode(A[i:i + batch])
            z = self.net.code({k: torch.from_numpy(v) for k, v in feats.items()})
            for b, v in self._flat(z).items():
                out[b].append(v)
        return {b: np.concatenate(v) for b, v in out.items()}

    def decode_features(self, codes: dict[str, np.ndarray], batch: int = 32) -> dict[str, np.ndarray]:
        z = self._join(codes)
        parts: dict[str, list[np.ndarray]] = {b: [] for b in self.bands}
        for i in range(0, len(z), batch):
            feats = self.net.decode(z[i:i + batch])
            for b in self.bands:
                parts[b].append(feats[b].cpu().numpy().astype(np.float64))
        out = {b: np.concatenate(v) for b, v in parts.items()}
        for b, v in out.items():
            if not np.isfinite(v).all():
                raise SpectralMeshError(f"{self.path}: the network produced NaN or Inf for band {b!r} "
                                        "(codes far outside the training range?)")
        return out

    def decode(self, codes: dict[str, np.ndarray]) -> np.ndarray:
        """Model-frame meshes (B,N,3) from per-band codes (eq. 9 assembly)."""
        P = self.pipeline.decode(self.decode_features(codes))
        if not np.isfinite(P).all():
            raise SpectralMeshError(f"{self.path}: decoding produced NaN or Inf coordinates")
        return P

    def decode_bands(self, codes: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Per-band meshes P'_i before assembly (each includes the mean)."""
        return self.pipeline.decode_bands(self.decode_features(codes))

    def linear_features(self, codes: dict[str, np.ndarray], batch: int = 32) -> dict[str, np.ndarray] | None:
        """Per band the features of the closed-form part of the decoder alone: the linear path
        ``W_d z_b`` of each band (its own code) plus the decoder's per-vertex bias, without the graph
        network's residual (``spectralmesh.nn.linear_path``); None for a model without a linear path.
        For the ``linear`` architecture (``train --preset pca``) this is :meth:`decode_features`."""
        module = self.net.module
        if module.linear is None:
            return None
        z = self._join(codes)
        parts: dict[str, list[np.ndarray]] = {b: [] for b in self.bands}
        with torch.no_grad():
            for i in range(0, len(z), batch):
                zb = z[i:i + batch].to(self.net.device)
                for b, s in self._slices.items():
                    out = module.linear[b].decode(zb[..., s])
                    bias = module.decoders[b].vertex_bias
                    if bias is not None:
                        out = out + bias.float()
                    parts[b].append(out.cpu().numpy().astype(np.float64))
        return {b: np.concatenate(v) for b, v in parts.items()}

    def reconstruct(self, A: np.ndarray) -> np.ndarray:
        """Encode (means) then decode model-frame meshes."""
        return self.decode(self.encode(A))
