"""Gridworld records: `python -m data_prep.gridworld` writes readable, consistent examples."""

from __future__ import annotations

import numpy as np
import pytest

from data_prep import gridworld as cli
from gp_jax.data import records
from gp_jax.data.images import decode_jpeg
from gp_jax.envs.gridworld import load_pddl
from gp_jax.envs.gridworld.render import render


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("gridworld")
    cli.main(["--out", str(out), "--train", "24", "--extra", "8", "--test", "16", "--val", "6",
              "--seed", "0", "--size", "96", "--no-progress"])  # fmt: skip
    return out


def test_splits_and_metadata(data_dir):
    pddl = load_pddl()
    meta = records.read_metadata(data_dir)
    assert meta["split_sizes"] == {"train": 24, "train_extra": 8, "test": 16, "val": 6}
    assert meta["propositions"] == list(pddl.propositions)
    assert meta["objects"] == list(pddl.objects)
    assert meta["with_state"] is True and meta["image_size"] == 96
    assert meta["sampler"]["emitted"] == 54


def test_examples_agree_with_their_states(data_dir):
    pddl = load_pddl()
    src = records.open_split(data_dir, "train")
    assert len(src) == 24
    for ex in src:
        call, state, labels = ex["action"], ex["state"], ex["labels"]
        assert ex["action_id"] >= 0
        assert pddl.is_applicable(state[0], call)
        np.testing.assert_array_equal(state[1], pddl.apply(state[0], call))
        np.testing.assert_array_equal(labels, pddl.partial_states(call))
        for side in (0, 1):
            assert state[side][labels[side, 0]].all() and not state[side][labels[side, 1]].any()
        renders = [
            render([pddl.propositions[i] for i in np.flatnonzero(s)], 96, pddl.objects)
            for s in state
        ]
        for side, phase in enumerate(("pre", "post")):
            assert len(ex[f"{phase}_frames"]) == 1
            image = decode_jpeg(ex[f"{phase}_frames"][0]).astype(int)
            assert image.shape == (96, 96, 3)
            # JPEG is lossy, but the frame is the rendering of the stored state, nearer to
            # it than to the rendering of the other side's state.
            err = [np.abs(image - r[0].astype(int)).mean() for r in renders]
            assert err[side] < 6.0
            if (renders[0][0] != renders[1][0]).any():
                assert err[side] < err[1 - side], (call, phase, err)
            np.testing.assert_allclose(ex[f"{phase}_boxes"][0], renders[side][1])
            assert ex[f"{phase}_present"].all()


def test_splits_are_seeded_and_independent(data_dir, tmp_path):
    other = tmp_path / "again"
    cli.main(["--out", str(other), "--train", "24", "--extra", "3", "--test", "16", "--val", "0",
              "--seed", "0", "--size", "96", "--no-progress"])  # fmt: skip
    a, b = records.open_split(data_dir, "test"), records.open_split(other, "test")
    for i in range(16):
        np.testing.assert_array_equal(a[i]["state"], b[i]["state"])  # despite another extra size
    assert a[0]["action"] == b[0]["action"]


def test_a_val_split_added_later_equals_one_built_at_once_and_changes_no_other(tmp_path):
    """Records built without a val split gain one (`dataset.add_splits`): the same examples as
    a build with it, every other split byte for byte as it was, the sampler counts added."""
    from gp_jax.envs.gridworld import dataset

    args = ["--train", "5", "--extra", "2", "--test", "4", "--seed", "3", "--size", "32",
            "--no-progress"]  # fmt: skip
    cli.main(["--out", str(tmp_path / "once"), *args, "--val", "3"])
    later = tmp_path / "later"
    cli.main(["--out", str(later), *args, "--val", "0"])
    before = {s: list(records.open_split(later, s)) for s in ("train", "train_extra", "test")}
    emitted = records.read_metadata(later)["sampler"]["emitted"]
    meta = dataset.add_splits(later, {"val": 3}, progress=False)
    assert meta["split_sizes"] == {"train": 5, "train_extra": 2, "test": 4, "val": 3}
    assert meta["sampler"]["emitted"] == emitted + 3
    for split, examples in before.items():
        again = list(records.open_split(later, split))
        assert [e["id"] for e in again] == [e["id"] for e in examples]
        for x, y in zip(again, examples, strict=True):
            assert x["pre_frames"] == y["pre_frames"] and x["post_frames"] == y["post_frames"]
            np.testing.assert_array_equal(x["state"], y["state"])
    once = list(records.open_split(tmp_path / "once", "val"))
    added = list(records.open_split(later, "val"))
    for x, y in zip(once, added, strict=True):
        assert x["action"] == y["action"] and x["pre_frames"] == y["pre_frames"]
        np.testing.assert_array_equal(x["state"], y["state"])
    with pytest.raises(records.RecordError, match="metadata.json: not found"):
        dataset.add_splits(tmp_path, {"val": 1})
