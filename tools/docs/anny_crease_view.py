"""The studio's pose heat maps as one finger bends (docs/data_anny.md, "In the studio"; docs tooling).

    python -m tools.docs.anny_crease_view --pose-map runs/hand3000_pose128_fixed_world \
        --out docs/anny/studio_crease_view.png --json docs/evaluation/crease_view.json
    python -m tools.docs.anny_crease_view --pose-map PM --no-figure --json docs/evaluation/crease_view/NAME.json

For curls 0, 0.33, 0.66, 1 of the index finger (the other joints at rest, the middle phenotype,
crease gain 1): three meshes through the studio's three heat maps,

* the pose map's synthesis S (what the studio shows),
* the band model's reconstruction C of the generator's true mesh (the ceiling: the best code),
* the true mesh T itself (the positive control: its view must be the creases),

against the synthesised rest pose (plain), against that rest pose carried by the rig's skinning
(``spectralmesh.apps.pose.skinned_like``, "beyond"), and the fine band of the latter
(``spectralmesh.apps.pose.fine_reference``, "fine"). Each view's heat is also compared with the
generator's true crease height change h(pose) - h(rest) (mm): its mean on the crease vertices
(|true change| > 0.05 mm), its 95th percentile elsewhere, and the correlation r over all vertices
of the heat's signed normal component with the true change. A view "shows the creases" where r is
high and the crease mean stands above the rest.
"""
import argparse
import json

import numpy as np

from spectralmesh.apps.pose import PoseMap, fine_reference, skinned_like
from spectralmesh.data.anny_rig import rig
from spectralmesh.data.articulated import AnnyFactors, synthesize
from spectralmesh.data.creases import part_detail
from spectralmesh.geometry.normals import vertex_normals
from spectralmesh.render import ColorScale, Framing, figure_grid, render_mesh

ap = argparse.ArgumentParser(description="the studio's pose heat maps as one finger bends")
ap.add_argument("--pose-map", default="runs/hand3000_pose128_fixed_world")
ap.add_argument("--out", default="docs/anny/studio_crease_view.png")
ap.add_argument("--json", default="docs/evaluation/crease_view.json")
ap.add_argument("--no-figure", action="store_true", help="write the JSON only")
args = ap.parse_args()
pm = PoseMap.load(args.pose_map)
model = pm.load_model()
spec = pm.spec
mm = 1e3 / model.pipeline.scale
ph = np.array([(lo + hi) / 2 for _, lo, hi in spec.phenotypes])
rest = np.array([0.0 if d.lo <= 0 <= d.hi else d.lo for d in spec.dofs])
r = rig("hand")
idx = [r.bones.index(b) for b in ("finger2-1.R", "finger2-2.R", "finger2-3.R")]
on_finger = r.weights[:, idx].sum(1) > 0.5
curls = [0.0, 0.33, 0.66, 1.0]
poses = []
for t in curls:
    a = rest.copy()
    for d in spec.dofs:
        if d.group == "index" and d.motion == "flex":
            a[spec.dof_names.index(d.name)] = d.lo + t * (d.hi - d.lo)
    poses.append(a)
poses = np.array(poses)
n = len(curls)
f = AnnyFactors("hand", np.repeat(ph[None], n, 0), poses, np.ones(n), np.zeros(n, dtype=np.int64),
                np.full(n, float(np.mean(spec.pore_amplitude))))
T_in, _ = synthesize(f)
T, _ = model.frame.align(T_in, mode="rigid")
meshes = {"synthesis": model.decode(pm.predict(poses, f.phenotype)), "ceiling": model.reconstruct(T), "truth": T}
h = part_detail("hand").creases.heights(poses, f.crease_gain) * 1e3  # mm, (n, N)


def scores(D, X, true):
    """mean |heat| on the crease, its p95 elsewhere, r of the normal component with the true change."""
    heat = np.linalg.norm(D, axis=1) * mm
    on = np.abs(true) > 0.05
    if not on.any():
        return {"crease_mm": 0.0, "elsewhere_p95_mm": float(np.percentile(heat, 95)), "r": None}
    signed = np.einsum("ij,ij->i", D, vertex_normals(X[None], model.faces)[0]) * mm
    return {"crease_mm": float(heat[on].mean()), "elsewhere_p95_mm": float(np.percentile(heat[~on], 95)),
            "r": float(np.corrcoef(signed, true)[0, 1])}


out, heat_tiles = {}, {}
for name, X in meshes.items():
    for i, t in enumerate(curls):
        ref = skinned_like(pm, X[0], rest, poses[i], ph, fit_to=X[i])
        views = {"plain": X[i] - X[0], "beyond": X[i] - ref, "fine": X[i] - fine_reference(model, X[i], ref)}
        true = h[i] - h[0]
        row = {v: {"mean_index_mm": float(np.linalg.norm(D, axis=1)[on_finger].mean() * mm), **scores(D, X[i], true)}
               for v, D in views.items()}
        out.setdefault(name, {})[f"{t:g}"] = row
        heat_tiles.setdefault(name, []).append((X[i], {v: np.linalg.norm(D, axis=1) * mm for v, D in views.items()}))
out["pose_map"] = {"kind": pm.kind, "features": pm.feature_set, "frame": model.frame.motion,
                   "code": model.code_sizes(), "train_meshes": pm.meta["splits"]["train"]}
out["true_crease_change_mm"] = {f"{t:g}": float(np.abs(h[i] - h[0]).max()) for i, t in enumerate(curls)}

if args.no_figure:
    with open(args.json, "w") as fh:
        json.dump(out, fh, indent=1)
    raise SystemExit(0)
size = (260, 260)
every = {v: np.concatenate([m[1][v] for k in ("synthesis", "truth") for m in heat_tiles[k]]) for v in ("plain", "fine")}
ps = ColorScale.from_values(every["plain"], label="change from the rest pose (mm)")
fs = ColorScale.from_values(every["fine"], label="fine band beyond skinning (mm)", vmax=0.35)
tiles = []
for i, t in enumerate(curls):
    S, hs = heat_tiles["synthesis"][i]
    Tm, ht = heat_tiles["truth"][i]
    fr = Framing.from_meshes([S], view=(20, 10), aspect=1.0)
    tiles.append([render_mesh(S, model.faces, framing=fr, size=size),
                  render_mesh(S, model.faces, framing=fr, size=size, colors=ps.colors(hs["plain"])),
                  render_mesh(S, model.faces, framing=fr, size=size, colors=fs.colors(hs["fine"])),
                  render_mesh(Tm, model.faces, framing=fr, size=size, colors=fs.colors(ht["fine"]))])
figure_grid(tiles, row_labels=[f"curl {t:g}" for t in curls],
            col_labels=[f"synthesis ({pm.kind})", "heat: against the rest pose", "heat: fine band beyond skinning",
                        "same view of the true mesh"],
            colorbars=[ps, fs], path=args.out,
            title=f"the studio's heat maps as the index finger bends ({pm.kind} pose map on {pm.feature_set} features, "
                  f"{model.frame.motion} frame, {' + '.join(str(v) for v in model.code_sizes().values())} code, "
                  f"{pm.meta['splits']['train']:,} hands)")
with open(args.json, "w") as fh:
    json.dump(out, fh, indent=1)
print(json.dumps(out, indent=1))
