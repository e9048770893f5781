"""The studio's decode with and without the small-inference sparse products, alternated in one
process (issue 28, item 3; BENCHMARKS.md "Sparse sums at small-batch inference").

Builds the ``quick`` model of a prepared directory as ``spectralmesh train`` does, gives every block
random non-zero weights (a trained model's cost), switches the inference cache on, and decodes one
code through both decoders (batch 1, 1 thread, ``inference_mode``) in rounds that alternate

* ``sparse``: the default; a transposed layer's slot rows and the up residual summed as sparse
  products of cached matrices (``VCConvTranspose.scatter_sum``, ``ResidualUp.weight_matrix``);
* ``index_add``: the same layers with the small path off (``_PairLayer.small_inference`` -> False),
  the per-bucket ``index_add_`` that training runs.

Alternating in one process is what makes the two comparable on a machine whose speed moves by
half within minutes. Writes the medians, every round's medians and the largest difference of the
two outputs to JSON:

    python -m research.probes.decode_sparse_ab PREPARED OUT.json [--rounds 12] [--per-round 10]
"""
import argparse
import json
import statistics
import time
from pathlib import Path

import torch

from spectralmesh.bench.common import machine_info
from spectralmesh.nn import vcconv
from spectralmesh.nn.inference import inference_cache


def build(prep: Path):
    """The ``quick`` model with random non-zero weights (research/probes/profile_layers.py), inference cache on."""
    from research.probes import profile_layers as layers
    model = layers.build(prep)
    model.eval()
    inference_cache(model)
    return model


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("prepared", type=Path)
    ap.add_argument("out", type=Path)
    ap.add_argument("--rounds", type=int, default=12)
    ap.add_argument("--per-round", type=int, default=10)
    a = ap.parse_args()
    torch.set_num_threads(1)
    decoders = list(build(a.prepared).decoders.values())
    small = vcconv._PairLayer.small_inference
    arms = {"sparse": small, "index_add": lambda self, x: False}

    def decode():
        with torch.inference_mode():
            outs = []
            for d in decoders:
                x = torch.linspace(-1, 1, d.blocks[0].conv.n_in * d.blocks[0].conv.c_in).view(
                    d.blocks[0].conv.n_in, 1, d.blocks[0].conv.c_in)
                for blk in d.blocks:
                    x = blk(x)
                outs.append(x)
            return torch.cat([o.reshape(-1) for o in outs])

    outputs, times, rounds = {}, {n: [] for n in arms}, []
    try:
        for n, fn in arms.items():
            vcconv._PairLayer.small_inference = fn
            outputs[n] = decode()
        for _ in range(a.rounds):
            row = {}
            for n, fn in arms.items():
                vcconv._PairLayer.small_inference = fn
                decode()
                ts = []
                for _ in range(a.per_round):
                    t0 = time.perf_counter()
                    decode()
                    ts.append(time.perf_counter() - t0)
                times[n] += ts
                row[n] = round(statistics.median(ts) * 1e3, 2)
            rounds.append(row)
    finally:
        vcconv._PairLayer.small_inference = small
    ref = outputs["index_add"]
    doc = {"machine": machine_info(), "threads": 1, "batch": 1,
           "median_ms": {n: round(statistics.median(t) * 1e3, 2) for n, t in times.items()},
           "max_rel_diff": float((outputs["sparse"] - ref).abs().max() / ref.abs().max()),
           "rounds_ms": rounds}
    doc["ratio"] = round(doc["median_ms"]["sparse"] / doc["median_ms"]["index_add"], 3)
    a.out.write_text(json.dumps(doc, indent=1))
    print(json.dumps({k: v for k, v in doc.items() if k != "rounds_ms"}))


if __name__ == "__main__":
    main()
