"""A model as a blend-shape rig: a base mesh and one shape per principal direction of each band's
code (issue 30).

The decoder of every band is, in its closed-form part, affine in the band's own code: the linear
path ``F_b(z) = W_d z_b + bias`` (``spectralmesh.nn.linear_path``), then the band's
representation (affine for the Euclidean ones), the band assembly of eq. 9 (linear) and the map to
the training data's units (a shift and a scale). So with ``g(z)`` that whole chain,

    g(mu + sum_j w_j sigma_j a_j) = g(mu) + sum_j w_j (g(mu + sigma_j a_j) - g(mu - sigma_j a_j)) / 2

exactly for any weights ``w``: ``g(mu)`` is the base mesh and each difference one blend shape.
``mu`` is the mean of the training meshes' codes of the band, ``a_j`` the principal directions
of their covariance (``MeshModel.code_distribution``; :func:`spectralmesh.linalg.covariance_axes`)
and ``sigma_j`` the standard deviation along ``a_j``: weight 1 on shape j is +1 sigma along
direction j, **the unit of the studio's sliders**, which move along the same directions
(``spectralmesh.studio.directions``): a rig weight w on shape j gives exactly the studio's mesh
with slider j at w (the others at 0, the code's mean). Principal directions rather than the code
elements: the shapes' weights of the training codes are then uncorrelated (a key moves along one
mode of the training set, not along a code element the others are correlated with), they are
ordered by how much of the training set they hold, and the directions that hold none (the code's
null space: sigma 0) are the last shapes, which no weight moves. Where the covariance is
diagonal, as that of the closed-form model's whitened codes (the identity on the elements it
uses), the directions are the code elements themselves.

Where ``g`` is not affine the same differences are its **linearisation at the mean** (central
differences over +-1 sigma), and the rig is only an approximation:

* a band whose representation is not affine in its features (the normalised DR of the paper,
  ``dr_norm``: rotations and the Poisson solve of section 3.3);
* ``source="decoder"``: the whole decoder of a graph network (a model without a linear path, or
  by request), whose residual is not linear in the code.

:func:`build_rig` measures which case each band is in: it evaluates the rig against ``g`` at
random weights (:data:`PROBES` draws from N(0, 1) per band) and records the largest deviation; a
band is ``exact`` when that is at float32 rounding (:data:`EXACT_TOLERANCE` of the mesh's size).
How far the rig is from the *model* (the graph residual it leaves out) is measured on the
training and test meshes by :func:`spectralmesh.workflows.export.measure_rig`.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ...errors import SpectralMeshError

#: random weight vectors per band at which the rig is compared with the function it linearises
PROBES = 3
#: a band is exact when the rig deviates from g by at most this share of the base mesh's bounding-box
#: diagonal at the probes (float32 features: ~1e-7 relative; measured ~1e-7 on the pca models)
EXACT_TOLERANCE = 1e-5
SOURCES = ("auto", "linear-path", "decoder")


@dataclass
class Rig:
    """Base mesh and blend shapes, in the training data's units and the model's orientation.

    ``deltas[t]`` is target ``names[t]``'s offset at weight 1; ``band_of[t]`` its band and
    ``index_of[t]`` its principal direction (or ``"codes"`` for a shape of given codes,
    ``index_of[t]`` then the code's row). The rig at weights ``w`` (T,) is ``base + w @ deltas``
    (:meth:`evaluate`); for band shapes ``w_j = (z - mean) . axes_j / sigma_j`` (:meth:`weights_of`).
    ``mean``/``axes``/``sigma`` hold every band of the model (a band without shapes stays at its
    mean): ``axes[b]`` (d, d) orthonormal rows, the principal directions of the band's training
    codes, ``sigma[b]`` (d,) the standard deviation along each."""

    base: np.ndarray  # (N, 3)
    faces: np.ndarray  # (F, 3)
    names: list[str]
    deltas: np.ndarray  # (T, N, 3)
    band_of: list[str]
    index_of: list[int]
    mean: dict[str, np.ndarray]  # per band (d,)
    axes: dict[str, np.ndarray]  # per band (d, d): row j = principal direction j
    sigma: dict[str, np.ndarray]  # per band (d,): the standard deviation along direction j
    info: dict = field(default_factory=dict)

    @property
    def n_targets(self) -> int:
        return len(self.names)

    def evaluate(self, weights: np.ndarray) -> np.ndarray:
        """The rig's mesh(es) at weights (T,) or (B, T): (N, 3) or (B, N, 3)."""
        w = np.asarray(weights, dtype=np.float64)
        if w.shape[-1] != self.n_targets:
            raise SpectralMeshError(f"rig has {self.n_targets} targets, got {w.shape[-1]} weights")
        return self.base + np.tensordot(w, self.deltas, axes=(-1, 0))

    def weights_of(self, codes: dict[str, np.ndarray]) -> np.ndarray:
        """Weights (B, T) of the band shapes that give ``codes`` ({band: (B, d)}): the coordinates
        along the principal directions in sigma units; directions with sigma 0 (that the training
        codes do not use) and the shapes of given codes get 0."""
        B = len(next(iter(codes.values())))
        W = np.zeros((B, self.n_targets))
        for t, (b, j) in enumerate(zip(self.band_of, self.index_of)):
            if b in self.sigma and self.sigma[b][j] > 0:
                W[:, t] = (np.asarray(codes[b], np.float64) - self.mean[b]) @ self.axes[b][j] / self.sigma[b][j]
        return W

    def codes_of(self, weights: np.ndarray) -> dict[str, np.ndarray]:
        """Codes ({band: (B, d)}) the band weights (B, T) stand for: ``mean + sum_j w_j sigma_j axes_j``."""
        w = np.atleast_2d(np.asarray(weights, dtype=np.float64))
        out = {b: np.repeat(m[None], len(w), 0) for b, m in self.mean.items()}
        for t, (b, j) in enumerate(zip(self.band_of, self.index_of)):
            if b in out:
                out[b] += (self.sigma[b][j] * w[:, t])[:, None] * self.axes[b][j]
        return out


def code_stats(model) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray], dict[str, np.ndarray], str]:
    """Per band the mean of the training meshes' codes, the principal directions of their
    covariance (d, d) and the standard deviation along each (d,)
    (:func:`spectralmesh.linalg.covariance_axes`, the studio's slider directions), and where they
    come from (a model without stored statistics: 0, the code axes and 1, the prior's)."""
    from ...linalg import covariance_axes

    mean, axes, sigma, src = {}, {}, {}, "the training codes"
    for b in model.bands:
        st = model.code_distribution(b)
        if st is None:
            d = model.code_size(b)
            mean[b], axes[b], sigma[b] = np.zeros(d), np.eye(d), np.ones(d)
            src = "the prior N(0, I) (the model stores no code statistics)"
        else:
            mean[b] = np.asarray(st[0], np.float64)
            axes[b], sigma[b] = covariance_axes(st[1])
    return mean, axes, sigma, src


