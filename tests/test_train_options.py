"""The original code's training choices as options of the steps (tiny model, CPU):
absent objects ("mask" | "score"), backbone BatchNorm ("frozen" | "adapted") and the loss
reduction ("mean" | "sum").

Each test sets one behaviour of the default config (ours) beside the same behaviour of
:func:`_original`, which switches all three at once, so that one extra train step compiles
for the whole file; each property tested depends on one option only.
"""

from __future__ import annotations

import functools

import jax
import numpy as np
import pytest
from test_train_support import make_batch, tiny_config, tiny_layout, tiny_pddl

from gp_jax import checkpoint, model, train

STEPS_PER_EPOCH = 2  # as in the other training test files: shared compiled steps


def _original():
    """The tiny config with the original code's choices: score, adapted, sum."""
    config = tiny_config(absent_objects="score", loss_reduction="sum")
    config.model.backbone.batch_norm = "adapted"
    return config


CONFIGS = {"ours": tiny_config, "original": _original}


def _host(tree):
    return jax.tree.map(lambda x: np.array(x), jax.device_get(tree))


@functools.lru_cache(maxsize=1)
def _initial_variables():
    """The default tiny model's initial variables; the options change no parameter shape,
    so every variant starts from these (one init compile for all)."""
    batch = make_batch(np.random.default_rng(0))
    state = train.create_train_state(
        tiny_config(), jax.random.PRNGKey(0), tiny_layout(), batch, STEPS_PER_EPOCH
    )
    return _host(state.variables)


def _state(config, batch) -> train.TrainState:
    return train.create_train_state(
        config, jax.random.PRNGKey(0), tiny_layout(), batch, STEPS_PER_EPOCH,
        variables=_initial_variables(),
    )  # fmt: skip


def _entry_valid(batch) -> np.ndarray:
    """[B, 2, N]: every object of the proposition's combination has a box (brute force)."""
    layout = tiny_layout()
    objects = [[o for o in layout.table[c] if o >= 0] for c in layout.prop_combination]
    present = batch["present"]
    return np.stack([present[..., objs].all(axis=-1) for objs in objects], axis=-1)  # [B, 2, N]


def _absent_batches():
    """put-into(a, b) with b absent from the pre image, and the same batch with the labels of
    b's entries in that image flipped (pos <-> neg)."""
    pddl = tiny_pddl()
    batch = make_batch(np.random.default_rng(0))
    batch["present"][:] = True
    batch["present"][0, 0, pddl.objects.index("b")] = False
    batch["labels"][0] = pddl.partial_states("put-into(a, b)")
    absent = (batch["labels"].any(axis=2)) & ~_entry_valid(batch)  # [B, 2, N]
    assert absent[0, 0].sum() >= 1 and not absent[:, 1].any()  # not closed(b)
    flipped = {k: np.array(v) for k, v in batch.items()}
    pos, neg = flipped["labels"][:, :, 0], flipped["labels"][:, :, 1]
    pos[absent], neg[absent] = neg[absent].copy(), pos[absent].copy()
    return batch, flipped, absent


@pytest.mark.parametrize("choice", ["ours", "original"])
def test_only_score_trains_and_scores_the_entries_of_an_absent_object(choice):
    config = CONFIGS[choice]()
    batch, flipped, absent_entries = _absent_batches()
    steps = train.make_steps(config, tiny_layout(), STEPS_PER_EPOCH)
    runs = []
    for b in (batch, flipped):
        state, m = steps.train_step(_state(config, b), b)
        runs.append((_host(state.params), _host(m)))
    (pa, ma), (pb, mb) = runs
    labelled = batch["labels"].any(axis=2)
    counted = sum(int(v.sum()) for v in ma["counts"].values())
    same = jax.tree.leaves(jax.tree.map(np.array_equal, pa, pb))
    if config.absent_objects == "score":
        assert counted == labelled.sum()  # the absent object's entries are scored
        assert float(ma["loss"]) != float(mb["loss"])  # ... and trained on
        assert not all(same)
    else:
        assert counted == (labelled & ~absent_entries).sum()
        assert float(ma["loss"]) == float(mb["loss"]) and all(same)


def test_score_gives_an_absent_argument_zero_features():
    """Under "score" a combination whose only argument has no box sees zero features: its
    logits are the same whatever the image and the (ignored) box, and not forced to 0."""
    layout, pddl = tiny_layout(), tiny_pddl()
    batch, _, _ = _absent_batches()
    other = make_batch(np.random.default_rng(1))  # other pixels and boxes
    b = pddl.objects.index("b")
    only_b = [c for c, row in enumerate(layout.table) if [o for o in row if o >= 0] == [b]]
    variables = _initial_variables()
    bias = variables["params"]["classifier"]["bias"]
    variables["params"]["classifier"]["bias"] = 1.0 + np.arange(bias.size, dtype=bias.dtype)
    apply = jax.jit(train.build_net(tiny_config(absent_objects="score"), layout).apply)
    logits = []
    for x in (batch, other):
        out, valid = apply(
            variables,
            model.normalize_images(x["images"][:, 0]),
            x["boxes"][:, 0],
            batch["present"][:, 0],
            layout.table,
        )
        assert not np.asarray(valid)[0, only_b].any()
        logits.append(np.asarray(out)[0, only_b])
    np.testing.assert_array_equal(logits[0], logits[1])
    # zero features through the head: the classifier's bias alone, not a forced 0
    np.testing.assert_allclose(
        logits[0], np.broadcast_to(1.0 + np.arange(bias.size), logits[0].shape)
    )


