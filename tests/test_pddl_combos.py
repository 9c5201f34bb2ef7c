"""Proposition order and the (combination, predicate) index maps (docs/design.md section 2)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from gp_jax.pddl import Pddl
from gp_jax.pddl.combos import Layout

DOMAIN = """(define (domain d) (:requirements :typing)
  (:types sth - object)
  (:constants hand - object)
  (:predicates (visible ?x - object) (open ?x - sth) (touching ?x - object ?y - object)
               (in ?x - sth ?y - object) (on ?x - sth ?y - sth)))"""
PROBLEM = "(define (problem p) (:domain d) (:objects a b c - sth))"


@pytest.fixture(scope="module")
def pddl() -> Pddl:
    return Pddl.from_text(DOMAIN, PROBLEM, distinct_arguments=True)


def test_standard_semantics_keeps_repeated_object_atoms_and_the_grid_refuses_them(pddl):
    standard = Pddl.from_text(DOMAIN, PROBLEM)
    distinct = set(pddl.propositions)
    repeated = [p for p in standard.propositions if p not in distinct]
    # every typed tuple: 4 + 3 + 4*4 + 3*4 + 3*3; the extra ones are exactly the repeats
    assert len(standard.propositions) == 4 + 3 + 16 + 12 + 9
    assert distinct <= set(standard.propositions)
    for prop in repeated:
        _, args = standard.proposition_parts(standard.index(prop))
        assert len(set(args)) < len(args), prop
    with pytest.raises(ValueError, match="distinct_arguments=True"):
        Layout.from_pddl(standard)


def test_propositions_follow_the_paper_rule_on_hand_a_b_c(pddl):
    assert pddl.objects == ("hand", "a", "b", "c")
    # unary over 4 objects, unary over a b c, binary over ordered distinct pairs:
    # object x object = 4*3, sth x object = 3*3, sth x sth = 3*2
    assert len(pddl.propositions) == 4 + 3 + 12 + 9 + 6
    assert pddl.propositions[:8] == (
        "visible(hand)",
        "visible(a)",
        "visible(b)",
        "visible(c)",
        "open(a)",
        "open(b)",
        "open(c)",
        "touching(hand, a)",
    )
    assert "touching(a, a)" not in pddl.propositions
    assert pddl.index("in(c,b)") == pddl.propositions.index("in(c, b)")


def test_combinations_are_ordered_by_length_then_tuple(pddl):
    cb = Layout.from_pddl(pddl)
    assert (cb.max_arity, cb.num_combinations, cb.num_predicates) == (2, 16, 5)
    expected = [(i,) for i in range(4)] + list(itertools.permutations(range(4), 2))
    got = [tuple(int(x) for x in row if x >= 0) for row in cb.table]
    assert got == expected
    assert cb.table[0].tolist() == [0, -1]


def test_each_proposition_maps_to_its_predicate_and_combination(pddl):
    cb = Layout.from_pddl(pddl)
    for n, prop in enumerate(pddl.propositions):
        pred = cb.predicates[cb.prop_predicate[n]]
        args = [cb.objects[i] for i in cb.table[cb.prop_combination[n]] if i >= 0]
        assert prop == f"{pred}({', '.join(args)})"
    assert cb.valid.sum() == len(pddl.propositions)
    assert not cb.valid[0, cb.predicates.index("open")]  # open(hand) is not a proposition


def test_label_grid_round_trip_and_gather(pddl):
    cb = Layout.from_pddl(pddl)
    rng = np.random.default_rng(0)
    labels = rng.random((3, 2, 2, len(pddl.propositions))) < 0.3
    grid = cb.labels_to_grid(labels)
    assert grid.shape == (3, 2, 16, 2, 5)
    assert not grid[..., ~cb.valid[:, None, :].repeat(2, 1)].any()  # invalid cells stay empty
    np.testing.assert_array_equal(cb.grid_to_labels(grid), labels)
    logits = rng.normal(size=(3, 16, 5))
    props = cb.gather(logits)
    n = pddl.index("in(b, hand)")
    assert props[1, n] == logits[1, cb.objects.index("b") * 3 + 4, cb.predicates.index("in")]


def test_nullary_predicates_are_rejected_with_a_clear_message():
    domain = "(define (domain d) (:predicates (raining) (wet ?x)))"
    pddl = Pddl.from_text(domain, "(define (problem p) (:domain d) (:objects a))")
    assert pddl.propositions == ("raining", "wet(a)")
    with pytest.raises(ValueError, match="without arguments \\(raining\\)"):
        Layout.from_pddl(pddl)
