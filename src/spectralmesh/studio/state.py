"""The studio's state and actions, without any GUI (``spectralmesh studio``, project issue 13).

A :class:`StudioState` holds a trained :class:`~spectralmesh.apps.model.MeshModel`, a library
of meshes (the files given on the command line, the model's training and test meshes, samples
drawn from the model) and the *current* per-band latent codes. Every user action is a method:

* :meth:`~StudioState.pick` a mesh: its codes become the current codes and its decoded
  reconstruction the *start* mesh that the heat map and "reset band" refer to;
* :meth:`~StudioState.set_slider`: move one band's code along one of its main directions
  (principal directions of the band's training codes, in standard deviations) -- the
  multi-frequency editing of paper 7.3 (Figure 10): the low band changes the overall shape,
  the high band the fine detail;
* :meth:`~StudioState.resample_band` / :meth:`~StudioState.reset_band`;
* :meth:`~StudioState.set_blend`: eq. 10 (paper 7.2, Figure 9),
  Z_{alpha,beta} = [(1 - beta) Z_A,low + beta Z_B,low | (1 - alpha) Z_A,high + alpha Z_B,high],
  and :meth:`~StudioState.vertex_lerp`, the plain vertex interpolation of eq. 11,
  P_delta = P_A + delta (P_B - P_A), for comparison;
* :meth:`~StudioState.transfer`: A's low band with B's high band (eq. 10 at alpha = 1, beta = 0);
* :meth:`~StudioState.export_mesh` (OBJ/PLY in the input's units and pose) and
  :meth:`~StudioState.export_codes` (JSON in the format ``spectralmesh decode`` reads);
* with a pose map (:class:`~spectralmesh.apps.pose.PoseMap`, ``studio --pose-map``, the paper's
  section 8): :meth:`~StudioState.set_pose` (one joint angle, degrees),
  :meth:`~StudioState.set_phenotype` and :meth:`~StudioState.reset_pose` set the current codes
  of every band to the pose map's prediction z = f(x(pose, phenotype)) (P1) and make that
  synthesis (library mesh ``pose``) the start mesh; the heat map then compares with the
  synthesised rest pose of the same phenotype (:meth:`~StudioState.heat_reference`), so a bent
  finger shows the finger and its creases moving.

How far one band's edit stays in its band depends on the Conditioning Factor gamma (paper
section 5): each decoder sees the other bands' codes scaled by gamma at inference, so at
gamma = 0 a low-band move leaves the high decoder's output exactly unchanged (and vice versa);
at gamma = 1 it changes the other band's features too, towards plausible faces.

Every value that comes from the page goes through :mod:`.checks`: numbers must be real (not
bool), finite and in range, names known, strings short; anything else is ignored with one
logged line (logger ``spectralmesh.studio``), and the action returns False. Nothing raised by
bad input reaches the server. The sliders' directions are :mod:`.directions`, the picker's
meshes :mod:`.library`, the pose panel :mod:`.pose`.

:meth:`~StudioState.render` decodes the current codes: network decode
(:meth:`MeshModel.decode_features`), each band's inverse representation g_i^-1 (for the high
band the DR inverse, section 4.5) and the eq. 9 assembly P' = (I - X) P'_high + X P'_low
(the single-mesh path of :class:`~spectralmesh.spectral.bands.BandSplitter`, in float32 for
the page). A band whose network features did not change since the last decode (its decoder's
input did not change: gamma = 0, or an edit of another band's code) reuses its inverse.
:attr:`StudioState.current`, the float64 assembly of the same band meshes, equals
:meth:`MeshModel.decode` of the codes exactly, so an exported mesh is what
``spectralmesh decode`` makes of the exported codes.
"""
from __future__ import annotations

import functools
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..errors import SpectralMeshError
from .checks import check_choice, check_int, check_number, check_text, log, reject
from .directions import MAX_PCA, N_DIRECTIONS, SLIDER_RANGE, band_directions, stored_distribution
from .library import MAX_LISTED, MeshEntry, add_entry, prepared_meshes
from .pose import HEAT_AGAINST, POSE_ID, PosePanel