@pytest.mark.parametrize("choice", ["ours", "original"])
def test_backbone_batch_norm_modes_and_their_checkpoints(choice, tmp_path):
    config = CONFIGS[choice]()
    batch_norm = config.model.backbone.batch_norm
    steps = train.make_steps(config, tiny_layout(), STEPS_PER_EPOCH)
    batch = make_batch(np.random.default_rng(0))
    batch["mask"][1] = 0.0  # a padding row: it must not enter any statistics
    other_padding = {k: np.array(v) for k, v in batch.items()}
    other_padding["images"][1] = 255 - other_padding["images"][1]
    init = _state(config, batch)
    before = _host({"params": init.params, "batch_stats": init.batch_stats})
    state, _ = steps.train_step(init, batch)
    twin, _ = steps.train_step(_state(config, other_padding), other_padding)
    after = _host({"params": state.params, "batch_stats": state.batch_stats})
    stats_before = jax.tree.leaves(before["batch_stats"]["backbone"])
    stats_after = jax.tree.leaves(after["batch_stats"]["backbone"])
    assert stats_before
    if batch_norm == "frozen":  # ImageNet statistics, bitwise unchanged
        assert all(map(np.array_equal, stats_before, stats_after))
    else:  # every running mean and variance adapted to the batch
        assert not any(map(np.array_equal, stats_before, stats_after))
        for x, y in zip(
            stats_after, jax.tree.leaves(_host(twin.batch_stats["backbone"])), strict=True
        ):
            np.testing.assert_array_equal(x, y)  # padding ignored
    # the convolution (and BatchNorm scale/bias) weights stay frozen in both modes
    same = jax.tree.map(np.array_equal, before["params"]["backbone"], after["params"]["backbone"])
    assert all(jax.tree.leaves(same))
    # saved and restored exactly (orbax, into the abstract state of the same config)
    saved = _host(state)
    with checkpoint.Checkpointer(tmp_path) as ckpt:
        ckpt.save(1, saved, {"config": config.to_dict()})
        template = train.abstract_train_state(config, tiny_layout(), batch, STEPS_PER_EPOCH)
        restored, _ = ckpt.restore(template)
    for x, y in zip(jax.tree.leaves(saved), jax.tree.leaves(restored), strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_adapted_batch_norm_needs_a_frozen_backbone():
    config = tiny_config()
    config.model.backbone.frozen = False
    config.model.backbone.batch_norm = "adapted"
    with pytest.raises(ValueError, match="batch_norm='adapted' is for a frozen backbone"):
        train.build_net(config, tiny_layout())
    config.model.backbone.batch_norm = "running"
    with pytest.raises(ValueError, match="backbone.batch_norm: expected one of"):
        train.build_net(config, tiny_layout())


@pytest.mark.parametrize("choice", ["ours", "original"])
def test_sum_reduction_is_the_mean_times_the_example_count(choice):
    """A batch of two copies of one example against that example beside a padding row: the
    same batch statistics and per-example loss, so "mean" gives the same gradient and "sum"
    twice it."""
    config = CONFIGS[choice]()
    steps = train.make_steps(config, tiny_layout(), STEPS_PER_EPOCH)
    one = make_batch(np.random.default_rng(0))
    for k in one:
        one[k][1] = one[k][0]
    padded = {k: np.array(v) for k, v in one.items()}
    padded["mask"][1] = 0.0
    _, twice = steps.train_step(_state(config, one), one)
    _, once = steps.train_step(_state(config, padded), padded)
    twice, once = _host(twice), _host(once)
    # the logged loss is the per-example mean either way
    assert float(twice["loss"]) == pytest.approx(float(once["loss"]), rel=1e-5)
    assert float(twice["loss_sum"]) == pytest.approx(2 * float(once["loss_sum"]), rel=1e-5)
    factor = 2.0 if config.loss_reduction == "sum" else 1.0
    assert float(twice["grad_norm"]) == pytest.approx(factor * float(once["grad_norm"]), rel=1e-4)


def test_unknown_option_values_are_refused():
    with pytest.raises(ValueError, match="config.loss_reduction: expected one of"):
        train.make_steps(tiny_config(loss_reduction="max"), tiny_layout(), STEPS_PER_EPOCH)
    with pytest.raises(ValueError, match="config.absent_objects: expected one of"):
        train.make_steps(tiny_config(absent_objects="drop"), tiny_layout(), STEPS_PER_EPOCH)
