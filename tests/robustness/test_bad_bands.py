"""Bad input to the n-band options (issue 22, item 1): ``prepare --bands/--band-repr``, ``transfer
--bands``, ``interpolate --weights``, ``evaluate --ks/--bands``. Each case is one line naming the
option and the problem, exit 2, nothing outside --out changed; good runs (exit 0) check their result."""
from __future__ import annotations

import json

import pytest

from robustness_kit import CASES, MODULE_OF, Case, case, run_case
from robustness_kit import run as _run


def _prepare(w, *opts):
    return ["prepare", str(w.good["data"]), "--out", str(w.root / "p"), "--quiet", *opts]


def _meshes(w, n=2):
    return [str(p) for p in sorted(w.good["data"].glob("*.ply"))[:n]]


@case
def prepare_bands_descending(w):
    return Case(_prepare(w, "--bands", "20,10"), says=("--bands", "strictly ascending"), out=w.root / "p")


@case
def prepare_bands_not_numbers(w):
    return Case(_prepare(w, "--bands", "10,mid"), says=("--bands", "'10,mid'"), out=w.root / "p")


@case
def prepare_bands_and_k(w):
    return Case(_prepare(w, "--bands", "10,20", "--k", "20"), says=("--bands", "not both"), out=w.root / "p")


@case
def prepare_bands_with_k_auto(w):
    return Case(_prepare(w, "--bands", "10,20", "--k", "auto"), says=("--bands", "not both"), out=w.root / "p")


@case
def prepare_bands_single(w):
    return Case(_prepare(w, "--bands", "10,20", "--single", "euclidean"), says=("--single", "--bands"),
                out=w.root / "p")


@case
def prepare_bands_beyond_vertex_count(w):
    return Case(_prepare(w, "--bands", "10,20000"), says=("--bands 10,20000", "vertex count"), out=w.root / "p")


@case
def prepare_band_repr_unknown_band(w):
    return Case(_prepare(w, "--bands", "10,20", "--band-repr", "mid2=euclidean"),
                says=("--band-repr", "'mid2'", "high, mid, low"), out=w.root / "p")


@case
def prepare_band_repr_unknown_representation(w):
    return Case(_prepare(w, "--bands", "10,20", "--band-repr", "mid=nope"), says=("--band-repr mid=nope", "dr_norm"),
                out=w.root / "p")


@case
def prepare_band_repr_not_a_pair(w):
    return Case(_prepare(w, "--band-repr", "mid"), says=("--band-repr", "NAME=REPRESENTATION"), out=w.root / "p")


@case
def prepare_band_repr_disagrees_with_high(w):
    return Case(_prepare(w, "--high", "dr_norm", "--band-repr", "high=euclidean"),
                says=("--high dr_norm", "--band-repr high=euclidean", "disagree"), out=w.root / "p")


@case
def prepare_three_bands(w):
    out = w.root / "p"

    def check():
        meta = json.loads((out / "prepared.json").read_text())
        assert [(b["name"], b["representation"], b["k_start"], b["k_stop"]) for b in meta["bands"]] == [
            ("high", "dr_norm", 20, None), ("mid", "euclidean_std", 10, 20), ("low", "euclidean_std", 0, 10)]

    return Case(_prepare(w, "--bands", "10,20", "--band-repr", "high=dr_norm"), rc=0, out=out, check=check)


@case
def transfer_bands_unknown(w):
    return Case(["transfer", "--model", str(w.good["model3"]), "--shape", _meshes(w, 1)[0], "--detail",
                 _meshes(w)[1], "--bands", "fine", "--out", str(w.root / "t")],
                says=("--bands", "no band 'fine'", "high, mid, low"), out=w.root / "t")


@case
def transfer_bands_all(w):
    return Case(["transfer", "--model", str(w.good["model3"]), "--shape", _meshes(w, 1)[0], "--detail",
                 _meshes(w)[1], "--bands", "low,mid,high", "--out", str(w.root / "t")],
                says=("--bands", "not all"), out=w.root / "t")


@case
def transfer_bands_mid_of_two_band_model(w):
    return Case(["transfer", "--model", str(w.good["model"]), "--shape", _meshes(w, 1)[0], "--detail",
                 _meshes(w)[1], "--bands", "mid", "--out", str(w.root / "t")],
                says=("--bands", "no band 'mid'", "high, low"), out=w.root / "t")


