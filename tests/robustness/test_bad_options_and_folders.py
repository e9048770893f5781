"""Bad option combinations and model folders that disagree with themselves: the n-band and k
options, silent fallbacks, bench --json outputs and cache entries. Each case is exit 2 with one line naming the option or file
and the problem (or exit 0 with a checked result), nothing outside --out changed (``robustness_kit``).

- ``bench ... --json``: checked before the benchmark runs, for every bench: a folder, an existing
  file without ``--overwrite``, a file the benchmark reads (an input is never an output);
- options that did nothing: ``--k-steps`` with the closed-form ``--k-preset pca``, ``interpolate
  --steps`` with ``--weights``; ``train --arch NET`` on a preset that trains nothing;
- messages that named the wrong thing: ``--bands -5,50``, ``--bands N`` (not ``--k``),
  ``--arch linear`` / ``--no-linear-path`` (not the Python keyword), ``edit --set`` / ``--add``;
- a model directory whose files disagree (band edges of pipeline.json, prepared.json and
  config.json; code statistics of one band missing; a basis shorter than the band edges; a band
  table with a gap): refused when the model is loaded, naming the files;
- a cache entry that cannot be read is named when it is rebuilt.
"""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from robustness_kit import CASES, MODULE_OF, Case, case, run_case
from robustness_kit import run as _run

from spectralmesh.cli.bench import BENCH_MODULES


def _meshes(w, n=2) -> list[str]:
    return [str(p) for p in sorted(w.good["data"].glob("*.ply"))[:n]]


def _prepare(w, *opts):
    return ["prepare", str(w.good["data"]), "--out", str(w.root / "p"), "--quiet", *opts]


def _train(w, *opts):
    return ["train", str(w.good["prep"]), "--out", str(w.root / "t"), "--no-progress", *opts]


# ----------------------------------------------------------------------------- bench --json

@case
def bench_json_over_a_data_set_manifest(w):
    d = w.copy("data")
    return Case(["bench", "io", "--quick", "--threads", "1", "--json", str(d / "manifest.json")],
                says=(str(d / "manifest.json"), "exists already", "--overwrite"))


@case
def bench_json_is_a_folder(w):
    (w.root / "j").mkdir()
    return Case(["bench", "io", "--quick", "--threads", "1", "--json", str(w.root / "j")],
                says=("--json", "is a directory"))


@case
def bench_json_is_the_benchmarks_input(w):
    d = w.copy("data")
    return Case(["bench", "io", "--quick", "--threads", "1", "--dataset", str(d), "--overwrite", "--json",
                 str(d / "split.json")], says=(str(d / "split.json"), "is an input", "--json"))


@case
def bench_figure_exists(w):
    (w.root / "f.png").write_bytes(b"png")
    return Case(["bench", "datagen", "--quick", "--figure", str(w.root / "f.png"), "--json", str(w.root / "b.json")],
                says=(str(w.root / "f.png"), "exists already"))


@case
def bench_figure_and_json_one_file(w):
    return Case(["bench", "datagen", "--quick", "--figure", str(w.root / "f.png"), "--json", str(w.root / "f.png")],
                says=("--figure", "--json", "the same file"))


@case
def bench_json_is_the_studio_model(w):
    m = w.copy("model")
    return Case(["bench", "studio", "--quick", "--model", str(m), "--overwrite", "--json", str(m / "config.json")],
                says=(str(m / "config.json"), "is an input", "--json"))


@pytest.mark.parametrize("bench", BENCH_MODULES + ["all"])
@pytest.mark.parametrize("how", ["exists", "folder"])
def test_bench_json_refused_before_the_run(world, bench, how):
    """Every bench: ``--json`` over an existing file (no --overwrite) or a folder fails at once."""
    target = world.root / "b.json"
    if how == "exists":
        target.write_text("[]\n")
    else:
        target.mkdir()
    says = ("exists already",) if how == "exists" else ("--json", "is a directory")
    _run(world, Case(["bench", bench, "--quick", "--json", str(target)], says=says))


# ----------------------------------------------------------------------------- options that did nothing

