"""``data anny``: registered meshes of shapes that bend (hands, bodies, heads) with every factor known.

The paper's section 8 asks for articulated shapes "decomposed into mean, low- and high-frequency
parts" and for the relation of those parts to the skeleton. This generator builds them from the
rigged MakeHuman models of ``anny`` (:mod:`spectralmesh.data.anny_rig`, optional extra
``spectralmesh[anny]``) and keeps every factor:

    P_b = LBS(S_b + (h_crease,b + h_pore,b) n(S_b); theta_b)                               (A2)
    S_b = anny's rest mesh of the phenotype phi_b (six values: gender, age, muscle, weight,
          height, proportions; anny's linear blend shapes)

* pose theta_b: the part's degrees of freedom (:mod:`spectralmesh.data.poses`: table, ranges,
  coupling), the root fixed;
* creases h_crease (:mod:`spectralmesh.data.creases`, C1-C3): at the flexing joints, their depth
  a recorded smooth function of the joint's angle times the subject's crease gain;
* pores h_pore: the band-limited noise (D3) of :mod:`spectralmesh.data.detail` on the part's
  template, peaked at 2.5 median edges, one seed and RMS amplitude per subject: it does not follow
  the pose (the skinning carries it);
* n(S_b): the area-weighted normals of the subject's rest mesh; LBS: anny's linear blend skinning.

Factor groups (for band swaps, :func:`swap_group`): ``phenotype``, ``pose`` (the creases' depth
follows it), ``detail`` (the subject's skin: crease gain and pores). ``synthesize(factors)``
depends on the factors alone, so "A with B's <group>" has an exact truth, and so has the crease
change a pose synthesis should reproduce (:func:`synthesize_parts`). Units: metres (anny's).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..errors import SpectralMeshError
from .poses import PARTS, PartSpec, part_spec, sample_phenotypes, sample_pose

FORMAT = "spectralmesh-anny-dataset"
VERSION = 1
LICENCE_NOTICE = ("Meshes posed with anny (NAVER, Apache-2.0 code; MakeHuman assets CC0, "
                  "https://github.com/naver/anny)")
#: random streams: default_rng(SeedSequence([seed, stream])), so a switch changes nothing else
STREAM_PHENOTYPE, STREAM_POSE, STREAM_CREASE, STREAM_PORES = 1, 2, 3, 4
#: the subject's crease gain ~ U(CREASE_GAIN)
CREASE_GAIN = (0.6, 1.0)
#: the factor groups a band swap can be scored against
FACTOR_GROUPS = ("phenotype", "pose", "detail")


@dataclass(frozen=True, eq=False)
class AnnyFactors:
    """Every per-mesh factor of a ``data anny`` set (n meshes).

    phenotype (n, P)         anny phenotype values (``spec.phenotype_names`` order)
    pose_deg (n, D)          each degree of freedom's angle in degrees (``spec.dof_names`` order)
    crease_gain (n,)         the subject's crease gain (0: no creases)
    pore_seed (n,) int64     seed of the subject's pore field
    pore_amplitude (n,)      its RMS over the skin, m (0: no pores)
    """

    part: str
    phenotype: np.ndarray
    pose_deg: np.ndarray
    crease_gain: np.ndarray
    pore_seed: np.ndarray
    pore_amplitude: np.ndarray
    seed: int | None = None

    def __post_init__(self):
        spec = self.spec
        n = len(self.phenotype)
        if self.phenotype.shape != (n, len(spec.phenotypes)) or self.pose_deg.shape != (n, len(spec.dofs)):
            raise SpectralMeshError(f"inconsistent anny factors: phenotype {self.phenotype.shape}, pose "
                                    f"{self.pose_deg.shape} for part {self.part} ({len(spec.dofs)} dofs)")
        if any(len(v) != n for v in (self.crease_gain, self.pore_seed, self.pore_amplitude)):
            raise SpectralMeshError(f"inconsistent anny factors: expected {n} meshes in every factor")

    @property
    def spec(self) -> PartSpec:
        return part_spec(self.part)

    @property
    def n(self) -> int:
        return len(self.phenotype)

    def __len__(self) -> int:
        return self.n

    def subset(self, idx) -> "AnnyFactors":
        idx = np.arange(self.n)[idx] if isinstance(idx, slice) else np.atleast_1d(np.asarray(idx, dtype=np.int64))
        return AnnyFactors(self.part, self.phenotype[idx], self.pose_deg[idx], self.crease_gain[idx],
                           self.pore_seed[idx], self.pore_amplitude[idx], self.seed)

    def replace(self, **kw) -> "AnnyFactors":
        d = {k: getattr(self, k) for k in ("part", "phenotype", "pose_deg", "crease_gain", "pore_seed",
                                           "pore_amplitude", "seed")}
        d.update(kw)
        return AnnyFactors(**d)

    def to_json(self) -> dict[str, Any]:
        spec = self.spec
        return {"seed": self.seed,
                "phenotype": {n: self.phenotype[:, j].tolist() for j, n in enumerate(spec.phenotype_names)},
                "pose_deg": {n: self.pose_deg[:, j].tolist() for j, n in enumerate(spec.dof_names)},
                "crease_gain": self.crease_gain.tolist(),
                "pores": {"seed": self.pore_seed.tolist(), "amplitude": self.pore_amplitude.tolist()}}

    @classmethod
    def from_json(cls, part: str, d: Mapping[str, Any], where: str = "factors") -> "AnnyFactors":
        spec = part_spec(part)
        try:
            if set(d["phenotype"]) != set(spec.phenotype_names) or set(d["pose_deg"]) != set(spec.dof_names):
                raise ValueError("phenotype or pose names differ from the part's table")
            ph = np.array([d["phenotype"][k] for k in spec.phenotype_names], dtype=np.float64).T
            po = np.array([d["pose_deg"][k] for k in spec.dof_names], dtype=np.float64).T
            return cls(part, ph.reshape(-1, len(spec.phenotypes)), po.reshape(-1, len(spec.dofs)),
                       np.asarray(d["crease_gain"], dtype=np.float64),
                       np.asarray(d["pores"]["seed"], dtype=np.int64),
                       np.asarray(d["pores"]["amplitude"], dtype=np.float64),
                       None if d.get("seed") is None else int(d["seed"]))
        except (KeyError, TypeError, ValueError) as e:
            raise SpectralMeshError(f"{where}: malformed anny factors ({type(e).__name__}: {e})") from None


def sample_factors(part: str, n: int, seed: int = 0, creases: bool = True, pores: bool = True) -> AnnyFactors:
    """Draw the factors of ``n`` meshes of ``part`` (no model is built; see the module docstring)."""
    spec = part_spec(part)
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise SpectralMeshError(f"--n {n}: need at least one mesh")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise SpectralMeshError(f"--seed {seed}: must be a non-negative integer")

    def rng(stream):
        return np.random.default_rng(np.random.SeedSequence([int(seed), stream]))

    ph = sample_phenotypes(spec, n, rng(STREAM_PHENOTYPE))
    pose = sample_pose(spec, n, rng(STREAM_POSE))
    gain = rng(STREAM_CREASE).uniform(CREASE_GAIN[0], CREASE_GAIN[1], n) if creases else np.zeros(n)
    r = rng(STREAM_PORES)
    pore_seed = r.integers(0, 2**31 - 1, n, dtype=np.int64)
    amp = r.uniform(spec.pore_amplitude[0], spec.pore_amplitude[1], n)
    return AnnyFactors(part, ph, pose, gain, pore_seed, amp if pores else np.zeros(n), int(seed))


def swap_group(factors: AnnyFactors, a_idx, b_idx, group: str) -> AnnyFactors:
    """Factors of meshes ``a_idx`` with one factor group (:data:`FACTOR_GROUPS`) of ``b_idx``."""
    if group not in FACTOR_GROUPS:
        raise SpectralMeshError(f"unknown factor group {group!r}; choose from {', '.join(FACTOR_GROUPS)}")
    A, B = factors.subset(a_idx), factors.subset(b_idx)
    if A.n != B.n:
        raise SpectralMeshError(f"swap_group: {A.n} meshes but {B.n} donors")
    if group == "phenotype":
        return A.replace(phenotype=B.phenotype, seed=None)
    if group == "pose":
        return A.replace(pose_deg=B.pose_deg, seed=None)
    return A.replace(crease_gain=B.crease_gain, pore_seed=B.pore_seed, pore_amplitude=B.pore_amplitude, seed=None)


# ---------------------------------------------------------------------------------- synthesis

def _rest_chunks(factors: AnnyFactors):
    """The rig, then per block of meshes: (its slice, its factors, rest meshes S, their bone
    frames, the normals n(S)) of (A2); one block of :data:`~.anny_rig.CHUNK` meshes at a time."""
    from ..geometry.normals import vertex_normals
    from .anny_rig import CHUNK, rig

    r = rig(factors.part)
    for s in range(0, factors.n, CHUNK):
        f = factors.subset(slice(s, min(s + CHUNK, factors.n)))
        S, frames = r.rest(f.phenotype)
        yield r, slice(s, s + f.n), f, S, frames, vertex_normals(S, r.faces)


def synthesize_parts(factors: AnnyFactors) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(base, creases, pores, faces): the posed mesh without detail, and the posed displacement of
    the creases and of the pores (each (n, N, 3)); ``base + creases + pores`` is (A2)."""
    from .creases import part_detail

    det = part_detail(factors.part)
    out = None
    for r, sl, f, S, frames, nrm in _rest_chunks(factors):
        if out is None:
            out = [np.empty((factors.n, r.n_vertices, 3)) for _ in range(3)]
        hc = det.creases.heights(f.pose_deg, f.crease_gain)[:, :, None] * nrm
        hp = det.pores.heights(f.pore_seed, f.pore_amplitude)[:, :, None] * nrm
        P0 = r.skin(S, frames, f.pose_deg)
        P1 = r.skin(S + hc, frames, f.pose_deg)
        P2 = r.skin(S + hc + hp, frames, f.pose_deg)
        out[0][sl], out[1][sl], out[2][sl] = P0, P1 - P0, P2 - P1
    Q = np.asarray(factors.spec.to_output).T
    return out[0] @ Q, out[1] @ Q, out[2] @ Q, r.faces


