"""The articulated parts of ``data anny``: which bones move, about which axis, within which range.

A part (:data:`PARTS`) is an ``anny`` rig and topology (rigged MakeHuman meshes, Apache-2.0 code,
CC0 assets) with a table of degrees of freedom. A degree of freedom (:class:`Dof`) is one
rotation of one bone about one axis of the bone's own rest frame (anny's ``local-bone`` pose
parameterisation: y along the bone, head to tail), by ``sign * angle`` with ``angle`` in the
drawn range ``[lo, hi]`` (degrees, 0 = the rig's rest pose). ``sign`` makes a positive angle the
anatomical one the name says (flexion brings a finger towards the palm, an elbow's forearm
forwards and up, a knee's shank backwards). A bone with several degrees of freedom turns by the
product of their rotations in table order:

    R_bone = prod_{d of bone, table order} exp(sign_d angle_d [axis_d]_x)                   (A1)

Bones without a degree of freedom stay at rest; the root is fixed (no global motion). Axes and
signs were read off the rigs by rotating each bone and watching where its tip went
(docs/data_anny.md gives the table and the check).

Sampling (:func:`sample_pose`): the degrees of freedom of a ``group`` marked ``coupled`` share a
per-mesh curl ``c_g ~ U(0, 1)``; each takes ``angle = lo + (hi - lo) clip(c_g + N(0, COUPLING_JITTER), 0, 1)``
(a finger's joints bend together, as they do; at ``c_g = 1`` every flexion is at its maximum: a
fist). The others are independent, ``angle ~ U(lo, hi)``. Fingers flex and spread; nothing twists
except the neck's turn.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..errors import SpectralMeshError

#: local-bone axis names -> index
AXES = {"x": 0, "y": 1, "z": 2}
#: standard deviation of a coupled angle around its group's curl (fraction of the range)
COUPLING_JITTER = 0.12


@dataclass(frozen=True)
class Dof:
    """One rotation of one bone about one axis of its rest frame; angles in degrees."""

    bone: str
    motion: str  # "flex", "spread", "deviate", "abduct", "turn", "bend", "open"
    axis: str  # "x", "y" or "z" of the bone's rest frame
    sign: int
    lo: float
    hi: float
    group: str  # the studio's slider group and the coupling group
    coupled: bool = False

    @property
    def name(self) -> str:
        return f"{self.bone}:{self.motion}"

    def to_json(self) -> dict:
        return {"name": self.name, "bone": self.bone, "motion": self.motion, "axis": self.axis, "sign": self.sign,
                "range_deg": [self.lo, self.hi], "group": self.group, "coupled": self.coupled}


@dataclass(frozen=True)
class CreaseSpec:
    """A skin crease at the head of ``bone`` driven by the angle of degree of freedom ``dof``.

    ``side``: ``flex`` (the side the joint closes on: palm side of a finger, front of an elbow,
    back of a knee) or ``extend`` (the other side: knuckle folds). ``depth`` (m) at full drive;
    ``sigma`` (m) the width of the window across the crease (along the bone); ``wavelength``
    (m) 0: one groove, else parallel folds of that wavelength under the window; ``offset`` (m)
    moves the crease along the bone from the bone's head. Its depth is
    ``gain * depth * drive(angle)`` (C1-C3 of :mod:`spectralmesh.data.creases`)."""

    name: str
    bone: str
    dof: str
    side: str
    depth: float
    sigma: float
    wavelength: float = 0.0
    offset: float = 0.0

    def to_json(self) -> dict:
        return dict(self.__dict__)


@dataclass(frozen=True)
class PartSpec:
    """One articulated part: the anny model, its degrees of freedom and creases, its ranges."""

    name: str
    rig: str | None
    topology: str | None
    dofs: tuple[Dof, ...]
    creases: tuple[CreaseSpec, ...]
    #: phenotype name -> (lo, hi) of its uniform draw (anny's phenotype values, in [0, 1])
    phenotypes: tuple[tuple[str, float, float], ...]
    #: RMS (m) of the per-subject pore field: uniform in this range
    pore_amplitude: tuple[float, float]
    description: str
    #: rotation (rows) from anny's frame to the written meshes' frame: Y up, the subject (or the
    #: palm) facing +Z, the convention of ICT and of spectralmesh's cameras
    to_output: tuple[tuple[float, float, float], ...] = ((1.0, 0.0, 0.0), (0.0, 0.0, 1.0), (0.0, -1.0, 0.0))

    @property
    def dof_names(self) -> tuple[str, ...]:
        return tuple(d.name for d in self.dofs)

    @property
    def posed_bones(self) -> tuple[str, ...]:
        """The bones with at least one degree of freedom, in table order (each once)."""
        return tuple(dict.fromkeys(d.bone for d in self.dofs))

    @property
    def groups(self) -> tuple[str, ...]:
        return tuple(dict.fromkeys(d.group for d in self.dofs))

    @property
    def phenotype_names(self) -> tuple[str, ...]:
        return tuple(p[0] for p in self.phenotypes)

    def dof(self, name: str) -> Dof:
        for d in self.dofs:
            if d.name == name:
                return d
        raise SpectralMeshError(f"part {self.name}: no degree of freedom {name!r}")

    def to_json(self) -> dict:
        return {"name": self.name, "rig": self.rig, "topology": self.topology, "description": self.description,
                "dofs": [d.to_json() for d in self.dofs], "creases": [c.to_json() for c in self.creases],
                "phenotypes": {p: [lo, hi] for p, lo, hi in self.phenotypes},
                "anny_to_output_rotation": [list(r) for r in self.to_output],
                "pore_amplitude_m": list(self.pore_amplitude)}


# ------------------------------------------------------------------------------------ tables

#: adults of either sex and every build: anny's age 0.6-1.0 is young adult to old (its anchors:
#: newborn -1/3, baby 0, child 1/3, young 2/3, old 1)
_ADULT = (("gender", 0.0, 1.0), ("age", 0.6, 1.0), ("muscle", 0.0, 1.0), ("weight", 0.0, 1.0),
          ("height", 0.0, 1.0), ("proportions", 0.0, 1.0))

_FINGERS = {2: "index", 3: "middle", 4: "ring", 5: "little"}
#: spread (abduction) half-range per finger, degrees: the middle finger spreads least
_SPREAD = {2: 12.0, 3: 6.0, 4: 10.0, 5: 14.0}


def _hand_dofs() -> tuple[Dof, ...]:
    s = ".R"
    dofs = [Dof(f"wrist{s}", "flex", "z", 1, -50.0, 60.0, "wrist"),
            Dof(f"wrist{s}", "deviate", "x", 1, -20.0, 20.0, "wrist"),
            Dof(f"finger1-1{s}", "flex", "x", 1, 0.0, 45.0, "thumb", True),
            Dof(f"finger1-1{s}", "abduct", "z", -1, -10.0, 40.0, "thumb"),
            Dof(f"finger1-2{s}", "flex", "x", 1, 0.0, 55.0, "thumb", True),
            Dof(f"finger1-3{s}", "flex", "x", 1, 0.0, 80.0, "thumb", True)]
    for i, g in _FINGERS.items():
        dofs += [Dof(f"finger{i}-1{s}", "flex", "x", 1, 0.0, 90.0, g, True),
                 Dof(f"finger{i}-1{s}", "spread", "z", 1, -_SPREAD[i], _SPREAD[i], g),
                 Dof(f"finger{i}-2{s}", "flex", "x", 1, 0.0, 100.0, g, True),
                 Dof(f"finger{i}-3{s}", "flex", "x", 1, 0.0, 80.0, g, True)]
    return tuple(dofs)


def _hand_creases() -> tuple[CreaseSpec, ...]:
    s = ".R"
    c = [CreaseSpec("wrist_palmar", f"wrist{s}", f"wrist{s}:flex", "flex", 1.2e-3, 3.0e-3, offset=8.0e-3),
         CreaseSpec("thumb_mcp_palmar", f"finger1-2{s}", f"finger1-2{s}:flex", "flex", 1.0e-3, 3.5e-3),
         CreaseSpec("thumb_ip_palmar", f"finger1-3{s}", f"finger1-3{s}:flex", "flex", 1.0e-3, 3.0e-3)]
    for i, g in _FINGERS.items():
        for j, joint in ((1, "mcp"), (2, "pip"), (3, "dip")):
            c.append(CreaseSpec(f"{g}_{joint}_palmar", f"finger{i}-{j}{s}", f"finger{i}-{j}{s}:flex", "flex",
                                1.2e-3 if j < 3 else 0.9e-3, 3.0e-3 if j == 1 else 2.5e-3))
        c.append(CreaseSpec(f"{g}_pip_knuckle", f"finger{i}-2{s}", f"finger{i}-2{s}:flex", "extend",
                            0.5e-3, 4.5e-3, wavelength=9.0e-3))
    return tuple(c)


def _body_dofs() -> tuple[Dof, ...]:
    dofs = []
    for side, m in (("L", 1), ("R", -1)):
        dofs += [Dof(f"upperarm01.{side}", "flex", "x", 1, -30.0, 60.0, f"arm_{side}"),
                 Dof(f"upperarm01.{side}", "abduct", "z", m, -30.0, 40.0, f"arm_{side}"),
                 Dof(f"lowerarm01.{side}", "flex", "x", 1, -35.0, 95.0, f"arm_{side}"),
                 Dof(f"upperleg01.{side}", "flex", "x", -1, -15.0, 80.0, f"leg_{side}"),
                 Dof(f"upperleg01.{side}", "abduct", "z", -m, -10.0, 35.0, f"leg_{side}"),
                 Dof(f"lowerleg01.{side}", "flex", "x", 1, 0.0, 110.0, f"leg_{side}")]
    dofs += [Dof("spine03", "flex", "x", 1, -15.0, 35.0, "spine"),
             Dof("spine03", "bend", "z", 1, -15.0, 15.0, "spine"),
             Dof("neck01", "flex", "x", 1, -20.0, 30.0, "neck"),
             Dof("neck01", "turn", "y", 1, -40.0, 40.0, "neck")]
    return tuple(dofs)


def _body_creases() -> tuple[CreaseSpec, ...]:
    c = []
    for side in ("L", "R"):
        c += [CreaseSpec(f"elbow_{side}", f"lowerarm01.{side}", f"lowerarm01.{side}:flex", "flex", 5.0e-3, 1.8e-2),
              CreaseSpec(f"elbow_back_{side}", f"lowerarm01.{side}", f"lowerarm01.{side}:flex", "extend",
                         2.0e-3, 1.6e-2, wavelength=1.6e-2),
              CreaseSpec(f"knee_{side}", f"lowerleg01.{side}", f"lowerleg01.{side}:flex", "flex", 6.0e-3, 2.2e-2)]
    return tuple(c)


def _head_dofs() -> tuple[Dof, ...]:
    return (Dof("jaw", "open", "x", 1, 0.0, 25.0, "jaw"),
            Dof("neck01", "flex", "x", 1, -20.0, 30.0, "neck"),
            Dof("neck01", "bend", "z", 1, -15.0, 15.0, "neck"),
            Dof("neck01", "turn", "y", 1, -35.0, 35.0, "neck"))


def _head_creases() -> tuple[CreaseSpec, ...]:
    return (CreaseSpec("neck_front", "neck02", "neck01:flex", "flex", 2.0e-3, 1.2e-2, wavelength=1.4e-2, offset=1.5e-2),)


PARTS: dict[str, PartSpec] = {
    "hand": PartSpec("hand", "anny-hand.R", "hand.R", _hand_dofs(), _hand_creases(), _ADULT, (3.0e-5, 8.0e-5),
                     "right hand (MakeHuman hand rig, 21 bones): wrist, thumb and four fingers",
                     ((0.0, 0.0, 1.0), (0.0, 1.0, 0.0), (-1.0, 0.0, 0.0))),
    "body": PartSpec("body", None, None, _body_dofs(), _body_creases(), _ADULT, (1.0e-4, 2.5e-4),
                     "whole body (MakeHuman default rig, 104 bones): shoulders, elbows, hips, knees, spine, neck"),
    "head": PartSpec("head", "makehuman-head", "head", _head_dofs(), _head_creases(), _ADULT, (3.0e-5, 8.0e-5),
                     "head and neck (MakeHuman head rig, 64 bones): jaw and neck"),
}


def part_spec(name: str) -> PartSpec:
    if name not in PARTS:
        raise SpectralMeshError(f"--part {name}: unknown part (choose from {', '.join(PARTS)})")
    return PARTS[name]


# ------------------------------------------------------------------------------ rotations

def axis_rotations(axis: int, angle_rad: np.ndarray) -> np.ndarray:
    """(n, 3, 3) rotations by ``angle_rad`` (n,) about coordinate axis ``axis`` (right-handed)."""
    a = np.asarray(angle_rad, dtype=np.float64)
    c, s = np.cos(a), np.sin(a)
    R = np.zeros((len(a), 3, 3))
    i, j = (axis + 1) % 3, (axis + 2) % 3  # cyclic: the plane turned right-handedly about the axis
    R[:, axis, axis] = 1.0
    R[:, i, i] = c
    R[:, j, j] = c
    R[:, j, i] = s
    R[:, i, j] = -s
    return R


def bone_rotations(spec: PartSpec, angles_deg: np.ndarray) -> np.ndarray:
    """(n, B, 3, 3) rotation of each posed bone (:attr:`PartSpec.posed_bones` order) by (A1)."""
    angles = np.asarray(angles_deg, dtype=np.float64).reshape(-1, len(spec.dofs))
    bones = spec.posed_bones
    R = np.broadcast_to(np.eye(3), (len(angles), len(bones), 3, 3)).copy()
    for k, d in enumerate(spec.dofs):
        b = bones.index(d.bone)
        R[:, b] = R[:, b] @ axis_rotations(AXES[d.axis], np.radians(d.sign * angles[:, k]))
    return R


def pose_features(spec: PartSpec, angles_deg: np.ndarray) -> np.ndarray:
    """(n, 9 B): the elements of ``R_bone - I`` of every posed bone (SMPL's pose-blend-shape
    feature, Loper et al. 2015): zero at rest, smooth, and without the wrap of raw angles."""
    R = bone_rotations(spec, angles_deg)
    return (R - np.eye(3)).reshape(len(R), -1)


# ------------------------------------------------------------------------------- sampling

def sample_pose(spec: PartSpec, n: int, rng: np.random.Generator) -> np.ndarray:
    """(n, D) angles in degrees, in table order (see the module docstring)."""
    groups = spec.groups
    curl = rng.uniform(0.0, 1.0, (n, len(groups)))
    out = np.empty((n, len(spec.dofs)))
    for k, d in enumerate(spec.dofs):
        if d.coupled:
            t = np.clip(curl[:, groups.index(d.group)] + rng.normal(0.0, COUPLING_JITTER, n), 0.0, 1.0)
        else:
            t = rng.uniform(0.0, 1.0, n)
        out[:, k] = d.lo + (d.hi - d.lo) * t
    return out


def sample_phenotypes(spec: PartSpec, n: int, rng: np.random.Generator) -> np.ndarray:
    """(n, P) anny phenotype values, uniform in each range of :attr:`PartSpec.phenotypes`."""
    return np.stack([rng.uniform(lo, hi, n) for _, lo, hi in spec.phenotypes], axis=1)


# ------------------------------------------------------------------------------ pose files

def check_angles(spec: PartSpec, angles_deg: np.ndarray, where: str) -> None:
    """Every angle inside its drawn range (a tolerance of 1e-9 degrees), else one line naming it."""
    a = np.asarray(angles_deg, dtype=np.float64).reshape(-1, len(spec.dofs))
    if not np.isfinite(a).all():
        raise SpectralMeshError(f"{where}: angles must be finite numbers")
    for k, d in enumerate(spec.dofs):
        bad = np.flatnonzero((a[:, k] < d.lo - 1e-9) | (a[:, k] > d.hi + 1e-9))
        if len(bad):
            raise SpectralMeshError(f"{where}: {d.name} = {a[bad[0], k]:g} degrees is outside the range the "
                                    f"model was fitted on [{d.lo:g}, {d.hi:g}]")


def read_pose_file(path: str | Path, spec: PartSpec) -> tuple[np.ndarray, np.ndarray]:
    """A pose file -> ((D,) angles in degrees, (P,) phenotype values).

    JSON: ``{"pose": {"<bone>": {"<motion>": degrees, ...}, ...}, "phenotype": {"<name>": value}}``.
    A bone or motion it leaves out stays at rest (0 degrees; a range that does not hold 0, none
    here, would be refused); a phenotype it leaves out takes the middle of its range. An unknown
    bone, motion or phenotype, a value that is not a number, or an angle outside the drawn range
    is refused in one line naming it."""
    from ..io.files import read_json

    path = Path(path)
    doc = read_json(path, "pose file")
    if not isinstance(doc, dict):
        raise SpectralMeshError(f"{path}: a pose file is a JSON object with 'pose' (and 'phenotype')")
    unknown = sorted(set(doc) - {"pose", "phenotype", "part"})
    if unknown:
        raise SpectralMeshError(f"{path}: unknown key {unknown[0]!r} (a pose file holds 'pose', 'phenotype', 'part')")
    if "part" in doc and doc["part"] != spec.name:
        raise SpectralMeshError(f"{path}: part {doc['part']!r}, but the model is of part {spec.name!r}")
    pose = doc.get("pose", {})
    if not isinstance(pose, dict):
        raise SpectralMeshError(f"{path}: 'pose' must map bone names to {{motion: degrees}}")
    angles = np.zeros(len(spec.dofs))
    bones = spec.posed_bones
    for bone, motions in pose.items():
        if bone not in bones:
            import difflib

            near = difflib.get_close_matches(str(bone), bones, n=3, cutoff=0.5)
            raise SpectralMeshError(f"{path}: unknown bone {bone!r} (part {spec.name} poses {len(bones)} bones, "
                                    f"{bones[0]} to {bones[-1]}{'; closest: ' + ', '.join(near) if near else ''})")
        if not isinstance(motions, dict):
            raise SpectralMeshError(f"{path}: pose of {bone!r} must be an object {{motion: degrees}}")
        for motion, value in motions.items():
            name = f"{bone}:{motion}"
            if name not in spec.dof_names:
                have = [d.motion for d in spec.dofs if d.bone == bone]
                raise SpectralMeshError(f"{path}: bone {bone!r} has no motion {motion!r} (it has {', '.join(have)})")
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise SpectralMeshError(f"{path}: {name} must be a finite number of degrees, got {value!r}")
            angles[spec.dof_names.index(name)] = float(value)
    check_angles(spec, angles, str(path))
    ph = read_phenotype(doc.get("phenotype", {}), spec, str(path))
    return angles, ph


def read_phenotype(values: Any, spec: PartSpec, where: str) -> np.ndarray:
    """{name: value} -> (P,) phenotype vector (missing: the middle of the range); checked."""
    if not isinstance(values, dict):
        raise SpectralMeshError(f"{where}: 'phenotype' must map phenotype names to numbers")
    out = np.array([(lo + hi) / 2 for _, lo, hi in spec.phenotypes])
    for name, value in values.items():
        if name not in spec.phenotype_names:
            raise SpectralMeshError(f"{where}: unknown phenotype {name!r} (choose from {', '.join(spec.phenotype_names)})")
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise SpectralMeshError(f"{where}: phenotype {name} must be a finite number, got {value!r}")
        _, lo, hi = spec.phenotypes[spec.phenotype_names.index(name)]
        if not lo - 1e-9 <= value <= hi + 1e-9:
            raise SpectralMeshError(f"{where}: phenotype {name} = {value:g} is outside the drawn range [{lo:g}, {hi:g}]")
        out[spec.phenotype_names.index(name)] = float(value)
    return out


def pose_to_json(spec: PartSpec, angles_deg: Sequence[float], phenotype: Sequence[float] | None = None) -> dict:
    """The pose-file form of one pose (what :func:`read_pose_file` reads back)."""
    pose: dict[str, dict[str, float]] = {}
    for d, a in zip(spec.dofs, angles_deg):
        pose.setdefault(d.bone, {})[d.motion] = float(a)
    doc: dict[str, Any] = {"part": spec.name, "pose": pose}
    if phenotype is not None:
        doc["phenotype"] = {n: float(v) for n, v in zip(spec.phenotype_names, phenotype)}
    return doc

