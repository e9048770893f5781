"""A model's decode with the inference cache on and off (the folded last block and the sparse sums
at batch <= FOLD_MAX_BATCH), on a model whose graph decoders do work: every block gets random
non-zero weights (research/probes/profile_layers.py's way), since a model that kept its closed-form start
runs its graph paths to zeros and would agree trivially. Writes, per batch size, the largest
relative difference of the features and the graph part's size against the whole:

    python -m research.probes.inference_cache_check MODEL OUT.json
"""
import argparse
import json
from pathlib import Path

import numpy as np
import torch

from spectralmesh.apps.model import MeshModel
from spectralmesh.bench.common import machine_info
from spectralmesh.nn.inference import inference_cache


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("model", type=Path)
    ap.add_argument("out", type=Path)
    a = ap.parse_args()
    torch.set_num_threads(1)
    m = MeshModel.load(a.model)
    m.net.module.skip_idle(False)
    from research.probes import profile_layers as layers
    layers.randomise(m.net.module)
    rng = np.random.default_rng(0)
    rows = []
    for B in (1, 4, 16):
        codes = {b: rng.standard_normal((B, m.code_size(b))) for b in m.bands}
        inference_cache(m.net.module, True)
        on = m.decode_features(codes)
        inference_cache(m.net.module, False)
        off = m.decode_features(codes)
        lin = m.linear_features(codes)
        rows.append({"batch": B,
                     "max_rel_diff": max(float(np.abs(on[b] - off[b]).max() / np.abs(off[b]).max()) for b in m.bands),
                     "graph_part_rel": min(float(np.abs(off[b] - lin[b]).max() / np.abs(off[b]).max()) for b in m.bands)})
        print(rows[-1], flush=True)
    a.out.write_text(json.dumps({"model": str(a.model), "machine": machine_info(), "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
