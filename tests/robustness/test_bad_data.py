"""Bad data sets and inputs that are also outputs (issue 21), each against the one-line contract of
``robustness_kit``: identical meshes or one training mesh (refused by ``prepare`` and ``data check``
alike), messages that name their file, one name rule for file stems and split.json, a second
training into a running folder (named by its PID whatever the flags), an input that is also an
output (refused even with --overwrite), and a cache that only a successful command writes.
"""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import unicodedata
from pathlib import Path

import numpy as np
import pytest

from spectralmesh.io import read_mesh, write_mesh

from robustness_kit import CASES, MODULE_OF, Case, case, run_case
from robustness_kit import run as _run


def _mesh(w, i=0) -> Path:
    return sorted(w.good["data"].glob("*.ply"))[i]


def _model(w) -> str:
    return str(w.good["model"])


def _rotz(deg: float) -> np.ndarray:
    t = np.radians(deg)
    return np.array([[np.cos(t), -np.sin(t), 0.0], [np.sin(t), np.cos(t), 0.0], [0.0, 0.0, 1.0]])


def _identical_set(w, n=5) -> Path:
    """``n`` copies of one mesh, each in another pose (the same shape after alignment)."""
    d = w.root / "same"
    d.mkdir()
    m = read_mesh(_mesh(w, 0))
    for i in range(n):
        write_mesh(d / f"m{i}.ply", m.vertices @ _rotz(20.0 * i).T + np.array([i, -2.0 * i, 0.5]), m.faces)
    return d


def _one_training_mesh(w) -> Path:
    d = w.copy("data")
    doc = json.loads((d / "split.json").read_text())
    doc["val"] += doc["train"][1:]
    doc["train"] = doc["train"][:1]
    (d / "split.json").write_text(json.dumps(doc))
    return d


def _prepare(d, w, *extra) -> list[str]:
    return ["prepare", str(d), "--k", "30", "--out", str(w.root / "p"), "--quiet", *extra]


# ----------------------------------------------------------------------------- item 1: nothing to model

@case
def data_check_identical_meshes(w):
    d = _identical_set(w)
    return Case(["data", "check", str(d)], says=(str(d), "all 5 meshes are identical (after alignment)",
                                                 "nothing to model"))


@case
def prepare_identical_meshes(w):
    d = _identical_set(w)
    return Case(_prepare(d, w), out=w.root / "p", says=(str(d), "all 5 meshes are identical (after alignment)",
                                                        "nothing to model"))


@case
def data_check_one_training_mesh(w):
    d = _one_training_mesh(w)
    return Case(["data", "check", str(d)], says=(str(d / "split.json"), "train split has 1 mesh", "at least 2"))


@case
def prepare_one_training_mesh(w):
    d = _one_training_mesh(w)
    return Case(_prepare(d, w), out=w.root / "p", says=(str(d / "split.json"), "train split has 1 mesh", "at least 2"))


def _noisy_constant(shape=(6, 50, 3), noise=1e-14, seed=0) -> np.ndarray:
    """(B, N, C) features: one value per channel (the same at every vertex and in every sample),
    times 1 + ``noise`` N(0, 1): what identical training meshes give a band representation."""
    rng = np.random.default_rng(seed)
    base = rng.uniform(0.5, 1.0, (1, 1, shape[2])) * rng.choice([-1.0, 1.0], shape[2])
    return base * (1.0 + noise * rng.standard_normal(shape))


@pytest.mark.parametrize("kind", ["standardize", "minmax", "minmax_per_vertex"])
def test_normalisation_never_stretches_noise(kind):
    """Training features that differ only by rounding keep scale 1 (the old fit gave ~1e-14 and
    stretched the noise to [-1, 1]); real spreads, however small, are still fitted."""
    from spectralmesh.representations.normalize import MinMaxNormalizer, Standardizer

    make = {"standardize": Standardizer, "minmax": MinMaxNormalizer,
            "minmax_per_vertex": lambda: MinMaxNormalizer(per_vertex=True)}[kind]
    X = _noisy_constant()
    n = make().fit(X)
    assert np.all(n.scale == 1.0)
    assert np.ptp(n.forward(X), axis=0).max() < 1e-12  # noise stays noise, never [-1, 1]
    real = _noisy_constant(noise=1e-4)
    m = make().fit(real)
    assert np.all(m.scale < 1e-3) and np.abs(m.forward(real)).max() > 0.5  # a real (small) spread is fitted


# ----------------------------------------------------------------------------- item 2: messages name their file

@case
def prepare_too_few_meshes(w):
    d = w.root / "two"
    d.mkdir()
    for i in range(2):
        shutil.copy(_mesh(w, i), d)
    return Case(_prepare(d, w), out=w.root / "p", says=(str(d), "need at least 3 meshes", "got 2"))


@case
def data_ict_too_few_meshes(w):
    o = w.root / "o"
    return Case(["data", "ict", "--n", "2", "--out", str(o), "--quiet"], out=o,
                says=("--n 2", "need at least 3 meshes", "got 2"))


