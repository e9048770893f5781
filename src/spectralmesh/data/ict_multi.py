"""``data ict-multi``: a multi-frequency face data set with known factors (project issue 12).

On the 150 ICT identity heads the high band beyond k = 500 holds ~0.15 % of the deformation
energy: ICT identities are smooth, global and linear, so the paper's multi-frequency claims
(independent low/high editing, Sections 7.2-7.3; the Conditioning Factor gamma trading
plausibility for control, Section 5) cannot be seen on them. This generator builds, from the MIT
ICT-FaceKit data, meshes with the structure the paper assumes, and keeps every factor:

    P_b = S_b + h_b n(S_b)                                                           (G1)
    S_b = neutral + sum_i w_bi (identity_i - neutral) + sum_j e_bj (expr_j - neutral)  (G2)
    h_b = sum_f h_f(x; a_bf, L_bf, phi_bf, theta_bf, o_bf) + pores(x; seed_b, A_b)    (G3)

* low frequency, global (G2, first sum): ICT identity weights ``w ~ N(0, 1)`` over the 100 modes,
  drawn exactly as ``data ict`` draws them (``default_rng(seed).standard_normal((n, 100))``), so
  seed s has the same identities as ``data ict --seed s``. By default every identity and
  expression delta is low-passed to the first k = 500 eigenvectors of the neutral head
  (:func:`shape_deltas`): ICT's modes carry a little scan detail of their own, linear in w, which
  would otherwise outweigh the procedural detail in the high band ~35 times;
* expressions (G2, second sum; FaceWarehouse-like): ICT's expression blendshapes
  (:data:`EXPRESSIONS`, 39 files), a few active ``e_j`` in [0, 1] per mesh, see
  :func:`sample_factors`; ``_L``/``_R`` pairs may co-occur;
* high frequency (G3), along the vertex normals ``n(S_b)`` of the shaped mesh: the wrinkle
  families and pores of :mod:`spectralmesh.data.detail` (wavelengths 10-25 mm, depth up to
  1.5 mm, random amplitude, phase, orientation and position per mesh and family);
* an optional correlation ``rho`` between the detail amplitude and an "age" direction ``d`` of
  the identity (the paper's wrinkles-vs-volume example, Sections 1 and 7.2):

      age_b = w_b . d,   t_b = rho age_b + sqrt(1 - rho^2) eps_b,   eps_b ~ N(0, 1)     (G4)
      level_b = Phi(t_b) in (0, 1),   a_bf = depth_f level_b u_bf,   u_bf ~ U(0.7, 1)    (G5)

  ``Phi`` the standard normal CDF (a monotone map of N(0,1) onto U(0,1) that keeps every
  amplitude in [0, depth_f]); corr(age, level) = rho sqrt(3/pi) = 0.977 rho. With rho = 0 the
  detail is independent of the shape (perfect disentanglement is possible); with rho > 0
  conditioning one band on the other pays off.

Everything is deterministic: ``synthesize(factors)`` depends on the factors alone, so the
ground truth of a band swap ("A's identity and expression with B's detail") is
``synthesize(swap_detail(factors, a, b))``; the detail heights h_b do not depend on the shape
(only their direction, the normals of S, does). Units are ICT's centimetres. Measured figures
(energy above k, generation times): ``docs/data_ict_multi.md``.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from ..errors import SpectralMeshError
from ..geometry.normals import vertex_normals
from ..spectral.bands import DEFAULT_K
from .detail import FAMILIES, FAMILY_NAMES, DetailTemplate, read_landmarks
from .ict import (LICENCE_NOTICE, N_IDENTITIES, REGIONS, _model_dir, load_modes, load_template, region_range,
                  sample_weights)

FORMAT = "spectralmesh-ict-multi-dataset"
VERSION = 1
#: ICT's expression blendshapes in the data shipped beside the project (``FaceXModel/<name>.obj``)
EXPRESSIONS: tuple[str, ...] = (
    "PupilDilate_L", "PupilDilate_R", "browDown_L", "browDown_R", "browOuterUp_L", "browOuterUp_R",
    "cheekRaiser_L", "cheekRaiser_R", "cheekSquint_L", "cheekSquint_R", "eyeLookDown_L", "eyeLookDown_R",
    "eyeLookIn_L", "eyeLookIn_R", "eyeLookOut_L", "eyeLookOut_R", "eyeLookUp_L", "eyeLookUp_R",
    "eyeSquint_L", "eyeSquint_R", "eyeWide_L", "eyeWide_R", "jawForward", "mouthDimple_L", "mouthDimple_R",
    "mouthFrown_L", "mouthFrown_R", "mouthLeft", "mouthLowerDown_L", "mouthLowerDown_R", "mouthPress_L",
    "mouthPress_R", "mouthRight", "mouthRollLower", "mouthRollUpper", "mouthShrugLower", "mouthShrugUpper",
    "mouthUpperUp_L", "mouthUpperUp_R",
)
#: never drawn: they move the pupils only (<= 0.005 cm inside the head region)
EXCLUDED_EXPRESSIONS = ("PupilDilate_L", "PupilDilate_R")
#: opposite motions of one control: at most one of them is active
EXCLUSIVE_EXPRESSIONS = (("mouthLeft", "mouthRight"),)
#: P(number of active expression units = 0, 1, 2, 3): 10 % neutral faces, else 1-3 units
N_ACTIVE_PROBS = (0.1, 0.3, 0.3, 0.3)
#: an active unit's weight e ~ U(E_MIN, 1): below 0.2 an expression is barely visible
E_MIN = 0.2
#: a mirrored pair is active on the left only, the right only, or both (probabilities)
PAIR_SIDE_PROBS = (0.3, 0.3, 0.4)
#: with both sides active the second weight is clip(e + N(0, PAIR_ASYMMETRY), 0, 1)
PAIR_ASYMMETRY = 0.1
#: per-family amplitude jitter u ~ U(U_MIN, 1) in (G5)
U_MIN = 0.7
#: pore RMS amplitude (cm) ~ U(PORE_AMPLITUDE): 0.02-0.06 mm, a texture under the wrinkles (pores
#: are random fields no latent code can carry, so they are kept below the wrinkles' energy)
PORE_AMPLITUDE = (0.002, 0.006)
#: random streams: identity uses default_rng(seed) (as ``data ict``); the others
#: default_rng(SeedSequence([seed, stream])) so that switching pores or rho changes nothing else
STREAM_EXPRESSION, STREAM_DETAIL, STREAM_PORES = 1, 2, 3
#: the identity and expression deltas are low-passed to this many eigenvectors of the neutral head
#: (the paper's k = 500, Section 6): ICT's PCA modes carry a small high band of their own (0.1-0.2 %
#: of the shape energy, yet ~35x the detail's), which would otherwise mix identity into the high
#: band (see :func:`shape_deltas`)
SHAPE_K = DEFAULT_K
#: meshes synthesised per block while writing (bounds the working memory to ~200 MB for the head)
CHUNK = 64

_FAMILY_KEYS = ("amplitude", "wavelength", "phase", "orientation_deg", "offset")


# ---------------------------------------------------------------------------------- factors

@dataclass(frozen=True, eq=False)
class MultiFactors:
    """Every per-mesh factor of an ``ict-multi`` set (n meshes); arrays are float64 unless noted.

    identity (n, n_modes)         ICT identity weights w (G2)
    expression (n, E)             expression weights e in [0, 1], column j = expression_names[j]
    expression_names (E,)         ICT blendshape names
    detail_latent (n,)            t of (G4); ``detail_level = Phi(t)``
    families                      name -> {"amplitude" (n,) cm, "wavelength" (n,) cm, "phase" (n,)
                                  rad, "orientation_deg" (n,) absolute across-angle, "offset" (n, 2)
                                  cm in the family frame (t1, t2)} (D1 of :mod:`.detail`)
    pore_seed (n,) int64          seed of each mesh's pore noise (D3)
    pore_amplitude (n,)           RMS of the pore heights over the face, cm (0: no pores)
    age_direction (n_modes,)      unit vector d of (G4)
    rho                           the correlation parameter of (G4)
    seed                          the seed they were drawn with (None for mixed factor sets)
    shape_k                       the identity and expression deltas are low-passed to the first
                                  shape_k eigenvectors of the neutral head (None: ICT as shipped),
                                  see :func:`shape_deltas`
    """

    identity: np.ndarray
    expression: np.ndarray
    expression_names: tuple[str, ...]
    detail_latent: np.ndarray
    families: dict[str, dict[str, np.ndarray]]
    pore_seed: np.ndarray
    pore_amplitude: np.ndarray
    age_direction: np.ndarray
    rho: float = 0.0
    seed: int | None = None
    shape_k: int | None = SHAPE_K

    def __post_init__(self):
        n = len(self.identity)
        shapes = [self.expression.shape[0], len(self.detail_latent), len(self.pore_seed), len(self.pore_amplitude)]
        shapes += [len(v) for p in self.families.values() for v in p.values()]
        if any(s != n for s in shapes):
            raise SpectralMeshError(f"inconsistent factor arrays: expected {n} meshes in every factor")
        if self.expression.shape[1] != len(self.expression_names):
            raise SpectralMeshError("expression weights and names disagree")
        if set(self.families) != set(FAMILY_NAMES):
            raise SpectralMeshError(f"wrinkle families {sorted(self.families)} differ from {list(FAMILY_NAMES)}")

    @property
    def n(self) -> int:
        return len(self.identity)

    def __len__(self) -> int:
        return self.n

    @property
    def age(self) -> np.ndarray:
        """The "age" factor w . d (n,) of (G4), ~ N(0, 1)."""
        return self.identity @ self.age_direction

    @property
    def detail_level(self) -> np.ndarray:
        """Phi(t) (n,) in (0, 1): the factor every wrinkle amplitude is proportional to (G5)."""
        from scipy.special import ndtr

        return ndtr(self.detail_latent)

    def subset(self, idx) -> "MultiFactors":
        """The factors of meshes ``idx`` (an index array, list or slice), in that order."""
        idx = np.arange(self.n)[idx] if isinstance(idx, slice) else np.asarray(idx, dtype=np.int64)
        return MultiFactors(
            self.identity[idx], self.expression[idx], self.expression_names, self.detail_latent[idx],
            {f: {k: v[idx] for k, v in p.items()} for f, p in self.families.items()},
            self.pore_seed[idx], self.pore_amplitude[idx], self.age_direction, self.rho, self.seed, self.shape_k)

    def to_json(self) -> dict[str, Any]:
        """Plain JSON types; floats are written with repr (exact round trip, see :meth:`from_json`)."""
        return {
            "seed": self.seed,
            "rho": float(self.rho),
            "shape_k": self.shape_k,
            "age_direction": self.age_direction.tolist(),
            "identity": self.identity.tolist(),
            "age": self.age.tolist(),
            "expression": {name: self.expression[:, j].tolist() for j, name in enumerate(self.expression_names)},
            "detail_latent": self.detail_latent.tolist(),
            "detail_level": self.detail_level.tolist(),
            "families": {f: {k: p[k].tolist() for k in _FAMILY_KEYS} for f, p in self.families.items()},
            "pores": {"seed": self.pore_seed.tolist(), "amplitude": self.pore_amplitude.tolist()},
        }

    @classmethod
    def from_json(cls, d: Mapping[str, Any], where: str = "factors") -> "MultiFactors":
        try:
            names = tuple(d["expression"])
            expr = np.array([d["expression"][k] for k in names], dtype=np.float64).T
            n = len(d["identity"])
            fam = {f: {k: np.asarray(p[k], dtype=np.float64) for k in _FAMILY_KEYS}
                   for f, p in d["families"].items()}
            for p in fam.values():
                p["offset"] = p["offset"].reshape(-1, 2)
            return cls(
                identity=np.asarray(d["identity"], dtype=np.float64).reshape(n, -1),
                expression=expr.reshape(n, len(names)),
                expression_names=names,
                detail_latent=np.asarray(d["detail_latent"], dtype=np.float64),
                families=fam,
                pore_seed=np.asarray(d["pores"]["seed"], dtype=np.int64),
                pore_amplitude=np.asarray(d["pores"]["amplitude"], dtype=np.float64),
                age_direction=np.asarray(d["age_direction"], dtype=np.float64),
                rho=float(d["rho"]),
                seed=None if d.get("seed") is None else int(d["seed"]),
                shape_k=None if d["shape_k"] is None else int(d["shape_k"]),
            )
        except (KeyError, TypeError, ValueError) as e:
            raise SpectralMeshError(f"{where}: malformed ict-multi factors ({type(e).__name__}: {e})") from None


def _expression_units(names: Sequence[str]) -> list[tuple[str, tuple[str, ...]]]:
    """Sampling units: ('pair', (L, R)), ('exclusive', (a, b)) or ('single', (name,)), in name order."""
    pool = [n for n in names if n not in EXCLUDED_EXPRESSIONS]
    excl = {x for grp in EXCLUSIVE_EXPRESSIONS for x in grp}
    units: list[tuple[str, tuple[str, ...]]] = []
    seen: set[str] = set()
    for nm in pool:
        if nm in seen:
            continue
        if nm in excl:
            grp = next(g for g in EXCLUSIVE_EXPRESSIONS if nm in g)
            members = tuple(g for g in grp if g in pool)
            units.append(("exclusive", members) if len(members) > 1 else ("single", members))
            seen.update(members)
        elif nm.endswith("_L") and nm[:-2] + "_R" in pool:
            units.append(("pair", (nm, nm[:-2] + "_R")))
            seen.update(units[-1][1])
        elif nm.endswith("_R") and nm[:-2] + "_L" in pool:
            units.append(("pair", (nm[:-2] + "_L", nm)))
            seen.update(units[-1][1])
        else:
            units.append(("single", (nm,)))
            seen.add(nm)
    return units


def _sample_expressions(n: int, names: Sequence[str], rng: np.random.Generator) -> np.ndarray:
    """(n, E) weights: K ~ N_ACTIVE_PROBS units per mesh, chosen without replacement.

    A unit is a mirrored ``_L``/``_R`` pair (left, right or both with PAIR_SIDE_PROBS; both: the
    second weight is the first plus N(0, 0.1), clipped), an exclusive group (one member, equally
    likely) or a single blendshape. Active weights e ~ U(0.2, 1). All draws are fixed-shape
    arrays in a fixed order, so the result depends on (n, names, rng state) only.
    """
    units = _expression_units(names)
    U = len(units)
    col = {nm: j for j, nm in enumerate(names)}
    k_active = rng.choice(len(N_ACTIVE_PROBS), size=n, p=N_ACTIVE_PROBS)
    order = np.argsort(rng.random((n, U)), axis=1, kind="stable")
    rank = np.empty_like(order)
    np.put_along_axis(rank, order, np.arange(U)[None].repeat(n, 0), axis=1)
    active = rank < np.minimum(k_active, U)[:, None]
    e = rng.uniform(E_MIN, 1.0, size=(n, U))
    side = rng.choice(3, size=(n, U), p=PAIR_SIDE_PROBS)
    second = np.clip(e + rng.normal(0.0, PAIR_ASYMMETRY, size=(n, U)), 0.0, 1.0)
    pick = rng.integers(0, 2, size=(n, U))
    W = np.zeros((n, len(names)))
    for j, (kind, members) in enumerate(units):
        a = active[:, j]
        if kind == "single":
            W[:, col[members[0]]] = np.where(a, e[:, j], 0.0)
        elif kind == "exclusive":
            for m, nm in enumerate(members[:2]):
                W[:, col[nm]] = np.where(a & (pick[:, j] == m), e[:, j], 0.0)
        else:
            left, right = members
            W[:, col[left]] = np.where(a & (side[:, j] != 1), e[:, j], 0.0)
            W[:, col[right]] = np.where(a & (side[:, j] == 1), e[:, j],
                                        np.where(a & (side[:, j] == 2), second[:, j], 0.0))
    return W


def _age_direction(age_direction, n_modes: int) -> np.ndarray:
    if age_direction is None:
        age_direction = 0
    if isinstance(age_direction, (int, np.integer)):
        if not 0 <= int(age_direction) < n_modes:
            raise SpectralMeshError(f"age direction: identity mode {age_direction} not in 0..{n_modes - 1}")
        d = np.zeros(n_modes)
        d[int(age_direction)] = 1.0
        return d
    d = np.asarray(age_direction, dtype=np.float64).ravel()
    if d.shape != (n_modes,) or not np.isfinite(d).all() or np.linalg.norm(d) == 0:
        raise SpectralMeshError(f"age direction: need a non-zero vector of {n_modes} identity weights")
    return d / np.linalg.norm(d)


def _check_seed(seed) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise SpectralMeshError(f"--seed {seed}: must be a non-negative integer")
    return int(seed)


def _check_rho(rho) -> float:
    rho = float(rho)
    if not (math.isfinite(rho) and -1.0 <= rho <= 1.0):
        raise SpectralMeshError(f"--rho {rho}: must be in [-1, 1]")
    return rho


def sample_factors(n: int, seed: int = 0, rho: float = 0.0, pores: bool = True, n_modes: int = N_IDENTITIES,
                   age_direction: int | Sequence[float] | None = None,
                   expression_names: Sequence[str] = EXPRESSIONS, shape_k: int | None = SHAPE_K) -> MultiFactors:
    """Draw the factors of ``n`` meshes (no data read; see the module docstring, G1-G5).

    * identity: ``default_rng(seed).standard_normal((n, n_modes))`` (as ``data ict``);
    * expressions (stream 1): :func:`_sample_expressions`;
    * detail (stream 2): eps of (G4), then per family, in :data:`~.detail.FAMILIES` order, u of
      (G5), wavelength ~ U(family range), phase ~ U(0, 2 pi), across-angle = nominal + U(+-jitter),
      offset ~ U(+-position_jitter)^2 cm;
    * pores (stream 3): seed ~ U{0..2^31-2}, RMS amplitude ~ U(0.002, 0.006) cm, or 0 if not ``pores``.

    ``age_direction``: an identity mode index (default 0, ICT's largest-variance mode: the most
    visible global shape change, standing in for volume loss since ICT has no age label) or a
    vector of ``n_modes`` weights (normalised).
    """
    from scipy.special import ndtr

    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise SpectralMeshError(f"--n {n}: need at least one mesh")
    seed = _check_seed(seed)
    rho = _check_rho(rho)
    if not 0 <= n_modes <= N_IDENTITIES:
        raise SpectralMeshError(f"n_modes must be in 0..{N_IDENTITIES}, got {n_modes}")
    names = tuple(expression_names)
    d = _age_direction(age_direction, n_modes) if n_modes > 0 else np.zeros(0)
    w = sample_weights(n, n_modes, seed)

    rng_e = np.random.default_rng(np.random.SeedSequence([seed, STREAM_EXPRESSION]))
    expr = _sample_expressions(n, names, rng_e)

    rng_d = np.random.default_rng(np.random.SeedSequence([seed, STREAM_DETAIL]))
    eps = rng_d.standard_normal(n)
    age = w @ d if n_modes > 0 else np.zeros(n)
    t = rho * age + math.sqrt(max(0.0, 1.0 - rho * rho)) * eps
    level = ndtr(t)
    fams: dict[str, dict[str, np.ndarray]] = {}
    for f in FAMILIES:
        u = rng_d.uniform(U_MIN, 1.0, n)
        fams[f.name] = {
            "amplitude": f.depth * level * u,
            "wavelength": rng_d.uniform(f.wavelength[0], f.wavelength[1], n),
            "phase": rng_d.uniform(0.0, 2.0 * np.pi, n),
            "orientation_deg": f.angle + rng_d.uniform(-f.angle_jitter, f.angle_jitter, n),
            "offset": rng_d.uniform(-f.position_jitter, f.position_jitter, (n, 2)),
        }
    rng_p = np.random.default_rng(np.random.SeedSequence([seed, STREAM_PORES]))
    pore_seed = rng_p.integers(0, 2**31 - 1, n, dtype=np.int64)
    pore_amp = rng_p.uniform(PORE_AMPLITUDE[0], PORE_AMPLITUDE[1], n)
    if not pores:
        pore_amp = np.zeros(n)
    return MultiFactors(w, expr, names, t, fams, pore_seed, pore_amp, d, rho, seed, _check_shape_k(shape_k))


def mix_factors(shape_from: MultiFactors, detail_from: MultiFactors) -> MultiFactors:
    """Identity and expression of ``shape_from``, all detail factors (wrinkles, pores, t) of ``detail_from``.

    Both must hold the same number of meshes; mesh b of the result is "shape of shape_from[b]
    with the detail of detail_from[b]" (the band-swap ground truth).
    """
    if shape_from.n != detail_from.n:
        raise SpectralMeshError(f"mix_factors: {shape_from.n} shapes but {detail_from.n} detail sets")
    return MultiFactors(shape_from.identity, shape_from.expression, shape_from.expression_names,
                        detail_from.detail_latent, detail_from.families, detail_from.pore_seed,
                        detail_from.pore_amplitude, shape_from.age_direction, shape_from.rho, None,
                        shape_from.shape_k)


def swap_detail(factors: MultiFactors, a_idx, b_idx) -> MultiFactors:
    """Factors of meshes with the shape (identity + expression) of ``a_idx`` and the detail of ``b_idx``.

    ``synthesize(swap_detail(f, a, b))`` is the ground truth that a band-swap test compares a
    decoded ``[Z_low(A) | Z_high(B)]`` with. ``swap_detail(f, i, i)`` is mesh i itself.
    """
    a = np.atleast_1d(np.asarray(a_idx, dtype=np.int64))
    b = np.atleast_1d(np.asarray(b_idx, dtype=np.int64))
    return mix_factors(factors.subset(a), factors.subset(b))


#: the factor groups a band swap can be scored against (:func:`swap_group`)
FACTOR_GROUPS = ("identity", "expression", "detail")


def swap_group(factors: MultiFactors, a_idx, b_idx, group: str) -> MultiFactors:
    """Factors of meshes ``a_idx`` with one factor group taken from ``b_idx``.

    ``group``: ``identity`` (the ICT identity weights w of G2), ``expression`` (the weights e of
    G2) or ``detail`` (every wrinkle and pore factor of G3, as :func:`swap_detail`). The ground
    truth of "A with B's <group>" is ``synthesize(swap_group(f, a, b, group))``; with a == b it is
    mesh a itself.
    """
    if group not in FACTOR_GROUPS:
        raise SpectralMeshError(f"unknown factor group {group!r}; choose from {', '.join(FACTOR_GROUPS)}")
    if group == "detail":
        return swap_detail(factors, a_idx, b_idx)
    A = factors.subset(np.atleast_1d(np.asarray(a_idx, dtype=np.int64)))
    B = factors.subset(np.atleast_1d(np.asarray(b_idx, dtype=np.int64)))
    if A.n != B.n:
        raise SpectralMeshError(f"swap_group: {A.n} meshes but {B.n} donors")
    identity = B.identity if group == "identity" else A.identity
    expression = B.expression if group == "expression" else A.expression
    return MultiFactors(identity, expression, A.expression_names, A.detail_latent, A.families, A.pore_seed,
                        A.pore_amplitude, A.age_direction, A.rho, None, A.shape_k)


def shape_only(factors: MultiFactors) -> MultiFactors:
    """The same factors with every wrinkle and pore amplitude zero: ``synthesize`` gives S_b (G2)."""
    fams = {f: {**p, "amplitude": np.zeros_like(p["amplitude"])} for f, p in factors.families.items()}
    return MultiFactors(factors.identity, factors.expression, factors.expression_names, factors.detail_latent,
                        fams, factors.pore_seed, np.zeros_like(factors.pore_amplitude), factors.age_direction,
                        factors.rho, factors.seed, factors.shape_k)


# ------------------------------------------------------------------------------- synthesis

@functools.lru_cache(maxsize=4)
def _load_expressions_cached(model_dir: str, region: str, names: tuple[str, ...]):
    from ..io.obj import read_obj_vertices

    d = Path(model_dir)
    neutral = read_obj_vertices(d / "generic_neutral_mesh.obj")
    ids = region_range(region, len(neutral))
    deltas = np.empty((len(names), len(ids), 3))
    for j, nm in enumerate(names):
        p = d / f"{nm}.obj"
        if not p.is_file():
            raise SpectralMeshError(f"{p}: expression blendshape missing")
        v = read_obj_vertices(p)
        if v.shape != neutral.shape:
            raise SpectralMeshError(f"{p}: {len(v)} vertices, neutral has {len(neutral)}")
        deltas[j] = v[ids] - neutral[ids]
    deltas.flags.writeable = False
    return deltas


def load_expressions(src: str | Path | None = None, region: str = "head",
                     names: Sequence[str] = EXPRESSIONS) -> np.ndarray:
    """Expression deltas ``expr_j - neutral`` (E, N, 3) of a region, cached in-process."""
    return _load_expressions_cached(str(_model_dir(src)), region, tuple(names))


@functools.lru_cache(maxsize=2)
def _detail_template_cached(model_dir: str) -> DetailTemplate:
    V, F = load_template(model_dir, "head")
    return DetailTemplate(V, F, read_landmarks(model_dir))


def detail_template(src: str | Path | None = None) -> DetailTemplate:
    """The :class:`~.detail.DetailTemplate` of the neutral ICT head (cached in-process)."""
    return _detail_template_cached(str(_model_dir(src)))


def detail_heights(factors: MultiFactors, src: str | Path | None = None, region: str = "head") -> np.ndarray:
    """h_b of (G3) on the region's vertices (n, N): wrinkles + pores, zero off the head skin.

    The detail lives on the head region (vertices 0..11247); all ICT regions start at vertex 0,
    so a smaller region takes its first N values and ``full`` pads with zeros (eyes, teeth, ...).
    """
    tmpl = detail_template(src)
    h = tmpl.wrinkle_heights(factors.families, factors.n)
    if np.any(factors.pore_amplitude != 0):
        h += tmpl.pore_heights(factors.pore_seed, factors.pore_amplitude)
    n_region = len(region_range(region, _n_total(src)))
    if n_region <= h.shape[1]:
        return h[:, :n_region]
    return np.concatenate([h, np.zeros((factors.n, n_region - h.shape[1]))], axis=1)


@functools.lru_cache(maxsize=4)
def _n_total_cached(model_dir: str) -> int:
    from ..io.obj import read_obj_vertices

    return len(read_obj_vertices(Path(model_dir) / "generic_neutral_mesh.obj"))


def _n_total(src) -> int:
    return _n_total_cached(str(_model_dir(src)))


def synthesize_parts(factors: MultiFactors, src: str | Path | None = None, region: str = "head",
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(shapes S (n,N,3) of (G2), detail displacements h n(S) (n,N,3), faces): P = S + detail."""
    shapes, faces = _shapes(factors, src, region)
    h = detail_heights(factors, src, region)
    if not np.any(h):
        return shapes, np.zeros_like(shapes), faces
    normals = vertex_normals(shapes, faces)
    return shapes, h[..., None] * normals, faces


