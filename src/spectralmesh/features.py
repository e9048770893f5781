"""From aligned meshes to network features and back (paper sections 3.1, 3.3, 4.1, 4.5).

A :class:`FeaturePipeline` holds what both directions need: the mean mesh P̄ and faces, the
spectral basis, the band cuts, one fitted representation per band and the alignment scale.

    forward:  P -> P̂ = P - P̄ -> bands P_i = U_i U_iᵀ M P̂ + P̄ (eq. 2, 5) -> F_i = g_i(P_i)
    inverse:  F'_i -> P'_i = g_i⁻¹(F'_i) -> P' = Σ_i U_i U_iᵀ M (P'_i - P̄) + P̄ (eq. 3 / eq. 9)

Bands are listed in latent order (the paper's Z = [Z_high | Z_low]: high first). Each band has a
spectral range [k_start, k_stop) of eigenvector indices; k_stop = None means "to the end" (the
remainder). A single band [0, None) is the whole deformation (the baselines of Table 3).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from .errors import SpectralMeshError
from .spectral.bands import DEFAULT_K

#: the files of a saved FeaturePipeline (part of every prepared directory, spectralmesh.prepared)
PIPELINE = "pipeline.json"
TEMPLATE = "template.safetensors"
BASIS = "basis.safetensors"
REPRESENTATIONS = "representations.safetensors"


def check_edges(edges: Sequence[int], where: str | None = "band edges") -> list[int]:
    """``edges`` as ints if they are strictly ascending positive eigenvector counts (the one rule
    for ``prepare --bands``, ``evaluate --ks/--bands`` and :meth:`BandSpec.at_edges`); else one line
    starting with ``where`` (an option, a file; None: the caller names it)."""
    try:
        out = [int(e) for e in edges]
    except (TypeError, ValueError):
        out = None
    if (not out or any(isinstance(e, bool) for e in edges) or out != [e for e in edges] or out[0] < 1
            or any(b <= a for a, b in zip(out, out[1:]))):
        at = f"{where}: " if where else ""
        raise SpectralMeshError(f"{at}must be strictly ascending positive eigenvector counts, got {list(edges)}")
    return out


@dataclass(frozen=True)
class BandSpec:
    """One frequency band: name, representation name, eigenvector range [k_start, k_stop)."""

    name: str
    representation: str
    k_start: int = 0
    k_stop: int | None = None

    @staticmethod
    def paper(k: int = DEFAULT_K) -> list["BandSpec"]:
        """The paper's two bands: high = remainder as normalised DR, low = first k as std. Euclidean."""
        return [BandSpec("high", "dr_norm", k, None), BandSpec("low", "euclidean_std", 0, k)]

    @staticmethod
    def default(k: int = DEFAULT_K) -> list["BandSpec"]:
        """This package's default two bands (issue 20): both as standardised Euclidean coordinates.

        A departure from the paper (4.1.2: the high band as normalised DR). With the PCA-started
        linear path (``spectralmesh.nn.linear_path``) a linear code transfers 0.415 of the true
        detail of a band swap when the high band is Euclidean and 0.254 when it is DR (no
        encoder of the DR features does much better: a ridge-regressed one reaches 0.274), and the
        trained model with the Euclidean high band is better on L1, DAME* and tau alike
        (docs/evaluation.md, the detail ablation). ``paper(k)`` keeps the paper's bands.
        """
        return [BandSpec("high", "euclidean_std", k, None), BandSpec("low", "euclidean_std", 0, k)]

    @staticmethod
    def names_for(n: int) -> list[str]:
        """Names of ``n`` bands in latent order (high first): ``high, low`` for two, ``high, mid,
        low`` for three, ``high, mid2, mid1, low`` for four (mid1 the lowest of the middle bands)."""
        if n < 2:
            raise SpectralMeshError(f"a band split has at least two bands, got {n}")
        mids = ["mid"] if n == 3 else [f"mid{i}" for i in range(n - 2, 0, -1)]
        return ["high", *mids, "low"]

    @staticmethod
    def at_edges(edges: Sequence[int], representations: dict[str, str] | None = None,
                 default_high: str = "euclidean_std", default_below: str = "euclidean_std") -> list["BandSpec"]:
        """Bands cut at ascending eigenvector counts ``edges`` (section 8's "more than two bands").

        ``edges = [60, 500]`` gives three bands [0, 60) ``low``, [60, 500) ``mid``, [500, N)
        ``high`` (eq. 2 with k_1 = 60, k_2 = 500), listed in latent order (high first).
        ``representations`` maps band names to representation names; a band not named there is
        ``default_high`` if it is the top band, else ``default_below``. One edge is the two bands
        of :meth:`default`.
        """
        edges = check_edges(edges)
        names = BandSpec.names_for(len(edges) + 1)
        reps = dict(representations or {})
        unknown = [b for b in reps if b not in names]
        if unknown:
            raise SpectralMeshError(f"no band {unknown[0]!r}: {len(names)} bands are {names}")
        starts = [0, *edges][::-1]  # latent order: the top band first
        stops = [None, *edges[::-1]]
        return [BandSpec(n, reps.get(n, default_high if n == "high" else default_below), a, b)
                for n, a, b in zip(names, starts, stops)]

    @staticmethod
    def single(representation: str) -> list["BandSpec"]:
        """One band holding the whole deformation (baselines, paper Table 3)."""
        return [BandSpec("full", representation, 0, None)]


