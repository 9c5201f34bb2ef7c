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
    cli.main(["--out", str(out), "--train", "24", "--extra", "8", "--test", "16", "--seed", "0",
              "--size", "96", "--no-progress"])  # fmt: skip
    return out


def test_splits_and_metadata(data_dir):
    pddl = load_pddl()
    meta = records.read_metadata(data_dir)
    assert meta["split_sizes"] == {"train": 24, "train_extra": 8, "test": 16}
    assert meta["propositions"] == list(pddl.propositions)
    assert meta["objects"] == list(pddl.objects)
    assert meta["with_state"] is True and meta["image_size"] == 96
    assert meta["sampler"]["emitted"] == 48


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
    cli.main(["--out", str(other), "--train", "24", "--extra", "3", "--test", "16", "--seed", "0",
              "--size", "96", "--no-progress"])  # fmt: skip
    a, b = records.open_split(data_dir, "test"), records.open_split(other, "test")
    for i in range(16):
        np.testing.assert_array_equal(a[i]["state"], b[i]["state"])  # despite another extra size
    assert a[0]["action"] == b[0]["action"]
