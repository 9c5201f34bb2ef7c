"""Reachability grounding and the indexed successors against full grounding and brute force."""

from __future__ import annotations

from collections import deque

import numpy as np
import pddl_domains
import pytest

from gp_jax.pddl import Pddl
from gp_jax.pddl.planner import Planner, bits_to_state, state_to_bits

# IPC-style: typed logistics with a self-loop road and a repeated-object negative precondition.
MINILOG_DOMAIN = """(define (domain minilog)
  (:requirements :strips :typing :negative-preconditions :equality)
  (:types place vehicle pkg - object truck - vehicle)
  (:predicates (at ?x - object ?p - place) (in ?k - pkg ?v - vehicle) (road ?a ?b - place)
               (visited ?a ?b - place))
  (:action drive :parameters (?t - truck ?a ?b - place)
    :precondition (and (at ?t ?a) (road ?a ?b))
    :effect (and (not (at ?t ?a)) (at ?t ?b) (visited ?a ?b)))
  (:action load :parameters (?k - pkg ?t - truck ?p - place)
    :precondition (and (at ?k ?p) (at ?t ?p))
    :effect (and (not (at ?k ?p)) (in ?k ?t)))
  (:action unload :parameters (?k - pkg ?t - truck ?p - place)
    :precondition (and (in ?k ?t) (at ?t ?p) (not (visited ?p ?p)))
    :effect (and (not (in ?k ?t)) (at ?k ?p)))
  (:action mark :parameters (?p - place)
    :precondition (and (not (visited ?p ?p)) (exists (?t - truck) (at ?t ?p)))
    :effect (visited ?p ?p)))"""

MINILOG_PROBLEM = """(define (problem two) (:domain minilog)
  (:objects p1 p2 p3 - place t - truck k1 k2 - pkg)
  (:init (at t p1) (at k1 p1) (at k2 p2) (road p1 p2) (road p2 p1) (road p2 p3) (road p3 p3))
  (:goal (and (at k1 p3) (at k2 p1))))"""

HANOI_DOMAIN = """(define (domain hanoi) (:requirements :strips)
  (:predicates (clear ?x) (on ?x ?y) (smaller ?x ?y))
  (:action move :parameters (?disc ?from ?to)
    :precondition (and (smaller ?to ?disc) (on ?disc ?from) (clear ?disc) (clear ?to))
    :effect (and (clear ?from) (on ?disc ?to) (not (on ?disc ?from)) (not (clear ?to)))))"""

HANOI_PROBLEM = """(define (problem three) (:domain hanoi) (:objects p1 p2 p3 d1 d2 d3)
  (:init (smaller p1 d1) (smaller p1 d2) (smaller p1 d3) (smaller p2 d1) (smaller p2 d2)
         (smaller p2 d3) (smaller p3 d1) (smaller p3 d2) (smaller p3 d3) (smaller d2 d1)
         (smaller d3 d1) (smaller d3 d2) (on d3 p1) (on d2 d3) (on d1 d2)
         (clear d1) (clear p2) (clear p3))
  (:goal (and (on d3 p3) (on d2 d3) (on d1 d2))))"""

DOMAINS = {
    "minilog": (MINILOG_DOMAIN, MINILOG_PROBLEM),
    "hanoi": (HANOI_DOMAIN, HANOI_PROBLEM),
    "kitchen": pddl_domains.KITCHEN,
    "switches": pddl_domains.ALL["switches"],
    "wires": pddl_domains.WIRES,  # derived predicates
    "roads": pddl_domains.ROADS,  # action costs
}


def explore(pddl: Pddl) -> tuple[list[np.ndarray], dict[bytes, dict[str, np.ndarray]]]:
    """Brute force over the full grounding: reachable states and each one's successors."""
    calls = pddl_domains.typed_calls(pddl)
    start = pddl.initial_state
    states, edges = [start], {}
    queue = deque([start])
    while queue:
        s = queue.popleft()
        out = {c: pddl.apply(s, c) for c in calls if pddl.is_applicable(s, c)}
        edges[s.tobytes()] = out
        for nxt in out.values():
            if nxt.tobytes() not in edges and not any((nxt == q).all() for q in queue):
                queue.append(nxt)
                states.append(nxt)
    return states, edges