@case
def reconstruct_collapsed_mesh(w):
    m = read_mesh(_mesh(w, 1))
    p = w.root / "point.ply"
    write_mesh(p, np.ones_like(m.vertices) * 3.0, m.faces)
    return Case(["reconstruct", "--model", _model(w), str(p), "--out", str(w.root / "r")], out=w.root / "r",
                says=(str(p), "all vertices coincide"))


# ----------------------------------------------------------------------------- item 3: a second training

def _hold_locks(*folders: Path) -> subprocess.Popen:
    holder = subprocess.Popen([sys.executable, "-c", (
        "import sys, time; from spectralmesh.train.lock import RunLock\n"
        "for f in sys.argv[1:]: RunLock(f).acquire()\n"
        "print('locked', flush=True); time.sleep(300)"), *map(str, folders)], stdout=subprocess.PIPE, text=True)
    assert holder.stdout.readline().strip() == "locked"
    return holder


def test_second_training_names_the_running_holder(world):
    """Plain, --overwrite and --resume into a folder a live run holds: each names the PID (plain used
    to advise "--resume, --overwrite" or "not empty; pass --overwrite", both then refused)."""
    started = world.copy("model", "started")  # a run that has not finished its first epoch yet
    (started / "checkpoint.json").unlink()
    running = world.copy("model", "running")  # a run with checkpoints
    holder = _hold_locks(started, running)
    try:
        pid = f"PID {holder.pid}"
        for run, flags in [(started, []), (running, []), (started, ["--overwrite"]), (running, ["--overwrite"]),
                           (running, ["--resume"])]:
            argv = ["train"] + ([] if "--resume" in flags else [str(world.good["prep"]), "--preset", "tiny"])
            _run(world, Case(argv + ["--out", str(run), "--no-progress", *flags], says=(str(run), pid, "in use")))
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait()


# ----------------------------------------------------------------------------- item 4: one name rule

def _named_set(w, split_name: str | None = None) -> Path:
    """The good set with two meshes renamed: one with a space, one with accents stored decomposed
    (NFD, as macOS writes file names) while split.json spells it composed (NFC)."""
    d = w.copy("data")
    doc = json.loads((d / "split.json").read_text())
    stems = [_mesh(w, 0).stem, _mesh(w, 1).stem]
    new = ["my head", unicodedata.normalize("NFD", "tête")]
    for old, nn in zip(stems, new):
        (d / f"{old}.ply").rename(d / f"{nn}.ply")
    spelled = {stems[0]: split_name or "my head", stems[1]: unicodedata.normalize("NFC", "tête")}
    for s in ("train", "val", "test"):
        doc[s] = [spelled.get(x, x) for x in doc[s]]
    (d / "split.json").write_text(json.dumps(doc, ensure_ascii=False))
    return d


@case
def data_check_names_with_space_and_accents(w):
    return Case(["data", "check", str(_named_set(w))], rc=0)


def test_prepare_names_with_space_and_accents(world):  # (not a doc row: its last line holds a timing)
    p = world.root / "p"

    def check():
        names = json.loads((p / "prepared.json").read_text())["names"]
        assert "my head" in names and unicodedata.normalize("NFC", "tête") in names

    _run(world, Case(_prepare(_named_set(world), world), rc=0, out=p, check=check))


@case
def data_check_split_name_with_trailing_space(w):
    d = _named_set(w, "my head ")
    return Case(["data", "check", str(d)], says=(str(d / "split.json"), "'my head '", "white space"))


@case
def prepare_split_name_with_trailing_space(w):
    d = _named_set(w, "my head ")
    return Case(_prepare(d, w), out=w.root / "p", says=(str(d / "split.json"), "'my head '", "white space"))


def test_data_check_and_prepare_say_the_same(world):
    """The refusal of a split.json name is one line from one rule: word for word the same in both."""
    said = []
    for name in ("data_check_split_name_with_trailing_space", "prepare_split_name_with_trailing_space"):
        said.append(_run(world, CASES[name](world)).said)
        shutil.rmtree(world.root / "data")
    assert said[0] == said[1]


# ----------------------------------------------------------------------------- item 5: an input is never an output

def _folder_with(w, names: list[str]) -> Path:
    """A folder D holding good meshes under the given names."""
    d = w.root / "D"
    d.mkdir(exist_ok=True)
    for i, n in enumerate(names):
        shutil.copy(_mesh(w, i), d / n)
    return d


@case
def reconstruct_input_is_an_output(w):
    d = _folder_with(w, ["A.ply", "A_rec.ply"])
    return Case(["reconstruct", "--model", _model(w), str(d / "A.ply"), str(d / "A_rec.ply"), "--out", str(d),
                 "--overwrite"], says=(str(d / "A_rec.ply"), "is an input", "even with --overwrite"))


