"""Tests of gp_jax.loss.constraint_loss and its clauses: the expected number of ground axiom
clauses an image breaks under independent Bernoullis, and its place in the train step."""

from __future__ import annotations

import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads
from test_train_support import tiny_config, tiny_layout

from gp_jax import loss, train
from gp_jax.pddl import Pddl, consistent
from tests.consistent_domains import ROOMS

CONFIDENT = 100.0  # |logit| of a one-hot prediction: P(wrong) = exp(-100), 0 in float32


def _rooms() -> Pddl:
    return Pddl.from_text(*ROOMS, frame="closure")


def _all_states(n: int) -> np.ndarray:
    return np.array(list(itertools.product([False, True], repeat=n)), bool)  # [2^n, n]


def test_one_hot_loss_counts_the_broken_clauses_of_every_state():
    """On one-hot predictions the loss is the number of clauses the state breaks: zero on
    every consistent state, positive on every other (all 2^14 states of the domain)."""
    pddl = _rooms()
    clauses = loss.Clauses.from_pddl(pddl, pddl.propositions)
    states = _all_states(pddl.num_propositions)
    logits = np.where(states, CONFIDENT, -CONFIDENT).astype(np.float32)
    per_state = jax.jit(
        jax.vmap(lambda y: loss.constraint_loss(y[None, None], clauses, reduction="sum"))
    )(logits)
    broken = np.array([len(consistent.broken_clauses(pddl, s)) for s in states])
    assert (broken == 0).any() and (broken > 0).any()
    np.testing.assert_array_equal(np.asarray(per_state), broken.astype(np.float32))


def test_loss_is_the_product_of_the_literals_false_probabilities():
    """One clause ``a or not b`` and one ``c``: P(broken) = (1 - p_a) p_b + (1 - p_c)."""
    y = np.array([[[0.3, -1.2, 2.0]]], np.float32)  # [B=1, 1 image, N=3]
    p = 1.0 / (1.0 + np.exp(-y[0, 0].astype(np.float64)))
    clauses = loss.Clauses(((1, -2), (3,)), 3)
    want = (1 - p[0]) * p[1] + (1 - p[2])
    assert float(loss.constraint_loss(y, clauses)) == pytest.approx(want, rel=1e-6)


def test_gradient_matches_finite_differences():
    pddl = _rooms()
    clauses = loss.Clauses.from_pddl(pddl, pddl.propositions)
    y = np.random.default_rng(0).normal(0.0, 2.0, (3, 2, pddl.num_propositions))
    mask = np.array([1.0, 1.0, 0.0], np.float32)

    def f(x):
        return loss.constraint_loss(x, clauses, mask=mask)

    check_grads(f, (jnp.asarray(y, jnp.float32),), order=1, modes=["rev"], atol=2e-2, rtol=2e-2)


def test_padding_rows_and_unscored_literals_do_not_count():
    """A padding row adds nothing; a clause with a literal the network does not score in that
    image (an argument without a box) is left out, as the decoder leaves it free."""
    clauses = loss.Clauses(((1, 2), (3,)), 3)
    y = np.full((2, 1, 3), -3.0, np.float32)  # both clauses likely broken
    full = float(loss.constraint_loss(y[:1], clauses))
    assert full > 1.8
    padded = loss.constraint_loss(y, clauses, mask=np.array([1.0, 0.0], np.float32))
    assert float(padded) == pytest.approx(full)
    entry = np.ones((1, 1, 3), bool)
    entry[0, 0, 1] = False  # proposition 2 unscored: the clause (1 or 2) is left out
    alone = float(loss.constraint_loss(y[:1], clauses, entry_mask=entry))
    assert alone == pytest.approx(float(loss.constraint_loss(y[:1], loss.Clauses(((3,),), 3))))


def test_clauses_follow_the_layout_order_of_the_propositions():
    pddl = _rooms()
    order = list(reversed(pddl.propositions))
    clauses = loss.Clauses.from_pddl(pddl, order)
    states = _all_states(pddl.num_propositions)[::97]
    logits = np.where(states, CONFIDENT, -CONFIDENT).astype(np.float32)
    got = jax.vmap(lambda y: loss.constraint_loss(y[::-1][None, None], clauses))(logits)
    broken = [len(consistent.broken_clauses(pddl, s)) for s in states]
    np.testing.assert_array_equal(np.asarray(got), np.asarray(broken, np.float32))
    with pytest.raises(ValueError, match="lacks the domain's propositions"):
        loss.Clauses.from_pddl(pddl, order[1:])
    with pytest.raises(ValueError, match="outside 1..3"):
        loss.Clauses(((1, 4),), 3)


def test_weight_zero_keeps_the_steps_of_a_config_without_the_key():
    """The default (weight 0) builds the same static step spec as a config written before
    the key, clauses given or not: the same compiled train step, bit for bit."""
    layout = tiny_layout()
    clauses = loss.Clauses(((1, 2),), layout.num_propositions)
    old = tiny_config()
    with old.unlocked():
        del old["constraint_weight"]
    specs = [
        train.setup(old, layout, 2).spec,
        train.setup(tiny_config(), layout, 2).spec,
        train.setup(tiny_config(), layout, 2, clauses=clauses).spec,
    ]
    assert specs[0] == specs[1] == specs[2] and hash(specs[0]) == hash(specs[2])
    assert specs[2].clauses is None
    weighted = train.setup(tiny_config(constraint_weight=0.5), layout, 2, clauses=clauses).spec
    assert weighted != specs[0] and weighted.clauses == clauses


def test_a_positive_weight_without_clauses_is_refused_when_the_steps_are_made():
    layout = tiny_layout()
    run = train.setup(tiny_config(constraint_weight=1.0), layout, 2)
    run.restore_template()  # a checkpoint of such a run restores for inference
    with pytest.raises(ValueError, match="needs the domain's axiom clauses"):
        run.steps()


def test_the_train_step_adds_the_weighted_term_to_the_objective():
    """From one state and batch, the weighted step's loss is the unweighted step's plus the
    weight times its ``constraint`` metric, and its update differs."""
    from test_train_support import make_batch

    layout = tiny_layout()
    n = {name: i + 1 for i, name in enumerate(layout.propositions)}
    # "a is in at most one of hand and b", and "b is closed or a is in it"
    clauses = loss.Clauses(
        ((-n["in(a, hand)"], -n["in(a, b)"]), (n["closed(b)"], n["in(a, b)"])),
        layout.num_propositions,
    )
    batch = make_batch(np.random.default_rng(0))
    out = {}
    for weight in (0.0, 0.5):
        config = tiny_config(constraint_weight=weight)
        run = train.setup(config, layout, 2, clauses=clauses)
        state = run.init_state(jax.random.PRNGKey(0), batch)
        new, m = run.steps().train_step(state, batch)
        out[weight] = (float(m["loss"]), m.get("constraint"), jax.device_get(new.params))
    assert out[0.0][1] is None
    constraint = float(out[0.5][1])
    assert 0.0 < constraint < 2 * 2  # two clauses, two images
    assert out[0.5][0] == pytest.approx(out[0.0][0] + 0.5 * constraint, rel=1e-5)
    same = jax.tree.leaves(jax.tree.map(np.array_equal, out[0.0][2], out[0.5][2]))
    assert not all(same)
