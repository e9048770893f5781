"""Run inside Blender (``blender -b --factory-startup --python blender_rig.py -- GLB WEIGHTS.json OUT.npz``):
import the glTF file with Blender's own importer, list its shape keys, set the weights named in
WEIGHTS.json ({"name": value}), and save the evaluated mesh's vertices (Blender's frame, Z up), the
key names and the base vertices to OUT.npz. With RENDER.png after OUT.npz: also render the view
(Workbench) to it. Nothing here is spectralmesh: it is what a user's Blender does with the file."""
import json
import sys

import numpy

numpy.bool = getattr(numpy, "bool", bool)  # Blender 3.4's glTF add-on still uses numpy.bool (numpy >= 1.24 removed it)

import bpy  # noqa: E402

argv = sys.argv[sys.argv.index("--") + 1:]
glb, weights_file, out = argv[:3]
render = argv[3] if len(argv) > 3 else None
weights = json.loads(open(weights_file).read())

bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.import_scene.gltf(filepath=glb)
obj = next(o for o in bpy.context.scene.objects if o.type == "MESH")
keys = obj.data.shape_keys.key_blocks
names = [k.name for k in keys]
for name, value in weights.items():
    k = keys[name]
    k.slider_min, k.slider_max = min(k.slider_min, float(value)), max(k.slider_max, float(value))
    k.value = float(value)
deps = bpy.context.evaluated_depsgraph_get()
ev = obj.evaluated_get(deps)
mesh = ev.to_mesh()
V = numpy.array([v.co[:] for v in mesh.vertices], dtype=numpy.float64)
base = numpy.array([v.co[:] for v in keys[0].data], dtype=numpy.float64)
world = numpy.array(obj.matrix_world, dtype=numpy.float64)
ev.to_mesh_clear()
numpy.savez(out, vertices=V, base=base, names=numpy.array(names), world=world)

if render:
    import math

    from mathutils import Vector

    scene = bpy.context.scene
    scene.render.engine = "BLENDER_WORKBENCH"
    scene.display.shading.light = "STUDIO"
    scene.display.shading.color_type = "SINGLE"
    scene.display.shading.single_color = (0.8, 0.72, 0.65)
    scene.render.resolution_x, scene.render.resolution_y = 1000, 1100
    scene.render.film_transparent = False
    scene.world = bpy.data.worlds.new("backdrop")
    scene.world.color = (0.93, 0.93, 0.93)
    world_pts = [obj.matrix_world @ Vector(c) for c in V]
    lo = Vector([min(p[i] for p in world_pts) for i in range(3)])
    hi = Vector([max(p[i] for p in world_pts) for i in range(3)])
    centre, size = (lo + hi) / 2, max(hi - lo)
    cam_data = bpy.data.cameras.new("cam")
    cam = bpy.data.objects.new("cam", cam_data)
    scene.collection.objects.link(cam)
    cam.location = centre + Vector((0.0, -1.9 * size, 0.05 * size))
    cam.rotation_euler = (math.radians(88), 0.0, 0.0)
    cam_data.lens = 50
    scene.camera = cam
    scene.render.filepath = render
    bpy.ops.render.render(write_still=True)
