"""Labels against brute force over complete states (docs/design.md section 2, 'Soundness')."""

from __future__ import annotations

import itertools

import numpy as np
import pddl_domains
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gp_jax.pddl import Pddl, PddlError, logic
from gp_jax.pddl import labels as lb


def all_states(n: int) -> np.ndarray:
    """Every complete state over n propositions, bool [2**n, n]."""
    return np.array(list(itertools.product([False, True], repeat=n)), dtype=bool)


def brute_force(pddl: Pddl, call: str, states: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """Label matrices [2, 2, N] from enumeration: literals common to all pre / post states."""
    pre = np.array([s for s in states if pddl.is_applicable(s, call)], dtype=bool)
    if len(pre) == 0:
        return None
    post = np.array([pddl.apply(s, call) for s in pre], dtype=bool)
    out = np.stack([np.stack([pre.all(0), (~pre).all(0)]), np.stack([post.all(0), (~post).all(0)])])
    return out, post


@pytest.fixture(scope="module", params=sorted(pddl_domains.ALL))
def domain(request):
    # switches has 15 propositions under standard semantics; distinct arguments keep it
    # at 12 for the enumeration, while kitchen and shop run under standard semantics.
    distinct = request.param == "switches"
    pddl = Pddl.from_text(*pddl_domains.ALL[request.param], distinct_arguments=distinct)
    states = all_states(pddl.num_propositions)
    consistent = states[[pddl.satisfies_axioms(s) for s in states]]
    return request.param, pddl, consistent


def test_labels_are_sound_and_exact_without_axioms_on_test_domains(domain):
    name, pddl, states = domain
    has_axioms = bool(pddl.closure.clauses)
    assert has_axioms == (name == "kitchen")
    checked = 0
    for call in pddl_domains.typed_calls(pddl):
        truth = brute_force(pddl, call, states)
        if truth is None:
            assert call not in pddl.action_calls() or has_axioms
            continue
        expected, post_states = truth
        if has_axioms:
            # The domain's effects are complete: successors satisfy the axioms.
            assert all(pddl.satisfies_axioms(s) for s in post_states), call
        assert call in pddl.action_calls()
        got = pddl.partial_states(call)
        assert not (got & ~expected).any(), (
            f"{call}: unsound labels "
            f"{[pddl.propositions[n] for n in np.argwhere(got & ~expected)[:, 2]]}"
        )
        if not has_axioms:
            np.testing.assert_array_equal(got, expected, err_msg=call)
        checked += 1
    assert checked >= 7


def test_axioms_add_entailed_literals_in_kitchen():
    pddl = Pddl.from_text(*pddl_domains.KITCHEN)
    pre, post = (
        pddl.format_literals(x)
        for x in (pddl.labels("place(a, b)").pre, pddl.labels("place(a, b)").post)
    )
    # in(a, hand) entails touching both ways and, with in-at-most-one-place, not in(a, b).
    assert {"in(a, hand)", "touching(a, hand)", "touching(hand, a)", "not in(a, b)"} <= set(pre)
    # open(b) entails not closed(b) (axiom), carried by the frame rule.
    assert {"open(b)", "not closed(b)", "in(a, b)", "touching(b, a)", "not in(a, hand)"} <= set(
        post
    )
    # Contrapositive of open -> not closed: closed(b) in the precondition gives not open(b).
    assert "not open(b)" in pddl.format_literals(pddl.labels("open(b)").pre)


def test_static_literals_are_shared_between_pre_and_post():
    domain = """(define (domain d) (:requirements :strips :negative-preconditions :domain-axioms)
      (:predicates (fragile ?x) (broken ?x) (held ?x))
      (:action smash :parameters (?x) :precondition (held ?x) :effect (broken ?x))
      (:axiom :vars (?x) :context (broken ?x) :implies (fragile ?x)))"""
    pddl = Pddl.from_text(domain, "(define (problem p) (:domain d) (:objects a))")
    assert pddl.static_predicates == ("fragile", "held")
    labels = pddl.labels("smash(a)")
    assert "fragile(a)" in pddl.format_literals(labels.post)
    # fragile is static, so what the post state reveals held before too.
    assert "fragile(a)" in pddl.format_literals(labels.pre)


def test_volatile_predicates_are_not_carried_by_the_frame_rule():
    domain = """(define (domain d) (:requirements :strips)
      (:predicates (visible ?x) (held ?x) (clean ?x))
      (:action wash :parameters (?x) :precondition (and (visible ?x) (held ?x)) :effect (clean ?x)))"""
    problem = "(define (problem p) (:domain d) (:objects a))"
    plain = Pddl.from_text(domain, problem)
    volatile = Pddl.from_text(domain, problem, volatile=("visible",))
    assert "visible(a)" in plain.format_literals(plain.labels("wash(a)").post)
    post = volatile.format_literals(volatile.labels("wash(a)").post)
    assert "visible(a)" not in post and {"held(a)", "clean(a)"} <= set(post)
    with pytest.raises(PddlError, match="volatile predicate 'seen'"):
        Pddl.from_text(domain, problem, volatile=("seen",))


def test_delete_before_add_and_conditions_read_before_the_action():
    domain = """(define (domain d) (:requirements :strips :conditional-effects :negative-preconditions)
      (:predicates (p ?x) (q ?x))
      (:action flip :parameters (?x) :precondition (p ?x)
        :effect (and (not (p ?x)) (p ?x) (when (p ?x) (q ?x)) (when (not (p ?x)) (not (q ?x))))))"""
    pddl = Pddl.from_text(domain, "(define (problem p) (:domain d) (:objects a))")
    assert pddl.format_literals(pddl.labels("flip(a)").post) == ["p(a)", "q(a)"]
    np.testing.assert_array_equal(pddl.apply(np.array([True, False]), "flip(a)"), [True, True])


def test_unknown_when_condition_splits_into_cases():
    domain = """(define (domain d) (:requirements :strips :conditional-effects :disjunctive-preconditions)
      (:predicates (p ?x) (q ?x) (r ?x))
      (:action go :parameters (?x) :precondition (r ?x)
        :effect (and (when (or (p ?x) (q ?x)) (not (r ?x))) (when (p ?x) (q ?x)))))"""
    pddl = Pddl.from_text(domain, "(define (problem p) (:domain d) (:objects a))")
    states = all_states(pddl.num_propositions)
    expected, _ = brute_force(pddl, "go(a)", states)
    np.testing.assert_array_equal(pddl.partial_states("go(a)"), expected)
    # r(a) may or may not be deleted: unknown after; nothing else is known either.
    assert pddl.format_literals(pddl.labels("go(a)").post) == []


def test_frame_rule_drops_pre_literals_that_conflict_with_ramifications():
    domain = """(define (domain d) (:requirements :strips :domain-axioms :negative-preconditions)
      (:predicates (open ?x) (closed ?x))
      (:action open :parameters (?x) :precondition (closed ?x) :effect (open ?x))
      (:action shut :parameters (?x) :precondition (open ?x) :effect (and (closed ?x) (not (open ?x))))
      (:axiom :vars (?x) :context (open ?x) :implies (not (closed ?x))))"""
    pddl = Pddl.from_text(domain, "(define (problem p) (:domain d) (:objects a))")
    # closed(a) is not carried: with open(a) the axiom gives not closed(a) (a ramification).
    assert pddl.format_literals(pddl.labels("open(a)").pre) == ["not open(a)", "closed(a)"]
    assert pddl.format_literals(pddl.labels("open(a)").post) == ["open(a)", "not closed(a)"]


def test_under_specified_action_raises_naming_action_and_axiom():
    domain = """(define (domain d) (:requirements :strips :domain-axioms :negative-preconditions)
      (:predicates (p ?x) (q ?x) (r ?x))
      (:action drop-r :parameters (?x) :precondition (and (p ?x) (q ?x)) :effect (not (r ?x)))
      (:action set :parameters (?x) :precondition (r ?x) :effect (and (p ?x) (q ?x) (not (p ?x))))
      (:axiom :vars (?x) :context (and (p ?x) (q ?x)) :implies (r ?x)))"""
    pddl = Pddl.from_text(domain, "(define (problem p) (:domain d) (:objects a))")
    # Each of p(a), q(a) alone may be carried next to not r(a); together they violate the axiom.
    with pytest.raises(
        PddlError,
        match=r"<domain>:3:7: drop-r\(a\) is under-specified: its effects \(not r\(a\)\) with the unchanged "
        r"literals \(p\(a\), q\(a\)\) violate the axiom at <domain>:5:7 with \?x=a",
    ):
        pddl.labels("drop-r(a)")


def test_axioms_changing_a_static_predicate_are_reported():
    domain = """(define (domain d) (:requirements :strips :domain-axioms)
      (:predicates (open ?x) (closed ?x))
      (:action open :parameters (?x) :precondition (closed ?x) :effect (open ?x))
      (:axiom :vars (?x) :context (open ?x) :implies (not (closed ?x))))"""
    pddl = Pddl.from_text(domain, "(define (problem p) (:domain d) (:objects a))")
    with pytest.raises(PddlError, match=r"open\(a\).*static.*closed\(a\)"):
        pddl.labels("open(a)")


def test_precondition_violating_the_axioms_everywhere_is_an_error_naming_the_axiom():
    domain = """(define (domain d) (:requirements :strips :domain-axioms)
      (:predicates (open ?x) (closed ?x))
      (:action shake :parameters (?x) :precondition (and (open ?x) (closed ?x)) :effect (open ?x))
      (:axiom :vars (?x) :context (open ?x) :implies (not (closed ?x))))"""
    pddl = Pddl.from_text(domain, "(define (problem p) (:domain d) (:objects a))")
    assert pddl.action_calls() == []
    with pytest.raises(
        PddlError, match=r"shake\(a\) violates the axioms: the axiom at <domain>:4:\d+ with \?x=a"
    ):
        pddl.labels("shake(a)")


# -- property tests --------------------------------------------------------------------------

N_VARS = 4


@st.composite
def formulas(draw, depth: int = 3) -> str:
    """Random formula text over p0..p3 (arity 0) and q over objects o1, o2."""
    atoms = [f"(p{i})" for i in range(N_VARS)] + ["(q o1)", "(q o2)"]
    if depth == 0 or draw(st.integers(0, 3)) == 0:
        return draw(st.sampled_from(atoms))
    kind = draw(st.sampled_from(["and", "or", "not", "imply", "forall", "exists"]))
    if kind == "not":
        return f"(not {draw(formulas(depth - 1))})"
    if kind == "imply":
        return f"(imply {draw(formulas(depth - 1))} {draw(formulas(depth - 1))})"
    if kind in ("forall", "exists"):
        body = draw(formulas(depth - 1))
        return (
            f"({kind} (?v) (and (q ?v) {body}))"
            if kind == "exists"
            else f"({kind} (?v) (or (q ?v) {body}))"
        )
    parts = draw(st.lists(formulas(depth - 1), min_size=0, max_size=3))
    return f"({kind} {' '.join(parts)})"


def _formula_domain(pre: str) -> Pddl:
    preds = " ".join(f"(p{i})" for i in range(N_VARS))
    domain = f"""(define (domain f) (:requirements :strips :negative-preconditions
        :disjunctive-preconditions :quantified-preconditions)
      (:predicates {preds} (q ?x))
      (:action a :parameters () :precondition {pre} :effect (and)))"""
    return Pddl.from_text(domain, "(define (problem p) (:domain f) (:objects o1 o2))")


@settings(max_examples=150, deadline=None)
@given(formulas())
def test_collapsed_dnf_equals_literals_true_in_all_satisfying_states(pre):
    pddl = _formula_domain(pre)
    states = all_states(pddl.num_propositions)
    sat = np.array([s for s in states if pddl.holds(s, pre)], dtype=bool)
    if len(sat) == 0:
        assert pddl.action_calls() == []
        return
    got = pddl.partial_states("a")[0]
    np.testing.assert_array_equal(got, np.stack([sat.all(0), (~sat).all(0)]), err_msg=pre)


@settings(max_examples=300, deadline=None)
@given(st.lists(st.lists(st.integers(-N_VARS, N_VARS - 1), max_size=4), max_size=5))
def test_theorem_1_on_random_dnfs(raw):
    """Collapse (drop contradictions, intersect) == literals common to all models."""
    dnf = [frozenset(t) for t in raw]
    models = [
        s
        for s in all_states(N_VARS)
        if any(all(s[lit] if lit >= 0 else not s[~lit] for lit in t) for t in dnf)
    ]
    collapsed = lb.collapse(dnf)
    if not models:
        assert collapsed is None
        return
    expected = {n for n in range(N_VARS) if all(m[n] for m in models)} | {
        ~n for n in range(N_VARS) if not any(m[n] for m in models)
    }
    assert collapsed == expected
    # The DNF built by the grounder is equivalent: simplify keeps the models.
    assert lb.collapse(logic.simplify(t for t in dnf if logic.is_consistent(t))) == expected


def test_action_calls_list_typed_satisfiable_calls_only():
    pddl = Pddl.from_text(*pddl_domains.KITCHEN)
    calls = pddl.action_calls()
    assert "place(a, b)" in calls and "place(b, b)" not in calls  # (not (= ?x ?c))
    assert all(not c.startswith("open(a") for c in calls)  # a is not a box
    assert len(calls) == len(set(calls))


def test_apply_and_is_applicable_on_complete_states():
    pddl = Pddl.from_text(*pddl_domains.KITCHEN)
    s = pddl.initial_state
    assert s[pddl.index("closed(b)")] and pddl.satisfies_axioms(s)
    assert not pddl.is_applicable(s, "place(a, b)")
    s = pddl.apply(s, "open(b)")
    s = pddl.apply(s, "pick(a)")
    assert pddl.is_applicable(s, "place(a, b)")
    s = pddl.apply(s, "place(a, b)")
    assert pddl.holds(s, "(and (in a b) (open b) (not (in a hand)))")
    assert pddl.satisfies_axioms(s)
    s[pddl.index("touching(a, b)")] = False
    assert "the axiom at" in pddl.violated_axiom(s)


def test_static_is_per_proposition_from_ground_effects():
    domain = """(define (domain d) (:requirements :strips :typing)
      (:types ball box - object)
      (:predicates (at ?x - object ?r - object))
      (:action move :parameters (?b - ball ?r - box) :precondition (and) :effect (at ?b ?r)))"""
    pddl = Pddl.from_text(domain, "(define (problem p) (:domain d) (:objects k - ball c e - box))")
    static = {p for p, s in zip(pddl.propositions, pddl.static, strict=True) if s}
    # Only a ball can be moved into a box: everything else about `at` never changes.
    assert static == set(pddl.propositions) - {"at(k, c)", "at(k, e)"}
    assert pddl.static_predicates == ()


def test_pddl_pickles_for_worker_processes_with_identical_labels():
    import pickle

    pddl = Pddl.from_text(*pddl_domains.KITCHEN)
    copy = pickle.loads(pickle.dumps(pddl))
    for call in pddl.action_calls():
        np.testing.assert_array_equal(copy.partial_states(call), pddl.partial_states(call))
    assert copy.hash == pddl.hash


def test_ramified_propositions_are_not_static():
    domain = """(define (domain t) (:requirements :strips :typing :negative-preconditions :domain-axioms)
      (:types sth - object) (:constants hand - object)
      (:predicates (touching ?x - object ?y - object) (torn ?x - sth) (is-tearable ?x - sth))
      (:axiom :vars (?x - object ?y - object) :context (touching ?x ?y) :implies (touching ?y ?x))
      (:axiom :vars (?x - sth) :context (torn ?x) :implies (is-tearable ?x))
      (:action grab :parameters (?a - sth) :precondition (not (touching ?a hand))
        :effect (and (touching ?a hand) (torn ?a))))"""
    pddl = Pddl.from_text(
        domain,
        "(define (problem t1) (:domain t) (:objects a - sth) (:init))",
        distinct_arguments=True,
    )
    static = {p for p, s in zip(pddl.propositions, pddl.static, strict=True) if s}
    # touching(hand, a) changes through the symmetry axiom; is-tearable is a static predicate.
    assert static == {"is-tearable(a)"}
    labels = pddl.labels("grab(a)")
    assert {"touching(hand, a)", "is-tearable(a)", "torn(a)"} <= set(
        pddl.format_literals(labels.post)
    )
    assert {"not touching(hand, a)", "is-tearable(a)"} <= set(pddl.format_literals(labels.pre))


# -- static literals shared across the examples of one problem ------------------------


@pytest.fixture(scope="module")
def locks():
    pddl = Pddl.from_text(*pddl_domains.LOCKS)
    states = all_states(pddl.num_propositions)
    return pddl, states[[pddl.satisfies_axioms(s) for s in states]]


def test_shared_static_labels_are_sound_against_brute_force_over_layouts(locks):
    """Draw sets of examples; a layout (the static propositions' values) is compatible when
    every example's action is applicable in some state with it. In every state of every
    compatible layout in which an example's action applies, its shared labels must hold
    (pre labels before, post labels after)."""
    pddl, states = locks
    calls = pddl.action_calls()
    layouts, layout_of = np.unique(states[:, pddl.static], axis=0, return_inverse=True)
    applicable = {c: np.array([pddl.is_applicable(s, c) for s in states]) for c in calls}
    rng = np.random.default_rng(0)
    checked = gained = refused = 0
    for _ in range(150):
        picked = list(rng.choice(calls, size=int(rng.integers(1, 6))))
        own = np.stack([pddl.partial_states(c) for c in picked])
        compatible = [
            j
            for j in range(len(layouts))
            if all(applicable[c][layout_of == j].any() for c in picked)
        ]
        if not compatible:
            # The true layout would have to satisfy all of them: sharing may reject the set.
            try:
                pddl.share_static(own)
            except lb.SharingError:
                refused += 1
            continue
        shared = pddl.share_static(own)  # must not raise: the examples fit one problem
        assert (shared >= own).all()
        gained += int((shared != own).any())
        for e, call in enumerate(picked):
            for s in states[applicable[call] & np.isin(layout_of, compatible)]:
                post = pddl.apply(s, call)
                for phase, image in ((0, s), (1, post)):
                    assert not (shared[e, phase, 0] & ~image).any(), (picked, e, phase)
                    assert not (shared[e, phase, 1] & image).any(), (picked, e, phase)
                checked += 1
    assert checked > 1000 and gained > 20 and refused > 5, (checked, gained, refused)


def test_sharing_closes_under_the_axioms_and_reports_conflicts(locks):
    pddl, _ = locks
    idx = pddl.index

    def labels(*calls):
        return np.stack([pddl.partial_states(c) for c in calls])

    # jammed(l1), seen where locking fails, holds in the other scene too, and with it
    # (axiom: jammed -> not locked) not locked(l1), which grab(k2) says nothing about.
    own = labels("lock-fail(l1)", "grab(k2)")
    assert not own[1, :, :, idx("jammed(l1)")].any()
    shared = pddl.share_static(own)
    for phase in range(2):
        assert shared[1, phase, 0, idx("jammed(l1)")]
        assert shared[1, phase, 1, idx("locked(l1)")]
        assert not shared[1, phase, :, idx("jammed(l2)")].any()  # nobody saw l2
    # A key that both opens and fails to open l1: not one problem.
    with pytest.raises(lb.SharingError, match=r"matches\(k1, l1\).*example a.*example b"):
        pddl.share_static(labels("unlock(l1, k1)", "unlock-fail(l1, k1)"), example_ids="ab")
    # Grouped by problem, each example keeps its own layout.
    both = labels("unlock(l1, k1)", "unlock-fail(l1, k1)")
    np.testing.assert_array_equal(pddl.share_static(both, groups=[0, 1]), both)
    with pytest.raises(ValueError, match="one entry per example"):
        pddl.share_static(both, groups=[0])


def test_sharing_reports_examples_whose_labels_and_layout_violate_an_axiom():
    # p is static. The two axioms say p and q exclude each other, but unit propagation
    # from q alone derives nothing (each clause keeps two open literals), so set's own
    # labels pass; with p shared into them, the closure conflicts.
    pddl = Pddl.from_text(
        """(define (domain d) (:requirements :strips :domain-axioms)
             (:predicates (p) (q) (r))
             (:action see-p :parameters () :precondition (p) :effect (and))
             (:action set :parameters () :precondition (q) :effect (not (q)))
             (:action reset :parameters () :precondition (not (q)) :effect (and (q) (r)))
             (:axiom :vars () :context (and (p) (q)) :implies (r))
             (:axiom :vars () :context (and (p) (q)) :implies (not (r))))""",
        "(define (problem one) (:domain d) (:objects) (:init))",
    )
    own = np.stack([pddl.partial_states(c) for c in ("see-p", "set")])
    with pytest.raises(lb.SharingError, match=r"example set-1 \(pre image\).*axiom"):
        pddl.share_static(own, example_ids=["see-0", "set-1"])


CONVERSE_DOMAIN = """
(define (domain converse) (:requirements :strips :negative-preconditions :domain-axioms)
  (:predicates (above ?x ?y) (under ?x ?y) (held ?x))
  (:action stack :parameters (?x ?y) :precondition (held ?x)
    :effect (and (not (held ?x)) (above ?x ?y)))
  (:axiom :vars (?x ?y) :context (above ?x ?y) :implies (under ?y ?x))
  (:axiom :vars (?x ?y) :context (under ?y ?x) :implies (above ?x ?y)))
"""
CONVERSE_PROBLEM = "(define (problem p) (:domain converse) (:objects a b))"


def test_a_converse_named_in_no_effect_must_be_declared_derived():
    # Static, `under` would be copied from post to pre: under(b, a) before stack(a, b).
    with pytest.raises(PddlError, match=r"'under'.*derived=\('under',\)"):
        Pddl.from_text(CONVERSE_DOMAIN, CONVERSE_PROBLEM)
    pddl = Pddl.from_text(CONVERSE_DOMAIN, CONVERSE_PROBLEM, derived=("under",))
    states = all_states(pddl.num_propositions)
    states = states[[pddl.satisfies_axioms(s) for s in states]]
    expected, _ = brute_force(pddl, "stack(a, b)", states)
    got = pddl.partial_states("stack(a, b)")
    # `apply` leaves derived atoms as they were; compare the others with brute force
    kept = np.array([pddl.proposition_parts(n)[0] != "under" for n in range(pddl.num_propositions)])
    assert not (got & ~expected)[..., kept].any()
    assert "under(b, a)" in pddl.format_literals(pddl.labels("stack(a, b)").post)
    assert "under(b, a)" not in pddl.format_literals(pddl.labels("stack(a, b)").pre)


def test_frame_rule_and_predicate_lists_are_checked():
    with pytest.raises(ValueError, match="frame rule 'open'.*stated, closure"):
        Pddl.from_text(*pddl_domains.KITCHEN, frame="open")
    with pytest.raises(PddlError, match="derived predicate 'emptyish' is not declared"):
        Pddl.from_text(*pddl_domains.KITCHEN, derived=("emptyish",))
    a = Pddl.from_text(*pddl_domains.KITCHEN)
    b = Pddl.from_text(*pddl_domains.KITCHEN, frame="closure")
    assert a.frame == "stated" and b.label_rule["frame"] == "closure"
    assert a.hash != b.hash  # the labels depend on the rule, so records must tell them apart


ONEOF_DOMAIN = """
(define (domain coin) (:requirements :strips :negative-preconditions :non-deterministic
                                     :conditional-effects)
  (:predicates (heads ?c) (held ?c) (flipped ?c))
  (:action flip :parameters (?c) :precondition (held ?c)
    :effect (and (flipped ?c) (oneof (heads ?c) (not (heads ?c)))
                 (oneof (held ?c) (and (not (held ?c)) (when (heads ?c) (flipped ?c)))))))
"""
ONEOF_PROBLEM = "(define (problem p) (:domain coin) (:objects c d))"


def test_oneof_post_labels_equal_brute_force_over_every_outcome():
    pddl = Pddl.from_text(ONEOF_DOMAIN, ONEOF_PROBLEM)
    states = all_states(pddl.num_propositions)
    for call in pddl_domains.typed_calls(pddl):
        pre = np.array([s for s in states if pddl.is_applicable(s, call)])
        post = np.concatenate([pddl.successors(s, call) for s in pre])
        expected = np.stack(
            [np.stack([pre.all(0), (~pre).all(0)]), np.stack([post.all(0), (~post).all(0)])]
        )
        np.testing.assert_array_equal(pddl.partial_states(call), expected, err_msg=call)
    post = pddl.format_literals(pddl.labels("flip(c)").post)
    assert "flipped(c)" in post and not {"heads(c)", "not heads(c)", "held(c)"} & set(post)
    assert len(pddl.successors(np.eye(pddl.num_propositions, dtype=bool)[1], "flip(c)")) == 4


def test_apply_and_the_planner_refuse_a_oneof_effect_clearly():
    from gp_jax.pddl.planner import Planner

    pddl = Pddl.from_text(ONEOF_DOMAIN, ONEOF_PROBLEM)
    with pytest.raises(PddlError, match="oneof.*successors"):
        pddl.apply(np.zeros(pddl.num_propositions, bool), "flip(c)")
    with pytest.raises(PddlError, match="planner cannot use flip"):
        Planner(pddl, calls=["flip(c)"])
    held = Pddl.from_text(
        ONEOF_DOMAIN, ONEOF_PROBLEM.replace("(:objects c d)", "(:objects c d) (:init (held c))")
    )
    with pytest.raises(PddlError, match="planner cannot use flip"):
        Planner(held)  # reachable from the initial state: grounded, and refused


def test_oneof_needs_two_alternatives():
    bad = ONEOF_DOMAIN.replace("(oneof (heads ?c) (not (heads ?c)))", "(oneof (heads ?c))")
    with pytest.raises(PddlError, match=r"<domain>:6:31: .*two or more"):
        Pddl.from_text(bad, ONEOF_PROBLEM)