@case
def prepare_k_steps_with_closed_form_preset(w):
    return Case(_prepare(w, "--k", "auto", "--k-criterion", "validated", "--k-steps", "5"),
                says=("--k-steps 5", "pca", "closed form"), out=w.root / "p")


@case
def prepare_align_unknown(w):
    return Case(_prepare(w, "--align", "procrustes"), says=("--align", "procrustes"), out=w.root / "p")


@case
def interpolate_weights_with_steps(w):
    return Case(["interpolate", "--model", str(w.good["model3"]), *_meshes(w), "--out", str(w.root / "i"),
                 "--weights", "mid=0.5", "--steps", "3"], says=("--steps", "--weights"), out=w.root / "i")


@case
def train_network_arch_on_pca_preset(w):
    return Case(_train(w, "--preset", "pca", "--arch", "vcconv"), says=("--arch vcconv", "pca", "trains nothing"),
                out=w.root / "t")


@case
def train_network_arch_with_zero_epochs(w):
    return Case(_train(w, "--epochs", "0", "--arch", "spiralnet"), says=("--arch spiralnet", "trains nothing"),
                out=w.root / "t")


# ----------------------------------------------------------------------------- messages naming the right thing

@case
def prepare_bands_negative_edge(w):
    return Case(_prepare(w, "--bands", "-5,50"), says=("argument --bands", "'-5,50'"), out=w.root / "p")


@case
def prepare_bands_one_edge_at_vertex_count(w):
    return Case(_prepare(w, "--bands", "11248"), says=("--bands 11248", "vertex count"), out=w.root / "p")


@case
def train_arch_linear_without_linear_path(w):
    return Case(_train(w, "--arch", "linear", "--no-linear-path"), says=("--no-linear-path", "--arch linear"),
                out=w.root / "t")


@case
def train_pca_preset_without_linear_path(w):
    return Case(_train(w, "--preset", "pca", "--no-linear-path"), says=("--no-linear-path", "preset pca"),
                out=w.root / "t")


@case
def train_arch_linear_on_paper_preset(w):
    return Case(_train(w, "--preset", "paper", "--arch", "linear"), says=("--arch linear", "--linear-path"),
                out=w.root / "t")


@case
def edit_set_dimension_outside_code(w):
    return Case(["edit", "--model", str(w.good["model3"]), _meshes(w, 1)[0], "--band", "mid", "--set", "999=1",
                 "--out", str(w.root / "e")], says=("--set", "[999]", "'mid'"), out=w.root / "e")


@case
def edit_add_not_a_number(w):
    return Case(["edit", "--model", str(w.good["model3"]), _meshes(w, 1)[0], "--band", "mid", "--add", "0=x",
                 "--out", str(w.root / "e")], says=("--add '0=x'", "VALUE a number"), out=w.root / "e")


# ----------------------------------------------------------------------------- model folders that disagree

def _pipeline_model(w, edges: dict[str, tuple[int, int | None]]) -> Path:
    """A copy of the three-band model whose prepared/pipeline.json has the band ranges ``edges``."""
    m = w.copy("model3")
    p = m / "prepared" / "pipeline.json"
    doc = json.loads(p.read_text())
    for b in doc["bands"]:
        if b["name"] in edges:
            b["k_start"], b["k_stop"] = edges[b["name"]]
    p.write_text(json.dumps(doc))
    return m


def _reconstruct(w, m: Path, says: tuple[str, ...]) -> Case:
    return Case(["reconstruct", "--model", str(m), *_meshes(w, 1), "--out", str(w.root / "o")], says=says,
                out=w.root / "o")


@case
def model_pipeline_edges_disagree_with_prepared_json(w):
    m = _pipeline_model(w, {"mid": (20, 30), "low": (0, 20)})
    return _reconstruct(w, m, (str(m / "prepared" / "pipeline.json"), "mid [20, 30)", str(m / "prepared" / "prepared.json"),
                               "mid [10, 30)", "disagree"))


