"""``evaluate --ks`` / ``evaluate --bands`` (issue 22, item 3) at the smallest size: the closed-form
pca preset on 8 ict-multi heads. The numbers of docs/evaluation.md come from the full run."""
import json

import numpy as np
import pytest


@pytest.fixture(scope="module")
def multi8(tmp_path_factory, ict_root):
    from spectralmesh.data.ict_multi import build_ict_multi_dataset

    return build_ict_multi_dataset(tmp_path_factory.mktemp("bs") / "data", n=8, seed=5, src=ict_root, progress=False)


def test_k_sweep_and_three_bands(multi8, tmp_path, monkeypatch, capsys):
    from spectralmesh.cli import main

    monkeypatch.setenv("SPECTRALMESH_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "study"
    argv = ["evaluate", str(multi8), "--bands", "10", "30", "10,30", "--preset", "pca", "--no-reference",
            "--out", str(out), "--quiet"]
    assert main(argv) == 0
    res = json.loads((out / "results.json").read_text())
    assert [r["band_set"] for r in res["rows"]] == [[10], [30], [10, 30]] and res["multi_frequency"]
    assert res["rows"][2]["bands"] == ["high", "mid", "low"] and (out / "k_sweep.png").is_file()
    for r in res["rows"]:
        assert r["test"]["l1_x1e3"] > 0 and set(r["swap"]["share"]) == set(r["bands"])
        assert r["tau_detail"] == r["swap"]["tau"]["high"]["detail"]
        # the oracle's top band moves the detail and not the identity
        assert r["swap"]["oracle_share"]["high"]["detail"] > 0.5 > abs(r["swap"]["oracle_share"]["high"]["identity"])
    # the two-band set of 30 and the three-band set share their top band [30, N): the same oracle
    assert res["rows"][1]["swap"]["oracle_share"]["high"] == pytest.approx(res["rows"][2]["swap"]["oracle_share"]["high"])
    three = res["rows"][2]
    assert three["preset"] == "pca" and three["code_sizes"] == {"high": 32, "mid": 32, "low": 32}
    assert set(three["swap"]["bands"]) == {"high", "mid", "low"}  # each band swapped in turn
    report = (out / "report.md").read_text()
    assert "k_sweep.png" in report and "unexplained" in report
    # a rerun reuses every variant: nothing trains again
    capsys.readouterr()
    assert main(argv) == 0
    said = capsys.readouterr().out
    assert said.count("reusing") == 3 and "training" not in said
    assert json.loads((out / "results.json").read_text())["rows"] == res["rows"]
    # the capacity control: two bands with 6 code channels each (96 numbers, as three bands of 4)
    out2 = tmp_path / "lc6"
    assert main(["evaluate", str(multi8), "--bands", "30", "--latent-channels", "6", "--preset", "pca",
                 "--no-reference", "--out", str(out2), "--quiet"]) == 0
    row = json.loads((out2 / "results.json").read_text())["rows"][0]
    assert row["code_sizes"] == {"high": 48, "low": 48} and row["name"] == "k30_lc6"
    assert res["rows"][1]["code_sizes"] == {"high": 32, "low": 32}  # the same band set, the usual code size
