"""Time one ``spectralmesh`` command (meant for ``evaluate``): its wall time, and every figure tile
it renders against the same tile rendered again alone in a fresh process (issue 28, item 2).

    python -m research.probes.time_evaluate OUT.json -- evaluate runs/multi300 --out runs/te --variants ours_e

Every call of the render backends (``render.backends.render_pyrender`` / ``render_numpy``, which
``render_mesh`` looks up at call time) is timed inside the command and its inputs are kept in
``OUT.tiles.npz`` (arrays only, read back without pickle). A new Python process then renders the
same tiles in the same order with the same backend, and OUT.json gets both timings per tile, their
medians and sums, and the ratio inside / alone. Run it with nothing else on the machine.
"""
from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

FRAMING_FIELDS = ("view", "distance", "yfov", "aspect", "znear", "zfar")


def _install_timers(calls: list) -> None:
    from spectralmesh.render import backends as B

    def timed(name, fn):
        def wrapper(V, F, colors, framing, size, background=B.BACKGROUND, *args, **kw):
            t0 = time.perf_counter()
            img = fn(V, F, colors, framing, size, background, *args, **kw)
            calls.append({"backend": name, "seconds": time.perf_counter() - t0, "V": np.array(V, dtype=np.float64),
                          "F": np.asarray(F), "colors": None if colors is None else np.array(colors),
                          "framing": framing, "size": [int(s) for s in size], "background": [float(b) for b in background]})
            return img
        return wrapper

    B.render_pyrender = timed("pyrender", B.render_pyrender)
    B.render_numpy = timed("numpy", B.render_numpy)


def _save_tiles(path: Path, calls: list) -> list[dict]:
    arrays, meta, faces = {}, [], []
    for i, c in enumerate(calls):
        fi = next((j for j, f in enumerate(faces) if f.shape == c["F"].shape and np.array_equal(f, c["F"])), None)
        if fi is None:
            faces.append(c["F"])
            fi = len(faces) - 1
            arrays[f"F{fi}"] = c["F"]
        arrays[f"V{i}"] = c["V"]
        if c["colors"] is not None:
            arrays[f"C{i}"] = c["colors"]
        fr = c["framing"]
        meta.append({"backend": c["backend"], "seconds": c["seconds"], "faces": fi, "colors": c["colors"] is not None,
                     "size": c["size"], "background": c["background"], "center": np.asarray(fr.center).tolist(),
                     **{k: (list(getattr(fr, k)) if k == "view" else float(getattr(fr, k))) for k in FRAMING_FIELDS},
                     "vertices": int(len(c["V"])), "triangles": int(len(c["F"]))})
    np.savez(path, **arrays)
    return meta


def rerender(tiles: Path, meta_path: Path) -> list[float]:
    """Render every kept tile again in this (fresh) process; seconds per tile."""
    from spectralmesh.render import backends as B
    from spectralmesh.render.camera import Framing

    meta = json.loads(meta_path.read_text())
    z = np.load(tiles, allow_pickle=False)
    out = []
    for i, m in enumerate(meta):
        fr = Framing(view=tuple(m["view"]), center=np.asarray(m["center"]),
                     **{k: m[k] for k in FRAMING_FIELDS if k != "view"})
        fn = B.render_pyrender if m["backend"] == "pyrender" else B.render_numpy
        colors = z[f"C{i}"] if m["colors"] else None
        t0 = time.perf_counter()
        fn(z[f"V{i}"], z[f"F{m['faces']}"], colors, fr, tuple(m["size"]), tuple(m["background"]))
        out.append(time.perf_counter() - t0)
    return out


def _summary(inside: list[float], alone: list[float]) -> dict:
    a, b = np.asarray(inside), np.asarray(alone)
    return {"tiles": len(a), "inside_sum_s": float(a.sum()), "alone_sum_s": float(b.sum()),
            "inside_median_ms": float(np.median(a) * 1e3), "alone_median_ms": float(np.median(b) * 1e3),
            "ratio_of_sums": float(a.sum() / b.sum()), "median_ratio": float(np.median(a / b)),
            "p90_ratio": float(np.percentile(a / b, 90)), "max_ratio": float(np.max(a / b))}


def main(argv: list[str]) -> int:
    if len(argv) >= 3 and argv[0] == "--rerender":
        print(json.dumps(rerender(Path(argv[1]), Path(argv[2]))))
        return 0
    if len(argv) < 3 or argv[1] != "--":
        print(__doc__.strip().splitlines()[2].strip(), file=sys.stderr)
        return 2
    out = Path(argv[0])
    command = argv[2:]
    from spectralmesh.cli import main as cli_main

    calls: list = []
    _install_timers(calls)
    t0 = time.perf_counter()
    rc = cli_main(command)
    wall = time.perf_counter() - t0
    tiles = out.with_suffix(".tiles.npz")
    meta = _save_tiles(tiles, calls)
    meta_path = out.with_suffix(".tiles.json")
    meta_path.write_text(json.dumps(meta))
    alone = json.loads(subprocess.run([sys.executable, __file__, "--rerender", str(tiles), str(meta_path)],
                                      check=True, capture_output=True, text=True).stdout.strip().splitlines()[-1])
    inside = [m["seconds"] for m in meta]
    by_backend = {b: _summary([m["seconds"] for m in meta if m["backend"] == b],
                              [t for m, t in zip(meta, alone) if m["backend"] == b])
                  for b in sorted({m["backend"] for m in meta})}
    doc = {"command": ["spectralmesh", *command], "exit_code": rc, "wall_seconds": wall,
           "renders": _summary(inside, alone) if meta else None, "by_backend": by_backend,
           "per_tile": [{"inside_s": m["seconds"], "alone_s": t, "triangles": m["triangles"], "size": m["size"]}
                        for m, t in zip(meta, alone)]}
    out.write_text(json.dumps(doc, indent=1))
    print(json.dumps({k: doc[k] for k in ("wall_seconds", "renders", "exit_code")}, indent=1))
    return rc


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