@pytest.mark.parametrize("how", ["relative", "symlink", "hardlink"])
def test_reconstruct_input_is_an_output_by_another_path(world, how):
    d = _folder_with(world, ["A.ply", "A_rec.ply"])
    if how == "relative":  # the cwd is the world: --out D, the inputs by another relative spelling
        out, inputs = "D", ["./D/../D/A.ply", str(d / "A_rec.ply")]
    elif how == "hardlink":  # the input B.ply is the same file as the output A_rec.ply
        (world.root / "B.ply").hardlink_to(d / "A_rec.ply")
        out, inputs = str(d), [str(d / "A.ply"), str(world.root / "B.ply")]
    else:
        (world.root / "L").symlink_to(d, target_is_directory=True)
        out, inputs = str(world.root / "L"), [str(d / "A.ply"), str(d / "A_rec.ply")]
    _run(world, Case(["reconstruct", "--model", _model(world), *inputs, "--out", out, "--overwrite"],
                     says=("A_rec.ply", "is an input")))


@case
def interpolate_input_is_an_output(w):
    d = _folder_with(w, ["interp_beta0.00_alpha0.00.ply", "b.ply"])
    a = d / "interp_beta0.00_alpha0.00.ply"
    return Case(["interpolate", "--model", _model(w), str(a), str(d / "b.ply"), "--steps", "2", "--out", str(d),
                 "--overwrite"], says=(str(a), "is an input"))


@case
def transfer_input_is_an_output(w):
    d = _folder_with(w, ["a.ply", "a_with_x_detail.ply", "x.ply"])
    return Case(["transfer", "--model", _model(w), "--shape", str(d / "a.ply"), str(d / "a_with_x_detail.ply"),
                 "--detail", str(d / "x.ply"), "--out", str(d), "--overwrite"],
                says=(str(d / "a_with_x_detail.ply"), "is an input"))


@case
def sample_base_is_an_output(w):
    d = _folder_with(w, ["sample_000.ply"])
    return Case(["sample", "--model", _model(w), "--band", "high", "--base", str(d / "sample_000.ply"), "--n", "2",
                 "--out", str(d), "--overwrite"], says=(str(d / "sample_000.ply"), "is an input"))


@case
def prepare_into_its_data_set(w):
    d = w.copy("data")
    return Case(["prepare", str(d), "--k", "30", "--out", str(d), "--overwrite", "--quiet"],
                says=(str(d), "is an input", "even with --overwrite"))


# ----------------------------------------------------------------------------- item 6: the cache

@case
def prepare_failing_late_writes_no_cache(w):
    """A directory where a prepared file goes, with --overwrite: refused before any work (it used to
    fail after the basis had been written to the cache, naming a staging path)."""
    o = w.root / "p"
    (o / "features.safetensors").mkdir(parents=True)
    return Case(["prepare", str(w.good["data"]), "--k", "30", "--out", str(o), "--overwrite", "--quiet"], out=o,
                says=(str(o / "features.safetensors"), "is a directory"))


def test_prepare_no_cache(world):  # (not a doc row: its last line holds a timing)
    o = world.root / "p"

    def check():
        assert (o / "prepared.json").is_file()
        assert not [p for p in (world.root / "cache").rglob("*") if p.is_file()], "--no-cache wrote to the cache"

    _run(world, Case(["prepare", str(world.good["data"]), "--k", "30", "--out", str(o), "--no-cache", "--quiet"],
                     rc=0, out=o, check=check))


def test_cache_written_only_on_success_and_atomically(tmp_path):
    from spectralmesh.cache import deferred_writes, store

    def writer(text):
        return lambda p: Path(p).write_text(text)

    with pytest.raises(RuntimeError):
        with deferred_writes():
            store(tmp_path / "a.txt", writer("a"))
            assert not (tmp_path / "a.txt").exists()  # held back while the command runs
            raise RuntimeError("the command failed")
    assert not list(tmp_path.iterdir())
    with deferred_writes(commit=False):
        store(tmp_path / "b.txt", writer("b"))
    assert not list(tmp_path.iterdir())
    with deferred_writes():
        with deferred_writes():  # an inner block hands its entries to the outer one
            store(tmp_path / "c.txt", writer("c"))
        assert not (tmp_path / "c.txt").exists()
    assert (tmp_path / "c.txt").read_text() == "c"

    def dies(p):  # a writer killed half-way leaves neither a partial entry nor a temporary
        Path(p).write_text("half")
        raise OSError("disk full")

    assert store(tmp_path / "d.txt", dies) is False
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.txt"]
    os.chmod(tmp_path, 0o500)
    try:
        if not os.access(tmp_path, os.W_OK):  # (root ignores the mode)
            assert store(tmp_path / "e.txt", writer("e")) is False
    finally:
        os.chmod(tmp_path, 0o700)


# ----------------------------------------------------------------------------- every named case

@pytest.mark.parametrize("name", sorted(n for n in CASES if MODULE_OF[n] == __name__))
def test_case(world, name):
    run_case(world, name)
