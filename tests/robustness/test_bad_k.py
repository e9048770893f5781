"""Bad input to ``prepare --k auto`` and ``spectrum FOLDER`` (issue 22, item 2): each case is one line
naming the option and the problem, exit 2, nothing outside --out changed; one good run (exit 0)."""
from __future__ import annotations

import json

import pytest

from robustness_kit import CASES, MODULE_OF, Case, case, run_case
from robustness_kit import run as _run


def _prepare(w, *opts, data=None):
    return ["prepare", str(data or w.good["data"]), "--out", str(w.root / "p"), "--quiet", *opts]


@case
def prepare_k_energy_above_one(w):
    return Case(_prepare(w, "--k", "auto", "--k-energy", "1.5"), says=("--k-energy 1.5", "strictly between 0 and 1"),
                out=w.root / "p")


@case
def prepare_k_criterion_unknown(w):
    return Case(_prepare(w, "--k", "auto", "--k-criterion", "nope"),
                says=("--k-criterion 'nope'", "energy, knee, validated"), out=w.root / "p")


@case
def prepare_k_max_zero(w):
    return Case(_prepare(w, "--k", "auto", "--k-max", "0"), says=("--k-max", "'0'"), out=w.root / "p")


@case
def prepare_k_max_above_vertex_count(w):
    return Case(_prepare(w, "--k", "auto", "--k-max", "20000"), says=("--k-max 20000", "vertex count"),
                out=w.root / "p")


@case
def prepare_k_auto_single(w):
    return Case(_prepare(w, "--k", "auto", "--single", "euclidean"), says=("--k auto", "--single"), out=w.root / "p")


@case
def prepare_k_criterion_without_auto(w):
    return Case(_prepare(w, "--k", "30", "--k-criterion", "knee"), says=("--k-criterion", "only with --k auto"),
                out=w.root / "p")


@case
def prepare_k_energy_for_knee(w):
    return Case(_prepare(w, "--k", "auto", "--k-criterion", "knee", "--k-energy", "0.9"),
                says=("--k-energy", "not an option of --k-criterion knee"), out=w.root / "p")


@case
def prepare_k_energy_not_reached(w):
    return Case(_prepare(w, "--k", "auto", "--k-max", "3", "--k-energy", "0.999"),
                says=("--k-energy 0.999", "k = 3", "raise --k-max"), out=w.root / "p")


@case
def prepare_k_validated_without_val(w):
    d = w.copy("data")
    split = json.loads((d / "split.json").read_text())
    split["train"] += split["val"]
    split["val"] = []
    (d / "split.json").write_text(json.dumps(split))
    return Case(_prepare(w, "--k", "auto", "--k-criterion", "validated", "--k-max", "10", data=d),
                says=("validated", "validation split is empty"), out=w.root / "p")


@case
def prepare_k_auto_energy(w):
    out = w.root / "p"

    def check():
        meta = json.loads((out / "prepared.json").read_text())
        ch = meta["k_choice"]
        assert ch["criterion"] == "energy" and meta["k"] == ch["k"] <= 30 and len(ch["curve"]["energy"]) == 30
        assert ch["curve"]["energy"][ch["k"] - 1] >= 0.9 and meta["provenance"]["k_choice"]["energy"] == 0.9

    return Case(_prepare(w, "--k", "auto", "--k-max", "30", "--k-energy", "0.9"), rc=0, out=out, check=check)


@case
def prepare_k_steps_for_knee(w):
    return Case(_prepare(w, "--k", "auto", "--k-criterion", "knee", "--k-steps", "3"),
                says=("--k-steps", "not an option of --k-criterion knee"), out=w.root / "p")


@case
def prepare_k_preset_unknown(w):
    return Case(_prepare(w, "--k", "auto", "--k-criterion", "validated", "--k-preset", "nope"),
                says=("--k-preset 'nope'", "unknown preset"), out=w.root / "p")


@case
def prepare_k_sweep_above_k_max(w):
    return Case(_prepare(w, "--k", "auto", "--k-criterion", "validated", "--k-sweep", "5,3000", "--k-max", "20"),
                says=("--k-sweep", "3000", "--k-max 20"), out=w.root / "p")


@case
def prepare_k_validated_sweep(w):
    out = w.root / "p"

    def check():
        ch = json.loads((out / "prepared.json").read_text())["k_choice"]
        assert ch["criterion"] == "validated" and ch["options"]["sweep"] == [5, 10] and ch["k"] in (5, 10)
        assert ch["options"]["preset"] == "pca"

    return Case(_prepare(w, "--k", "auto", "--k-criterion", "validated", "--k-sweep", "5,10", "--k-preset", "pca"),
                rc=0, out=out, check=check)


@case
def spectrum_folder_with_dataset(w):
    return Case(["spectrum", str(w.good["prep"]), "--dataset", str(w.good["data"]), "--out", str(w.root / "s")],
                says=(str(w.good["prep"]), "given alone"), out=w.root / "s")


@case
def spectrum_k_energy_above_one(w):
    return Case(["spectrum", str(w.good["prep"]), "--k-energy", "1.5", "--out", str(w.root / "s")],
                says=("--k-energy 1.5", "strictly between 0 and 1"), out=w.root / "s")


@pytest.mark.parametrize("name", sorted(n for n in CASES if MODULE_OF[n] == __name__))
def test_case(world, name):
    run_case(world, name)


@pytest.mark.parametrize("value", ["abc", "nan", "0", "1", "-0.5"])
def test_prepare_bad_k_energy(world, value):
    _run(world, Case(_prepare(world, "--k", "auto", "--k-energy", value), says=("--k-energy",), out=world.root / "p"))


@pytest.mark.parametrize("value", ["auto5", "", "-1", "1.5"])
def test_prepare_bad_k_value(world, value):
    _run(world, Case(_prepare(world, "--k", value), says=("--k",), out=world.root / "p"))
