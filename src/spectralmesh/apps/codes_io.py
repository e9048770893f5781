"""Latent codes to and from JSON or NPZ files, per band (no pickle).

JSON (``spectralmesh-codes``)::

    {"format": "spectralmesh-codes", "bands": {"high": [[...], ...], "low": [[...], ...]},
     "names": ["a", "b"],                                  # optional, one per mesh
     "poses": {"rotations": [...], "centroids": [...],     # optional: where each mesh was, so
               "scales": [...], "relative_size": [...],    # ``decode`` writes it back in its
               "similarity": [...]}}                       # own units and pose

NPZ holds the same as arrays ``band_<name>``, ``names`` (strings), ``pose_<field>``. Loading
checks everything: a ``format`` (if given) of ``spectralmesh-codes``, every band a finite (B, d)
array of numbers (JSON ``true`` or ``"1"`` are not numbers) with one B for all bands, names (if
given) one per mesh and plain file names, poses (if given) of the right shapes; given the model's
code sizes (``decode``), exactly the model's bands, each of its length. Every error names the file.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import SpectralMeshError
from ..geometry.alignment import Pose

FORMAT = "spectralmesh-codes"
_POSE_FIELDS = {"rotations": (3, 3), "centroids": (3,), "scales": (), "relative_size": (), "similarity": ()}


def save_codes(path: str | Path, codes: dict[str, np.ndarray], names: list[str] | None = None,
               pose: Pose | None = None) -> Path:
    from ..io.files import atomic_write_with, write_json

    path = Path(path)
    for b, v in codes.items():
        if not np.isfinite(np.asarray(v)).all():
            raise SpectralMeshError(f"{path}: code of band {b!r} holds NaN or Inf; refusing to write it")
    poses = None if pose is None else {k: np.asarray(v).astype(float if k != "similarity" else bool)
                                       for k, v in pose.to_arrays().items()}
    if path.suffix.lower() == ".npz":
        arrays = {f"band_{b}": np.asarray(v, np.float64) for b, v in codes.items()}
        if names is not None:
            arrays["names"] = np.asarray(names, dtype=str)
        for k, v in (poses or {}).items():
            arrays[f"pose_{k}"] = v
        atomic_write_with(path, lambda tmp: np.savez(str(tmp), **arrays))
    elif path.suffix.lower() == ".json":
        doc = {"format": FORMAT, "bands": {b: np.asarray(v, np.float64) for b, v in codes.items()}}
        if names is not None:
            doc["names"] = list(names)
        if poses is not None:
            doc["poses"] = poses
        write_json(path, doc)
    else:
        raise SpectralMeshError(f"{path}: codes file must end in .json or .npz")
    return path


def _numbers(v, path: Path, what: str) -> np.ndarray:
    """A JSON list (of lists) of numbers as float64; booleans, strings and nulls are refused (numpy
    would read ``true`` as 1.0 and ``"2"`` as 2.0). Codes are small: the walk over the leaves is cheap."""
    stack = [v]
    while stack:
        x = stack.pop()
        if isinstance(x, list):
            stack.extend(x)
        elif isinstance(x, bool) or not isinstance(x, (int, float)):
            raise SpectralMeshError(f"{path}: {what} must hold numbers only, got {x!r}")
    try:
        return np.asarray(v, dtype=np.float64)
    except (TypeError, ValueError):
        raise SpectralMeshError(f"{path}: {what} must be a list of lists of numbers (rows of one length)") from None


def _check(path: Path, codes: dict[str, np.ndarray], names, poses,
           bands: dict[str, int] | None = None) -> tuple[dict, list[str] | None, Pose | None]:
    from ..io.files import safe_name

    if not codes:
        raise SpectralMeshError(f"{path}: holds no band codes")
    if bands is not None:
        unknown = [b for b in codes if b not in bands]
        if unknown:
            raise SpectralMeshError(f"{path}: band {unknown[0]!r} is not a band of the model (its bands: "
                                    f"{list(bands)})")
        missing = [b for b in bands if b not in codes]
        if missing:
            raise SpectralMeshError(f"{path}: no codes for band(s) {missing} (the model's bands: {list(bands)})")
    sizes = set()
    for b, v in codes.items():
        if v.dtype.kind not in "fiu" or v.ndim != 2 or v.shape[0] == 0:
            raise SpectralMeshError(f"{path}: band {b!r} must be a non-empty (meshes, dims) array of numbers, "
                                    f"got shape {v.shape}")
        if not np.isfinite(v).all():
            raise SpectralMeshError(f"{path}: band {b!r} holds NaN or Inf")
        if np.abs(v).max() > 1e6:
            raise SpectralMeshError(f"{path}: band {b!r} holds values beyond 1e6 (latent codes are O(1))")
        if bands is not None and v.shape[1] != bands[b]:
            raise SpectralMeshError(f"{path}: code of band {b!r} must have {bands[b]} numbers per mesh (shape "
                                    f"({v.shape[0]}, {bands[b]})), got {v.shape}")
        sizes.add(v.shape[0])
    if len(sizes) != 1:
        raise SpectralMeshError(f"{path}: bands hold different mesh counts {sorted(sizes)}")
    n = sizes.pop()
    if names is not None:
        if len(names) != n:
            raise SpectralMeshError(f"{path}: {len(names)} names for {n} codes (give one name per mesh)")
        names = [safe_name(x, f"{path}: name") for x in names]
    pose = None
    if poses is not None:
        arrs = {}
        for k, shape in _POSE_FIELDS.items():
            if k not in poses:
                raise SpectralMeshError(f"{path}: poses lack '{k}'")
            a = np.asarray(poses[k])
            if a.shape != (n, *shape) or (a.dtype.kind not in "fiub"):
                raise SpectralMeshError(f"{path}: poses '{k}' must have shape {(n, *shape)}, got {a.shape}")
            if a.dtype.kind == "f" and not np.isfinite(a).all():
                raise SpectralMeshError(f"{path}: poses '{k}' hold NaN or Inf")
            arrs[k] = a
        if (arrs["scales"] <= 0).any():
            raise SpectralMeshError(f"{path}: poses 'scales' must be positive")
        pose = Pose.from_arrays(arrs)
    return {b: v.astype(np.float64) for b, v in codes.items()}, names, pose


def load_codes_with_pose(path: str | Path, bands: dict[str, int] | None = None,
                         ) -> tuple[dict[str, np.ndarray], list[str] | None, Pose | None]:
    """(codes {band: (B, d)}, names or None, poses or None), all validated; with ``bands``
    ({band: code length}, :meth:`MeshModel.code_sizes`) also against a model: every band of it
    and no other, each of its length. Errors name the file."""
    from ..io.files import read_json

    path = Path(path)
    if path.is_dir():
        raise SpectralMeshError(f"{path}: is a directory, expected a codes file (.json or .npz)")
    if not path.is_file():
        raise SpectralMeshError(f"{path}: no such codes file")
    suffix = path.suffix.lower()
    if suffix == ".npz":
        import zipfile

        try:
            with np.load(path, allow_pickle=False) as z:
                fmt = str(z["format"]) if "format" in z.files else FORMAT
                codes = {k[5:]: z[k] for k in z.files if k.startswith("band_")}
                names = [str(s) for s in z["names"]] if "names" in z.files else None
                poses = {k[5:]: z[k] for k in z.files if k.startswith("pose_")} or None
        except (ValueError, OSError, zipfile.BadZipFile, EOFError, KeyError) as e:
            raise SpectralMeshError(f"{path}: not a readable codes NPZ ({type(e).__name__}: "
                                    f"{str(e).splitlines()[0] if str(e) else 'corrupt'})") from None
        if fmt != FORMAT:
            raise SpectralMeshError(f"{path}: 'format' is {fmt!r}, expected {FORMAT!r}")
    elif suffix == ".json":
        doc = read_json(path, "codes file")
        if not isinstance(doc, dict) or not isinstance(doc.get("bands"), dict):
            raise SpectralMeshError(f"{path}: not a spectralmesh codes file (no 'bands' object)")
        if "format" in doc and doc["format"] != FORMAT:
            raise SpectralMeshError(f"{path}: 'format' is {doc['format']!r}, expected {FORMAT!r}")
        codes = {b: _numbers(v, path, f"band {b!r}") for b, v in doc["bands"].items()}
        names = doc.get("names")
        if names is not None and not isinstance(names, list):
            raise SpectralMeshError(f"{path}: 'names' must be a list of strings")
        poses = doc.get("poses")
        if poses is not None and not isinstance(poses, dict):
            raise SpectralMeshError(f"{path}: 'poses' must be an object")
        if poses is not None:
            try:
                poses = {k: np.asarray(v, dtype=bool) if k == "similarity" else _numbers(v, path, f"poses {k!r}")
                         for k, v in poses.items()}
            except SpectralMeshError:
                raise
            except (TypeError, ValueError):
                raise SpectralMeshError(f"{path}: 'poses' must hold arrays of numbers") from None
    else:
        raise SpectralMeshError(f"{path}: codes file must end in .json or .npz")
    return _check(path, codes, names, poses, bands)


def load_codes(path: str | Path, bands: dict[str, int] | None = None) -> tuple[dict[str, np.ndarray], list[str] | None]:
    codes, names, _ = load_codes_with_pose(path, bands)
    return codes, names
