"""The k study (research harness): each criterion of ``prepare --k auto`` measured on one data set.

(The ``validated`` criterion itself is the product's: :mod:`spectralmesh.workflows.choose_k`.)
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from spectralmesh.errors import SpectralMeshError
from spectralmesh.metrics.scoring import METRICS, heading

CRITERIA = ("energy", "knee", "validated")


def measure(data: str | Path, work: str | Path, results: str | Path, sweep: list[int] | None = None,
            k_max: int = 1000, energy: float = 0.99, criteria: tuple[str, ...] = CRITERIA) -> dict:
    """``prepare --k auto`` with each of ``criteria`` (default :data:`CRITERIA`) on ``data`` (one after
    the other, into ``work/<criterion>``); the k each chose, the validated sweep's scores, E(k) at the
    sweep's ks and the wall times, written to ``results`` (JSON). Every prepare recomputes (``force``);
    bases come from the basis cache ($SPECTRALMESH_CACHE) when an earlier run left them there."""
    from spectralmesh.io.files import write_json
    from spectralmesh.prepare import prepare
    from spectralmesh.train.distributed import machine_line
    from spectralmesh.prepared import read_prepared_meta

    data, work = Path(data), Path(work)
    doc: dict = {"data": str(data), "k_max": k_max, "energy_share": energy,
                 "machine": machine_line(), "criteria": {},
                 "command": " ".join(["python -m research.choose_k measure --data", str(data),
                                      "--work", str(work), "--results", str(results)]
                                     + (["--sweep", ",".join(map(str, sweep))] if sweep else [])
                                     + (["--criteria", ",".join(criteria)] if tuple(criteria) != CRITERIA else []))}
    for name in criteria:
        opts = {"k_max": k_max, **({"energy": energy} if name == "energy" else {}),
                **({"sweep": list(sweep)} if name == "validated" and sweep else {})}
        t0 = time.perf_counter()
        out = prepare(data, work / name, k="auto", k_criterion=name, k_options=opts, progress=False, overwrite=True,
                      force=True, say=lambda m: print(f"[choose_k] {m}", flush=True))  # measured: never reused
        seconds = time.perf_counter() - t0
        meta = read_prepared_meta(out)
        ch = meta["k_choice"]
        print(f"[choose_k] {ch['line']} ({seconds:.0f} s)", flush=True)
        doc["criteria"][name] = {"k": ch["k"], "line": ch["line"], "options": ch["options"], "seconds": seconds}
        doc.setdefault("splits", {s: len(v) for s, v in meta["splits"].items()})
        E = ch["curve"]["energy"]
        if name == "validated":
            c = ch["curve"]
            doc["sweep"] = [{"k": k, "energy_below_k": E[k - 1], **{key: c[key][i] for key in (
                "val_l1_x1e3", "val_dame_x1e2", "val_dihedral_x1e2", "objective", "seconds")}}
                for i, k in enumerate(c["sweep"])]
            doc["mean_predictor"] = c["mean_predictor"]
        doc["criteria"][name]["energy_below_k"] = E[ch["k"] - 1]
    Path(results).parent.mkdir(parents=True, exist_ok=True)
    write_json(results, doc)
    return doc


def tables(results: list[str | Path]) -> dict[str, str]:
    """The markdown tables of :func:`measure` results files (docs/evaluation.md's generated blocks,
    :mod:`tools.docs.doc_tables` kind ``choose-k``): ``criteria`` (the k each criterion
    chose, one row per criterion and file) and ``sweep`` (the validated sweeps merged by k; a k
    measured in two files must have the same scores, the wall times are given as a range)."""
    from spectralmesh.io.files import read_json

    docs = [(Path(r), read_json(r, "choose_k results")) for r in results]
    crit = ["| criterion | chosen k | E(k) | wall time (prepare --k auto, all of it) |", "|---|---:|---:|---:|"]
    rows: dict[int, list[dict]] = {}
    chosen: dict[int, str] = {}
    mean = None
    for path, doc in docs:
        for name, c in doc["criteria"].items():
            o = c["options"]
            what = {"energy": f"energy ({o.get('energy', 0):.0%})", "knee": f"knee (k <= {o['k_max']})"}.get(name, name)
            if name == "validated":
                sw = o.get("sweep") or [r["k"] for r in doc.get("sweep", [])]
                what = f"validated (sweep {min(sw)}...{max(sw)}, {o.get('preset', 'pca')})"
                chosen[int(c["k"])] = f"sweep {min(sw)}...{max(sw)}"
            crit.append(f"| {what} | {c['k']} | {c['energy_below_k']:.4f} | {c['seconds']:.0f} s |")
        for r in doc.get("sweep", []):
            rows.setdefault(int(r["k"]), []).append(r)
        if doc.get("mean_predictor"):
            mp = doc["mean_predictor"]
            if mean is not None and (f"{mean['l1_x1e3']:.3f}", f"{mean['dame_x1e2']:.3f}") != (
                    f"{mp['l1_x1e3']:.3f}", f"{mp['dame_x1e2']:.3f}"):
                raise SpectralMeshError(f"{path}: another mean predictor than the other results files "
                                        "(another data set?)")
            mean = mp
    keys = ("val_l1_x1e3", "val_dame_x1e2", "val_dihedral_x1e2")
    sweep = ["| k | E(k) | " + "".join(f"val {heading(m, markdown=True)} | " for m in METRICS) + "J | prepare + fit + score |",
             "|---:|---:|---:|---:|---:|---:|---:|"]
    for k in sorted(rows):
        rs = rows[k]
        cells = [f"{rs[0][key]:.3f}" for key in keys]
        if any([f"{r[key]:.3f}" for key in keys] != cells for r in rs[1:]):
            raise SpectralMeshError(f"k = {k}: the results files disagree on its scores")
        sec = sorted({round(r["seconds"]) for r in rs})
        secs = f"{sec[0]} s" if len(sec) == 1 else f"{sec[0]}-{sec[-1]} s"
        mark = f" (chosen: {chosen[k]})" if k in chosen else ""
        sweep.append(f"| {k}{mark} | {rs[0]['energy_below_k']:.5f} | {' | '.join(cells)} | {rs[0]['objective']:.4f} "
                     f"| {secs} |")
    if mean is not None:
        sweep.append(f"| mean predictor P̄ | | {mean['l1_x1e3']:.3f} | {mean['dame_x1e2']:.3f} | | 2 | |")
    return {"criteria": "\n".join(crit) + "\n", "sweep": "\n".join(sweep) + "\n"}


def doc_table(folder: str | Path, part: str) -> str:
    """One of :func:`tables` of every ``results*.json`` in ``folder`` (in name order)."""
    files = sorted(Path(folder).glob("results*.json"))
    if not files:
        raise SpectralMeshError(f"{folder}: no results*.json")
    t = tables(files)
    if part not in t:
        raise SpectralMeshError(f"part: {part!r} is not one of {', '.join(t)}")
    return t[part]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m spectralmesh.workflows.choose_k", description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    m = sub.add_parser("measure", help="run prepare --k auto with each criterion and write the results JSON")
    m.add_argument("--data", required=True)
    m.add_argument("--work", required=True, help="scratch folder for the prepared directories")
    m.add_argument("--results", required=True, help="results JSON to write")
    m.add_argument("--sweep", default=None, help="validated sweep, e.g. 50,100,250,500,1000 (default from --k-max)")
    m.add_argument("--k-max", type=int, default=1000)
    m.add_argument("--energy", type=float, default=0.99)
    m.add_argument("--criteria", default=",".join(CRITERIA), help="which criteria to run (default: all)")
    t = sub.add_parser("table", help="print the markdown tables of results JSON files")
    t.add_argument("results", nargs="+")
    a = ap.parse_args(argv)
    try:
        if a.cmd == "measure":
            sweep = [int(x) for x in a.sweep.split(",")] if a.sweep else None
            measure(a.data, a.work, a.results, sweep=sweep, k_max=a.k_max, energy=a.energy,
                    criteria=tuple(a.criteria.split(",")))
        t = tables(a.results if a.cmd == "table" else [a.results])
        print(t["criteria"] + "\n" + t["sweep"], end="")
    except SpectralMeshError as e:
        print(f"choose_k: error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
