"""How much of a band swap's true detail change is wrinkles, how much pores (issue 27, item 4).

For the test pairs (A, B) of a prepared ict-multi directory (the pairs ``evaluate`` and the
learning curve score), three oracle "swaps" built from the generator's factors, scored with the
evaluation's tau (``spectralmesh.eval.swap.detail_transferred``: the share of the true change
T - A that S - A moves, with the reconstruction of A exact):

* ``wrinkles``: A with B's wrinkle families and A's own pores (a model that moves every wrinkle
  factor exactly and no pore);
* ``pores``: A with B's pores and A's own wrinkles;
* ``both``: T itself (tau = 1).

A code that cannot hold a mesh's pore field (a random field per mesh, seed and amplitude: D3 of
docs/data_ict_multi.md) is bounded by the ``wrinkles`` figure, whatever its decoder.

    python -m research.probes.detail_oracle DATA PREPARED OUT.json   (e.g. runs/multi3000 runs/lc/n2550/prepared
        docs/evaluation/learning_curve/probe/oracle_multi3000.json)

OUT.json (read by ``doc_tables``' ``detail-oracle`` table, docs/evaluation.md): per oracle the mean,
median and sd of tau over the pairs, the pairs' count, the data and prepared folders' names, and the
mean energy shares of the wrinkles' and the pores' change in ||T - A||^2.
"""
import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from spectralmesh.data.ict_multi import load_factors, read_manifest, synthesize
from spectralmesh.eval.swap import detail_transferred, swap_pairs
from spectralmesh.prepared import split_names

data, prep, out_json = Path(sys.argv[1]), Path(sys.argv[2]), Path(sys.argv[3])
man = read_manifest(data)
fac = load_factors(data)
index = {Path(m).stem: i for i, m in enumerate(man["meshes"])}
pairs = swap_pairs(split_names(prep, "test"))
a = np.array([index[p[0]] for p in pairs])
b = np.array([index[p[1]] for p in pairs])
fa, fb = fac.subset(a), fac.subset(b)
region = man.get("region", "head")
A = synthesize(fa, region=region)[0]
T = synthesize(replace(fa, families=fb.families, pore_seed=fb.pore_seed, pore_amplitude=fb.pore_amplitude,
                       detail_latent=fb.detail_latent), region=region)[0]
W = synthesize(replace(fa, families=fb.families), region=region)[0]
P = synthesize(replace(fa, pore_seed=fb.pore_seed, pore_amplitude=fb.pore_amplitude), region=region)[0]
out = {"data": data.name, "prepared": str(prep), "pairs": len(pairs)}
for name, S in (("wrinkles", W), ("pores", P), ("both", T)):
    t = detail_transferred(S, A, A, T)
    out[name] = {"tau_mean": float(np.nanmean(t)), "tau_median": float(np.nanmedian(t)), "tau_sd": float(np.nanstd(t))}
    print(f"{name:9s} tau mean {np.nanmean(t):.3f}  median {np.nanmedian(t):.3f}  (sd {np.nanstd(t):.3f}, {np.isfinite(t).sum()} pairs)")
d = (T - A).reshape(len(A), -1)
dw, dp = (W - A).reshape(len(A), -1), (P - A).reshape(len(A), -1)
out["energy_wrinkles"] = float(np.mean((dw ** 2).sum(1) / (d ** 2).sum(1)))
out["energy_pores"] = float(np.mean((dp ** 2).sum(1) / (d ** 2).sum(1)))
print(f"energy of the true change: wrinkles {out['energy_wrinkles']:.3f}, pores {out['energy_pores']:.3f} "
      "(mean per pair of ||.||^2 / ||T - A||^2)")
out_json.write_text(json.dumps(out, indent=1) + "\n")