def synthesize(factors: AnnyFactors, detail: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """The meshes (n, N, 3) of (A2) and their triangles; ``detail=False``: without creases and pores."""
    from .creases import part_detail

    det = part_detail(factors.part) if detail else None
    out = None
    for r, sl, f, S, frames, nrm in _rest_chunks(factors):
        if out is None:
            out = np.empty((factors.n, r.n_vertices, 3))
        if det is not None:
            h = det.creases.heights(f.pose_deg, f.crease_gain) + det.pores.heights(f.pore_seed, f.pore_amplitude)
            S = S + h[:, :, None] * nrm
        out[sl] = r.skin(S, frames, f.pose_deg)
    return out @ np.asarray(factors.spec.to_output).T, r.faces


# ---------------------------------------------------------------------------------- writer

def build_anny_dataset(out: str | Path, part: str = "hand", n: int = 300, seed: int = 0, creases: bool = True,
                       pores: bool = True, overwrite: bool = False, progress: bool = True) -> Path:
    """Sample ``n`` meshes of ``part`` (A2) and write them with a manifest of every factor.

    Output: ``anny_<part>_<i>.ply`` (binary PLY, float64, metres), ``split.json`` (85:5:10, seeded)
    and ``manifest.json`` (format, source, licence, the part's table of bones, ranges and creases,
    every factor by name). Byte-identical for the same arguments on one machine. The folder
    rules are those of :mod:`spectralmesh.data.dataset_writer`.
    """
    from tqdm.auto import tqdm

    from ..io import write_mesh
    from .anny_rig import CHUNK, anny_cache_dir, anny_version, rig
    from .creases import part_detail
    from .dataset_writer import begin_dataset, finish_dataset
    from .splits import make_split

    spec = part_spec(part)
    factors = sample_factors(part, n, seed=seed, creases=creases, pores=pores)
    names = [f"anny_{part}_{i:04d}" for i in range(factors.n)]
    split = make_split(names, seed=factors.seed, where=f"--n {factors.n}")
    r = rig(part)  # builds the model (minutes the first time) before any file is written
    det = part_detail(part)
    od = begin_dataset(out, overwrite=overwrite)
    with tqdm(total=factors.n, desc=f"writing {part} meshes", unit="mesh", disable=not progress) as bar:
        for start in range(0, factors.n, CHUNK):
            idx = np.arange(start, min(start + CHUNK, factors.n))
            verts, faces = synthesize(factors.subset(idx))
            for i, v in zip(idx, verts):
                write_mesh(od.path / f"{names[i]}.ply", v, faces, comments=[LICENCE_NOTICE])
            bar.update(len(idx))
    manifest = {
        "format": FORMAT,
        "version": VERSION,
        "source": f"anny {anny_version()} ({'default body rig' if spec.rig is None else spec.rig + ' / ' + spec.topology}), "
                  "linear blend skinning",
        "licence": LICENCE_NOTICE,
        "part": part,
        "n": factors.n,
        "seed": factors.seed,
        "creases": bool(creases),
        "pores": bool(pores),
        "vertices": int(r.n_vertices),
        "triangles": int(len(r.faces)),
        "units": "m (anny's metres); the root bone fixed at the origin",
        "axes": "Y up, the subject (the palm of a hand) facing +Z: anny's frame turned by part_table's "
                "anny_to_output_rotation (crease_geometry is in anny's frame)",
        "part_table": spec.to_json(),
        "rule": {
            "mesh": "P = LBS(S + (h_crease + h_pore) n(S); pose), S anny's rest mesh of the phenotype, n(S) its "
                    "area-weighted vertex normals, LBS anny's linear blend skinning (local-bone parameterisation)",
            "pose": "R_bone = product over the bone's dofs (table order) of the rotation by sign * angle about the "
                    "dof's axis of the bone's rest frame; coupled dofs of a group share a curl c ~ U(0, 1): "
                    "angle = lo + (hi - lo) clip(c + N(0, 0.12), 0, 1); the others angle ~ U(lo, hi)",
            "crease": "h_crease = gain sum_c depth_c drive_c(angle) g_c(x); drive = smoothstep((angle - lo)/(hi - lo)) "
                      "on the flex side, 1 - that on the extend side; g_c of (C1) in spectralmesh.data.creases",
            "pores": f"difference of two implicit diffusions of white noise (seed) on the template, peaked at "
                     f"{det.pore_wavelength:.6g} m (2.5 median edges), scaled to RMS amplitude",
            "code": f"spectralmesh.data.articulated (format {FORMAT} version {VERSION})",
        },
        "crease_geometry": det.creases.geometry,
        "meshes": [f"{nm}.ply" for nm in names],
        "factors": factors.to_json(),
        "anny_cache": str(anny_cache_dir()),
    }
    return finish_dataset(od, manifest, split, factors.seed)


def read_manifest(folder: str | Path) -> dict[str, Any]:
    """The ``manifest.json`` of a ``data anny`` folder, checked for its format and part."""
    from .dataset_writer import read_generated_manifest

    doc = read_generated_manifest(folder, FORMAT, VERSION, "anny data set")
    if doc.get("part") not in PARTS:
        raise SpectralMeshError(f"{Path(folder) / 'manifest.json'}: unknown part {doc.get('part')!r}")
    return doc


def load_factors(folder: str | Path) -> AnnyFactors:
    """The exact factors a folder was written with (``synthesize`` of them gives its meshes)."""
    doc = read_manifest(folder)
    f = AnnyFactors.from_json(doc["part"], doc.get("factors", {}), where=str(Path(folder) / "manifest.json"))
    if f.n != doc.get("n"):
        raise SpectralMeshError(f"{folder}/manifest.json: {f.n} factor rows but n = {doc.get('n')}")
    return f


# ------------------------------------------------------------------------------ factor set

def _register() -> None:
    from .factor_sets import FACTOR_SETS, FactorSet

    @FACTOR_SETS.register(FORMAT)
    class AnnyFactorSet(FactorSet):
        """A ``data anny`` folder: groups phenotype, pose and detail (crease gain and pores)."""

        groups = FACTOR_GROUPS
        swap_words = ("A's phenotype and pose with B's skin detail (B's crease gain and pores; the creases stay where "
                      "A's pose puts them)")

        def __init__(self, folder):
            super().__init__(folder)
            self.manifest = read_manifest(folder)
            self.factors = load_factors(folder)

        def truth(self, a, b=None, group=None):
            f = self.factors.subset(a) if b is None else swap_group(self.factors, a, b, group)
            return synthesize(f)[0]


_register()
