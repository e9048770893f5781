"""The pictures of docs/data_anny.md and the README's articulated-shapes section (docs tooling, not the product).

    python tools/docs/anny_figures.py --out docs/anny [--pose-map runs/hand3000_pose --pose-map runs/hand3000_pose_mlp]

Writes, from the generator (spectralmesh.data.articulated) with fixed seeds:
  samples_hand.png, samples_body.png, samples_head.png  rest pose, every flexion at its maximum,
      four random poses: the mesh and |crease| in mm, from the front and the back; the body and the
      head also a close-up framed on the mesh's deepest crease;
  hand_curl.png     one hand at curl 0, 0.3, 0.6, 0.9 of every finger: palm creases deepen, knuckle folds flatten;
  crease_drive.png  depth of each hand crease against its joint angle (C3), the recorded function;
and with ``--pose-map`` (folders of `spectralmesh pose fit` of one model, repeated): pose_synthesis.png,
test meshes of the data set beside each map's synthesis from the pose alone, with the errors and
the creases as heat maps.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from spectralmesh.data.articulated import sample_factors, synthesize_parts
from spectralmesh.render import ColorScale, Framing, figure_grid, render_mesh

SIZE = (300, 300)


def _rest_and_max(spec) -> tuple[np.ndarray, np.ndarray]:
    rest = np.array([0.0 if d.lo <= 0 <= d.hi else d.lo for d in spec.dofs])
    top = np.array([d.hi if d.motion == "flex" else r for d, r in zip(spec.dofs, rest)])
    return rest, top


def samples(part: str, out: Path) -> Path:
    f = sample_factors(part, 6, seed=1)
    rest, top = _rest_and_max(f.spec)
    f = f.replace(pose_deg=np.concatenate([rest[None], top[None], f.pose_deg[:4]]))
    B, C, P, F = synthesize_parts(f)
    V = B + C + P
    mag = 1e3 * np.linalg.norm(C, axis=2)
    scale = ColorScale.from_values(mag, label="|crease| mm", vmax=float(np.percentile(mag[mag > 0], 99)))
    tiles = []
    for b in range(len(V)):
        front = Framing.from_meshes([V[b]], view="front", aspect=1.0)
        back = Framing.from_meshes([V[b]], view=(180, 0), aspect=1.0)
        row = [render_mesh(V[b], F, framing=front, size=SIZE), render_mesh(V[b], F, framing=front, size=SIZE,
                                                                        colors=scale.colors(mag[b])),
               render_mesh(V[b], F, framing=back, size=SIZE), render_mesh(V[b], F, framing=back, size=SIZE,
                                                                       colors=scale.colors(mag[b]))]
        if part != "hand":  # the creases are centimetres on a 1.7 m body: frame the deepest one
            c = V[b][int(np.argmax(mag[b]))]
            near = np.linalg.norm(V[b] - c, axis=1) < (0.12 if part == "body" else 0.08)
            fr = Framing.from_meshes([V[b][near]], view=(np.degrees(np.arctan2(c[0] - V[b][:, 0].mean(), 0.2)), 10),
                                     aspect=1.0, margin=1.1)
            row.append(render_mesh(V[b], F, framing=fr, size=SIZE, colors=scale.colors(mag[b])))
        tiles.append(row)
    cols = ["front", "|crease| front", "back", "|crease| back"] + (["deepest crease, close"] if part != "hand" else [])
    labels = ["rest", "every flexion at max"] + [f"random pose {i}" for i in range(4)]
    path = out / f"samples_{part}.png"
    figure_grid(tiles, row_labels=labels, col_labels=cols, colorbars=[scale], path=path,
                title=f"data anny --part {part}: pose-driven creases (seed 1)")
    return path


def hand_curl(out: Path) -> Path:
    f = sample_factors("hand", 1, seed=2)
    spec = f.spec
    curls = (0.0, 0.3, 0.6, 0.9)
    rest, _ = _rest_and_max(spec)
    poses = np.array([[d.lo + t * (d.hi - d.lo) if d.coupled else r for d, r in zip(spec.dofs, rest)] for t in curls])
    g = f.subset([0] * len(curls)).replace(pose_deg=poses, crease_gain=np.ones(len(curls)))
    B, C, P, F = synthesize_parts(g)
    V = B + C + P
    mag = 1e3 * np.linalg.norm(C, axis=2)
    scale = ColorScale.from_values(mag, label="|crease| mm", vmax=float(mag.max()))
    tiles = []
    for b in range(len(V)):
        palm = Framing.from_meshes([V[b]], view=(20, 10), aspect=1.0)
        back = Framing.from_meshes([V[b]], view=(160, 20), aspect=1.0)
        tiles.append([render_mesh(V[b], F, framing=palm, size=SIZE),
                      render_mesh(V[b], F, framing=palm, size=SIZE, colors=scale.colors(mag[b])),
                      render_mesh(V[b], F, framing=back, size=SIZE),
                      render_mesh(V[b], F, framing=back, size=SIZE, colors=scale.colors(mag[b]))])
    path = out / "hand_curl.png"
    figure_grid(tiles, row_labels=[f"curl {t:g}" for t in curls], col_labels=["palm", "palm creases", "back",
                                                                           "knuckle folds"],
                colorbars=[scale], path=path, title="one hand, every finger curled together (crease gain 1)")
    return path


def crease_drive(out: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from spectralmesh.data.creases import drive
    from spectralmesh.data.poses import PARTS

    spec = PARTS["hand"]
    fig, ax = plt.subplots(figsize=(6.4, 3.8), dpi=120)
    seen = set()
    for cr in spec.creases:
        d = spec.dof(cr.dof)
        kind = (cr.name.split("_", 1)[1], cr.side)
        if kind in seen:
            continue
        seen.add(kind)
        a = np.linspace(d.lo, d.hi, 200)
        ax.plot(a, 1e3 * cr.depth * drive(spec, cr, a), label=f"{kind[0]} ({cr.side} side, {cr.dof.split(':')[0][:-2]}...)")
    ax.set_xlabel("driving joint angle (degrees)")
    ax.set_ylabel("crease depth at gain 1 (mm)")
    ax.set_title("hand creases: depth = gain x depth_c x drive(angle) (C2-C3)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    path = out / "crease_drive.png"
    fig.savefig(path)
    plt.close(fig)
    return path


def pose_synthesis(pose_maps: list[Path], out: Path, rows: int = 3) -> Path:
    """Test meshes of the first map's data set beside each map's synthesis and its error (one
    error scale for all), the true creases and the last map's high band against the truth's."""
    from spectralmesh.apps.pose import PoseMap, pose_data
    from spectralmesh.data.articulated import synthesize
    from spectralmesh.apps.pose import highest_band
    from spectralmesh.eval.pose import to_frame

    pms = [PoseMap.load(p) for p in pose_maps]
    model = pms[0].load_model()
    pd = pose_data(model, pms[0].meta["dataset"], splits=("train", "test"))
    f = pd.factors["test"].subset(np.arange(rows))
    T_in, F = synthesize(f)
    T0_in, _ = synthesize(f.replace(crease_gain=np.zeros(f.n)))
    T, pose = model.frame.align(T_in, mode="rigid")
    T0 = to_frame(model.frame, pose, T0_in)
    syn = [pm.load_model().decode(pm.predict(f.pose_deg, f.phenotype)) for pm in pms]
    err = [np.linalg.norm(S - T, axis=2) for S in syn]
    top = highest_band(model)
    crease_true = np.linalg.norm(T - T0, axis=2)
    crease_syn = np.linalg.norm(model.pipeline.split(syn[-1])[top] - model.pipeline.split(T0)[top], axis=2)
    es = ColorScale.from_values(np.concatenate(err), label="|S - T| (cube)",
                                vmax=float(np.percentile(np.concatenate(err), 99)))
    cs = ColorScale.from_values(crease_true, label="crease (cube)", vmax=float(crease_true.max()))
    tiles = []
    for b in range(rows):
        fr = Framing.from_meshes([T[b]] + [S[b] for S in syn], view=(20, 10), aspect=1.0)
        row = [render_mesh(T[b], F, framing=fr, size=SIZE)]
        for S, e in zip(syn, err):
            row += [render_mesh(S[b], F, framing=fr, size=SIZE), render_mesh(S[b], F, framing=fr, size=SIZE,
                                                                          colors=es.colors(e[b]))]
        row += [render_mesh(T[b], F, framing=fr, size=SIZE, colors=cs.colors(crease_true[b])),
                render_mesh(syn[-1][b], F, framing=fr, size=SIZE, colors=cs.colors(crease_syn[b]))]
        tiles.append(row)
    cols = ["truth T"]
    for pm in pms:
        cols += [f"synthesis S ({pm.kind})", f"|S - T| ({pm.kind})"]
    cols += ["true creases |T - T0|", f"high band |H(S) - H(T0)| ({pms[-1].kind})"]
    path = out / "pose_synthesis.png"
    figure_grid(tiles, row_labels=[f"test {pd.names['test'][b][-4:]}" for b in range(rows)], col_labels=cols,
                colorbars=[es, cs], path=path,
                title=f"unseen poses synthesised from the skeleton alone ({len(pd.names['train'])} training hands)")
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--pose-map", type=Path, action="append", default=None,
                    help="a pose map folder (repeat: one synthesis column pair per map, all of one model)")
    ap.add_argument("--parts", default="hand,body,head", help="sample grids of these parts (none: skip them)")
    a = ap.parse_args()
    a.out.mkdir(parents=True, exist_ok=True)
    done = [samples(p, a.out) for p in a.parts.split(",") if p and p != "none"]
    done += [hand_curl(a.out), crease_drive(a.out)]
    if a.pose_map is not None:
        done.append(pose_synthesis(a.pose_map, a.out))
    for p in done:
        print(f"wrote {p}")


if __name__ == "__main__":
    main()