def _check_shape_k(k) -> int | None:
    if k is None or k == 0:
        return None
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
        raise SpectralMeshError(f"--shape-k {k}: must be a positive number of eigenvectors (0: no low-pass)")
    return int(k)


@functools.lru_cache(maxsize=2)
def _head_lowpass(model_dir: str, k: int):
    """(U (N_head, k), mass) of the neutral head's basis (eq. 1), from the project's basis cache."""
    from ..spectral import load_or_compute_basis

    V, F = load_template(model_dir, "head")
    b = load_or_compute_basis(V, F, k)
    return b.U, b.mass


def _lowpass(deltas: np.ndarray, model_dir: str, k: int, region: str) -> np.ndarray:
    """X d for each delta d (m, N_region, 3) on the head vertices (eq. 5's X = U U^T M).

    The head is the domain of the filter whatever the region: every region starts at vertex 0,
    so its head part is filtered and the rest (``full``: eyes, teeth, ...) is kept as shipped.
    """
    U, mass = _head_lowpass(model_dir, k)
    Nh = len(mass)
    m = len(deltas)
    out = np.array(deltas, dtype=np.float64, copy=True)
    n_head = min(Nh, out.shape[1])
    Dh = np.zeros((Nh, m * 3))
    Dh[:n_head] = out[:, :n_head].transpose(1, 0, 2).reshape(n_head, m * 3)
    low = U @ (U.T @ (mass[:, None] * Dh))
    out[:, :n_head] = low[:n_head].reshape(n_head, m, 3).transpose(1, 0, 2)
    return out


