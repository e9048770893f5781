"""A docs check, not a test of the package: the figures quoted in BENCHMARKS.md are those of the
committed benchmark results under docs/benchmarks/ (written by `bench studio --json` and the probes
of research/probes/)."""
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]
RESULTS = ROOT / "docs" / "benchmarks"


def _move_ms(name: str) -> float:
    recs = json.loads((RESULTS / f"{name}.json").read_text())
    recs = recs if isinstance(recs, list) else recs["records"]
    (move,) = [r for r in recs if r["task"] == "move"]
    return float(move["median_ms"])


def test_studio_figures_are_the_committed_ones():
    bench = (ROOT / "BENCHMARKS.md").read_text()
    default = _move_ms("studio_default_process")
    trained = sorted(_move_ms(f"studio_trained_decoders_{c}") for c in ("process", "thread"))
    assert f"shipped default **{default:.1f} ms**" in bench
    assert f"trained graph decoders {trained[0]:.0f}-{trained[1]:.0f} ms" in bench
    for name in ("studio_default_process", "studio_default_thread", "studio_trained_decoders_process",
                 "studio_trained_decoders_thread"):
        assert f"| {_move_ms(name):.1f} ms |" in bench or f"| **{_move_ms(name):.1f} ms** |" in bench, name


def test_evaluate_render_ratios_are_the_committed_ones():
    bench = (ROOT / "BENCHMARKS.md").read_text()
    for when in ("before", "after"):
        doc = json.loads((RESULTS / f"evaluate_multi300_{when}.json").read_text())
        r = doc["renders"]
        assert r["tiles"] > 0
        assert f"| **{r['ratio_of_sums']:.2f}** |" in bench, when
        assert f"{r['inside_sum_s']:.2f} s | {r['alone_sum_s']:.2f} s" in bench, when
        assert f"| {doc['wall_seconds']:.0f} s | {doc['variants']['ours_e']['train_seconds']:.0f} s |" in bench, when


def test_small_inference_figures_are_the_committed_ones():
    bench = (ROOT / "BENCHMARKS.md").read_text()
    ab = json.loads((RESULTS / "decode_sparse_ab.json").read_text())
    med = ab["median_ms"]
    assert ab["max_rel_diff"] < 1e-6 and len(ab["rounds_ms"]) > 1
    assert f"| {med['index_add']:.2f} ms | **{med['sparse']:.2f} ms** | {ab['ratio']:.3f} |" in bench
    for i in (1, 2):
        for name in (f"studio_q16_index_add_{i}", f"studio_q16_sparse_{i}"):
            recs = json.loads((RESULTS / f"{name}.json").read_text())
            (move,) = [r for r in recs if r["task"] == "move"]
            assert f"{move['median_ms']:.1f} ms ({move['server']['network_ms']:.1f} ms)" in bench, name


def test_step_bound_figures_are_the_committed_ones():
    bench = (ROOT / "BENCHMARKS.md").read_text()
    speedups = []
    for i in (1, 2):
        x = json.loads((RESULTS / f"step_bound_{i}.json").read_text())
        pm = x["profiled_ms"]
        assert abs(pm["gemm"] + pm["per_slot"] + pm["rest"] - pm["total"]) < 0.5
        bound = pm["gemm"] + x["slot_gflop_per_step"] / x["fused_gflops"] * 1e3 + pm["rest"]
        assert abs(bound - x["bound_ms"]) < 1.0 and abs(pm["total"] / bound - x["bound_speedup"]) < 0.01
        row = (f"| {i} | {x['step_ms']:.0f} ms | {pm['total']:.0f} ms | {pm['gemm']:.0f} ms ({x['gemm_gflops']:.0f} "
               f"GFLOP/s) | {pm['per_slot']:.0f} ms | {pm['rest']:.0f} ms | {x['fused_gflops']:.1f} GFLOP/s | "
               f"{x['slot_at_fused_ms']:.0f} ms | {x['bound_ms']:.0f} ms | **{x['bound_speedup']:.2f}x** |")
        assert row in bench, i
        best = pm["total"] / (pm["gemm"] + x["slot_gflop_per_step"] / 79.0 * 1e3 + pm["rest"])
        speedups.append((x["bound_speedup"], best))
    (lo, _), (hi, _) = sorted(speedups)
    assert f"at most **{lo:.2f}-{hi:.2f}x** faster" in bench
    best = sorted(b for _, b in speedups)
    assert f"{best[0]:.2f}-{best[1]:.2f}x (runs 1 and 2)" in " ".join(bench.split())
    xs = [json.loads((RESULTS / f"step_bound_{i}.json").read_text()) for i in (1, 2)]
    rates = sorted(x["gemm_gflops"] for x in xs)
    shares = sorted(100 * x["profiled_ms"]["gemm"] / x["profiled_ms"]["total"] for x in xs)
    assert f"already at {rates[0]:.0f}-{rates[1]:.0f} GFLOP/s, are {shares[0]:.0f}-{shares[1]:.0f} % of it" in bench


