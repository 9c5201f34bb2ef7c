"""Standard PDDL on IPC-style domains: repeated-object atoms and the constructs real files use."""

from __future__ import annotations

import warnings

import pytest

from gp_jax.pddl import Pddl, PddlError
from gp_jax.pddl.planner import Planner

LOOPS_DOMAIN = """(define (domain loops) (:requirements :strips)
  (:predicates (closed ?x ?y) (loop ?x ?y))
  (:action close :parameters (?x ?y) :precondition (and) :effect (closed ?x ?y))
  (:action use :parameters (?x) :precondition (closed ?x ?x) :effect (loop ?x ?x)))"""

ONCE_DOMAIN = """(define (domain once) (:requirements :strips :negative-preconditions)
  (:predicates (v ?x ?y) (did-one) (did-two))
  (:action one :parameters (?x ?y) :precondition (not (v ?x ?y)) :effect (and (v ?x ?y) (did-one)))
  (:action two :parameters (?x ?y) :precondition (not (v ?x ?y)) :effect (and (v ?x ?y) (did-two))))"""


def problem(domain: str, objects: str = "a", init: str = "", goal: str = "(and)") -> str:
    return f"(define (problem p) (:domain {domain}) (:objects {objects}) (:init {init}) (:goal {goal}))"


def test_an_atom_over_a_repeated_object_is_a_proposition_and_reaches_its_goal():
    pddl = Pddl.from_text(LOOPS_DOMAIN, problem("loops", goal="(loop a a)"))
    assert "loop(a, a)" in pddl.propositions and "closed(a, a)" in pddl.propositions
    assert Planner(pddl).search(pddl.initial_state).plan == ["close(a, a)", "use(a)"]
    # The vision domains' reading: such atoms are false constants, the goal unsatisfiable.
    distinct = Pddl.from_text(
        LOOPS_DOMAIN, problem("loops", goal="(loop a a)"), distinct_arguments=True
    )
    assert distinct.propositions == ()
    assert Planner(distinct).search(distinct.initial_state).reason == "the goal is unsatisfiable"


def test_a_negative_precondition_on_a_repeated_object_is_deleted_by_the_first_step():
    pddl = Pddl.from_text(ONCE_DOMAIN, problem("once", goal="(and (did-one) (did-two))"))
    after = pddl.apply(pddl.initial_state, "one(a, a)")
    assert pddl.is_applicable(pddl.initial_state, "one(a, a)")
    assert not pddl.is_applicable(after, "two(a, a)")
    result = Planner(pddl).search(pddl.initial_state)
    assert result.plan is None and result.reason == "the goal is unreachable from this state"
    # With a second object both steps fit on different pairs.
    two = Pddl.from_text(ONCE_DOMAIN, problem("once", "a b", goal="(and (did-one) (did-two))"))
    steps = Planner(two).search(two.initial_state).plan
    assert len(steps) == 2 and steps[0].split("(")[1] != steps[1].split("(")[1]


def test_init_may_hold_repeated_object_atoms_unless_arguments_are_distinct():
    hanoi = """(define (domain h) (:requirements :strips)
      (:predicates (smaller ?x ?y) (on ?x ?y)))"""
    prob = problem("h", "d1 p1", "(smaller d1 d1) (on d1 p1)")
    assert Pddl.from_text(hanoi, prob).holds(
        Pddl.from_text(hanoi, prob).initial_state, "(smaller d1 d1)"
    )
    with pytest.raises(
        PddlError, match=r"'smaller\(d1, d1\)' is not a proposition: its objects repeat"
    ):
        Pddl.from_text(hanoi, prob, distinct_arguments=True)


def test_standard_semantics_is_recorded_in_the_label_rule():
    standard = Pddl.from_text(LOOPS_DOMAIN, problem("loops"))
    distinct = Pddl.from_text(LOOPS_DOMAIN, problem("loops"), distinct_arguments=True)
    assert standard.label_rule["arguments"] == "standard"
    assert "arguments" not in distinct.label_rule  # the records' hashes from before stay valid
    assert standard.hash != distinct.hash


# -- valid PDDL that real files use ---------------------------------------------------------

ACCEPTED_DOMAIN = """(define (domain real) (:requirements :strips :typing)
  (:types area - object crate surface - object area - surface)
  (:constants depot - area)
  (:predicates (in ?obj ?obj) (on ?c - crate ?s - surface))
  (:action wait :parameters () :precondition () :effect ())
  (:action stack :parameters (?c - crate ?s - surface) :precondition () :effect (on ?c ?s)))"""


def test_the_four_constructs_real_files_use_are_accepted():
    prob = problem("real", "depot - area c - crate", "(in c depot)", "(on c depot)")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        pddl = Pddl.from_text(ACCEPTED_DOMAIN, prob, domain_file="d.pddl")
    # a type under two parents: the union, with a warning that names the place
    (warning,) = [w for w in caught if "declared again" in str(w.message)]
    assert str(warning.message).startswith("d.pddl:2:") and "(object, surface)" in str(
        warning.message
    )
    assert pddl.is_of_type("depot", "surface") and pddl.is_of_type("depot", "area")
    assert pddl.objects == ("depot", "c")  # the constant declared again stays one object
    assert pddl.arity("in") == 2 and "in(c, c)" in pddl.propositions  # repeated variable name
    assert pddl.is_applicable(pddl.initial_state, "wait")  # `()` precondition and effect
    assert (pddl.apply(pddl.initial_state, "wait") == pddl.initial_state).all()
    assert Planner(pddl).search(pddl.initial_state).plan == ["stack(c, depot)"]


@pytest.mark.filterwarnings("ignore:.*declared again")
@pytest.mark.parametrize(
    ("objects", "anchor", "message"),
    [
        ("depot - crate", "depot - crate", "domain constant 'depot' has type 'area', here 'crate'"),
        ("c c - crate", "c - crate", "duplicate object 'c'"),
    ],
)
def test_what_is_really_wrong_stays_an_error_with_its_place(objects, anchor, message):
    prob = problem("real", objects)
    with pytest.raises(PddlError) as info:
        Pddl.from_text(ACCEPTED_DOMAIN, prob, problem_file="p.pddl")
    err = info.value
    assert (err.file, err.line, err.column) == ("p.pddl", 1, 1 + prob.index(anchor)), str(err)
    assert message in err.message
    # a parameter list still takes each variable once
    bad = ACCEPTED_DOMAIN.replace("(?c - crate ?s - surface)", "(?c ?c - crate)")
    with pytest.raises(PddlError, match="duplicate parameter '\\?c'"):
        Pddl.from_text(bad, problem("real"))