MESH_FORMATS = ("ply", "obj")


@dataclass
class Decoded:
    """One decode (model frame) and where its time went (ms).

    ``vertices``: the eq. 9 assembly for the page, float32 (the single-mesh float32 path of
    :class:`~spectralmesh.spectral.bands.BandSplitter`, ~1e-7 relative from the float64 one);
    ``parts``: the per-band meshes P'_i (float64) it was assembled from, for the exact float64
    assembly that :attr:`StudioState.current` (exports, measurements) uses.
    """

    vertices: np.ndarray
    serial: int
    timings: dict[str, float]
    reused: list[str] = field(default_factory=list)  # bands whose inverse was reused
    parts: dict[str, np.ndarray] = field(default_factory=dict)



def _band_action(fn):
    """A state method whose first argument is a band name from the page: under the lock the name is
    checked (an unknown one is logged and ignored: False), then ``fn(self, band, ...)`` runs; the
    result is True unless ``fn`` returns False (a bad further argument)."""

    @functools.wraps(fn)
    def action(self, band: Any, *args: Any) -> bool:
        with self.lock:
            b = check_choice(band, self.bands, "band")
            if b is None:
                return False
            return fn(self, b, *args) is not False

    return action


class StudioState:
    """Model, mesh library and current codes; every action validates its inputs.

    ``inputs``: (name, vertices in the file's units and pose) of the meshes given on the
    command line; ``codes_inputs``: (name, {band: (d,)}) from codes files. ``prepared``: the
    prepared directory for the training/test meshes ("auto": the one recorded in the model;
    None: none). ``out``: export folder; ``overwrite``: reuse an export name instead of adding
    ``_2``, ``_3``, ... ``pose_map``: a :class:`~spectralmesh.apps.pose.PoseMap` into this model
    (its bands and code sizes checked): adds the pose panel (:class:`PosePanel`, :attr:`pose`) and
    its synthesis as the library mesh ``pose``, the studio's first mesh (the rest pose).
    """

    def __init__(self, model, inputs: Sequence[tuple[str, np.ndarray]] = (),
                 codes_inputs: Sequence[tuple[str, dict[str, np.ndarray]]] = (),
                 prepared: str | Path | None = "auto", out: str | Path = "studio_exports",
                 overwrite: bool = False, seed: int = 0, n_directions: int = N_DIRECTIONS,
                 max_listed: int = MAX_LISTED, pose_map=None):
        from ..features import cuts_of

        self.model = model
        self.lock = threading.RLock()
        self.bands = list(model.bands)
        _, freq = cuts_of(model.pipeline.bands)  # ascending frequency
        self._freq = list(freq)
        self.low_band = freq[0]
        self.high_band = freq[-1]
        self.can_transfer = len(self.bands) >= 2
        self.gamma = model.gamma
        self.out = Path(out)
        self.overwrite = bool(overwrite)
        self.scale = float(model.pipeline.scale)  # cube units per data unit (section 4.1)
        self.seed = int(seed)
        self._n_samples = 0
        self._n_resamples = 0
        self._serial = 0
        self._band_cache: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self.notes: list[str] = []
        self.library: dict[str, MeshEntry] = {}
        self.exports: list[Path] = []
        self.n_decodes = 0
        self.last: Decoded | None = None
        self.decoded_codes: dict[str, np.ndarray] = {}
        self._exact: np.ndarray | None = None

        for i, (name, P) in enumerate(inputs):
            A, pose = model.align(np.asarray(P, dtype=np.float64)[None])
            self._add(MeshEntry(f"input:{i}", f"file {name}", "input", geometry=A[0], pose=pose))
        for i, (name, c) in enumerate(codes_inputs):
            self._add(MeshEntry(f"codes:{i}", f"codes {name}", "codes",
                                codes={b: np.asarray(c[b], np.float64).reshape(-1) for b in self.bands}))
        train_codes = self._load_prepared(prepared, max_listed)
        self.directions = band_directions(model, train_codes, n_directions)
        if inputs:
            self._encode_entries([e for e in self.library.values() if e.kind == "input"])
        if not self.library:
            self.new_sample(pick=False)
        # blend defaults: A = the first mesh, B = the next one (or A)
        ids = list(self.library)
        self.blend_a, self.blend_b = ids[0], ids[1] if len(ids) > 1 else ids[0]
        self.alpha, self.beta = 0.0, 0.0
        #: weight of B's code for each band between the lowest and the top one (three or more bands)
        self.mid_weights = {b: 0.0 for b in self._freq[1:-1]}
        self.base_id = ids[0]
        self.codes: dict[str, np.ndarray] = {}
        self.pose: PosePanel | None = None
        if pose_map is not None:
            self.pose = PosePanel(pose_map, model)
            self._add(MeshEntry(POSE_ID, "pose synthesis", "pose", codes=self.pose.codes()))
            self.blend_a, self.blend_b = POSE_ID, ids[0]
            ids = [POSE_ID]
        self._select(ids[0])

    # ------------------------------------------------------------------ setup
    def _add(self, entry: MeshEntry) -> None:
        add_entry(self.library, entry)

    def _load_prepared(self, prepared, max_listed: int) -> np.ndarray | None:
        """Add the training/test meshes; return the training codes encoded for the directions."""
        from ..prepared import prepared_dir_of

        prep = prepared_dir_of(self.model) if prepared == "auto" else (Path(prepared) if prepared else None)
        if prep is None:
            self.notes.append("no prepared directory recorded: the picker offers the given meshes and samples")
            return None
        splits = prepared_meshes(prep, self.model.n_vertices, self.notes)
        if splits is None:
            self.notes.append(f"prepared directory {prep} not readable: the picker offers the given meshes "
                              "and samples")
            log.info("studio: %s", self.notes[-1])
            return None
        for split, M in splits.items():
            for i in range(min(len(M), max_listed)):
                self._add(MeshEntry(f"{split}:{i}", f"{split} {i:03d}", split, geometry=M[i]))
        train = splits.get("train")
        if train is None:
            return None
        need_pca = any(stored_distribution(self.model, b) is None for b in self.bands)
        n_enc = min(len(train), MAX_PCA if need_pca else max_listed)
        codes = self.model.encode(train[:n_enc])
        for i in range(min(n_enc, max_listed)):
            self.library[f"train:{i}"].codes = {b: codes[b][i].astype(np.float64) for b in self.bands}
        return {b: codes[b] for b in self.bands} if need_pca else None

    def _encode_entries(self, entries: Sequence[MeshEntry]) -> None:
        todo = [e for e in entries if e.codes is None]
        if not todo:
            return
        codes = self.model.encode(np.stack([e.geometry for e in todo]))
        for i, e in enumerate(todo):
            e.codes = {b: codes[b][i].astype(np.float64) for b in self.bands}

    def _entry_codes(self, entry: MeshEntry) -> dict[str, np.ndarray]:
        if entry.codes is None:
            self._encode_entries([entry])
        return entry.codes

    def _entry_start(self, entry: MeshEntry) -> np.ndarray:
        if entry.start is None:
            entry.start = self._decode(self._entry_codes(entry), keep=False, exact=True).vertices
        return entry.start

    # ------------------------------------------------------------------ decode (eq. 9)
    def _decode(self, codes: dict[str, np.ndarray], keep: bool = True, exact: bool = False) -> Decoded:
        """Network decode, per-band inverse (cached per band on unchanged features), eq. 9
        (float32 for the page; ``exact``: float64, equal to :meth:`MeshModel.decode`)."""
        t0 = time.perf_counter()
        F = self.model.decode_features({b: np.asarray(codes[b], np.float64)[None] for b in self.bands})
        t1 = time.perf_counter()
        parts, reused = {}, []
        for b in self.bands:
            f = F[b]
            hit = self._band_cache.get(b)
            if hit is not None and hit[0].shape == f.shape and np.array_equal(hit[0], f):
                parts[b] = hit[1]
                reused.append(b)
            else:
                # g_b^-1 (FeaturePipeline.decode_bands, one band): DR inverse for the high band
                parts[b] = self.model.pipeline.reps[b].decode(np.asarray(f, dtype=np.float64))
                if keep:
                    self._band_cache[b] = (f, parts[b])
        t2 = time.perf_counter()
        pipe = self.model.pipeline
        if exact or not pipe.cuts:
            V = np.asarray(pipe.assemble(parts))[0]  # eq. 9, float64 (FeaturePipeline.decode's)
        else:  # eq. 9 on the single-mesh float32 path: half the bytes of U to read
            V = pipe.splitter.assemble([np.asarray(parts[b], np.float32)[0] for b in self._freq])
        t3 = time.perf_counter()
        self._serial += 1
        return Decoded(V, self._serial, {"network_ms": (t1 - t0) * 1e3, "inverse_ms": (t2 - t1) * 1e3,
                                         "assembly_ms": (t3 - t2) * 1e3}, reused, parts)

    def render(self) -> Decoded:
        """Decode the current codes (the mesh to show); counts in :attr:`n_decodes`."""
        with self.lock:
            d = self._decode(self.codes)
            self.n_decodes += 1
            self.last = d
            self._exact = None
            self.decoded_codes = {b: c.copy() for b, c in self.codes.items()}
            return d

    @property
    def current(self) -> np.ndarray:
        """The current mesh (model frame, float64: equal to :meth:`MeshModel.decode` of the codes),
        decoding if the codes changed since the last render."""
        with self.lock:
            if self.last is None or any(not np.array_equal(self.decoded_codes[b], self.codes[b])
                                        for b in self.bands):
                self.render()
            if self._exact is None:
                self._exact = np.asarray(self.model.pipeline.assemble(self.last.parts))[0]
            return self._exact

    @property
    def start(self) -> np.ndarray:
        return self._entry_start(self.library[self.base_id])

    def heat_reference(self) -> tuple[np.ndarray, str]:
        """(the mesh the heat map compares the current one with (N,3), what it is): the start mesh,
        or, while the start is the pose synthesis, the synthesised rest pose of the same phenotype
        (the pose map's prediction at :attr:`PosePanel.rest`, decoded in float64)."""
        with self.lock:
            p = self.pose
            if p is None or self.base_id != POSE_ID:
                return self.start, "the start mesh"
            key = p.phenotype.tobytes()
            if p.rest_key != key or p.rest_mesh is None:
                p.rest_mesh = self._decode(p.codes(p.rest), keep=False, exact=True).vertices
                p.rest_key = key
            if p.heat_against in HEAT_AGAINST[1:]:
                from ..apps.pose import fine_reference, skinned_like

                ref = skinned_like(p.map, p.rest_mesh, p.rest, p.angles, p.phenotype, fit_to=self.current)
                if p.heat_against == HEAT_AGAINST[2]:
                    return (fine_reference(self.model, self.current, ref),
                            "the rest pose skinned to this pose, the fine band only (the creases, less the smooth error)")
                return ref, "the rest pose skinned to this pose (what the model adds: creases, correctives)"
            return p.rest_mesh, "the rest pose (same phenotype)"

    # ------------------------------------------------------------------ facts for the page
    def mesh_ids(self) -> list[str]:
        return list(self.library)

    def label(self, mesh_id: str) -> str:
        return self.library[mesh_id].label

    def slider_values(self, band: str) -> list[float]:
        """The current code's coordinates along the band's directions, clamped to the sliders."""
        with self.lock:
            t = self.directions[band].coords(self.codes[band])
            return [float(np.clip(x, -SLIDER_RANGE, SLIDER_RANGE)) for x in t]

    def change(self, units: str = "cube") -> np.ndarray:
        """Per-vertex distance |P' - P_start| (N,), in cube units or the data's units."""
        d = np.linalg.norm(self.current - self.start, axis=1)
        return d if units == "cube" else d / self.scale

    # ------------------------------------------------------------------ actions
    def _select(self, mesh_id: str) -> None:
        entry = self.library[mesh_id]
        self.base_id = mesh_id
        self.codes = {b: v.copy() for b, v in self._entry_codes(entry).items()}
        self._entry_start(entry)

    def pick(self, mesh_id: Any) -> bool:
        """Make a library mesh the current one (its codes; its decode is the new start) and the
        blend's A (alpha = beta = 0)."""
        with self.lock:
            mid = check_choice(mesh_id, list(self.library), "mesh id")
            if mid is None:
                return False
            self._select(mid)
            self._blend_from(mid)
            return True

    def _blend_from(self, mid: str) -> None:
        self.blend_a, self.alpha, self.beta = mid, 0.0, 0.0
        self.mid_weights = {b: 0.0 for b in self.mid_weights}
        if self.blend_b == mid:
            self.blend_b = next((i for i in self.library if i != mid), mid)

    def new_sample(self, pick: bool = True) -> str:
        """Add a mesh drawn from the model (:func:`spectralmesh.apps.sample.sample_codes`)."""
        from ..apps.sample import sample_codes

        with self.lock:
            k = self._n_samples
            self._n_samples += 1
            c = sample_codes(self.model, 1, seed=self.seed + 1000 + k)
            mid = f"sample:{k}"
            self._add(MeshEntry(mid, f"sample {k}", "sample", codes={b: np.asarray(v[0], np.float64)
                                                                      for b, v in c.items()}))
            if pick:
                self._select(mid)
                self._blend_from(mid)
            return mid

    # ------------------------------------------------------------------ pose panel (studio --pose-map)
    def _pose_value(self, name: Any, value: Any, what: str) -> tuple[int, float] | None:
        """(index, value) of a pose-panel slider from the page (:meth:`PosePanel.checked`), or None
        (logged; also without a pose map)."""
        if self.pose is None:
            reject(what, name, "no pose map (start the studio with --pose-map)")
            return None
        return self.pose.checked(name, value, what)

    def _pose_changed(self) -> None:
        """The pose synthesis becomes the start mesh and the blend's A; every band's current code
        is the pose map's prediction (band edits start again from it)."""
        entry = self.library[POSE_ID]
        entry.codes = self.pose.codes()
        entry.start = None  # decoded when something asks for it
        self.base_id = POSE_ID
        self.codes = {b: v.copy() for b, v in entry.codes.items()}
        self._blend_from(POSE_ID)

    def set_pose(self, dof: Any, value: Any) -> bool:
        """Set one joint angle (``dof`` a name of the part's table, e.g. ``finger2-1.R:flex``; degrees
        inside its drawn range) and synthesise: the current codes become the pose map's prediction."""
        with self.lock:
            got = self._pose_value(dof, value, "pose joint")
            if got is None:
                return False
            self.pose.angles[got[0]] = got[1]
            self._pose_changed()
            return True

    def set_phenotype(self, name: Any, value: Any) -> bool:
        """Set one phenotype value (inside its drawn range) and synthesise the current pose with it."""
        with self.lock:
            got = self._pose_value(name, value, "phenotype")
            if got is None:
                return False
            self.pose.phenotype[got[0]] = got[1]
            self._pose_changed()
            return True

    def set_pose_heat(self, value: Any) -> bool:
        """What the heat map compares the pose synthesis with: one of :data:`HEAT_AGAINST`."""
        with self.lock:
            if self.pose is None:
                return reject("pose heat map", value, "no pose map (start the studio with --pose-map)")
            v = check_choice(value, HEAT_AGAINST, "pose heat map")
            if v is None:
                return False
            self.pose.heat_against = v
            return True

    def reset_pose(self) -> bool:
        """Every joint back to the rest pose (the phenotype kept) and synthesise it."""
        with self.lock:
            if self.pose is None:
                return reject("rest pose", None, "no pose map (start the studio with --pose-map)")
            self.pose.angles = self.pose.rest.copy()
            self._pose_changed()
            return True

    @_band_action
    def set_slider(self, b: str, index: Any, value: Any) -> bool:
        """Set the current code's coordinate along direction ``index`` of band ``b`` (in std)."""
        j = check_int(index, 0, self.directions[b].n - 1, f"{b} direction")
        if j is None:
            return False
        t = check_number(value, -SLIDER_RANGE, SLIDER_RANGE, f"{b} slider {j}")
        if t is None:
            return False
        self.codes[b] = self.directions[b].moved(self.codes[b], j, t)
        return True

    @_band_action
    def resample_band(self, b: str) -> None:
        """Draw a new code for one band, the others kept (``sample_codes`` with ``band``)."""
        from ..apps.sample import sample_codes

        self._n_resamples += 1
        c = sample_codes(self.model, 1, seed=self.seed + 5000 + self._n_resamples, band=b,
                         base={k: v[None] for k, v in self.codes.items()})
        self.codes[b] = np.asarray(c[b][0], np.float64)

    @_band_action
    def reset_band(self, b: str) -> None:
        """Put one band's code back to the start mesh's."""
        self.codes[b] = self._entry_codes(self.library[self.base_id])[b].copy()

    def blend_weights(self, alpha: float, beta: float, mids: dict[str, float] | None = None) -> dict[str, float]:
        """Per-band weight of B in eq. 10: beta for the lowest band, alpha for the top band, and
        with three or more bands each middle band its own weight (``mids``, default the current)."""
        mids = self.mid_weights if mids is None else mids
        return {b: beta if b == self.low_band else alpha if b == self.high_band else mids[b] for b in self.bands}

    def set_blend(self, a: Any = None, b: Any = None, alpha: Any = None, beta: Any = None,
                  weights: dict | None = None) -> bool:
        """Eq. 10: current codes = per-band interpolation of A's and B's codes (A is the start).

        ``weights``: {middle band: weight of B} for models of three or more bands (alpha is the
        top band's, beta the lowest's). Arguments left None keep their last value; one bad
        argument rejects the whole call.
        """
        from ..apps.interpolate import interpolate_codes

        with self.lock:
            ids = list(self.library)
            new_a, new_b, al, be = self.blend_a, self.blend_b, self.alpha, self.beta
            if a is not None and (new_a := check_choice(a, ids, "blend A")) is None:
                return False
            if b is not None and (new_b := check_choice(b, ids, "blend B")) is None:
                return False
            if alpha is not None and (al := check_number(alpha, 0.0, 1.0, "alpha")) is None:
                return False
            if beta is not None and (be := check_number(beta, 0.0, 1.0, "beta")) is None:
                return False
            if len(self.bands) == 1 and be != 0.0 and beta is not None:
                return reject("beta", beta, "the model has one band (alpha weights it)")
            mids = dict(self.mid_weights)
            if weights is not None:
                if not isinstance(weights, dict):
                    return reject("weights", weights, "must map middle bands to weights")
                for band, w in weights.items():
                    if check_choice(band, list(self.mid_weights), "middle band") is None:
                        return False
                    v = check_number(w, 0.0, 1.0, f"{band} weight")
                    if v is None:
                        return False
                    mids[band] = v
            self.blend_a, self.blend_b, self.alpha, self.beta = new_a, new_b, al, be
            self.mid_weights = mids
            ca = self._entry_codes(self.library[new_a])
            cb = self._entry_codes(self.library[new_b])
            w = self.blend_weights(al, be, mids) if len(self.bands) > 1 else {self.bands[0]: al}
            mixed = interpolate_codes({k: v[None] for k, v in ca.items()}, {k: v[None] for k, v in cb.items()}, w)
            self.base_id = new_a
            self._entry_start(self.library[new_a])
            self.codes = {k: np.asarray(v[0], np.float64) for k, v in mixed.items()}
            return True

    def transfer(self, a: Any = None, b: Any = None) -> bool:
        """Detail transfer: A's low band with B's high band (eq. 10 at alpha = 1, beta = 0; any
        middle bands stay A's)."""
        if not self.can_transfer:
            return reject("detail transfer", a, "the model has a single band")
        return self.set_blend(a, b, alpha=1.0, beta=0.0, weights={m: 0.0 for m in self.mid_weights})

    def vertex_lerp(self, delta: Any) -> np.ndarray | None:
        """Eq. 11 between the blend meshes A and B (their geometry, model frame), or None."""
        with self.lock:
            t = check_number(delta, 0.0, 1.0, "delta")
            if t is None:
                return None
            pa = self._geometry(self.library[self.blend_a])
            pb = self._geometry(self.library[self.blend_b])
            return pa + t * (pb - pa)

    def _geometry(self, entry: MeshEntry) -> np.ndarray:
        return entry.geometry if entry.geometry is not None else self._entry_start(entry)

    # ------------------------------------------------------------------ export
    def _export_path(self, name: Any, suffix: str) -> Path | None:
        from ..io.files import safe_name

        stem = self._default_stem() if name is None or name == "" else check_text(name, "export name")
        if stem is None:
            return None
        stem = stem.strip()
        for ext in (".ply", ".obj", ".json"):
            if stem.lower().endswith(ext):
                stem = stem[: -len(ext)]
        try:
            safe_name(stem + suffix, "export name")
        except SpectralMeshError as e:
            reject("export name", name, str(e).split(": ", 1)[-1])
            return None
        if self.out.exists() and not self.out.is_dir():
            reject("export folder", str(self.out), "exists and is not a directory")
            return None
        for i in range(1, 10000):
            p = self.out / (f"{stem}{suffix}" if i == 1 else f"{stem}_{i}{suffix}")
            if self.overwrite and not p.is_dir():
                return p
            if not p.exists():
                return p
        reject("export name", name, "no free name left")
        return None

    def _default_stem(self) -> str:
        from ..io.files import safe_name

        label = self.library[self.base_id].label.replace(" ", "_")
        try:
            return safe_name(f"studio_{label}", "name")
        except SpectralMeshError:
            return "studio_mesh"

    def export_frame(self, A: np.ndarray) -> tuple[np.ndarray, str]:
        """The current mesh where ``spectralmesh decode`` (default ``--frame input``) puts the
        decode of the exported codes: a file's own units and pose (:meth:`MeshModel.unalign`),
        else the training data's units in the model's orientation."""
        entry = self.library[self.base_id]
        if entry.pose is not None:
            return self.model.unalign(A[None], entry.pose)[0], "the input file's units and pose"
        return (A - self.model.pipeline.mean.mean(axis=0)) / self.scale, "the training data's units"

    def export_mesh(self, fmt: Any = "ply", name: Any = None) -> Path | None:
        """The current mesh as OBJ/PLY (:meth:`export_frame`). A new name is chosen rather than
        replacing a file (unless ``overwrite``)."""
        from ..io import write_mesh
        from ..io.files import atomic_write_with

        with self.lock:
            f = check_choice(fmt, MESH_FORMATS, "mesh format")
            if f is None:
                return None
            path = self._export_path(name, f".{f}")
            if path is None:
                return None
            X, _ = self.export_frame(self.current)
            faces = self.model.faces
            return self._record_export(path, lambda: atomic_write_with(path, lambda tmp: write_mesh(tmp, X, faces)))

    def export_codes(self, name: Any = None) -> Path | None:
        """The current codes as JSON for ``spectralmesh decode`` (:func:`save_codes`: names = the
        file stem, and the input file's pose when the start mesh is a file)."""
        from ..apps.codes_io import save_codes

        with self.lock:
            path = self._export_path(name, ".json")
            if path is None:
                return None
            codes = {b: np.asarray(self.codes[b], np.float64)[None] for b in self.bands}
            pose = self.library[self.base_id].pose
            return self._record_export(path, lambda: save_codes(path, codes, [path.stem], pose=pose))

    def _record_export(self, path: Path, write) -> Path | None:
        """Run ``write()``; a failed write is rejected with one line naming ``path`` (None), a
        finished one is listed in :attr:`exports` and logged."""
        try:
            write()
        except (OSError, SpectralMeshError) as e:
            reject("export", str(path), f"could not write ({e})")
            return None
        self.exports.append(path)
        log.info("studio: wrote %s", path)
        return path
