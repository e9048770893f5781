"""Model selection (issue 27): the model directory holds the best validation state, the start included."""
from __future__ import annotations

import csv
import json

import pytest
import torch
from safetensors.torch import load_file

from spectralmesh.errors import SpectralMeshError
from spectralmesh.train import train
from spectralmesh.train.selection import BEST, LAST, Selection


def test_selection_rule_by_hand():
    s = Selection.begin(0, {"low": 2.0, "high": 0.1})
    assert (s.criterion, s.epoch, s.objective) == (BEST, 0, 1.0)
    # the low band better by 10 %, the high band worse: not eligible, whatever the sum says
    assert not s.consider(1, {"low": 1.0, "high": 0.1001})
    # both better: J = (1.8/2 + 0.09/0.1) / 2 = 0.9
    assert s.consider(2, {"low": 1.8, "high": 0.09})
    assert s.epoch == 2 and s.objective == pytest.approx(0.9)
    # the high band counts as much as the low one although its L1 is 20x smaller (ratios, not a sum)
    assert s.consider(3, {"low": 1.99, "high": 0.05})  # J = (0.995 + 0.5) / 2 = 0.7475
    assert s.epoch == 3
    # a tie keeps the earlier epoch; NaN is never eligible
    assert not s.consider(4, {"low": 1.99, "high": 0.05})
    assert not s.consider(5, {"low": float("nan"), "high": 0.01})
    assert s.epoch == 3 and s.val == {"low": 1.99, "high": 0.05}
    back = Selection.from_dict(json.loads(json.dumps(s.to_dict())), "x")
    assert back == s
    with pytest.raises(SpectralMeshError, match="no validation L1 for band 'high'"):
        s.consider(6, {"low": 1.0})


def test_without_validation_the_last_epoch_is_kept():
    s = Selection.begin(0, {})
    assert s.criterion == LAST
    assert s.consider(1, {}) and s.consider(2, {}) and s.epoch == 2


def test_stored_selection_checked():
    with pytest.raises(SpectralMeshError, match="checkpoint.json: 'selection' is not a model selection"):
        Selection.from_dict({"epoch": 1}, "run/checkpoint.json")
    with pytest.raises(SpectralMeshError, match="unknown model selection criterion"):
        Selection.from_dict({"criterion": "luck", "epoch": 1}, "run/checkpoint.json")


def _weights(run):
    return load_file(str(run / "weights.safetensors"))


def test_a_run_that_only_hurts_ships_its_start_bit_for_bit(prepared8, tmp_path, hierarchy_cache):
    """The quick preset's linear path trained at the networks' rate (linear_lr=1) erases its PCA
    start in a step: every epoch is worse on validation, so the model is the start, bit for bit."""
    kw = dict(preset="quick", seed=0, progress=False, cache_dir=hierarchy_cache, precision="fp32",
              hidden=(8, 16, 16, 16), arch_options={"n_basis": 8},
              linear_basis="features")  # this bare prepared folder has no aligned meshes
    train(prepared8, tmp_path / "start", epochs=0, **kw)
    res = train(prepared8, tmp_path / "hurt", epochs=2, linear_lr=1.0, **kw)
    rows = list(csv.DictReader(open(tmp_path / "hurt" / "losses.csv")))
    cfg = json.loads((tmp_path / "hurt" / "config.json").read_text())
    start = cfg["selection"]["start"]
    assert len(rows) == 2 and [r["selected_epoch"] for r in rows] == ["0", "0"]
    assert all(float(r["val_l1_low"]) > start["low"] or float(r["val_l1_high"]) > start["high"] for r in rows)
    assert cfg["training"]["selected_epoch"] == 0 and cfg["selection"]["epoch"] == 0
    a, b = _weights(tmp_path / "start"), _weights(tmp_path / "hurt")
    assert a.keys() == b.keys()
    for k in a:
        assert torch.equal(a[k], b[k]), k
    # the checkpoint still holds the last state (to resume), which differs from the start
    last = load_file(str(next((tmp_path / "hurt").glob("checkpoint-*.safetensors"))))
    assert not torch.equal(last["model/linear.low.dec.weight"], a["linear.low.dec.weight"])
    # the training codes' statistics are those of the start, as in the untrained run
    ca, cb = load_file(str(tmp_path / "start" / "codes.safetensors")), load_file(str(tmp_path / "hurt" / "codes.safetensors"))
    for k in ca:
        assert torch.equal(ca[k], cb[k]), k
    assert res.epochs_done == 2


def test_a_run_that_learns_selects_its_best_epoch(prepared8, tmp_path, hierarchy_cache):
    """The tiny preset starts from random weights: training helps, and the selected epoch is the
    one of the smallest mean validation ratio among the eligible ones, recomputed from losses.csv."""
    res = train(prepared8, tmp_path / "run", preset="tiny", epochs=6, seed=0, progress=False, cache_dir=hierarchy_cache)
    rows = list(csv.DictReader(open(tmp_path / "run" / "losses.csv")))
    cfg = json.loads((tmp_path / "run" / "config.json").read_text())
    start = cfg["selection"]["start"]
    best, best_j = 0, 1.0
    for r in rows:
        v = {b: float(r[f"val_l1_{b}"]) for b in start}
        if all(v[b] <= start[b] for b in start):
            j = sum(v[b] / start[b] for b in start) / len(start)
            if j < best_j:
                best, best_j = int(r["epoch"]), j
    assert best > 0, "training the random start should help on validation"
    assert cfg["training"]["selected_epoch"] == best == int(rows[-1]["selected_epoch"])
    assert cfg["selection"]["objective"] == pytest.approx(best_j)
    from safetensors import safe_open

    with safe_open(str(tmp_path / "run" / "weights.safetensors"), "pt") as f:
        assert f.metadata()["epoch"] == str(best)
    assert res.epochs_done == 6


def test_the_linear_maps_stay_frozen_without_linear_lr(prepared8, tmp_path, hierarchy_cache):
    """With ``linear_lr`` 0 (the quick preset) training moves the graph networks and the gate, never
    the linear path's maps: the last state's maps equal the closed-form start bit for bit."""
    kw = dict(preset="quick", seed=0, progress=False, cache_dir=hierarchy_cache, precision="fp32",
              hidden=(8, 16, 16, 16), arch_options={"n_basis": 8}, linear_basis="features")
    train(prepared8, tmp_path / "start", epochs=0, **kw)
    train(prepared8, tmp_path / "run", epochs=1, **kw)
    start = _weights(tmp_path / "start")
    last = load_file(str(next((tmp_path / "run").glob("checkpoint-*.safetensors"))))
    maps = [k for k in start if k.startswith("linear.") and k.split(".")[2] in ("enc", "dec")]
    assert len(maps) == 8  # weight and bias of enc and dec, two bands
    for k in maps:
        assert torch.equal(last[f"model/{k}"], start[k]), k
    moved = [k for k in start if k.startswith("decoders.") and not torch.equal(last[f"model/{k}"], start[k])]
    assert moved, "the graph decoders should have trained"