@case
def model_pipeline_edges_disagree_with_config(w):
    m = _pipeline_model(w, {"mid": (20, 30), "low": (0, 20)})
    meta = m / "prepared" / "prepared.json"
    doc = json.loads(meta.read_text())
    for b in doc["bands"]:
        b["k_start"], b["k_stop"] = {"mid": (20, 30), "low": (0, 20)}.get(b["name"], (b["k_start"], b["k_stop"]))
    meta.write_text(json.dumps(doc))
    return _reconstruct(w, m, ("pipeline.json", str(m / "config.json"), "mid [10, 30)", "disagree"))


@case
def model_basis_shorter_than_band_edges(w):
    m = _pipeline_model(w, {"high": (60, None), "mid": (10, 60)})
    return _reconstruct(w, m, (str(m / "prepared" / "basis.safetensors"), "30 vectors",
                               str(m / "prepared" / "pipeline.json"), "need 60"))


@case
def model_band_table_with_gap(w):
    m = _pipeline_model(w, {"mid": (12, 30)})
    return _reconstruct(w, m, (str(m / "prepared" / "pipeline.json"), "tile the spectrum"))


def _codes_model(w, drop: str) -> Path:
    from safetensors.torch import load_file, save_file

    m = w.copy("model3")
    t = load_file(m / "codes.safetensors")
    save_file({k: v for k, v in t.items() if not k.startswith(drop + "/")}, m / "codes.safetensors")
    return m


@case
def sample_band_without_code_statistics(w):
    m = _codes_model(w, "mid")
    return Case(["sample", "--model", str(m), "--band", "mid", "--n", "2", "--out", str(w.root / "s")],
                says=(str(m / "codes.safetensors"), "band 'mid'", "config.json"), out=w.root / "s")


@case
def sample_first_band_without_code_statistics(w):
    m = _codes_model(w, "high")
    return Case(["sample", "--model", str(m), "--n", "2", "--out", str(w.root / "s")],
                says=(str(m / "codes.safetensors"), "band 'high'"), out=w.root / "s")


@case
def sample_model_with_all_code_statistics(w):
    out = w.root / "s"

    def check():
        assert sorted(p.name for p in out.iterdir()) == ["sample_000.ply", "sample_001.ply"]

    return Case(["sample", "--model", str(w.good["model3"]), "--band", "mid", "--n", "2", "--out", str(out)], rc=0,
                out=out, check=check)


# ----------------------------------------------------------------------------- caches

@case
def train_with_unreadable_cache_entry(w):
    """A hierarchy entry cut short: named in a warning, rebuilt, and (with --no-cache) left as it was."""
    import shutil

    src = Path(w.good["cache"]) / "hierarchy"
    dst = w.root / "cache" / "hierarchy"
    shutil.copytree(src, dst)
    for entry in dst.glob("*.safetensors"):
        entry.write_bytes(entry.read_bytes()[:100])
    out = w.root / "t"

    def check():
        assert (out / "weights.safetensors").is_file()

    return Case(["train", str(w.good["prep"]), "--out", str(out), "--preset", "pca", "--no-cache", "--no-progress"],
                rc=0, out=out, check=check, warns=("cache entry", str(dst), "cannot be read", "rebuilding"))


# ----------------------------------------------------------------------------- issue 28's bench options

@case
def bench_render_too_few_heads(w):
    return Case(["bench", "render", "--threads", "1", "--heads", "3"], says=("--heads 3", "must be >= 6"))


@case
def bench_render_no_repeats(w):
    return Case(["bench", "render", "--threads", "1", "--repeats", "0"], says=("--repeats 0", "must be >= 1"))


@case
def bench_render_tile_too_small(w):
    return Case(["bench", "render", "--threads", "1", "--tile", "0", "10"], says=("--tile 0 10", ">= 8 pixels"))


@case
def bench_train_beside_unknown(w):
    return Case(["bench", "train", "--threads", "1", "--beside", "party"], says=("--beside", "invalid choice"))


@pytest.mark.parametrize("name", sorted(n for n in CASES if MODULE_OF[n] == __name__))
def test_case(world, name):
    run_case(world, name)