def check_bands(model, bands) -> list[str]:
    """The bands to give shapes (default all), in the model's order; an unknown or repeated name is
    one line."""
    if bands is None:
        return list(model.bands)
    bands = list(bands)
    for b in bands:
        if b not in model.bands:
            raise SpectralMeshError(f"--bands: no band {b!r}; the model's bands are {model.bands}")
    if len(set(bands)) != len(bands):
        raise SpectralMeshError(f"--bands: a band is named twice in {bands}")
    return [b for b in model.bands if b in bands]


def rig_function(model, source: str = "auto"):
    """(g, words): ``g(codes) -> meshes (B, N, 3)`` in the training data's units, what the rig
    linearises; ``auto`` is the linear path where the model has one, else the whole decoder."""
    if source not in SOURCES:
        raise SpectralMeshError(f"rig source {source!r}: choose from {', '.join(SOURCES)}")
    has_path = model.net.module.linear is not None
    if source == "linear-path" and not has_path:
        raise SpectralMeshError(f"{model.path}: the model has no linear path (trained with --no-linear-path or "
                                "an older preset); use the whole decoder's linearisation (source 'decoder')")
    if source == "decoder" or (source == "auto" and not has_path):
        return (lambda codes: model.to_data_units(model.decode(codes))), "decoder"
    return (lambda codes: model.to_data_units(model.pipeline.decode(model.linear_features(codes)))), "linear-path"