def check_bands(bands: Sequence[BandSpec], where: str | Path | None = None) -> None:
    """Unique names, and ranges that tile the spectrum [0, N) without gaps or overlaps; an error
    names ``where`` (the file the bands came from) when given."""
    at = f"{where}: " if where is not None else ""
    names = [b.name for b in bands]
    if len(set(names)) != len(names):
        raise SpectralMeshError(f"{at}band names must be unique, got {names}")
    ranges = sorted((b.k_start, b.k_stop if b.k_stop is not None else np.inf) for b in bands)
    if ranges[0][0] != 0 or ranges[-1][1] != np.inf:
        raise SpectralMeshError(f"{at}bands must cover the spectrum from eigenvector 0 to the end")
    for (a0, a1), (b0, b1) in zip(ranges, ranges[1:]):
        if a1 != b0:
            raise SpectralMeshError(f"{at}bands must tile the spectrum without gaps/overlaps: {ranges}")


def check_basis_covers(bands: Sequence[BandSpec], basis, where: str | Path | None = None,
                       bands_from: str | Path | None = None) -> None:
    """The basis holds every eigenvector the band cuts use (the basis file ``where``, the bands' file
    ``bands_from``, named when given)."""
    cuts, _ = cuts_of(bands)
    if not cuts:
        return
    at = f"{where}: " if where is not None else ""
    if basis is None:
        raise SpectralMeshError(f"{at}a spectral basis is needed for more than one band")
    if basis.U.shape[1] < cuts[-1]:
        of = f" of {bands_from}" if bands_from is not None else ""
        raise SpectralMeshError(f"{at}basis has {basis.U.shape[1]} vectors, the band cuts{of} need {cuts[-1]}")


def cuts_of(bands: Sequence[BandSpec]) -> tuple[list[int], list[str]]:
    """Cut indices k_1 < k_2 < ... and band names in ascending-frequency order."""
    order = sorted(bands, key=lambda b: b.k_start)
    return [b.k_start for b in order[1:]], [b.name for b in order]


def _frame_motion(frame_doc: dict, where) -> dict:
    """The ``motion`` and ``centre`` of a pipeline.json frame record (absent: rigid, section 4.1)."""
    from .geometry.alignment import MOTIONS

    motion = frame_doc.get("motion", "rigid")
    if motion not in MOTIONS:
        raise SpectralMeshError(f"{where}: frame motion {motion!r}: choose from {', '.join(MOTIONS)}")
    if motion == "rigid":
        return {}
    c = frame_doc.get("centre")
    if (not isinstance(c, list) or len(c) != 3
            or not all(isinstance(x, (int, float)) and not isinstance(x, bool) and np.isfinite(x) for x in c)):
        raise SpectralMeshError(f"{where}: a fixed frame needs 'centre', three finite numbers")
    return {"motion": motion, "centre": np.asarray(c, dtype=np.float64)}


