"""Tests of the jitted train/eval steps of gp_jax.train (tiny model, 32x32 images, CPU)."""

from __future__ import annotations

import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from test_train_support import make_batch, tiny_config, tiny_layout

from gp_jax import loss, metrics, model, train
from gp_jax.pddl.combos import Layout

STEPS_PER_EPOCH = 2  # as in the other training test files: shared compiled steps


@pytest.fixture(scope="module")
def setup():
    config = tiny_config()
    layout = tiny_layout()
    batch = make_batch(np.random.default_rng(0))
    steps = train.make_steps(config, layout, STEPS_PER_EPOCH)
    return config, layout, batch, steps


def _fresh_state(setup, seed: int = 0) -> train.TrainState:
    config, layout, batch, _ = setup
    return train.create_train_state(
        config, jax.random.PRNGKey(seed), layout, batch, STEPS_PER_EPOCH
    )


def _host(tree):
    return jax.tree.map(lambda x: np.array(x), jax.device_get(tree))


def test_schedule_halves_the_rate_every_four_epochs():
    config = tiny_config(learning_rate=1e-4)
    schedule = train.learning_rate_schedule(config, steps_per_epoch=10)
    assert float(schedule(0)) == pytest.approx(1e-4)
    assert float(schedule(39)) == pytest.approx(1e-4)
    assert float(schedule(40)) == pytest.approx(5e-5)
    assert float(schedule(80)) == pytest.approx(2.5e-5)
    with pytest.raises(ValueError, match="steps_per_epoch"):
        train.learning_rate_schedule(config, steps_per_epoch=0)


def test_default_config_follows_the_paper():
    from configs import base as base_config

    config = base_config.get_config("tiny")
    assert config.learning_rate == 1e-4
    assert (config.lr_decay_factor, config.lr_decay_epochs) == (0.5, 4)
    assert config.grad_clip_norm == 1.0
    assert config.num_epochs == 20


def test_repeated_steps_fit_a_fixed_batch(setup):
    _, _, batch, steps = setup
    state = _fresh_state(setup)
    losses = []
    for _ in range(8):
        state, m = steps.train_step(state, batch)
        losses.append(float(m["loss"]))
    assert all(np.isfinite(losses))
    assert losses[-1] < 0.7 * losses[0], losses
    assert int(state.step) == 8


def test_frozen_backbone_stays_put_while_head_and_its_statistics_move(setup):
    _, _, batch, steps = setup
    state = _fresh_state(setup)
    before = _host({"params": state.params, "batch_stats": state.batch_stats})
    for _ in range(2):
        state, _ = steps.train_step(state, batch)  # donates the old state
    after = _host({"params": state.params, "batch_stats": state.batch_stats})
    same = jax.tree.map(np.array_equal, before["params"]["backbone"], after["params"]["backbone"])
    assert all(jax.tree.leaves(same)), "frozen backbone parameters changed (weight decay?)"
    same = jax.tree.map(
        np.array_equal, before["batch_stats"]["backbone"], after["batch_stats"]["backbone"]
    )
    assert all(jax.tree.leaves(same)), "frozen backbone BatchNorm statistics changed"
    changed = jax.tree.map(
        lambda a, b: not np.array_equal(a, b), before["params"]["head"], after["params"]["head"]
    )
    assert any(jax.tree.leaves(changed))
    assert not np.array_equal(
        before["params"]["classifier"]["kernel"], after["params"]["classifier"]["kernel"]
    )
    changed = jax.tree.map(
        lambda a, b: not np.array_equal(a, b),
        before["batch_stats"]["head"],
        after["batch_stats"]["head"],
    )
    assert any(jax.tree.leaves(changed))


def test_steps_compile_once_and_equal_configs_share_the_compiled_code(setup):
    config, layout, _, steps = setup
    rng = np.random.default_rng(1)
    state = _fresh_state(setup)
    state, _ = steps.train_step(state, make_batch(rng))
    size = train.steps._train_step._cache_size()
    again = train.make_steps(tiny_config(), layout, STEPS_PER_EPOCH)
    for _ in range(2):
        state, _ = again.train_step(state, make_batch(rng))
    assert train.steps._train_step._cache_size() == size