def closed_form(model) -> bool:
    """Whether the model is its linear path alone (architecture ``linear``: ``train --preset pca``)."""
    return model.net.model_config.architecture == "linear" and model.net.module.linear is not None


def _mean_codes(mean: dict[str, np.ndarray], n: int) -> dict[str, np.ndarray]:
    return {b: np.repeat(m[None], n, 0) for b, m in mean.items()}


def build_rig(model, bands=None, source: str = "auto", codes: dict[str, np.ndarray] | None = None,
              code_names: list[str] | None = None, seed: int = 0) -> Rig:
    """The rig of ``model`` (module docstring): base ``g(mean)``, per principal direction j of every
    band in ``bands`` (default all) the shape ``(g(mean + sigma_j a_j) - g(mean - sigma_j a_j)) / 2``
    named ``BAND_NN`` (NN = j, by decreasing sigma); with ``codes`` ({band: (B, d)}, every band of the model) one more shape per code,
    the model's own ``decode`` of it minus the base (named by ``code_names``, default ``code_NNN``),
    so weight 1 on it alone is exactly what ``spectralmesh decode`` writes for it (no pose)."""
    from ...io.files import safe_name, unique_names

    bands = check_bands(model, bands)
    g, src = rig_function(model, source)
    mean, axes, sigma, stats_src = code_stats(model)
    base = g(_mean_codes(mean, 1))[0]
    names, band_of, index_of, deltas = [], [], [], []
    report = {}
    extent = float(np.linalg.norm(np.ptp(base, axis=0))) or 1.0
    rng = np.random.default_rng(seed)
    for b in bands:
        d = model.code_size(b)
        width = len(str(d - 1)) if d > 100 else 2
        Z = _mean_codes(mean, 2 * d)
        step = sigma[b][:, None] * axes[b]  # (d, d): row j = sigma_j a_j
        Z[b][0::2] += step
        Z[b][1::2] -= step
        M = g(Z)
        D = 0.5 * (M[0::2] - M[1::2])  # (d, N, 3)
        W = rng.standard_normal((PROBES, d))
        P = _mean_codes(mean, PROBES)
        P[b] = P[b] + (W * sigma[b]) @ axes[b]
        dev = float(np.abs(g(P) - (base + np.tensordot(W, D, axes=(1, 0)))).max())
        rep = model.pipeline.reps[b].name
        report[b] = {"shapes": d, "zero_shapes": int((sigma[b] <= 0).sum()), "representation": rep,
                     "probe_max_deviation": dev, "probe_relative": dev / extent,
                     "exact": bool(dev <= EXACT_TOLERANCE * extent)}
        names += [f"{b}_{j:0{width}d}" for j in range(d)]
        band_of += [b] * d
        index_of += list(range(d))
        deltas.append(D)
    if codes is not None:
        n = len(next(iter(codes.values())))
        given = [safe_name(x, "codes name") for x in code_names] if code_names else [f"code_{i:03d}" for i in range(n)]
        full = model.to_data_units(model.decode(codes))
        deltas.append(full - base)
        uniq = unique_names(names + given)
        names = uniq
        band_of += ["codes"] * n
        index_of += list(range(n))
    info = {"source": src, "frame": "the training data's units and the model's orientation (written as Y up)",
            "weight_unit": f"weight 1 = +1 standard deviation along each principal direction of {stats_src} "
                           "(the studio's slider unit)",
            "bands": report, "closed_form": closed_form(model),
            "exact": bool((src == "decoder" or closed_form(model)) and all(r["exact"] for r in report.values())),
            "linearisation": "central differences over +-1 sigma along each principal direction at the training "
                             "codes' mean",
            "probes_per_band": PROBES, "exact_tolerance": EXACT_TOLERANCE}
    T = np.concatenate(deltas) if deltas else np.zeros((0, *base.shape))
    return Rig(base=base, faces=np.asarray(model.faces, np.int64), names=names, deltas=T, band_of=band_of,
               index_of=index_of, mean=mean, axes=axes, sigma=sigma, info=info)