@functools.lru_cache(maxsize=4)
def _identity_deltas(model_dir: str, region: str, n_modes: int, k: int | None):
    neutral, deltas, faces = load_modes(model_dir, region, n_modes)
    if k is not None and n_modes:
        deltas = _lowpass(deltas, model_dir, k, region)
        deltas.flags.writeable = False
    return neutral, deltas, faces


@functools.lru_cache(maxsize=4)
def _expression_deltas(model_dir: str, region: str, k: int | None) -> np.ndarray:
    ex = load_expressions(model_dir, region, EXPRESSIONS)
    if k is not None:
        ex = _lowpass(ex, model_dir, k, region)
        ex.flags.writeable = False
    return ex


def shape_deltas(src: str | Path | None = None, region: str = "head", n_modes: int = N_IDENTITIES,
                 shape_k: int | None = SHAPE_K, expression_names: Sequence[str] = EXPRESSIONS):
    """(neutral (N,3), identity deltas (n_modes,N,3), expression deltas (E,N,3), faces) used by (G2).

    With ``shape_k`` every delta d is replaced by its low band X d (eq. 5, X = U U^T M) on the
    neutral head's first ``shape_k`` eigenvectors (the project's cached basis: a few seconds,
    once). ICT's identity modes carry a high band of their own: scan-level skin detail (at large
    |w| a nasolabial fold or forehead texture is visible) that is *linear* in w. It is 0.1-0.2 %
    of the shape energy but ~35 times the energy of the procedural detail above k = 500, so
    without the filter the high band of a mesh would mostly be its identity, and a band swap
    ("A's identity with B's detail") would have no ground truth. Measured on 100 meshes
    (seed 0), the filter moves a vertex by 0.52 mm on average (99th percentile 2.1 mm, largest
    6.7 mm inside the ear's concha); the neutral itself is kept as shipped. ``shape_k=None``
    (CLI ``--shape-k 0``) keeps ICT as shipped.
    """
    model = str(_model_dir(src))
    k = _check_shape_k(shape_k)
    if region not in REGIONS:
        raise SpectralMeshError(f"unknown ICT region '{region}' (choose from {', '.join(REGIONS)})")
    neutral, id_d, faces = _identity_deltas(model, region, n_modes, k)
    col = {nm: j for j, nm in enumerate(EXPRESSIONS)}
    unknown = [nm for nm in expression_names if nm not in col]
    if unknown:
        raise SpectralMeshError(f"unknown ICT expression '{unknown[0]}' (this data holds {len(EXPRESSIONS)})")
    ex = _expression_deltas(model, region, k)[[col[nm] for nm in expression_names]]
    return neutral, id_d, ex, faces