def test_eval_step_equals_the_model_applied_per_image(setup):
    config, layout, batch, steps = setup
    state = _fresh_state(setup)
    got = steps.eval_step(state, batch)
    net = train.build_net(config, layout)

    @jax.jit
    def apply(images, boxes, present):
        return net.apply(
            state.variables, model.normalize_images(images), boxes, present, layout.table
        )

    props, entry_mask = [], []
    for t in range(2):  # pre, post separately
        logits, valid = apply(batch["images"][:, t], batch["boxes"][:, t], batch["present"][:, t])
        props.append(np.asarray(logits)[:, layout.prop_combination, layout.prop_predicate])
        entry_mask.append(np.asarray(valid)[:, layout.prop_combination])
    props, entry_mask = np.stack(props, 1), np.stack(entry_mask, 1)  # [B, 2, N]
    want_loss = loss.dnf_cross_entropy(
        props, batch["labels"], None, layout.prop_predicate, entry_mask=entry_mask
    )
    assert float(got["loss"]) == pytest.approx(float(want_loss), rel=1e-5, abs=1e-6)
    want = metrics.counts_from_labels(
        props, batch["labels"], layout.prop_predicate, layout.num_predicates, None, entry_mask
    )
    for k in want:
        np.testing.assert_array_equal(got["counts"][k], want[k])
    # Only labelled entries of valid combinations are counted.
    labelled = batch["labels"].any(axis=2) & entry_mask
    assert sum(int(np.sum(got["counts"][k])) for k in want) == int(labelled.sum())
    # Class-balanced weights enter the step's loss per (sign, predicate).
    weights = np.array([[0.5, 2.0, 1.5], [3.0, 0.25, 1.0]], np.float32)
    weighted = train.make_steps(config, layout, STEPS_PER_EPOCH, weights).eval_step(state, batch)
    want_loss = loss.dnf_cross_entropy(
        props, batch["labels"], weights, layout.prop_predicate, entry_mask=entry_mask
    )
    assert float(weighted["loss"]) == pytest.approx(float(want_loss), rel=1e-5, abs=1e-6)


def test_padded_examples_do_not_change_eval_results(setup):
    _, _, batch, steps = setup
    state = _fresh_state(setup)
    rng = np.random.default_rng(7)
    a = dict(batch, mask=np.array([1.0, 0.0], np.float32))
    b = dict(a)
    other = make_batch(rng)
    for k in ("images", "boxes", "present", "labels", "state"):
        b[k] = np.concatenate([batch[k][:1], other[k][1:]])
    ra, rb = _host(steps.eval_step(state, a)), _host(steps.eval_step(state, b))
    assert float(ra["num_examples"]) == 1.0
    assert float(ra["loss"]) == pytest.approx(float(rb["loss"]), rel=1e-6)
    for k in ra["counts"]:
        np.testing.assert_array_equal(ra["counts"][k], rb["counts"][k])


def test_state_target_counts_every_valid_entry(setup):
    config, layout, batch, _ = setup
    state = _fresh_state(setup)
    config_state = tiny_config(eval_target="state")
    got = train.make_steps(config_state, layout, STEPS_PER_EPOCH).eval_step(state, batch)
    total = sum(int(np.sum(v)) for v in got["counts"].values())
    # Valid entries: propositions all of whose arguments are present in that image.
    args = layout.table[layout.prop_combination]  # [N, M]
    present = batch["present"]  # [B, 2, O]
    ok = np.ones(present.shape[:2] + (layout.num_propositions,), bool)
    for m in range(args.shape[1]):
        used = args[:, m] >= 0
        ok &= ~used | present[:, :, np.maximum(args[:, m], 0)]
    assert total == int(ok.sum())
    positives = int(np.sum(got["counts"]["tp"]) + np.sum(got["counts"]["fn"]))
    assert positives == int((batch["state"] & ok).sum())


