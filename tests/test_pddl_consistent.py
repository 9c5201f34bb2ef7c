"""The consistent-state decoder and disjunctive axioms, against brute force over every state."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from pysat.solvers import Solver

from gp_jax.envs.gridworld import load_pddl as gridworld_pddl
from gp_jax.envs.gridworld.sampler import consistent_states, layout_evidence
from gp_jax.envs.twentybn import load_pddl as twentybn_pddl
from gp_jax.pddl import Pddl, PddlError
from gp_jax.pddl.consistent import (
    EPS,
    InconsistentEvidence,
    breaks_axioms,
    broken_clauses,
    most_likely_state,
    most_likely_states,
)
from tests import pddl_domains as dom
from tests.consistent_domains import ROOMS, rooms_axioms_hold

# Ties closer than this may be broken either way (integer weights; see consistent.SCALE).
TOL = 1e-4


def _all_states(n: int) -> np.ndarray:
    return np.array(list(itertools.product([False, True], repeat=n)), dtype=bool)


def _loglik(states: np.ndarray, probs: np.ndarray) -> np.ndarray:
    """log-likelihood of states [S, N] under probs [N] (NaN: no weight), clamped as the
    decoder clamps: [S]."""
    known = ~np.isnan(probs)
    q = np.clip(np.where(known, probs, 0.5), EPS, 1 - EPS)
    terms = np.where(states, np.log(q), np.log1p(-q))
    return (terms * known).sum(axis=1)


@pytest.fixture(scope="module")
def rooms():
    return Pddl.from_text(*ROOMS, frame="closure")


@pytest.fixture(scope="module")
def rooms_states(rooms):
    """Every assignment of the 14 propositions and whether the axioms (in Python) hold."""
    states = _all_states(rooms.num_propositions)
    valid = np.array(
        [rooms_axioms_hold(dict(zip(rooms.propositions, s, strict=True))) for s in states]
    )
    return states, valid


@pytest.fixture(scope="module")
def kitchen():
    return Pddl.from_text(*dom.KITCHEN, distinct_arguments=True)


def _random_probs(rng: np.random.Generator, n: int, nan_share: float = 0.2) -> np.ndarray:
    p = rng.random(n)
    # Some confident entries, some exact 0 / 1 (clamped), some unknown.
    sure = rng.random(n) < 0.2
    p[sure] = rng.choice([0.0, 1.0, 0.999, 0.001], size=int(sure.sum()))
    p[rng.random(n) < nan_share] = np.nan
    return p


def _random_evidence(rng: np.random.Generator, truth: np.ndarray, k: int) -> np.ndarray:
    """k literals of a state that satisfies the axioms, as bool [2, N]."""
    ev = np.zeros((2, len(truth)), dtype=bool)
    for n in rng.choice(len(truth), size=k, replace=False):
        ev[0 if truth[n] else 1, n] = True
    return ev


def test_disjunctive_axioms_ground_to_the_clauses_python_states(rooms, rooms_states):
    """`exists`, `forall`, `or` of `and`s and `imply` conclusions: the ground clauses admit
    exactly the states the axioms written in Python admit."""
    states, valid = rooms_states
    assert rooms.num_propositions == 14
    assert 0 < valid.sum() < len(states)
    np.testing.assert_array_equal(~breaks_axioms(rooms, states), valid)
    assert max(len(c.literals) for c in rooms.closure.clauses) >= 3


@pytest.mark.parametrize("frame", ["closure", "stated"])
def test_labels_with_disjunctive_axioms_are_sound_and_closed_world_exact(frame, rooms_states):
    """Brute force over every state the axioms admit: pre labels hold wherever the call applies
    and post labels in every successor; with the `closure` frame (effects complete, which is
    checked first) they are exactly the literals common to all those states."""
    pddl = Pddl.from_text(*ROOMS, frame=frame)
    states, valid = rooms_states
    good = states[valid]
    rows = {s.tobytes() for s in good}
    checked = 0
    for call in pddl.action_calls():
        pre = np.array([s for s in good if pddl.is_applicable(s, call)])
        if len(pre) == 0:
            continue
        post = np.stack([pddl.apply(s, call) for s in pre])
        assert {s.tobytes() for s in post} <= rows, f"{call} breaks an axiom"
        lab = pddl.partial_states(call)
        for phase, xs in ((0, pre), (1, post)):
            assert xs[:, lab[phase, 0]].all() and not xs[:, lab[phase, 1]].any(), (call, phase)
            if frame == "closure":
                np.testing.assert_array_equal(lab[phase, 0], xs.all(axis=0), err_msg=call)
                np.testing.assert_array_equal(lab[phase, 1], (~xs).all(axis=0), err_msg=call)
        checked += 1
    assert checked >= 30


def test_unit_propagation_uses_clauses_of_three_literals(rooms):
    """`lit(p2)` and `not open(p2)` leave one thing to be in p2; with t1 elsewhere, t2 is."""
    names = rooms.propositions
    lits = [names.index("lit(p2)"), ~names.index("open(p2)"), names.index("in(t1, p1)")]
    closed = rooms.closure.close(lits)
    assert names.index("in(t2, p2)") in closed
    assert ~names.index("held(t2)") in closed


@pytest.mark.parametrize("seed", range(3))
def test_most_likely_state_equals_brute_force_on_rooms(rooms, rooms_states, seed):
    """Random probabilities with NaNs, 0 and 1, with and without evidence: the decoded state
    satisfies the axioms and the evidence and is as likely as the best of every state."""
    states, valid = rooms_states
    good = states[valid]
    rng = np.random.default_rng(seed)
    n = rooms.num_propositions
    for trial in range(40):
        probs = _random_probs(rng, n)
        ev = None
        admitted = good
        if trial % 2:
            ev = _random_evidence(rng, good[rng.integers(len(good))], k=int(rng.integers(1, 5)))
            admitted = good[good[:, ev[0]].all(axis=1) & ~good[:, ev[1]].any(axis=1)]
        got = most_likely_state(rooms, probs, evidence=ev)
        assert got.dtype == bool and got.shape == (n,)
        assert got.tobytes() in {s.tobytes() for s in admitted}
        best = _loglik(admitted, probs).max()
        assert _loglik(got[None], probs)[0] >= best - TOL


@pytest.mark.parametrize("domain", ["kitchen", "locks"])
def test_most_likely_state_equals_brute_force_on_label_test_domains(domain):
    pddl = Pddl.from_text(
        *{"kitchen": dom.KITCHEN, "locks": dom.LOCKS}[domain], distinct_arguments=True
    )
    n = pddl.num_propositions
    assert n <= 16
    states = _all_states(n)
    good = states[[pddl.satisfies_axioms(s) for s in states]]
    rng = np.random.default_rng(7)
    for _ in range(30):
        probs = _random_probs(rng, n)
        got = most_likely_state(pddl, probs)
        assert pddl.satisfies_axioms(got)
        assert _loglik(got[None], probs)[0] >= _loglik(good, probs).max() - TOL


def _random_cnf_domain(rng: np.random.Generator, n: int, k: int) -> str:
    """A domain of n 0-ary predicates, k random axioms `(or LITERAL ...)` and a few
    equivalences (`vi <-> vj` or `vi <-> not vj`, as two binary clauses)."""
    axioms = []

    def lit(i: int, positive: bool) -> str:
        return f"(v{i})" if positive else f"(not (v{i}))"

    for _ in range(k):
        props = rng.choice(n, size=int(rng.integers(1, 5)), replace=False)
        lits = [lit(i, rng.random() < 0.5) for i in props]
        axioms.append(f"(:axiom :vars () :context (and) :implies (or {' '.join(lits)}))")
    for _ in range(int(rng.integers(0, 4))):
        i, j = rng.choice(n, size=2, replace=False)
        same = bool(rng.random() < 0.5)
        for a, b in (((i, False), (j, same)), ((i, True), (j, not same))):
            axioms.append(f"(:axiom :vars () :context (and) :implies (or {lit(*a)} {lit(*b)}))")
    preds = " ".join(f"(v{i})" for i in range(n))
    return (
        f"(define (domain cnf) (:requirements :strips :domain-axioms) (:predicates {preds}) "
        + " ".join(axioms)
        + ")"
    )


@pytest.mark.parametrize("seed", range(8))
def test_most_likely_state_equals_brute_force_on_random_clause_sets(seed):
    """Random clauses of one to four literals over 12 propositions, with random evidence
    (unit clauses, equivalent propositions, monotone literals, independent parts: every
    reduction before the solver gets exercised, and infeasible evidence too)."""
    rng = np.random.default_rng(100 + seed)
    problem = "(define (problem p) (:domain cnf) (:init) (:goal (and)))"
    n = 12
    for _ in range(4):
        try:
            pddl = Pddl.from_text(_random_cnf_domain(rng, n, int(rng.integers(4, 30))), problem)
        except PddlError:
            continue  # two unit axioms that contradict each other
        states = _all_states(n)
        good = states[~breaks_axioms(pddl, states)]
        for trial in range(10):
            probs = _random_probs(rng, n)
            if not len(good):
                with pytest.raises(InconsistentEvidence, match="no model"):
                    most_likely_state(pddl, probs)
                continue
            ev, admitted = None, good
            if trial % 2:
                ev = _random_evidence(rng, states[rng.integers(len(states))], k=2)
                admitted = good[good[:, ev[0]].all(axis=1) & ~good[:, ev[1]].any(axis=1)]
            if not len(admitted):
                with pytest.raises(InconsistentEvidence, match="contradicts the axioms"):
                    most_likely_state(pddl, probs, evidence=ev)
                continue
            got = most_likely_state(pddl, probs, evidence=ev)
            assert got.tobytes() in {s.tobytes() for s in admitted}
            assert _loglik(got[None], probs)[0] >= _loglik(admitted, probs).max() - TOL


def test_ties_and_all_unknown(rooms):
    n = rooms.num_propositions
    for probs in (np.full(n, np.nan), np.full(n, 0.5)):
        got = most_likely_state(rooms, probs)
        assert not breaks_axioms(rooms, got[None])[0]


def test_evidence_forms_agree_and_batches_match_single_states(rooms, rooms_states):
    states, valid = rooms_states
    good = states[valid]
    rng = np.random.default_rng(3)
    probs = np.stack([_random_probs(rng, rooms.num_propositions) for _ in range(6)])
    masks = np.stack([_random_evidence(rng, good[i * 17], 3) for i in range(6)])
    maps = [
        {rooms.propositions[n]: bool(s == 0) for s, n in zip(*np.nonzero(m), strict=True)}
        for m in masks
    ]
    batch = most_likely_states(rooms, probs, evidence=masks)
    assert batch.shape == probs.shape
    np.testing.assert_array_equal(batch, most_likely_states(rooms, probs, evidence=maps))
    for b in range(6):
        np.testing.assert_array_equal(
            batch[b], most_likely_state(rooms, probs[b], evidence=maps[b])
        )
    np.testing.assert_array_equal(
        most_likely_states(rooms, probs), [most_likely_state(rooms, p) for p in probs]
    )
    # One [2, N] mask for the whole batch.
    np.testing.assert_array_equal(
        most_likely_states(rooms, probs, evidence=masks[0]),
        [most_likely_state(rooms, p, evidence=masks[0]) for p in probs],
    )


def test_infeasible_evidence_names_the_conflicting_literals(rooms):
    n = rooms.num_propositions
    probs = np.full(n, 0.3)
    # Held things are nowhere: held(t1) and in(t1, p2) contradict the axioms; open(p3) is
    # innocent and must not be named.
    ev = {"held(t1)": True, "in(t1, p2)": True, "open(p3)": True}
    with pytest.raises(InconsistentEvidence) as e:
        most_likely_state(rooms, probs, evidence=ev)
    assert set(e.value.literals) == {"held(t1)", "in(t1, p2)"}
    assert "held(t1)" in str(e.value) and "in(t1, p2)" in str(e.value)
    assert "open(p3)" not in str(e.value)
    assert isinstance(e.value, PddlError)
    # A conflict through a clause of three literals: t1 and t2 both elsewhere, p2 lit, closed.
    ev = {"lit(p2)": True, "open(p2)": False, "in(t1, p1)": True, "in(t2, p3)": True}
    with pytest.raises(InconsistentEvidence) as e:
        most_likely_state(rooms, probs, evidence=ev)
    assert set(e.value.literals) == {"lit(p2)", "not open(p2)", "in(t1, p1)", "in(t2, p3)"}
    # Evidence that contradicts itself.
    mask = np.zeros((2, n), dtype=bool)
    mask[:, 0] = True
    with pytest.raises(InconsistentEvidence, match=r"both true and false of in\(t1, p1\)"):
        most_likely_state(rooms, probs, evidence=mask)


def test_evidence_against_an_equivalence_names_both_sides():
    domain = """(define (domain eq) (:requirements :strips :domain-axioms)
      (:predicates (a) (b) (c))
      (:axiom :vars () :context (a) :implies (b))
      (:axiom :vars () :context (b) :implies (a))
      (:axiom :vars () :context (a) :implies (not (c)))
      (:axiom :vars () :context (not (c)) :implies (a)))"""
    pddl = Pddl.from_text(domain, "(define (problem p) (:domain eq) (:init) (:goal (and)))")
    probs = np.array([0.9, 0.2, 0.9])  # a and c both likely, but a == b == not c
    got = most_likely_state(pddl, probs)
    # a b c: true true false scores log .9 + log .2 + log .1; false false true beats it.
    np.testing.assert_array_equal(got, [False, False, True])
    with pytest.raises(InconsistentEvidence) as e:
        most_likely_state(pddl, probs, evidence={"a": True, "b": False})
    assert set(e.value.literals) == {"a", "not b"}
    with pytest.raises(InconsistentEvidence) as e:
        most_likely_state(pddl, probs, evidence={"b": True, "c": True})
    assert set(e.value.literals) == {"b", "c"}


def test_bad_input_is_refused_clearly(rooms):
    n = rooms.num_propositions
    with pytest.raises(ValueError, match=rf"float \[{n}\]"):
        most_likely_state(rooms, np.zeros(n + 1))
    with pytest.raises(ValueError, match=r"in\(t1, p2\) has 1.5"):
        most_likely_state(rooms, np.r_[0.1, 1.5, np.zeros(n - 2)])
    with pytest.raises(ValueError, match="not a proposition"):
        most_likely_state(rooms, np.zeros(n), evidence={"in(t1, t2)": True})
    with pytest.raises(ValueError, match=rf"bool \[2, {n}\]"):
        most_likely_state(rooms, np.zeros(n), evidence=np.zeros((2, n), dtype=int))
    with pytest.raises(ValueError, match="3 entries for 2 states"):
        most_likely_states(rooms, np.zeros((2, n)), evidence=[None] * 3)


def test_broken_clauses_read_the_ground_clauses_and_agree_with_satisfies_axioms(kitchen):
    states = _all_states(kitchen.num_propositions)
    flags = breaks_axioms(kitchen, states)
    for s, flag in zip(states[::7], flags[::7], strict=True):
        broken = broken_clauses(kitchen, s)
        assert bool(broken) == bool(flag) == (not kitchen.satisfies_axioms(s))
    s = np.zeros(kitchen.num_propositions, dtype=bool)
    s[kitchen.index("in(a, hand)")] = True
    broken = broken_clauses(kitchen, s)
    assert any(
        "not in(a, hand) or touching(a, hand)" in b and "the axiom at" in b for b in broken
    ), broken


def test_conclusions_that_multiply_out_too_far_are_refused():
    things = " ".join(f"o{i}" for i in range(14))
    domain = """(define (domain big) (:requirements :strips :domain-axioms)
      (:predicates (p ?x) (q ?x))
      (:axiom :vars (?y) :context (p ?y)
        :implies (exists (?x) (and (p ?x) (q ?x) (not (= ?x ?y))))))"""
    problem = f"(define (problem b) (:domain big) (:objects {things}) (:init) (:goal (and)))"
    with pytest.raises(PddlError, match="more than 4096 clauses"):
        Pddl.from_text(domain, problem)


# -- Gridworld: the axioms now say what the enumeration encodes ---------------


@pytest.fixture(scope="module")
def grid():
    pddl = gridworld_pddl()
    return pddl, consistent_states(pddl), layout_evidence(pddl)


def test_gridworld_axiom_states_with_the_layout_fixed_are_exactly_consistent_states(grid):
    """Every model of the ground clauses with the non-changeable propositions fixed from
    :init (enumerated by the SAT solver), against the enumeration of the scene."""
    pddl, states, ev = grid
    assert (~ev.any(axis=0)).sum() == 23
    units = [int(n) + 1 for n in np.flatnonzero(ev[0])] + [
        -int(n) - 1 for n in np.flatnonzero(ev[1])
    ]
    clauses = [[lit + 1 if lit >= 0 else lit for lit in c.literals] for c in pddl.closure.clauses]
    models = set()
    with Solver(name="g4", bootstrap_with=clauses + [[u] for u in units]) as sat:
        for m in sat.enum_models():
            models.add(np.array([v > 0 for v in m[: pddl.num_propositions]]).tobytes())
    assert models == {s.tobytes() for s in states}


def test_gridworld_decoder_is_never_worse_than_the_enumeration(grid):
    """200 random probability vectors: the decoded state breaks no clause, lies in the
    enumeration and is as likely as its best state."""
    pddl, states, ev = grid
    rows = {s.tobytes() for s in states}
    rng = np.random.default_rng(0)
    probs = rng.random((200, pddl.num_propositions))
    got = most_likely_states(pddl, probs, evidence=np.broadcast_to(ev, (200, *ev.shape)))
    assert not breaks_axioms(pddl, got).any()
    for p, s in zip(probs, got, strict=True):
        assert s.tobytes() in rows
        assert _loglik(s[None], p)[0] >= _loglik(states, p).max() - TOL


def test_twentybn_decoded_states_break_no_axiom():
    pddl = twentybn_pddl()
    rng = np.random.default_rng(1)
    probs = rng.random((5, pddl.num_propositions))
    probs[:, ::9] = np.nan
    thresholded = probs > 0.5
    assert breaks_axioms(pddl, thresholded).all()
    assert not breaks_axioms(pddl, most_likely_states(pddl, probs)).any()
