"""Tests of gp_jax.loss: DNF cross entropy and class-balanced weights."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gp_jax import loss


def _softplus(x: float) -> float:
    return math.log1p(math.exp(x))


def test_dnf_cross_entropy_matches_hand_computed_sum():
    # B=2 examples, N=3 propositions over P=2 predicates.
    prop_predicate = np.array([0, 1, 1])
    logits = np.array(
        [[[1.0, -2.0, 0.5], [0.0, 3.0, -1.0]], [[2.0, 2.0, 2.0], [-3.0, 0.0, 1.0]]], np.float32
    )
    labels = np.zeros((2, 2, 2, 3), bool)
    labels[0, 0, 0, 0] = True  # ex0 pre: prop0 positive
    labels[0, 0, 1, 1] = True  # ex0 pre: prop1 negative
    labels[0, 1, 0, 2] = True  # ex0 post: prop2 positive
    labels[1, 1, 1, 0] = True  # ex1 post: prop0 negative
    got = float(loss.dnf_cross_entropy(logits, labels, None, prop_predicate))
    ex0 = _softplus(-1.0) + _softplus(-2.0) + _softplus(1.0)
    ex1 = _softplus(-3.0)
    assert got == pytest.approx((ex0 + ex1) / 2, rel=1e-6)


def test_weights_apply_per_sign_and_predicate():
    prop_predicate = np.array([0, 1])
    logits = np.array([[[0.3, -0.7], [1.1, 0.2]]], np.float32)
    labels = np.zeros((1, 2, 2, 2), bool)
    labels[0, 0, 0, 0] = True  # pos, predicate 0
    labels[0, 0, 1, 1] = True  # neg, predicate 1
    labels[0, 1, 1, 0] = True  # neg, predicate 0
    weights = np.array([[2.0, 5.0], [3.0, 7.0]], np.float32)  # [sign, predicate]
    got = float(loss.dnf_cross_entropy(logits, labels, weights, prop_predicate))
    want = 2.0 * _softplus(-0.3) + 7.0 * _softplus(-0.7) + 3.0 * _softplus(1.1)
    assert got == pytest.approx(want, rel=1e-6)


def test_mask_excludes_padding_examples_from_sum_and_mean():
    prop_predicate = np.array([0])
    logits = np.array([[[1.0], [1.0]], [[50.0], [50.0]]], np.float32)
    labels = np.zeros((2, 2, 2, 1), bool)
    labels[:, :, 1, 0] = True  # negatives everywhere: the padded example would dominate
    mask = np.array([1.0, 0.0], np.float32)
    got = float(loss.dnf_cross_entropy(logits, labels, None, prop_predicate, mask=mask))
    assert got == pytest.approx(2 * _softplus(1.0), rel=1e-6)
    empty = loss.dnf_cross_entropy(logits, labels, None, prop_predicate, mask=np.zeros(2))
    assert float(empty) == 0.0


def test_sum_reduction_is_the_mean_times_the_real_example_count():
    rng = np.random.default_rng(0)
    prop_predicate = np.array([0, 1, 1])
    logits = rng.normal(size=(4, 2, 3)).astype(np.float32)
    labels = rng.random((4, 2, 2, 3)) < 0.4
    mask = np.array([1.0, 1.0, 1.0, 0.0], np.float32)

    def value(reduction: str, x=logits) -> jax.Array:
        return loss.dnf_cross_entropy(x, labels, None, prop_predicate, mask, reduction=reduction)

    assert float(value("sum")) == pytest.approx(3 * float(value("mean")), rel=1e-6)
    g_sum, g_mean = (jax.grad(lambda x, r=r: value(r, x))(logits) for r in ("sum", "mean"))
    np.testing.assert_allclose(np.asarray(g_sum), 3 * np.asarray(g_mean), rtol=1e-6)
    unmasked = loss.dnf_cross_entropy(logits, labels, None, prop_predicate, reduction="sum")
    assert float(unmasked) > float(value("sum"))  # the fourth example counts without a mask
    with pytest.raises(ValueError, match="reduction must be 'mean' or 'sum'"):
        value("max")


def test_entry_mask_drops_entries():
    prop_predicate = np.array([0, 0])
    logits = np.zeros((1, 2, 2), np.float32)
    labels = np.ones((1, 2, 2, 2), bool) & np.array([True, False])[:, None]  # all positive
    entry_mask = np.array([[[True, False], [False, False]]])
    got = float(loss.dnf_cross_entropy(logits, labels, None, prop_predicate, entry_mask=entry_mask))
    assert got == pytest.approx(math.log(2.0), rel=1e-6)


def test_loss_is_finite_with_finite_gradient_for_extreme_logits():
    prop_predicate = np.array([0, 0])
    labels = np.zeros((1, 2, 2, 2), bool)
    labels[0, :, 0, 0] = True
    labels[0, :, 1, 1] = True
    logits = jnp.array([[[-1e4, 1e4], [1e4, -1e4]]], jnp.float32)

    def f(y):
        return loss.dnf_cross_entropy(y, labels, None, prop_predicate)

    value, grad = jax.value_and_grad(f)(logits)
    assert np.isfinite(float(value))
    # The pre entries are wrong by 1e4 each, the post entries right: loss 2e4.
    assert float(value) == pytest.approx(2e4, rel=1e-6)
    assert np.all(np.isfinite(np.asarray(grad)))


def test_label_counts_sum_pre_and_post_per_sign_and_predicate():
    prop_predicate = np.array([0, 1, 1])
    labels = np.zeros((2, 2, 2, 3), bool)
    labels[0, 0, 0, 1] = True
    labels[0, 1, 0, 2] = True
    labels[1, 0, 1, 0] = True
    labels[1, 1, 1, 0] = True
    counts = loss.label_counts(labels, prop_predicate, 3)
    np.testing.assert_array_equal(counts, [[0, 2, 0], [2, 0, 0]])
    with pytest.raises(ValueError, match="prop_predicate"):
        loss.label_counts(labels, prop_predicate[:2], 3)


def test_class_balanced_weights_follow_cui_formula_and_average_one():
    counts = np.array([[10, 1000], [0, 3]])
    beta = 0.99
    w = loss.class_balanced_weights(counts, beta)
    raw = np.array([(1 - beta) / (1 - beta**n) if n > 0 else 0.0 for n in counts.ravel()])
    raw = raw.reshape(2, 2)
    occurs = counts > 0
    want = raw / raw[occurs].mean()
    np.testing.assert_allclose(w, want, rtol=1e-5)
    assert w[1, 0] == 0.0
    assert w[occurs].mean() == pytest.approx(1.0, rel=1e-6)
    # Rarer entries weigh more.
    assert w[1, 1] > w[0, 0] > w[0, 1]


def test_class_balanced_weights_limits_and_degenerate_input():
    counts = np.array([[4, 8], [0, 2]])
    np.testing.assert_allclose(loss.class_balanced_weights(counts, 0.0), [[1, 1], [0, 1]])
    inv = np.array([[1 / 4, 1 / 8], [0, 1 / 2]])
    inv = inv / inv[counts > 0].mean()
    np.testing.assert_allclose(loss.class_balanced_weights(counts, 1.0), inv, rtol=1e-6)
    # beta very close to 1 approaches 1/n without cancellation error.
    np.testing.assert_allclose(loss.class_balanced_weights(counts, 1 - 1e-12), inv, rtol=1e-4)
    zeros = loss.class_balanced_weights(np.zeros((2, 3)), 0.9)
    assert np.all(zeros == 0) and np.all(np.isfinite(zeros))
    with pytest.raises(ValueError, match="beta"):
        loss.class_balanced_weights(counts, 1.5)
    with pytest.raises(ValueError, match="nonnegative"):
        loss.class_balanced_weights(-counts, 0.5)


def test_beta_from_counts_uses_geometric_mean_of_nonzero_counts():
    counts = np.array([[4, 0], [16, 1]])
    g = (4 * 16 * 1) ** (1 / 3)
    assert loss.beta_from_counts(counts) == pytest.approx((g - 1) / g)
    assert loss.beta_from_counts(np.zeros((2, 2))) == 0.0
    assert loss.beta_from_counts(np.ones((2, 2))) == 0.0