class FeaturePipeline:
    """Frame, basis, band cuts and fitted representations: P <-> {band: F_band}.

    ``frame`` (:class:`~spectralmesh.geometry.alignment.Frame`) is the model frame: its mean is
    P̄ (the mean of the aligned training meshes, cube units) and its scale the cube scale.
    """

    def __init__(self, bands: Sequence[BandSpec], faces: np.ndarray, frame, basis=None,
                 representations: dict | None = None):
        from .geometry.alignment import Frame

        check_bands(bands)
        if not isinstance(frame, Frame):
            raise SpectralMeshError(f"FeaturePipeline needs a Frame, got {type(frame).__name__}")
        self.bands = list(bands)
        self.faces = np.asarray(faces, dtype=np.int64)
        self.frame = frame
        self.mean = np.asarray(frame.mean, dtype=np.float64)
        self.cuts, self._freq_order = cuts_of(self.bands)
        check_basis_covers(self.bands, basis)
        self.basis = basis
        self.reps = dict(representations or {})
        self._splitter = None

    @property
    def scale(self) -> float:
        """Cube units per input unit of the training set (section 4.1)."""
        return self.frame.scale

    # ---------------------------------------------------------------- facts
    @property
    def n_vertices(self) -> int:
        return len(self.mean)

    @property
    def band_names(self) -> list[str]:
        return [b.name for b in self.bands]

    def spec(self, name: str) -> BandSpec:
        for b in self.bands:
            if b.name == name:
                return b
        raise SpectralMeshError(f"unknown band {name!r}; bands are {self.band_names}")

    @property
    def splitter(self):
        from .spectral import BandSplitter

        if self._splitter is None and self.cuts:
            self._splitter = BandSplitter(self.basis, self.cuts, self.mean)
        return self._splitter

    # ---------------------------------------------------------------- bands
    def split(self, P: np.ndarray) -> dict[str, np.ndarray]:
        """Band meshes P_i = U_i U_iᵀ M (P - P̄) + P̄ (eq. 2, 5), each (B,N,3)."""
        P = np.asarray(P, dtype=np.float64)
        if not self.cuts:
            return {self.bands[0].name: P}
        parts = self.splitter.split(P)
        return dict(zip(self._freq_order, parts))

    def assemble(self, parts: dict[str, np.ndarray]) -> np.ndarray:
        """P' = Σ_i U_i U_iᵀ M (P'_i - P̄) + P̄ (eq. 3; eq. 9 for two bands)."""
        if not self.cuts:
            return np.asarray(parts[self.bands[0].name], dtype=np.float64)
        return self.splitter.assemble([np.asarray(parts[n], dtype=np.float64) for n in self._freq_order])

    def band_energy(self, D: np.ndarray) -> dict[str, np.ndarray]:
        """M-norm energy ||D_i||²_M of each band component of displacements D (B,N,3)."""
        D = np.asarray(D, dtype=np.float64)
        if D.ndim == 2:
            D = D[None]
        m = self.basis.mass if self.basis is not None else None
        if not self.cuts:
            w = np.ones(self.n_vertices) if m is None else m
            return {self.bands[0].name: np.einsum("n,bnc->b", w, D * D)}
        parts = self.split(D + self.mean)
        return {n: np.einsum("n,bnc->b", m, (p - self.mean) ** 2) for n, p in parts.items()}

    # ---------------------------------------------------------------- features
    def fit(self, P_train: np.ndarray) -> "FeaturePipeline":
        """Fit each band's representation on the training meshes (model frame)."""
        return self.begin_fit().update_fit(P_train).end_fit()

    def begin_fit(self) -> "FeaturePipeline":
        """Streaming fit: ``begin_fit``, ``update_fit(chunk)`` per chunk of training meshes, ``end_fit``
        (bounded memory; the representations accumulate their statistics chunk by chunk)."""
        from .representations import get_representation

        for b in self.bands:
            self.reps[b.name] = get_representation(b.representation).begin_fit(self.mean, self.faces)
        return self

    def update_fit(self, P_chunk: np.ndarray) -> "FeaturePipeline":
        return self.fold_fit(self.prepare_fit(P_chunk))

    def prepare_fit(self, P_chunk: np.ndarray) -> dict:
        """Band split and each representation's stateless fit step of a chunk (thread-safe)."""
        parts = self.split(P_chunk)
        return {b.name: self.reps[b.name].prepare_fit(parts[b.name]) for b in self.bands}

    def fold_fit(self, prepared: dict) -> "FeaturePipeline":
        for b in self.bands:
            self.reps[b.name].fold_fit(prepared[b.name])
        return self

    def end_fit(self) -> "FeaturePipeline":
        for b in self.bands:
            self.reps[b.name].end_fit()
        return self

    def encode(self, P: np.ndarray) -> dict[str, np.ndarray]:
        """Network features {band: (B,N,C) float32} of model-frame meshes P (B,N,3)."""
        parts = self.split(P)
        return {b.name: self.reps[b.name].encode(parts[b.name]).astype(np.float32) for b in self.bands}

    def decode_bands(self, F: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """P'_i = g_i⁻¹(F'_i) per band (section 3.3)."""
        return {b.name: self.reps[b.name].decode(np.asarray(F[b.name], dtype=np.float64)) for b in self.bands}

    def decode(self, F: dict[str, np.ndarray]) -> np.ndarray:
        """Model-frame meshes from network features: g_i⁻¹ then eq. 9 (``to_mesh``)."""
        return self.assemble(self.decode_bands(F))

    def affine(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(scale, offset) of band ``name``: physical = network * scale + offset (eq. 7-8)."""
        s, o = self.reps[name].physical_affine()
        shape = (self.n_vertices, self.reps[name].channels)
        return np.broadcast_to(s, shape).astype(np.float32), np.broadcast_to(o, shape).astype(np.float32)

    # ---------------------------------------------------------------- storage
    def save(self, folder: str | Path) -> None:
        """pipeline.json + template/basis/representations safetensors (no pickle)."""
        from .io.files import write_json
        from .io.tensors import save_numpy

        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        save_numpy(folder / TEMPLATE, {"faces": self.faces, "mean": self.mean})
        if self.basis is not None:
            save_numpy(folder / BASIS, {"U": self.basis.U, "eigenvalues": self.basis.eigenvalues,
                                        "mass": self.basis.mass})
        rep_arrays: dict[str, np.ndarray] = {}
        rep_configs = {}
        for name, rep in self.reps.items():
            arrays, cfg = rep.state_dict()
            rep_configs[name] = cfg
            for k, v in arrays.items():
                if k in ("mean", "faces"):
                    continue  # shared template, stored once
                rep_arrays[f"{name}/{k}"] = v
        save_numpy(folder / REPRESENTATIONS, rep_arrays or {"_empty": np.zeros(1)})
        doc = {"format": "spectralmesh-pipeline", "version": 2, "bands": [asdict(b) for b in self.bands],
               "scale": self.frame.scale, "frame": self.frame.to_dict(), "representations": rep_configs,
               "basis": None if self.basis is None else {"k": int(self.basis.U.shape[1])}}
        write_json(folder / PIPELINE, doc)

    @classmethod
    def load(cls, folder: str | Path) -> "FeaturePipeline":
        from .geometry.alignment import Frame
        from .io.files import read_json
        from .io.schema import field, list_of
        from .io.tensors import read_tensors
        from .representations import representation_from_state

        folder = Path(folder)
        for f in (PIPELINE, TEMPLATE, REPRESENTATIONS):
            if not (folder / f).is_file():
                raise SpectralMeshError(f"{folder / f}: missing (not a prepared/model directory?)")
        pj = folder / PIPELINE
        doc = read_json(pj, PIPELINE)
        scale = field(doc, "scale", "number", pj)
        bands_doc = list_of(doc, "bands", "dict", pj, min_len=1)
        reps_doc = field(doc, "representations", "dict", pj)
        frame_doc = field(doc, "frame", "dict", pj, required=False, default={})
        try:
            bands = [BandSpec(**b) for b in bands_doc]
        except TypeError as e:
            raise SpectralMeshError(f"{pj}: field 'bands' malformed ({e})") from None
        check_bands(bands, pj)
        t = read_tensors(folder / TEMPLATE, required=("faces", "mean"))
        basis = None
        if field(doc, "basis", "dict", pj, required=False, nullable=True):
            from .spectral import SpectralBasis

            b = read_tensors(folder / BASIS, required=("U", "eigenvalues", "mass"))
            basis = SpectralBasis(U=b["U"], eigenvalues=b["eigenvalues"], mass=b["mass"])
        check_basis_covers(bands, basis, folder / BASIS if basis is not None else pj, pj)
        size_range = frame_doc.get("size_range", [1.0, 1.0])
        frame = Frame(mean=np.asarray(t["mean"], np.float64), scale=float(scale),
                      size_range=(float(size_range[0]), float(size_range[1])),
                      iterations=int(frame_doc.get("iterations", 0)), fitted_on=str(frame_doc.get("fitted_on", "all")),
                      **_frame_motion(frame_doc, pj))
        ra = read_tensors(folder / REPRESENTATIONS)
        reps = {}
        for name, cfg in reps_doc.items():
            if not isinstance(cfg, dict):
                raise SpectralMeshError(f"{pj}: field 'representations.{name}' must be an object")
            arrays = {k.split("/", 1)[1]: v for k, v in ra.items() if k.startswith(name + "/")}
            arrays["mean"], arrays["faces"] = t["mean"], t["faces"]
            try:
                reps[name] = representation_from_state(arrays, cfg)
            except KeyError as e:
                raise SpectralMeshError(f"{folder / 'representations.safetensors'}: no '{name}/{e.args[0]}'") from None
            except TypeError as e:
                raise SpectralMeshError(f"{pj}: field 'representations.{name}' malformed ({e})") from None
        return cls(bands, t["faces"], frame, basis, reps)
