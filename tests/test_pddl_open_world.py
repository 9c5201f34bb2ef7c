"""Labels against brute force over open worlds simulated behind the PDDL (docs/design.md section 2).

The worlds (tests/open_world_sims.py) hold more than their domains say: unnamed things in a
container, free positions after a move, a hand that may let go. Each domain is first checked
to be true of its world (axioms hold in every projected state, a satisfied precondition
means the real action can be done, effects hold after it), then every label of the `stated`
frame rule must hold in every real state the action applies to and in every real successor.
The `closure` rule must fail on the same worlds, at named literals.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any

import numpy as np
import open_world_sims as sims
import pddl_domains
import pytest

from gp_jax.pddl import Pddl, logic, parse_call


@dataclasses.dataclass
class Explored:
    """A world, its domain and every real transition of every action call."""

    world: sims.World
    pddl: Pddl
    states: list[Any]
    proj: np.ndarray  # bool [R, N]: the projection of every real state
    # Per call (all typed calls), int [T, 2]: (real state, real successor) rows, for every real
    # state whose projection satisfies the precondition.
    transitions: dict[str, np.ndarray]
    impossible: list[tuple[str, Any]]  # (call, state): precondition holds, action cannot be done
    escaped: list[tuple[str, Any, Any]]  # (call, state, successor) outside the world's states


def make_pddl(
    world: sims.World | type[sims.World],
    frame: str = "stated",
    derived: tuple[str, ...] | None = None,
    domain: str | None = None,
) -> Pddl:
    return Pddl.from_text(
        world.domain if domain is None else domain,
        world.problem,
        volatile=world.volatile,
        derived=world.derived if derived is None else derived,
        frame=frame,
        distinct_arguments=True,  # the simulated worlds relate distinct things only
    )


def project(world: sims.World, pddl: Pddl, states: list[Any]) -> np.ndarray:
    """bool [R, N]: the complete PDDL state of every real state."""
    proj = np.zeros((len(states), pddl.num_propositions), dtype=bool)
    for r, s in enumerate(states):
        proj[r, [pddl.index(p) for p in world.true_propositions(s)]] = True
    return proj


@functools.cache
def explore(world_type: type[sims.World], domain: str | None = None) -> Explored:
    world = world_type()
    pddl = make_pddl(world, domain=domain)
    states = world.states()
    row = {s: r for r, s in enumerate(states)}
    proj = project(world, pddl, states)
    # Preconditions are read on the projection: evaluate each distinct one once.
    unique, inverse = np.unique(proj, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    transitions: dict[str, np.ndarray] = {}
    impossible, escaped = [], []
    for call in pddl_domains.typed_calls(pddl):
        applies = np.array([pddl.is_applicable(u, call) for u in unique])[inverse]
        name, args = parse_call(call)
        pairs = []
        for r in np.flatnonzero(applies):
            succ = world.successors(states[r], name, args)
            if not succ:
                impossible.append((call, states[r]))
            escaped += [(call, states[r], t) for t in succ if t not in row]
            pairs += sorted((int(r), row[t]) for t in succ if t in row)
        transitions[call] = np.array(pairs, dtype=int).reshape(-1, 2)
    return Explored(world, pddl, states, proj, transitions, impossible, escaped)


@pytest.fixture(scope="module", params=sims.WORLDS, ids=lambda w: w.name)
def explored(request) -> Explored:
    return explore(request.param)


def literal(pddl: Pddl, text: str) -> tuple[int, int]:
    """`not p(a, b)` -> (1, index of p(a, b)); `p(a, b)` -> (0, index): a label matrix position."""
    negated = text.startswith("not ")
    return int(negated), pddl.index(text[4:] if negated else text)


def _true_in(state: np.ndarray, lit: int) -> bool:
    return bool(state[lit]) if lit >= 0 else not state[~lit]


def fired_effects(outcome: list, pre: np.ndarray) -> tuple[list[int], list[int]]:
    """(propositions set, propositions cleared) by an outcome: conditions read in `pre`,
    deletes before adds."""
    fired = [
        lit for cond, lit in outcome if any(all(_true_in(pre, m) for m in term) for term in cond)
    ]
    adds = {lit for lit in fired if lit >= 0}
    return sorted(adds), sorted({~lit for lit in fired if lit < 0} - adds)


# -- the domains are true of their worlds ---------------------------------------------------


def test_domain_is_a_true_description_of_every_simulated_world(explored):
    pddl, proj, states = explored.pddl, explored.proj, explored.states
    unique, first = np.unique(proj, axis=0, return_index=True)
    for u, r in zip(unique, first, strict=True):
        assert pddl.satisfies_axioms(u), f"{states[r]} violates {pddl.violated_axiom(u)}"
    assert not explored.impossible, (
        f"precondition holds, action impossible: {explored.impossible[:3]}"
    )
    assert not explored.escaped, f"successors outside the world's states: {explored.escaped[:3]}"
    static = pddl.static
    triples = 0
    for call, pairs in explored.transitions.items():
        outcomes = pddl.ground(call).outcomes
        for r in np.unique(pairs[:, 0]):
            after = proj[pairs[pairs[:, 0] == r, 1]]  # [S, N]
            ok = np.zeros(len(after), dtype=bool)
            for outcome in outcomes:  # some `oneof` outcome holds in each successor
                adds, deletes = fired_effects(outcome, proj[r])
                ok |= after[:, adds].all(axis=1) & ~after[:, deletes].any(axis=1)
            bad = np.flatnonzero(~ok)
            assert not bad.size, f"{call}: the effects fail from {states[r]} in {after[bad[0]]}"
            changed = np.flatnonzero((after[:, static] != proj[r, static]).any(axis=0))
            assert not changed.size, (
                f"{call} changes the static {pddl.propositions[np.flatnonzero(static)[changed[0]]]} "
                f"from {states[r]}"
            )
        triples += len(pairs)
        # A call the library drops as unsatisfiable with the axioms applies to no real state.
        if call not in pddl.action_calls():
            assert not len(pairs), f"{call} applies to {states[pairs[0, 0]]}"
    # Every satisfiable call is exercised by the world: the brute force below is not vacuous.
    assert all(len(explored.transitions[c]) for c in pddl.action_calls())
    assert triples > 1000, triples


# -- the stated rule is sound in the open world ---------------------------------------------


def check_labels(explored: Explored, pddl: Pddl) -> tuple[dict[str, dict[str, tuple]], int]:
    """Labels of every call against every real transition.

    Returns ({call: {literal: (real state, real successor)}} for every label literal that a
    real state (`pre ...`, successor None) or a real successor contradicts, the number of
    (real state, call, successor) triples checked).
    """
    proj, states = explored.proj, explored.states
    wrong: dict[str, dict[str, tuple]] = {}
    triples = 0
    for call in pddl.action_calls():
        label = pddl.partial_states(call)
        pairs = explored.transitions[call]
        triples += len(pairs)
        found: dict[str, tuple] = {}
        for phase in (0, 1):
            seen = proj[pairs[:, phase]]  # [T, N]
            bad = np.stack([label[phase, 0] & ~seen, label[phase, 1] & seen], axis=1)
            for sign, n in zip(*np.nonzero(bad.any(axis=0)), strict=True):
                k = int(np.flatnonzero(bad[:, sign, n])[0])  # the first witness
                text = ("", "not ")[sign] + pddl.propositions[n]
                r, t = pairs[k]
                found[("pre ", "")[phase] + text] = (states[r], states[t] if phase else None)
        if found:
            wrong[call] = found
    return wrong, triples


def test_stated_labels_hold_in_every_real_state_and_real_successor(explored):
    wrong, triples = check_labels(explored, explored.pddl)
    assert not wrong, f"unsound stated labels (literal: (real state, real successor)): {wrong}"
    assert triples > 1000, triples


# -- the closure rule is not ----------------------------------------------------------------

# (world, `derived` of the domain (None: the world's), call, a closure label literal that some
# real successor contradicts). Each is a premise the axioms drew from, destroyed by the action.
CLOSURE_COUNTEREXAMPLES = {
    "hidden_container": [
        # Lifted out, a may be held over the box: in(a, b) -> not above(a, b) is gone.
        (None, "take-out(a, b)", "not above(a, b)"),
        # Before: not in(a, hand) -> not above(a, b). Picked up, a may be held over the box.
        (None, "pick(a)", "not above(a, b)"),
        # Before: in(a, hand) -> not in(a, b). Dropped over the open box, a may fall in.
        (None, "drop(a)", "not in(a, b)"),
        # Without `empty` declared derived, closure carries in(a, b) -> not empty(b); the
        # box is empty after when no unnamed thing was in it (or one came out with a).
        ((), "take-out(a, b)", "not empty(b)"),
    ],
    "free_positions": [
        # on(a, b) -> above(a, b), touching(a, b), not next-to(a, b): lifted, a may be
        # anywhere (behind is volatile: neither rule carries it).
        (None, "unstack(a, b)", "above(a, b)"),
        (None, "unstack(a, b)", "touching(a, b)"),
        (None, "unstack(a, b)", "touching(b, a)"),
        (None, "unstack(a, b)", "not next-to(a, b)"),
    ],
    "attach_push": [
        # on(a, b) -> above(a, b), touching(a, b): pushed off, a slid away or lies beside b.
        (None, "push-off(a, b)", "above(a, b)"),
        (None, "push-off(a, b)", "touching(a, b)"),
        # attached(a, b) -> touching(a, b): detached, a may be pulled away.
        (None, "detach(a, b)", "touching(a, b)"),
        # held(a) -> not on(a, b): held over b, a stands on b once released.
        (None, "release(a)", "not on(a, b)"),
    ],
}


def test_closure_labels_literals_that_a_real_successor_contradicts(explored):
    world = explored.world
    stated = explored.pddl
    by_derived: dict[tuple[str, ...] | None, dict] = {}
    for derived, call, text in CLOSURE_COUNTEREXAMPLES[world.name]:
        if derived not in by_derived:
            by_derived[derived] = check_labels(explored, make_pddl(world, "closure", derived))[0]
        wrong = by_derived[derived].get(call, {})
        assert text in wrong, f"closure should label {text} after {call} and be wrong: {wrong}"
        state, successor = wrong[text]
        sign, n = literal(stated, text)
        after = explored.proj[explored.states.index(successor)]
        assert after[n] == bool(sign), (call, text, successor)  # the successor contradicts it
        # The stated rule does not label it (with the world's own derived predicates).
        assert not stated.partial_states(call)[1, sign, n], (call, text)
    # Closure is wrong after the action only: its pre labels are the same as stated's.
    for wrong in by_derived.values():
        assert not any(k.startswith("pre ") for w in wrong.values() for k in w), wrong


def test_stated_rule_needs_derived_predicates_declared():
    # take-out states `not empty(b)`; whether b is empty after depends on things the
    # problem does not name. Declared derived, it is not carried (the test above); not
    # declared, the stated rule carries it and a real successor has empty(b).
    explored = explore(sims.HiddenContainer)
    wrong, _ = check_labels(explored, make_pddl(explored.world, "stated", derived=()))
    assert set(wrong) == {"take-out(a, b)", "take-out(c, b)"}, wrong
    for call in wrong:
        assert set(wrong[call]) == {"not empty(b)"}, wrong[call]
        successor = wrong[call]["not empty(b)"][1]
        assert successor.hidden == 0 and "box" not in successor.loc


# -- the stated labels are not empty --------------------------------------------------------

# (world, call, literal): stated post literals that are neither effects nor ramifications of
# them: a stated literal the action leaves alone, or a static one the axioms draw.
PERSISTING = {
    "hidden_container": [
        ("take-out(a, b)", "open(b)"),  # stated
        ("take-out(a, b)", "fits(a, b)"),  # static, from in(a, b) by an axiom
        ("put-in(a, b)", "fits(a, b)"),  # stated and static
        ("dump(b)", "open(b)"),  # stated
    ],
    "free_positions": [
        ("unstack(a, b)", "not on(c, a)"),  # stated: a was clear
        ("put-beside(a, b)", "not on(b, c)"),  # stated: b stands on the table
    ],
    "attach_push": [
        ("detach(a, b)", "held(a)"),
        ("push-off(a, b)", "not attached(a, c)"),
        ("collide(a, b)", "held(a)"),
    ],
}


def test_stated_labels_keep_the_effects_and_the_stated_literals_that_persist(explored):
    pddl, proj = explored.pddl, explored.proj
    never_carried = set(pddl.volatile) | set(pddl.derived)
    checked = 0
    for call in pddl.action_calls():
        label = pddl.partial_states(call)
        ground = pddl.ground(call)
        outcomes = ground.outcomes
        pairs = explored.transitions[call]
        # The unconditional effects every outcome has, deletes before adds.
        sets = [fired_effects([e for e in o if e[0] == logic.TRUE], proj[0]) for o in outcomes]
        conditional = {
            logic.prop_of(lit) for o in outcomes for cond, lit in o if cond != logic.TRUE
        }
        adds = set.intersection(*(set(a) for a, _ in sets)) - conditional
        deletes = set.intersection(*(set(d) for _, d in sets)) - conditional
        assert all(label[1, 0, n] for n in adds), (call, "missing an add effect")
        assert all(label[1, 1, n] for n in deletes), (call, "missing a delete effect")
        named = {logic.prop_of(lit) for o in outcomes for _, lit in o}
        # A stated literal that no effect names and that the world keeps is labelled after.
        terms = ground.precondition
        for lit in terms[0] if len(terms) == 1 else ():
            n = logic.prop_of(lit)
            if n in named or pddl.proposition_parts(n)[0] in never_carried:
                continue
            sign = int(lit < 0)
            if (proj[pairs[:, 1], n] != bool(sign)).all():
                assert label[1, sign, n], f"{call}: {pddl.format_literals([lit])} not carried"
                checked += 1
        # What is known of a static proposition before is known after.
        static = pddl.static
        np.testing.assert_array_equal(label[0][:, static], label[1][:, static], err_msg=call)
    assert checked >= 5, checked
    for call, text in PERSISTING[explored.world.name]:
        sign, n = literal(pddl, text)
        assert pddl.partial_states(call)[1, sign, n], f"{text} should stay labelled after {call}"


# -- a oneof effect -------------------------------------------------------------------------


def test_oneof_leaves_the_nondeterministic_proposition_unlabelled_and_stays_sound():
    explored = explore(sims.AttachPush)
    pddl, proj = explored.pddl, explored.proj
    held = pddl.index("held(a)")
    wrong, _ = check_labels(explored, pddl)
    calls = [c for c in pddl.action_calls() if c.startswith("try-attach(a,")]
    assert len(calls) == 2
    for call in calls:
        y = parse_call(call)[1][1]
        assert len(pddl.ground(call).outcomes) == 2
        label = pddl.partial_states(call)
        assert label[0, 0, held] and not label[1, :, held].any(), call
        # What both outcomes share stays labelled.
        for text in (f"attached(a, {y})", f"attached({y}, a)", f"touching(a, {y})"):
            assert label[1, 0, pddl.index(text)], (call, text)
        # The world does both from one real state, as the library's successors do.
        pairs = explored.transitions[call]
        r = pairs[0, 0]
        assert set(proj[pairs[pairs[:, 0] == r, 1], held]) == {False, True}
        assert set(pddl.successors(proj[r], call)[:, held]) == {False, True}
        assert call not in wrong, wrong.get(call)


# -- without axioms the two rules agree ------------------------------------------------------


@pytest.mark.parametrize("name", ["switches", "shop"])
def test_stated_and_closure_give_identical_labels_without_axioms(name):
    stated = Pddl.from_text(*pddl_domains.ALL[name], frame="stated")
    closure = Pddl.from_text(*pddl_domains.ALL[name], frame="closure")
    assert not stated.closure.clauses
    carried = 0
    for call in stated.action_calls():
        label = stated.partial_states(call)
        np.testing.assert_array_equal(label, closure.partial_states(call), err_msg=call)
        named = {logic.prop_of(lit) for o in stated.ground(call).outcomes for _, lit in o}
        carried += int(label[1][:, sorted(set(range(stated.num_propositions)) - named)].any())
    # The frame rule is exercised: some post labels hold literals that no effect names.
    assert carried >= 3, carried


# -- why the world check compares static propositions ---------------------------------------


def test_world_check_rejects_a_domain_that_leaves_a_moving_relation_static():
    # Without drop's `not above`, no effect names `above`: it is a static predicate, and
    # static literals are carried and shared between pre and post. The world moves it (a
    # picked thing may be held over the box): the world check must reject the domain.
    assert sims.BINS_DOMAIN.count("(and (not (above ?x ?b))") == 1
    domain = sims.BINS_DOMAIN.replace("(and (not (above ?x ?b))", "(and")
    explored = explore(sims.HiddenContainer, domain)
    pddl, proj = explored.pddl, explored.proj
    assert "above" in pddl.static_predicates
    n = pddl.index("above(a, b)")
    pairs = explored.transitions["pick(a)"]
    assert (proj[pairs[:, 0], n] != proj[pairs[:, 1], n]).any()
    with pytest.raises(AssertionError, match=r"changes the static above\(a, b\)"):
        test_domain_is_a_true_description_of_every_simulated_world(explored)
