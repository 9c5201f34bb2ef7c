"""Tests of gp_jax.metrics against hand-counted confusion tables."""

from __future__ import annotations

import jax
import numpy as np
import pytest

from gp_jax import metrics

# P = 3 predicates, N = 4 propositions: props 0, 1 -> predicate 0; prop 2 -> 1; prop 3 -> 2.
PROP_PREDICATE = np.array([0, 0, 1, 2])
NAMES = ("in", "closed", "far")


def _example():
    """B=2 examples, logits [2, 2, 4] and partial labels [2, 2, 2, 4] with known confusion."""
    logits = np.array(
        [
            [[1.0, -1.0, 2.0, -3.0], [0.5, 0.5, -0.5, 0.1]],
            [[-1.0, 1.0, 0.0, 4.0], [-2.0, -2.0, 3.0, -0.1]],
        ],
        np.float32,
    )
    labels = np.zeros((2, 2, 2, 4), bool)
    pos, neg = 0, 1
    # ex0 pre: prop0 pos (pred 1 -> TP p0), prop1 pos (pred 0 -> FN p0), prop2 neg (pred 1 -> FP p1)
    labels[0, 0, pos, 0] = labels[0, 0, pos, 1] = labels[0, 0, neg, 2] = True
    # ex0 post: prop1 neg (pred 1 -> FP p0); prop3 neg (pred 1 -> FP p2)
    labels[0, 1, neg, 1] = labels[0, 1, neg, 3] = True
    # ex1 pre: prop0 neg (pred 0 -> TN p0), prop2 pos (logit 0 -> pred 0 -> FN p1)
    labels[1, 0, neg, 0] = labels[1, 0, pos, 2] = True
    # ex1 post: prop2 pos (pred 1 -> TP p1)
    labels[1, 1, pos, 2] = True
    return logits, labels


def test_counts_from_labels_match_hand_count():
    logits, labels = _example()
    c = jax.jit(metrics.counts_from_labels, static_argnums=3)(logits, labels, PROP_PREDICATE, 3)
    np.testing.assert_array_equal(c["tp"], [1, 1, 0])
    np.testing.assert_array_equal(c["fp"], [1, 1, 1])
    np.testing.assert_array_equal(c["fn"], [1, 1, 0])
    np.testing.assert_array_equal(c["tn"], [1, 0, 0])


def test_batch_mask_and_entry_mask_skip_entries():
    logits, labels = _example()
    c = metrics.counts_from_labels(logits, labels, PROP_PREDICATE, 3, mask=np.array([1.0, 0.0]))
    np.testing.assert_array_equal(c["tp"], [1, 0, 0])
    np.testing.assert_array_equal(c["fn"], [1, 0, 0])
    np.testing.assert_array_equal(c["tn"], [0, 0, 0])
    entry_mask = np.ones((2, 2, 4), bool)
    entry_mask[..., 3] = False
    c = metrics.counts_from_labels(logits, labels, PROP_PREDICATE, 3, entry_mask=entry_mask)
    np.testing.assert_array_equal(c["fp"], [1, 1, 0])


def test_summary_scores_follow_the_formulas():
    logits, labels = _example()
    # Accumulate the two examples one batch at a time: sums must equal the joint count.
    c0 = metrics.counts_from_labels(logits[:1], labels[:1], PROP_PREDICATE, 3)
    c1 = metrics.counts_from_labels(logits[1:], labels[1:], PROP_PREDICATE, 3)
    total = metrics.add_counts(metrics.add_counts(metrics.zeros_counts(3), c0), c1)
    s = metrics.summarize(total, NAMES)
    # "in": tp1 fp1 fn1 tn1
    assert s["in"] == pytest.approx(
        dict(precision=0.5, recall=0.5, f1=0.5, accuracy=0.5, dist=0.5, support=2, count=4)
    )
    # "closed": tp1 fp1 fn1 tn0
    assert s["closed"]["f1"] == pytest.approx(0.5)
    assert s["closed"]["accuracy"] == pytest.approx(1 / 3)
    assert s["closed"]["dist"] == pytest.approx(2 / 3)
    # "far": only a false positive: precision 0/1, recall 0/0 -> 0, no support.
    assert s["far"] == pytest.approx(
        dict(precision=0.0, recall=0.0, f1=0.0, accuracy=0.0, dist=0.0, support=0, count=1)
    )
    # Overall (micro): tp2 fp3 fn2 tn1.
    assert s["Overall"]["precision"] == pytest.approx(2 / 5)
    assert s["Overall"]["recall"] == pytest.approx(2 / 4)
    assert s["Overall"]["f1"] == pytest.approx(2 * 2 / (2 * 2 + 3 + 2))
    assert s["Overall"]["accuracy"] == pytest.approx(3 / 8)
    assert s["Overall"]["count"] == 8
    # Average (macro) over "in" and "closed" only ("far" has no support).
    assert s["Average"]["f1"] == pytest.approx(0.5)
    assert s["Average"]["accuracy"] == pytest.approx((0.5 + 1 / 3) / 2)
    table = metrics.format_table(s)
    assert "| Overall |" in table and "| far |" in table


def test_counts_from_state_count_every_entry():
    logits, _ = _example()
    state = np.zeros((2, 2, 4), bool)
    state[0, 0, 0] = state[1, 1, 2] = state[1, 0, 3] = True
    c = metrics.counts_from_state(logits, state, PROP_PREDICATE, 3)
    pred = logits > 0
    for k, want_fn in {
        "tp": lambda p, t: p & t,
        "fp": lambda p, t: p & ~t,
        "fn": lambda p, t: ~p & t,
        "tn": lambda p, t: ~p & ~t,
    }.items():
        cell = want_fn(pred, state)
        want = [cell[..., np.equal(PROP_PREDICATE, i)].sum() for i in range(3)]
        np.testing.assert_array_equal(c[k], want)
    assert sum(int(np.sum(c[k])) for k in c) == state.size


def test_all_empty_summary_has_zeros_not_nan():
    s = metrics.summarize(metrics.zeros_counts(3), NAMES)
    for row in s.values():
        assert all(np.isfinite(v) and v == 0 for v in row.values())
    with pytest.raises(ValueError, match="predicate names"):
        metrics.summarize(metrics.zeros_counts(3), NAMES[:2])