def _shapes(factors: MultiFactors, src, region: str) -> tuple[np.ndarray, np.ndarray]:
    n_modes = factors.identity.shape[1]
    neutral, id_deltas, ex, faces = shape_deltas(src, region, n_modes, factors.shape_k, factors.expression_names)
    N = len(neutral)
    S = np.broadcast_to(neutral.reshape(1, -1), (factors.n, 3 * N)).copy()
    if n_modes:
        S += factors.identity @ id_deltas.reshape(n_modes, -1)
    if len(factors.expression_names):
        S += factors.expression @ ex.reshape(len(factors.expression_names), -1)
    return S.reshape(factors.n, N, 3), faces


def synthesize(factors: MultiFactors, src: str | Path | None = None, region: str = "head",
               detail: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """The meshes (n, N, 3) and triangles of ``factors`` (G1); ``detail=False`` gives the shapes S (G2).

    Deterministic: the same factors give the same floats (same machine and BLAS). A mesh
    synthesised in another batch (``factors.subset``) agrees to rounding (~1e-15 relative: the
    matrix products of (G2) may sum in another order for another batch size).
    """
    if not detail:
        return _shapes(factors, src, region)
    S, D, faces = synthesize_parts(factors, src, region)
    return S + D, faces


# ---------------------------------------------------------------------------------- energy

def energy_above_k(D: np.ndarray, basis) -> tuple[float, float]:
    """(energy above the basis' k, total energy) of displacements D (n, N, 3) or (N, 3), M-norm.

    ||D||_M^2 = sum_b sum_v m_v |D_bv|^2 and, by Parseval over the M-orthonormal eigenvectors,
    the part above k is ||D||_M^2 - sum_b ||U^T M D_b||^2 (eq. 5: the energy of (I - X) D), so
    the N x N projection X is never formed.
    """
    D = np.asarray(D, dtype=np.float64)
    if D.ndim == 2:
        D = D[None]
    m = np.asarray(basis.mass, dtype=np.float64)
    total = float(np.einsum("bnc,n,bnc->", D, m, D))
    MD = (m[None, :, None] * D).transpose(1, 0, 2).reshape(len(m), -1)
    coef = basis.U.T @ MD
    low = float(np.einsum("ij,ij->", coef, coef))
    return total - low, total


# ---------------------------------------------------------------------------------- writer

def _region_name(region: str) -> str:
    if region not in REGIONS:
        raise SpectralMeshError(f"unknown ICT region '{region}' (choose from {', '.join(REGIONS)})")
    return region


def build_ict_multi_dataset(out: str | Path, n: int = 300, seed: int = 0, region: str = "head",
                            rho: float = 0.0, pores: bool = True, overwrite: bool = False,
                            progress: bool = True, src: str | Path | None = None,
                            shape_k: int | None = SHAPE_K) -> Path:
    """Sample ``n`` multi-frequency faces (G1-G5) and write them with a manifest of every factor.

    ``shape_k``: low-pass of the identity and expression deltas (:func:`shape_deltas`; 0 or
    None: ICT as shipped).

    Output: ``ictmulti_<region>_<i>.ply`` (binary PLY, float64, the licence in a comment),
    ``split.json`` (85:5:10, seeded) and ``manifest.json`` (format, source, licence, every
    factor by name, the family geometry). Byte-identical for the same arguments on one machine.
    The folder rules are those of :mod:`spectralmesh.data.dataset_writer` (empty, or
    ``overwrite`` replacing a previous generated set; no stale meshes survive).
    """
    from tqdm.auto import tqdm

    from ..io import write_mesh
    from .dataset_writer import begin_dataset, finish_dataset
    from .splits import make_split

    region = _region_name(region)
    factors = sample_factors(n, seed=seed, rho=rho, pores=pores, shape_k=shape_k)
    names = [f"ictmulti_{region}_{i:04d}" for i in range(factors.n)]
    split = make_split(names, seed=factors.seed, where=f"--n {factors.n}")  # refuses a small n before any write
    model = _model_dir(src)
    tmpl = detail_template(model)
    od = begin_dataset(out, overwrite=overwrite)
    path = od.path
    faces = None
    N = 0
    with tqdm(total=factors.n, desc="writing meshes", unit="mesh", disable=not progress) as bar:
        for start in range(0, factors.n, CHUNK):
            idx = np.arange(start, min(start + CHUNK, factors.n))
            verts, faces = synthesize(factors.subset(idx), model, region)
            N = verts.shape[1]
            for i, v in zip(idx, verts):
                write_mesh(path / f"{names[i]}.ply", v, faces, comments=[LICENCE_NOTICE])
            bar.update(len(idx))
    manifest = {
        "format": FORMAT,
        "version": VERSION,
        "source": "ICT-FaceKit FaceXModel (generic_neutral_mesh, identity000..099, expression blendshapes, "
                  "vertex_indices.json landmarks)",
        "source_path": str(model.parent if model.name == "FaceXModel" else model),
        "licence": LICENCE_NOTICE,
        "region": region,
        "n": factors.n,
        "seed": factors.seed,
        "rho": factors.rho,
        "pores": bool(pores),
        "shape_k": factors.shape_k,
        "vertices": int(N),
        "triangles": int(len(faces)),
        "units": "cm (as ICT ships them); X to the subject's left, Y up, Z forward",
        "rule": {
            "mesh": "P = S + h n(S), n(S) the area-weighted vertex normals of S",
            "shape": "S = neutral + sum_i w_i (identity_i - neutral) + sum_j e_j (expr_j - neutral), every delta "
                     "low-passed to the first shape_k eigenvectors of the neutral head (X of eq. 5) unless shape_k is null",
            "identity": "w = numpy default_rng(seed).standard_normal((n, 100)) (as data ict)",
            "age": "age = w . age_direction; t = rho age + sqrt(1 - rho^2) eps; detail_level = Phi(t)",
            "wrinkle": "h_f = -a W(s', l) cos(2 pi s'/L + phase) mask; W = max(0, 1 - r^2/8)^4, "
                       "r^2 = (s'/sigma_s)^2 + (l/sigma_l)^2, s' = s - curvature l^2 "
                       "(spectralmesh.data.detail)",
            "amplitude": "a_f = depth_f detail_level u_f, u_f ~ U(0.7, 1)",
            "pores": "difference of two implicit diffusions of white noise (seed), scaled to RMS amplitude "
                     "over the face mask",
            "code": f"spectralmesh.data.ict_multi (format {FORMAT} version {VERSION})",
        },
        "meshes": [f"{nm}.ply" for nm in names],
        "factors": factors.to_json(),
        "family_geometry": tmpl.geometry_json(),
    }
    return finish_dataset(od, manifest, split, factors.seed)


def read_manifest(folder: str | Path) -> dict[str, Any]:
    """The ``manifest.json`` of an ``ict-multi`` folder, checked for its format."""
    from .dataset_writer import read_generated_manifest

    return read_generated_manifest(folder, FORMAT, VERSION, "ict-multi")


def load_factors(folder: str | Path) -> MultiFactors:
    """The exact factors a folder was written with (``synthesize`` of them gives its meshes)."""
    doc = read_manifest(folder)
    f = MultiFactors.from_json(doc.get("factors", {}), where=str(Path(folder) / "manifest.json"))
    if f.n != doc.get("n"):
        raise SpectralMeshError(f"{folder}/manifest.json: {f.n} factor rows but n = {doc.get('n')}")
    return f


# ------------------------------------------------------------------------------ factor set

def _register() -> None:
    from .factor_sets import FACTOR_SETS, FactorSet

    @FACTOR_SETS.register(FORMAT)
    class IctMultiFactorSet(FactorSet):
        """An ``ict-multi`` folder: groups identity, expression and detail (wrinkles and pores)."""

        groups = FACTOR_GROUPS
        swap_words = "A's identity and expression with B's wrinkles and pores"

        def __init__(self, folder):
            super().__init__(folder)
            self.manifest = read_manifest(folder)
            self.factors = load_factors(folder)
            self.region = self.manifest.get("region", "head")

        def truth(self, a, b=None, group=None):
            f = self.factors.subset(a) if b is None else swap_group(self.factors, a, b, group)
            return synthesize(f, region=self.region)[0]


_register()