def test_latest_make_test_figure_is_the_committed_log():
    """The latest suite run quoted in BENCHMARKS.md is the one in its committed pytest log."""
    import re

    bench = (ROOT / "BENCHMARKS.md").read_text()
    log = (RESULTS / "make_test_e14b6dd.txt").read_text()
    m = re.search(r"(\d+) passed, (\d+) skipped in ([\d.]+)s", log)
    passed, skipped, sec = int(m.group(1)), int(m.group(2)), float(m.group(3))
    assert f"{passed} passed, {skipped} skipped in **{sec:.0f} s ({sec / 60:.1f} min)**" in bench
    assert f"**{sec / 60:.1f} min** in the latest" in bench
    assert f"margin to 12 min is {720 - sec:.0f} s" in bench


def test_band_swap_recheck_reproduces_the_committed_ablation():
    """docs/evaluation.md's recheck: the rerun configurations equal the committed ablation rows to
    the tolerances it quotes, both seeds kept epoch 0, and the cache-on/off figures are the file's."""
    ev = (ROOT / "docs" / "evaluation.md").read_text()
    check, ref = ROOT / "docs" / "evaluation" / "ablation_recheck", ROOT / "docs" / "evaluation" / "ablation"
    rel = leak = 0.0
    for name in ("pca_eh", "lin_eh_c_sel", "lin_eh_c_sel_s1"):
        a, b = (json.loads((d / f"{name}.json").read_text()) for d in (check, ref))
        if name != "pca_eh":
            assert a["selected_epoch"] == b["selected_epoch"] == 0, name
        for part in ("test", "swap"):
            for key, v in b[part].items():
                if not isinstance(v, float):
                    continue
                if "leak" in key:
                    leak = max(leak, abs(a[part][key] - v))
                else:
                    rel = max(rel, abs(a[part][key] - v) / abs(v))
    assert rel <= 8.3e-13 * 1.01 and leak <= 7.5e-16 * 1.01, (rel, leak)
    assert "to 8.3e-13 relative" in ev and "to 7.5e-16 absolute" in ev
    rows = {r["batch"]: r for r in json.loads((check / "inference_cache.json").read_text())["rows"]}
    few = f"{max(rows[1]['max_rel_diff'], rows[4]['max_rel_diff']):.1e}".replace("e-0", "e-")
    assert f"difference of {few} at batch 1 and 4" in ev
    assert rows[16]["max_rel_diff"] == 0 and "0 at batch 16" in ev
    lo, hi = min(r["graph_part_rel"] for r in rows.values()), max(r["graph_part_rel"] for r in rows.values())
    assert f"{100 * lo:.0f}-{100 * hi:.0f} %" in ev


def test_articulated_figures_are_the_committed_ones():
    bench = (ROOT / "BENCHMARKS.md").read_text()
    anny = json.loads((RESULTS / "anny.json").read_text())
    for r in (r for r in anny if r["task"] == "generate"):
        assert f"| {r['meshes']} | {r['seconds']:.2f} s | **{r['meshes_per_s']:.1f}** |" in bench, r["method"]
    (prep,) = [r for r in anny if r["task"] == "prepare"]
    assert f"**{prep['seconds']:.1f} s**,\nof which the basis {prep['basis_s']:.2f} s" in bench
    for name in ("train_hand", "train_ict"):
        (r,) = [x for x in json.loads((RESULTS / f"{name}.json").read_text()) if x["task"] == "train_step"]
        assert f"| **{r['meshes_per_s']:.1f}** | {r['gflop_per_mesh_train']:.3f} |" in bench, name
