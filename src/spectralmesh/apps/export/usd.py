"""USD writer (Pixar's usd-core, the optional extra ``spectralmesh[usd]``): UsdSkel blend shapes.

Layout (UsdSkel's "blend shapes" schema)::

    /Rig                 SkelRoot (the default prim; stage up axis Y, as the data)
    /Rig/Skel            Skeleton: one joint "root" at the identity (what binds the mesh)
    /Rig/Skel/Anim       SkelAnimation: blendShapes (the names) and blendShapeWeights, all 0
    /Rig/Mesh            Mesh: points (the base), triangles, vertex normals; SkelBindingAPI with
                         skel:blendShapes = the names and skel:blendShapeTargets = the children
    /Rig/Mesh/<name>     BlendShape: offsets of every point at weight 1

Names become valid USD identifiers (``Tf.MakeValidIdentifier``; ``low_00`` stays ``low_00``), made
unique. The root layer's ``customLayerData["spectralmesh"]`` is the same JSON the glTF file holds
in ``asset.extras``. ``.usda`` is text, ``.usdc`` and ``.usd`` the binary crate format.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ...errors import SpectralMeshError
from .writers import RigWriter, register_format

MISSING = ("--format usd needs Pixar's usd-core, an optional extra: pip install 'spectralmesh[usd]' "
           "(or pip install usd-core)")


def _pxr():
    try:
        from pxr import Sdf, Tf, Usd, UsdGeom, UsdSkel, Vt  # noqa: F401
    except ImportError:
        raise SpectralMeshError(MISSING) from None
    import pxr

    return pxr


def usd_names(names: list[str]) -> list[str]:
    """Valid, unique USD identifiers for ``names`` (the blend shapes' prim names and tokens)."""
    from ...io.files import unique_names

    Tf = _pxr().Tf
    return unique_names([Tf.MakeValidIdentifier(n) for n in names])


@register_format("usd")
class UsdWriter(RigWriter):
    suffixes = (".usdc", ".usda", ".usd")

    @classmethod
    def check_available(cls) -> None:
        _pxr()

    def stage(self, rig, metadata: dict):
        """An in-memory stage holding ``rig`` (module docstring)."""
        from ...geometry.normals import vertex_normals
        from ...io.files import dumps_json

        pxr = _pxr()
        Usd, UsdGeom, UsdSkel, Vt, Gf = pxr.Usd, pxr.UsdGeom, pxr.UsdSkel, pxr.Vt, pxr.Gf
        stage = Usd.Stage.CreateInMemory()
        UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
        root = UsdSkel.Root.Define(stage, "/Rig")
        stage.SetDefaultPrim(root.GetPrim())
        names = usd_names(rig.names)
        skel = UsdSkel.Skeleton.Define(stage, "/Rig/Skel")
        skel.CreateJointsAttr(["root"])
        eye = Vt.Matrix4dArray([Gf.Matrix4d(1.0)])
        skel.CreateBindTransformsAttr(eye)
        skel.CreateRestTransformsAttr(eye)
        anim = UsdSkel.Animation.Define(stage, "/Rig/Skel/Anim")
        anim.CreateBlendShapesAttr(names)
        anim.CreateBlendShapeWeightsAttr(Vt.FloatArray([0.0] * len(names)))
        UsdSkel.BindingAPI.Apply(skel.GetPrim()).CreateAnimationSourceRel().SetTargets([anim.GetPath()])

        mesh = UsdGeom.Mesh.Define(stage, "/Rig/Mesh")
        mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(rig.base, dtype=np.float32)))
        mesh.CreateFaceVertexCountsAttr(Vt.IntArray([3] * len(rig.faces)))
        mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(np.ascontiguousarray(rig.faces.reshape(-1),
                                                                                        dtype=np.int32)))
        normals = np.ascontiguousarray(vertex_normals(rig.base, rig.faces), dtype=np.float32)
        mesh.CreateNormalsAttr(Vt.Vec3fArray.FromNumpy(normals))
        mesh.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
        mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
        lo, hi = rig.base.min(axis=0), rig.base.max(axis=0)
        mesh.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(*map(float, lo)), Gf.Vec3f(*map(float, hi))]))
        binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
        binding.CreateSkeletonRel().SetTargets([skel.GetPath()])
        binding.CreateJointIndicesPrimvar(constant=True, elementSize=1).Set(Vt.IntArray([0]))
        binding.CreateJointWeightsPrimvar(constant=True, elementSize=1).Set(Vt.FloatArray([1.0]))
        binding.CreateBlendShapesAttr(names)
        paths = []
        for n, D in zip(names, rig.deltas):
            bs = UsdSkel.BlendShape.Define(stage, mesh.GetPath().AppendChild(n))
            bs.CreateOffsetsAttr(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(D, dtype=np.float32)))
            paths.append(bs.GetPath())
        binding.CreateBlendShapeTargetsRel().SetTargets(paths)
        layer = stage.GetRootLayer()
        layer.customLayerData = {"spectralmesh": dumps_json(metadata, indent=None)}
        return stage

    def write(self, rig, path: Path, metadata: dict) -> Path:
        from ...io.files import atomic_write_with

        stage = self.stage(rig, metadata)

        def export(tmp):  # the format follows the suffix (.usd: the crate format, USD's default)
            if not stage.GetRootLayer().Export(str(tmp)):
                raise SpectralMeshError(f"{path}: USD could not write the layer")

        return atomic_write_with(path, export)


def read_metadata(path: str | Path) -> dict:
    """``customLayerData["spectralmesh"]`` of a written USD file (tests, users)."""
    Sdf = _pxr().Sdf
    layer = Sdf.Layer.FindOrOpen(str(path))
    if layer is None:
        raise SpectralMeshError(f"{path}: not a USD layer")
    return json.loads(layer.customLayerData["spectralmesh"])