def test_bad_configuration_values_are_rejected(setup):
    _, layout, _, _ = setup
    with pytest.raises(ValueError, match="eval_target"):
        train.make_steps(tiny_config(eval_target="full"), layout, 1)
    with pytest.raises(ValueError, match="loss_weights"):
        train.make_steps(tiny_config(), layout, 1, loss_weights=np.ones((2, 1)))
    with pytest.raises(ValueError, match="label counts"):
        train.resolve_loss_weights(tiny_config(loss_weighting="class_balanced"), None)
    counts = np.array([[3, 0, 9], [1, 2, 0]])
    w = train.resolve_loss_weights(tiny_config(loss_weighting="class_balanced"), counts)
    np.testing.assert_allclose(
        w, loss.class_balanced_weights(counts, loss.beta_from_counts(counts))
    )
    assert train.resolve_loss_weights(tiny_config(), counts) is None


def test_layout_rejects_inconsistent_arrays():
    good = tiny_layout().to_json()
    with pytest.raises(ValueError, match="prop_predicate"):
        Layout.from_json({**good, "prop_predicate": good["prop_predicate"][:-1]})
    with pytest.raises(ValueError, match="table"):
        Layout.from_json({**good, "table": [[5, -1]] * len(good["table"])})
    with pytest.raises(ValueError, match="missing layout keys"):
        Layout.from_json({"propositions": []}, where="ckpt/metadata")


def test_typed_keys_are_accepted(setup):
    config, layout, batch, _ = setup
    state = train.create_train_state(config, jax.random.key(0), layout, batch, STEPS_PER_EPOCH)
    assert state.rng.dtype == jnp.uint32


def test_label_modes_are_just_different_labels(setup):
    """Oracle (labels from full states) and Half DNF (one image's labels dropped) need no mode."""
    _, layout, batch, steps = setup
    valid = np.ones(batch["state"].shape, bool)
    args = layout.table[layout.prop_combination]
    for m in range(args.shape[1]):
        used = args[:, m] >= 0
        valid &= ~used | batch["present"][:, :, np.maximum(args[:, m], 0)]
    oracle = dict(batch, labels=np.stack([batch["state"], ~batch["state"]], axis=2))
    half = dict(batch, labels=batch["labels"].copy())
    half["labels"][:, 1] = False  # only the pre image is labelled
    state = _fresh_state(setup)
    state, m_oracle = steps.train_step(state, oracle)
    state, m_half = steps.train_step(state, half)
    assert sum(int(np.sum(v)) for v in m_oracle["counts"].values()) == int(valid.sum())
    labelled_pre = (half["labels"].any(axis=2) & valid)[:, 0]
    assert sum(int(np.sum(v)) for v in m_half["counts"].values()) == int(labelled_pre.sum())


def test_a_users_cpu_init_compiles_at_level_1_and_the_restore_template_still_works(
    setup, monkeypatch
):
    """Without an LLVM level in XLA_FLAGS (a user's default; this suite sets 0), init on CPU
    compiles at level 1; the restore template (``abstract_state``: init under eval_shape,
    where jax refuses compiler options on a nested jit) takes the plain jit. Both give
    the variables of the plain jit's init."""
    from gp_jax.train import steps as steps_lib

    config, layout, batch, _ = setup
    run = steps_lib.setup(config, layout, STEPS_PER_EPOCH)
    rng = jax.random.PRNGKey(3)
    want = _host(run.init_state(rng, batch))  # the suite's level: the plain jit
    flags = [f for f in os.environ.get("XLA_FLAGS", "").split() if "optimization_level" not in f]
    monkeypatch.setenv("XLA_FLAGS", " ".join(flags))
    calls = []
    level_1 = steps_lib._init_jit_cpu

    def counted(*args):
        calls.append(args)
        return level_1(*args)

    monkeypatch.setattr(steps_lib, "_init_jit_cpu", counted)
    abstract = run.abstract_state(batch)
    assert not calls  # eval_shape: nothing compiles, no compiler options
    got = _host(run.init_state(rng, batch))
    assert len(calls) == 1
    assert jax.tree.structure(abstract) == jax.tree.structure(got)
    for a, g, w in zip(jax.tree.leaves(abstract), jax.tree.leaves(got), jax.tree.leaves(want),
                       strict=True):  # fmt: skip
        assert (a.shape, a.dtype) == (g.shape, g.dtype)
        np.testing.assert_allclose(g, w, rtol=1e-6, atol=1e-7)
