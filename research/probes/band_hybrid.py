"""A trained band beside a band kept at its closed-form start, scored (issue 27: per-band selection, a probe).

Model selection (spectralmesh.train.selection) keeps one epoch for the whole model, and an epoch is
eligible only when no band is worse on validation than at the start. At n = 2,550 the low band's
graph path improves on validation while the high band's gets worse every epoch, so the start is
kept. This script builds the model that a per-band choice would ship: the parameters of the bands
named by ``--trained`` (encoder, decoder, linear path) from the run's last checkpoint, every other
band's from its ``weights.safetensors`` (the kept start), and scores it exactly as the learning
curve scores a model (validation and train L1 per band, test L1 / DAME* / |Δθ|, band swaps).

    python -m research.probes.band_hybrid RUN PREPARED DATA OUT_RUN OUT.json --trained low

RUN must have kept its start (selected epoch 0) and hold its last checkpoint. OUT_RUN is a new model
directory (a copy of RUN's files with the merged weights). The figures in docs/evaluation.md
("Per band: the low band's network beats its closed form at n = 2,550") came from this script.
"""
import argparse
import json
import shutil
import sys
from pathlib import Path

import torch

from research.scores import score_model
from spectralmesh.io.files import write_json
from spectralmesh.prepared import split_names
from spectralmesh.train.artefact import read_config, write_config
from spectralmesh.train.checkpoint import atomic_save_tensors, load_tensors
from spectralmesh.train.distributed import machine_line

p = argparse.ArgumentParser()
p.add_argument("run")
p.add_argument("prepared")
p.add_argument("data")
p.add_argument("out_run")
p.add_argument("out_json")
p.add_argument("--trained", default="low", help="comma-separated bands taken from the last checkpoint")
a = p.parse_args()
run, out = Path(a.run), Path(a.out_run)
trained = [b for b in a.trained.split(",") if b]
cfg = read_config(run)
if cfg.get("training", {}).get("selected_epoch") != 0:
    sys.exit(f"{run}: selected epoch {cfg.get('training', {}).get('selected_epoch')}, not its start")
ck = json.loads((run / "checkpoint.json").read_text())
last = {k[len("model/"):]: v for k, v in load_tensors(run / ck["tensors"]).items() if k.startswith("model/")}
start = load_tensors(run / "weights.safetensors")
bands = sorted({k.split(".")[1] for k in start})
bad = [b for b in trained if b not in bands]
if bad:
    sys.exit(f"--trained: no band {bad[0]!r} (bands: {', '.join(bands)})")
merged = {k: (last[k] if k.split(".")[1] in trained else v) for k, v in start.items()}
moved = sum(int(not torch.equal(merged[k], start[k])) for k in start)
if out.exists():
    sys.exit(f"{out}: exists")
shutil.copytree(run, out, ignore=shutil.ignore_patterns("checkpoint*"))
atomic_save_tensors(out / "weights.safetensors", merged, metadata={"epoch": str(ck["epoch"])})
cfg["training"]["hybrid"] = {"trained_bands": trained, "from_epoch": ck["epoch"], "other_bands": "start (epoch 0)"}
write_config(out, {k: v for k, v in cfg.items() if k not in ("format", "version")})
doc = {"run": str(run), "n_train": len(split_names(a.prepared, "train")), "trained_bands": trained, "from_epoch": ck["epoch"], "tensors_moved": moved,
       "machine": machine_line(), **score_model(out, a.prepared, a.data)}
write_json(a.out_json, doc)
t, s = doc["test"], doc["swap"]
print(f"hybrid ({','.join(trained)} from epoch {ck['epoch']}, the rest at the start): test L1 {t['l1_x1e3']:.4f} "
      f"DAME* {t['dame_x1e2']:.4f} tau {s['detail_transferred']:.4f}; band L1 {doc['band_l1']}")
