"""Labels against brute force over open worlds simulated behind the PDDL (DESIGN.md section 2).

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
import pytest

from gp_jax.pddl import Pddl, parse_call

Triples = list[tuple[int, np.ndarray]]  # (real state row, rows of its real successors)


@dataclasses.dataclass
class Explored:
    """A world, its domain and every real transition of every action call."""

    world: sims.World
    pddl: Pddl
    states: list[Any]
    proj: np.ndarray  # bool [R, N]: the projection of every real state
    transitions: dict[str, Triples]  # per action call, the real states it applies to
    impossible: list[tuple[str, Any]]  # (call, state): precondition holds, action cannot be done
    escaped: list[tuple[str, Any, Any]]  # (call, state, successor) outside the world's states


def make_pddl(world: sims.World, frame: str = "stated", derived: tuple[str, ...] | None = None):
    return Pddl.from_text(
        world.domain,
        world.problem,
        volatile=world.volatile,
        derived=world.derived if derived is None else derived,
        frame=frame,
        distinct_arguments=True,  # the simulated worlds relate distinct things only
    )


@functools.cache
def explore(world_type: type[sims.World]) -> Explored:
    world = world_type()
    pddl = make_pddl(world)
    states = world.states()
    row = {s: r for r, s in enumerate(states)}
    proj = np.zeros((len(states), pddl.num_propositions), dtype=bool)
    for r, s in enumerate(states):
        proj[r, [pddl.index(p) for p in world.true_propositions(s)]] = True
    # Preconditions are read on the projection: evaluate each distinct one once.
    unique, inverse = np.unique(proj, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    transitions: dict[str, Triples] = {}
    impossible, escaped = [], []
    for call in all_calls(pddl):
        applies = np.array([pddl.is_applicable(u, call) for u in unique])[inverse]
        name, args = parse_call(call)
        triples = []
        for r in np.flatnonzero(applies):
            succ = world.successors(states[r], name, args)
            if not succ:
                impossible.append((call, states[r]))
            escaped += [(call, states[r], t) for t in succ if t not in row]
            triples.append((int(r), np.array(sorted(row[t] for t in succ if t in row))))
        transitions[call] = triples
    return Explored(world, pddl, states, proj, transitions, impossible, escaped)


def all_calls(pddl: Pddl) -> list[str]:
    """Every typed call, also those `action_calls` drops as unsatisfiable."""
    calls = []
    for action in pddl.actions.values():
        domains = [
            [o for o in pddl.objects if any(pddl.is_of_type(o, t) for t in types)]
            for _, types in action.parameters
        ]
        calls += [
            f"{action.name}({', '.join(args)})" if args else action.name
            for args in _product(domains)
        ]
    return calls


def _product(domains: list[list[str]]) -> list[tuple[str, ...]]:
    out: list[tuple[str, ...]] = [()]
    for d in domains:
        out = [(*t, o) for t in out for o in d]
    return out


@pytest.fixture(scope="module", params=sims.WORLDS, ids=lambda w: w.name)
def explored(request) -> Explored:
    return explore(request.param)


def holds(label: np.ndarray, states: np.ndarray) -> np.ndarray:
    """bool [S]: whether each complete state bool [S, N] satisfies a label bool [2, N]."""
    return ~((label[0] & ~states) | (label[1] & states)).any(axis=1)


def literal(pddl: Pddl, text: str) -> tuple[int, int]:
    """`not p(a, b)` -> (1, index of p(a, b)); `p(a, b)` -> (0, index): a label matrix position."""
    negated = text.startswith("not ")
    return int(negated), pddl.index(text[4:] if negated else text)


def _true_in(state: np.ndarray, lit: int) -> bool:
    return bool(state[lit]) if lit >= 0 else not state[~lit]


def _cond_holds(cond: list, state: np.ndarray) -> bool:
    return any(all(_true_in(state, m) for m in term) for term in cond)


def outcome_holds(outcome: list, pre: np.ndarray, post: np.ndarray) -> bool:
    """Whether a ground outcome's effects (conditions read in `pre`, deletes before adds) hold."""
    fired = [lit for cond, lit in outcome if _cond_holds(cond, pre)]
    adds = {lit for lit in fired if lit >= 0}
    deletes = {~lit for lit in fired if lit < 0} - adds
    return all(post[a] for a in adds) and not any(post[d] for d in deletes)


# -- the domains are true of their worlds ---------------------------------------------------


def test_domain_is_a_true_description_of_every_simulated_world(explored):
    pddl, proj, states = explored.pddl, explored.proj, explored.states
    for r in np.flatnonzero([not pddl.satisfies_axioms(u) for u in proj]):
        pytest.fail(f"{states[r]} projects to a state violating {pddl.violated_axiom(proj[r])}")
    assert not explored.impossible, (
        f"precondition holds, action impossible: {explored.impossible[:3]}"
    )
    assert not explored.escaped, f"successors outside the world's states: {explored.escaped[:3]}"
    static = pddl.static
    triples = 0
    for call, transitions in explored.transitions.items():
        outcomes = pddl.ground(call).outcomes
        for r, succ in transitions:
            for t in succ:
                assert any(outcome_holds(o, proj[r], proj[t]) for o in outcomes), (
                    f"{call}: the effects fail from {states[r]} to {states[t]}"
                )
                assert (proj[r, static] == proj[t, static]).all(), (
                    f"{call} changes a static proposition from {states[r]} to {states[t]}"
                )
                triples += 1
        # A call the library drops as unsatisfiable with the axioms applies to no real state.
        if call not in pddl.action_calls():
            assert not transitions, f"{call} applies to {states[transitions[0][0]]}"
    # Every satisfiable call is exercised by the world: the brute force below is not vacuous.
    assert all(explored.transitions[c] for c in pddl.action_calls())
    assert triples > 1000, triples


# -- the stated rule is sound in the open world ---------------------------------------------


def check_labels(explored: Explored, pddl: Pddl) -> tuple[dict[str, dict[str, tuple]], int]:
    """Labels of every call against every real transition.

    Returns ({call: {literal: (real state, real successor)}} for every label literal that a
    real state or successor contradicts (pre literals have successor None), the number of
    (real state, call, successor) triples checked).
    """
    proj, states = explored.proj, explored.states
    wrong: dict[str, dict[str, tuple]] = {}
    triples = 0
    for call in pddl.action_calls():
        label = pddl.partial_states(call)
        found = wrong.setdefault(call, {})
        for r, succ in explored.transitions[call]:
            triples += len(succ)
            for phase, rows in ((0, np.array([r])), (1, succ)):
                bad_pos = label[phase, 0] & ~proj[rows]  # [S, N]
                bad_neg = label[phase, 1] & proj[rows]
                for k, n in np.argwhere(bad_pos | bad_neg):
                    text = pddl.propositions[n] if bad_pos[k, n] else f"not {pddl.propositions[n]}"
                    witness = states[rows[k]] if phase else None
                    found.setdefault(text if phase else f"pre {text}", (states[r], witness))
        if not found:
            del wrong[call]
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
