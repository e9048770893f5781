"""glTF 2.0 writer (pygltflib): one mesh, its morph targets, binary ``.glb`` or ``.gltf``; the
package's one glTF writer (:func:`mesh_document`): the rig files of ``spectralmesh export``
(:class:`GltfWriter`) and the studio's heat-map mesh (:func:`mesh_glb`, with vertex colours).

Layout (Khronos glTF 2.0, "Morph Targets"): one buffer with the triangle indices (UNSIGNED_INT),
the base positions and unit vertex normals (FLOAT VEC3), the vertex colours when given
(``COLOR_0``, FLOAT VEC3, linear as the specification requires: sRGB colours are converted by
the renderer's sRGB -> linear conversion, ``spectralmesh.render.backends``, with a non-metallic double-sided material so that a
viewer shows them), then each target's POSITION offsets
(FLOAT VEC3, with the min/max the specification requires of POSITION accessors); the mesh's
``weights`` are all 0 and its ``extras.targetNames`` name the targets (what Blender's importer,
three.js and Babylon read as shape-key / morph names). Targets carry no NORMAL offsets: viewers
recompute the normals of the deformed mesh (Blender does), where an offset would be only a
linearisation. ``asset.extras.spectralmesh`` holds what the rig is (model, source, frame, per band
the code mean and sigma the weights are in, its measured distance from the model).

glTF is Y-up and metre-agnostic here: coordinates are the training data's own, in their own
orientation (the ICT heads are Y-up already). ``.gltf`` embeds the buffer as a data URI (one file).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ...errors import SpectralMeshError
from .writers import RigWriter, register_format

#: glTF component types and targets (the specification's numbers)
FLOAT, UNSIGNED_INT = 5126, 5125
ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER = 34962, 34963


def _pygltflib():
    try:
        import pygltflib
    except ImportError:  # a dependency of the package: only a broken install lacks it
        raise SpectralMeshError("--format gltf needs pygltflib (a dependency of spectralmesh: pip install "
                                "pygltflib, or reinstall spectralmesh)") from None
    return pygltflib


def mesh_document(V: np.ndarray, F: np.ndarray, *, colors: np.ndarray | None = None, targets=None,
                  target_names=(), name: str = "mesh", generator: str = "spectralmesh", extras: dict | None = None):
    """The ``GLTF2`` document (module docstring's layout) of one triangle mesh, its binary blob
    attached: vertices ``V`` (N,3), faces ``F`` (F,3), optional sRGB vertex colours (N,3) in [0, 1],
    morph targets (T,N,3) named ``target_names`` (a rig: even none), ``asset.extras`` ``extras``."""
    from ...render.backends import srgb_to_linear
    from ...geometry.normals import vertex_normals

    g = _pygltflib()
    pos = np.ascontiguousarray(V, dtype=np.float32)
    nrm = np.ascontiguousarray(vertex_normals(V, F), dtype=np.float32)
    idx = np.ascontiguousarray(F, dtype=np.uint32).reshape(-1)
    chunks, views, accessors = [], [], []

    def add(arr: np.ndarray, kind: str, component: int, target: int | None, minmax: bool = False) -> int:
        offset = sum(len(c) for c in chunks)
        data = arr.tobytes()
        chunks.append(data + b"\0" * (-len(data) % 4))
        views.append(g.BufferView(buffer=0, byteOffset=offset, byteLength=len(data), target=target))
        acc = g.Accessor(bufferView=len(views) - 1, componentType=component,
                         count=int(arr.shape[0]) if kind != "SCALAR" else int(arr.size), type=kind)
        if minmax:
            acc.min = [float(x) for x in arr.min(axis=0)]
            acc.max = [float(x) for x in arr.max(axis=0)]
        accessors.append(acc)
        return len(accessors) - 1

    i_idx = add(idx, "SCALAR", UNSIGNED_INT, ELEMENT_ARRAY_BUFFER)
    attributes = g.Attributes(POSITION=add(pos, "VEC3", FLOAT, ARRAY_BUFFER, minmax=True),
                              NORMAL=add(nrm, "VEC3", FLOAT, ARRAY_BUFFER))
    materials, material = [], None
    if colors is not None:
        col = np.ascontiguousarray(srgb_to_linear(colors), dtype=np.float32)
        attributes.COLOR_0 = add(col, "VEC3", FLOAT, ARRAY_BUFFER)
        materials, material = [g.Material(pbrMetallicRoughness=g.PbrMetallicRoughness(
            baseColorFactor=[1.0, 1.0, 1.0, 1.0], metallicFactor=0.0, roughnessFactor=0.75), doubleSided=True)], 0
    morph = [{"POSITION": add(np.ascontiguousarray(D, dtype=np.float32), "VEC3", FLOAT, ARRAY_BUFFER, minmax=True)}
             for D in (() if targets is None else targets)]
    prim = g.Primitive(attributes=attributes, indices=i_idx, mode=4, material=material, targets=morph)
    mesh = g.Mesh(name=name, primitives=[prim])
    if targets is not None:
        mesh.weights = [0.0] * len(morph)
        mesh.extras = {"targetNames": list(target_names)}
    blob = b"".join(chunks)
    doc = g.GLTF2(asset=g.Asset(version="2.0", generator=generator, extras=extras or {}),
                  scene=0, scenes=[g.Scene(nodes=[0])], nodes=[g.Node(name=name, mesh=0)], meshes=[mesh],
                  materials=materials, accessors=accessors, bufferViews=views, buffers=[g.Buffer(byteLength=len(blob))])
    doc.set_binary_blob(blob)
    return doc


def mesh_glb(V: np.ndarray, F: np.ndarray, colors: np.ndarray | None = None, generator: str = "spectralmesh") -> bytes:
    """One triangle mesh as GLB bytes (:func:`mesh_document`), with per-vertex sRGB colours (N,3)
    in [0, 1] if given: the studio's heat map."""
    return b"".join(mesh_document(V, F, colors=colors, generator=generator).save_to_bytes())


@register_format("gltf")
class GltfWriter(RigWriter):
    suffixes = (".glb", ".gltf")

    @classmethod
    def check_available(cls) -> None:
        _pygltflib()

    def build(self, rig, metadata: dict):
        """The ``GLTF2`` document of ``rig`` with its binary blob attached (:func:`mesh_document`)."""
        from ...io.files import to_jsonable

        return mesh_document(rig.base, rig.faces, targets=rig.deltas, target_names=rig.names,
                             name=metadata.get("name", "spectralmesh_rig"), generator="spectralmesh export",
                             extras={"spectralmesh": to_jsonable(metadata, "glTF extras")})

    def write(self, rig, path: Path, metadata: dict) -> Path:
        from ...io.files import atomic_write_bytes

        g = _pygltflib()
        doc = self.build(rig, metadata)
        if Path(path).suffix.lower() == ".glb":
            data = b"".join(doc.save_to_bytes())
        else:
            doc.convert_buffers(g.BufferFormat.DATAURI)
            data = doc.gltf_to_json().encode("utf-8")
        return atomic_write_bytes(path, data)