@pytest.fixture(scope="module", params=sorted(DOMAINS))
def explored(request):
    pddl = Pddl.from_text(*DOMAINS[request.param])
    return request.param, pddl, *explore(pddl)


def test_reachable_grounding_equals_full_grounding_on_every_reachable_state(explored):
    name, pddl, states, edges = explored
    planner = Planner(pddl)
    grounded = len(planner.calls)
    if name in ("minilog", "hanoi", "wires", "roads"):
        assert grounded < len(pddl_domains.typed_calls(pddl))
    n = pddl.num_propositions
    for s in states:
        got = dict(planner.successors(state_to_bits(s)))
        expected = edges[s.tobytes()]
        assert set(got) == set(expected), (name, sorted(set(got) ^ set(expected)))
        for call, nxt in expected.items():
            np.testing.assert_array_equal(bits_to_state(got[call], n), nxt, err_msg=call)
    # The closure of the initial state already held every action these states use.
    assert len(planner.calls) == grounded
    assert len(states) >= 4


def shortest(edges: dict[bytes, dict[str, np.ndarray]], start: np.ndarray, goal) -> int | None:
    """Brute-force BFS distance from start to the nearest state where goal(state) holds."""
    dist = {start.tobytes(): 0}
    queue = deque([start])
    while queue:
        s = queue.popleft()
        if goal(s):
            return dist[s.tobytes()]
        for nxt in edges[s.tobytes()].values():
            if nxt.tobytes() not in dist:
                dist[nxt.tobytes()] = dist[s.tobytes()] + 1
                queue.append(nxt)
    return None


def test_bfs_plan_lengths_equal_brute_force_for_every_single_literal_goal(explored):
    name, pddl, states, edges = explored
    planner = Planner(pddl)
    start = pddl.initial_state
    goals = [pddl.goal] if pddl.goal else []
    goals += [f"({p.replace('(', ' ').replace(',', '').rstrip(')')})" for p in pddl.propositions]
    goals += [f"(not {g})" for g in goals[-len(pddl.propositions) :]]
    reachable = 0
    for goal in goals:
        dnf = pddl.grounder.dnf(pddl.formula(goal), {})
        expected = shortest(
            edges,
            start,
            lambda s, d=dnf: any(all(s[m] if m >= 0 else not s[~m] for m in t) for t in d),
        )
        result = planner.search(start, goal)
        if expected is None:
            assert result.plan is None, (goal, result.plan)
            continue
        reachable += 1
        assert result.plan is not None and len(result.plan) == expected, (goal, result)
        state = start
        for call in result.plan:
            assert pddl.is_applicable(state, call), (goal, call)
            state = pddl.apply(state, call)
        assert pddl.holds(state, goal)
    assert reachable > 3


def test_a_search_from_a_state_outside_the_closure_grounds_what_it_needs():
    pddl = Pddl.from_text(MINILOG_DOMAIN, MINILOG_PROBLEM)
    planner = Planner(pddl)
    assert "drive(t, p1, p3)" not in {c.call for c in planner.calls}  # no road p1 -> p3
    state = pddl.initial_state
    state[pddl.index("road(p1, p3)")] = True
    result = planner.search(state, "(at t p3)")
    assert result.plan == ["drive(t, p1, p3)"]
    # The closure of the new start was added; the successors still match full grounding.
    got = {call for call, _ in planner.successors(state_to_bits(state))}
    assert got == {c for c in pddl_domains.typed_calls(pddl) if pddl.is_applicable(state, c)}


def test_without_drops_the_banned_calls_only():
    pddl = Pddl.from_text(MINILOG_DOMAIN, MINILOG_PROBLEM)
    full = Planner(pddl)
    banned = Planner(pddl).without(["drive(t, p1, p2)"])
    assert {c.call for c in banned.calls} == {c.call for c in full.calls} - {"drive(t, p1, p2)"}
    assert banned.search(pddl.initial_state).reason == "the goal is unreachable from this state"
    assert full.search(pddl.initial_state).plan is not None