@case
def transfer_bands_mid_high(w):
    out = w.root / "t"

    def check():
        assert len(list(out.glob("*_detail.ply"))) == 1

    return Case(["transfer", "--model", str(w.good["model3"]), "--shape", _meshes(w, 1)[0], "--detail",
                 _meshes(w)[1], "--bands", "mid,high", "--out", str(out)], rc=0, out=out, check=check)


def _interp(w, *opts, model="model3"):
    return ["interpolate", "--model", str(w.good[model]), *_meshes(w), "--out", str(w.root / "i"), *opts]


@case
def interpolate_weights_unknown_band(w):
    return Case(_interp(w, "--weights", "fine=0.5"), says=("--weights", "no band 'fine'"), out=w.root / "i")


@case
def interpolate_weights_above_one(w):
    return Case(_interp(w, "--weights", "mid=1.5"), says=("--weights", "mid", "[0, 1]"), out=w.root / "i")


@case
def interpolate_weights_not_a_pair(w):
    return Case(_interp(w, "--weights", "0.5"), says=("--weights", "NAME=WEIGHT"), out=w.root / "i")


@case
def interpolate_weights_with_render(w):
    return Case(_interp(w, "--weights", "mid=1", "--render"), says=("--render", "--weights"), out=w.root / "i")


@case
def interpolate_weights_per_band(w):
    out = w.root / "i"

    def check():
        assert sorted(p.name for p in out.iterdir()) == ["interp_high0.00_mid0.50_low0.00.ply",
                                                         "interp_high1.00_mid1.00_low1.00.ply"]

    return Case(_interp(w, "--weights", "mid=0.5", "--weights", "low=1,mid=1,high=1"), rc=0, out=out, check=check)


@case
def edit_band_unknown_of_three(w):
    return Case(["edit", "--model", str(w.good["model3"]), _meshes(w, 1)[0], "--band", "fine", "--add", "0=1",
                 "--out", str(w.root / "e")], says=("--band 'fine'", "high, mid, low"), out=w.root / "e")


def _evaluate(w, *opts):
    return ["evaluate", str(w.good["data"]), "--out", str(w.root / "ev"), "--quiet", *opts]


@case
def evaluate_ks_and_bands(w):
    return Case(_evaluate(w, "--ks", "10,20", "--bands", "10"), says=("--ks", "not both"), out=w.root / "ev")


@case
def evaluate_ks_with_variants(w):
    return Case(_evaluate(w, "--ks", "10,20", "--variants", "ours"), says=("--variants", "--ks"), out=w.root / "ev")


@case
def evaluate_ks_repeated(w):
    return Case(_evaluate(w, "--ks", "10,10"), says=("--ks", "strictly ascending"), out=w.root / "ev")


@case
def evaluate_bands_repeated_set(w):
    return Case(_evaluate(w, "--bands", "10", "10"), says=("--bands", "given twice"), out=w.root / "ev")


@case
def evaluate_variants_only_commas(w):
    return Case(_evaluate(w, "--variants", ","), says=("--variants", "names no variant"), out=w.root / "ev")


@case
def evaluate_variants_empty(w):
    return Case(_evaluate(w, "--variants", ""), says=("--variants", "names no variant"), out=w.root / "ev")


@case
def evaluate_no_reference_without_ks(w):
    return Case(_evaluate(w, "--no-reference"), says=("--no-reference", "--ks"), out=w.root / "ev")


@case
def evaluate_bands_into_the_data_set(w):
    d = w.copy("data")
    return Case(["evaluate", str(d), "--out", str(d), "--bands", "10", "--quiet"], says=(str(d),), out=None)


@pytest.mark.parametrize("name", sorted(n for n in CASES if MODULE_OF[n] == __name__))
def test_case(world, name):
    run_case(world, name)


@pytest.mark.parametrize("value", ["", ",", "10,,20", "-5", "0,10", "1.5"])
def test_prepare_bad_bands_value(world, value):
    _run(world, Case(_prepare(world, "--bands", value), says=("--bands",), out=world.root / "p"))
