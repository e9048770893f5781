"""Bad input to ``data anny``, ``pose fit`` and ``pose synth`` (issue 36): each case ends with exit 0
and its result, or exit 2, one line naming the option or file and the problem, and nothing
changed outside ``--out`` (see ``robustness_kit``).

Bad pose files (an unknown bone or motion, an angle outside the drawn range, a phenotype outside
its range, another part, not JSON), a folder that is not a pose map, a model whose data set has no
poses, outputs that exist or are inputs, and bad options of the generator.
"""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from robustness_kit import CASES, MODULE_OF, Case, case, run_case


def _need_anny(w):
    if "hand_pose" not in w.good:
        pytest.skip("anny not installed: pip install 'spectralmesh[anny]'")


def _pose(w, doc, name="pose.json") -> Path:
    p = w.root / name
    p.write_text(doc if isinstance(doc, str) else json.dumps(doc))
    return p


def _synth(w, pose: Path, out: Path | None = None, pose_map=None) -> Case:
    _need_anny(w)
    out = out or w.root / "synth"
    return Case(["pose", "synth", "--pose-map", str(pose_map or w.good["hand_pose"]), str(pose), "--out", str(out)],
                out=out)


@case
def pose_synth_good(w):
    c = _synth(w, _pose(w, {"pose": {"finger2-1.R": {"flex": 40}}, "phenotype": {"weight": 0.3}}))

    def check():
        assert (c.out / "pose.ply").is_file()

    c.rc, c.check = 0, check
    return c


@case
def pose_synth_unknown_bone(w):
    c = _synth(w, _pose(w, {"pose": {"finger7-1.R": {"flex": 10}}}))
    c.says = ("pose.json", "unknown bone 'finger7-1.R'")
    return c


@case
def pose_synth_unknown_motion(w):
    c = _synth(w, _pose(w, {"pose": {"finger2-2.R": {"spread": 10}}}))
    c.says = ("pose.json", "has no motion 'spread'")
    return c


@case
def pose_synth_angle_out_of_range(w):
    c = _synth(w, _pose(w, {"pose": {"finger3-3.R": {"flex": 95}}}))
    c.says = ("pose.json", "finger3-3.R:flex = 95 degrees is outside the range")
    return c


@case
def pose_synth_phenotype_out_of_range(w):
    c = _synth(w, _pose(w, {"phenotype": {"age": 0.2}}))
    c.says = ("pose.json", "phenotype age = 0.2 is outside the drawn range")
    return c


@case
def pose_synth_other_part(w):
    c = _synth(w, _pose(w, {"part": "body", "pose": {}}))
    c.says = ("pose.json", "part 'body'")
    return c


@case
def pose_synth_not_json(w):
    c = _synth(w, _pose(w, '{"pose": {'))
    c.says = ("pose.json", "not valid JSON")
    return c


@case
def pose_synth_not_a_pose_map(w):
    c = _synth(w, _pose(w, {"pose": {}}), pose_map=w.good["hand_model"])
    c.says = ("pose_map.json", "no such pose map")
    return c


@case
def pose_synth_exists(w):
    out = w.root / "synth"
    out.mkdir()
    (out / "pose.ply").write_text("x")
    c = _synth(w, _pose(w, {"pose": {}}), out=out)
    c.says = ("pose.ply", "exists already")
    return c


@case
def pose_fit_not_a_posed_set(w):
    _need_anny(w)
    out = w.root / "pm"
    return Case(["pose", "fit", "--model", str(w.good["model3"]), "--data", str(w.good["data"]), "--out", str(out)],
                out=out, says=("manifest.json", "not an anny data set manifest"))


@case
def pose_fit_out_is_the_model(w):
    _need_anny(w)
    m = w.copy("hand_model")
    return Case(["pose", "fit", "--model", str(m), "--data", str(w.good["hands"]), "--out", str(m), "--overwrite"],
                out=None, says=("is an input of this command",))


def _fit_option(w, option: str, value: str) -> Case:
    _need_anny(w)
    out = w.root / "pm"
    return Case(["pose", "fit", "--model", str(w.good["hand_model"]), option, value, "--out", str(out)],
                out=out, says=(option, value))


@case
def pose_fit_bad_kind(w):
    return _fit_option(w, "--kind", "forest")


@case
def pose_fit_bad_features(w):
    return _fit_option(w, "--features", "global")


@case
def pose_map_with_an_unknown_feature_set(w):
    _need_anny(w)
    pm = w.copy("hand_pose")
    doc = json.loads((pm / "pose_map.json").read_text())
    (pm / "pose_map.json").write_text(json.dumps({**doc, "feature_set": "global"}))
    c = _synth(w, _pose(w, {"pose": {"finger2-1.R": {"flex": 40}}}), pose_map=pm)
    c.says = ("pose_map.json", "feature_set 'global'")
    return c


@case
def data_anny_bad_part(w):
    out = w.root / "set"
    return Case(["data", "anny", "--part", "tail", "--out", str(out)], out=out, says=("--part", "tail"))


@case
def data_anny_zero_meshes(w):
    out = w.root / "set"
    return Case(["data", "anny", "--n", "0", "--out", str(out)], out=out, says=("--n",))


@case
def data_anny_not_empty(w):
    _need_anny(w)
    out = w.root / "set"
    out.mkdir()
    (out / "mine.ply").write_text("x")
    return Case(["data", "anny", "--n", "4", "--out", str(out)], out=out, says=("not empty",))


NAMES = [n for n in CASES if MODULE_OF[n] == __name__]


@pytest.mark.parametrize("name", NAMES)
def test_case(world, name):
    run_case(world, name)
