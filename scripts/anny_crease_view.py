"""The studio's two pose heat maps as one finger bends (docs/data_anny.md, "In the studio"; docs tooling).

    python scripts/anny_crease_view.py      # reads runs/hand3000_pose_mlp, writes docs/anny/studio_crease_view.png
                                            # and docs/evaluation/crease_view.json

For curls 0, 0.33, 0.66, 1 of the index finger (the other joints at rest, the middle phenotype):
the MLP pose map's synthesis, its change from the synthesised rest pose, and its change from that
rest pose carried to the pose by the rig's skinning (spectralmesh.apps.pose.skinned_like, the
studio's "heat map against: rest pose, skinned to this pose"), in mm.
"""
import numpy as np, json
from spectralmesh.apps.pose import PoseMap, skinned_like
from spectralmesh.data.anny_rig import rig
from spectralmesh.render import ColorScale, Framing, figure_grid, render_mesh
pm = PoseMap.load("runs/hand3000_pose_mlp"); model = pm.load_model(); spec = pm.spec
ph = np.array([(lo+hi)/2 for _,lo,hi in spec.phenotypes])
rest = np.array([0.0 if d.lo <= 0 <= d.hi else d.lo for d in spec.dofs])
r = rig("hand"); idx = [r.bones.index(b) for b in ("finger2-1.R","finger2-2.R","finger2-3.R")]
on = r.weights[:, idx].sum(1) > 0.5
R0 = model.decode(pm.predict(rest[None], ph[None]))[0]
rows, tiles, out = [0.0, 0.33, 0.66, 1.0], [], {}
meshes = []
for t in rows:
    a = rest.copy()
    for d in spec.dofs:
        if d.group == "index" and d.motion == "flex":
            a[spec.dof_names.index(d.name)] = d.lo + t * (d.hi - d.lo)
    S = model.decode(pm.predict(a[None], ph[None]))[0]
    ref = skinned_like(pm, R0, rest, a, ph, fit_to=S)
    plain = np.linalg.norm(S - R0, axis=1); beyond = np.linalg.norm(S - ref, axis=1)
    out[f"{t:g}"] = {"plain_mean_index_mm": float(plain[on].mean() / model.pipeline.scale * 1e3),
                     "beyond_mean_index_mm": float(beyond[on].mean() / model.pipeline.scale * 1e3),
                     "beyond_max_mm": float(beyond.max() / model.pipeline.scale * 1e3)}
    meshes.append((S, plain / model.pipeline.scale * 1e3, beyond / model.pipeline.scale * 1e3))
ps = ColorScale.from_values(np.concatenate([m[1] for m in meshes]), label="change from the rest pose (mm)")
bs = ColorScale.from_values(np.concatenate([m[2] for m in meshes]), label="beyond skinning (mm)",
                            vmax=float(np.percentile(np.concatenate([m[2] for m in meshes]), 99.5)))
for S, p, b in meshes:
    fr = Framing.from_meshes([S], view=(20, 10), aspect=1.0)
    tiles.append([render_mesh(S, model.faces, framing=fr, size=(300,300)), render_mesh(S, model.faces, framing=fr, size=(300,300), colors=ps.colors(p)),
                  render_mesh(S, model.faces, framing=fr, size=(300,300), colors=bs.colors(b))])
figure_grid(tiles, row_labels=[f"index curl {t:g}" for t in rows], col_labels=["synthesis (mlp)", "heat: against the rest pose", "heat: against the rest pose skinned"],
            colorbars=[ps, bs], path="docs/anny/studio_crease_view.png", title="the studio's two heat maps as the index finger bends (mlp pose map, 2,550 hands)")
json.dump(out, open("docs/evaluation/crease_view.json", "w"), indent=1)
print(json.dumps(out, indent=1))
