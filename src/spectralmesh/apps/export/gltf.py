"""glTF 2.0 writer (pygltflib): one mesh, its morph targets, binary ``.glb`` or ``.gltf``.

Layout (Khronos glTF 2.0, "Morph Targets"): one buffer with the triangle indices (UNSIGNED_INT),
the base positions and unit vertex normals (FLOAT VEC3), then each target's POSITION offsets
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


@register_format("gltf")
class GltfWriter(RigWriter):
    suffixes = (".glb", ".gltf")

    @classmethod
    def check_available(cls) -> None:
        _pygltflib()

    def build(self, rig, metadata: dict):
        """The ``GLTF2`` document of ``rig`` with its binary blob attached."""
        from ...data.detail import batched_vertex_normals
        from ...io.files import to_jsonable

        g = _pygltflib()
        V = np.ascontiguousarray(rig.base, dtype=np.float32)
        N = np.ascontiguousarray(batched_vertex_normals(rig.base, rig.faces), dtype=np.float32)
        I = np.ascontiguousarray(rig.faces, dtype=np.uint32).reshape(-1)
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

        i_idx = add(I, "SCALAR", UNSIGNED_INT, ELEMENT_ARRAY_BUFFER)
        i_pos = add(V, "VEC3", FLOAT, ARRAY_BUFFER, minmax=True)
        i_nrm = add(N, "VEC3", FLOAT, ARRAY_BUFFER)
        targets = [{"POSITION": add(np.ascontiguousarray(D, dtype=np.float32), "VEC3", FLOAT, ARRAY_BUFFER,
                                    minmax=True)} for D in rig.deltas]
        prim = g.Primitive(attributes=g.Attributes(POSITION=i_pos, NORMAL=i_nrm), indices=i_idx, mode=4,
                           targets=targets)
        mesh = g.Mesh(name=metadata.get("name", "spectralmesh_rig"), primitives=[prim],
                      weights=[0.0] * rig.n_targets, extras={"targetNames": list(rig.names)})
        blob = b"".join(chunks)
        doc = g.GLTF2(asset=g.Asset(version="2.0", generator="spectralmesh export",
                                    extras={"spectralmesh": to_jsonable(metadata, "glTF extras")}),
                      scene=0, scenes=[g.Scene(nodes=[0])], nodes=[g.Node(name=mesh.name, mesh=0)], meshes=[mesh],
                      accessors=accessors, bufferViews=views, buffers=[g.Buffer(byteLength=len(blob))])
        doc.set_binary_blob(blob)
        return doc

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
