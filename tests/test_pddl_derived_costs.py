"""`:derived` predicates (stratified) and `:action-costs`, against brute force."""

from __future__ import annotations

import heapq
import itertools
import re

import numpy as np
import pddl_domains
import pytest

from gp_jax.pddl import Pddl, PddlError
from gp_jax.pddl.planner import Planner

NODES = ("n1", "n2", "n3")


def powered_by_definition(pddl: Pddl, s: np.ndarray) -> set[str]:
    """The least set closed under the rule, computed directly over object names."""
    on = {x for x in NODES if s[pddl.index(f"source({x})")]}
    grew = True
    while grew:
        grew = False
        for y, x in itertools.product(NODES, NODES):
            if (
                y in on
                and x not in on
                and s[pddl.index(f"edge({y}, {x})")]
                and not s[pddl.index(f"broken({y})")]
            ):
                on.add(x)
                grew = True
    return on


@pytest.fixture(scope="module")
def wires() -> Pddl:
    return Pddl.from_text(*pddl_domains.WIRES)


def test_derived_predicates_take_the_stratified_fixpoint_in_complete_states(wires):
    rng = np.random.default_rng(0)
    assert wires.derived == ("powered", "dark")  # never carried by the frame rule
    assert [r.stratum for r in wires.derived_rules] == [0, 1]
    for _ in range(200):
        s = wires.derive(rng.random(wires.num_propositions) < 0.4)  # derived bits overwritten
        on = powered_by_definition(wires, s)
        for x in NODES:
            assert s[wires.index(f"powered({x})")] == (x in on)
            assert s[wires.index(f"dark({x})")] == (x not in on)
            assert wires.holds(s, f"(dark {x})") == (x not in on)
    # apply re-derives: breaking n2 cuts n3 off in the initial state + edge n2 n3
    s = wires.apply(wires.initial_state, "connect(n2, n3)")
    assert wires.holds(s, "(powered n3)")
    s = wires.apply(s, "break(n2)")
    assert wires.holds(s, "(and (dark n3) (powered n2))")
    assert wires.is_applicable(wires.apply(s, "break(n1)"), "fix(n2)")


def test_the_planner_uses_derived_predicates(wires):
    result = Planner(wires).search(wires.initial_state)
    assert result.plan == ["connect(n2, n3)", "break(n3)"]
    # dark n3 needs a broken n1 or n2 after n3 got power: one fewer step than it has
    result = Planner(wires).search(wires.initial_state, "(and (dark n2) (broken n2))")
    assert result.plan == ["break(n2)", "break(n1)"]


def test_labels_of_a_derived_domain_are_sound_and_never_carry_derived_atoms(wires):
    """Labels hold in every complete (derived) state that fits the precondition, and after."""
    base = [
        n
        for n in range(wires.num_propositions)
        if wires.proposition_parts(n)[0] not in wires.derived
    ]
    # every value of the changeable and source atoms over n1, n2; can-link as in :init
    varied = [
        n
        for n in base
        if "n3" not in wires.proposition_parts(n)[1] and wires.proposition_parts(n)[0] != "can-link"
    ]
    states = []
    for bits in itertools.product([False, True], repeat=len(varied)):
        s = wires.initial_state.copy()
        s[varied] = bits
        states.append(wires.derive(s))
    checked = 0
    for call in ["break(n1)", "break(n2)", "fix(n1)", "fix(n2)", "connect(n2, n3)"]:
        labels = wires.partial_states(call)
        pre = [s for s in states if wires.is_applicable(s, call)]
        assert pre, call
        for s in pre:
            post = wires.apply(s, call)
            for phase, state in ((0, s), (1, post)):
                assert not (labels[phase, 0] & ~state).any(), (call, phase)
                assert not (labels[phase, 1] & state).any(), (call, phase)
            checked += 1
        derived = [n for n in range(wires.num_propositions) if n not in base]
        # the precondition's derived literals are labelled before, never carried after
        assert not labels[1][:, derived].any(), call
    assert wires.partial_states("fix(n1)")[0, 0, wires.index("dark(n1)")]
    assert checked > 50


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("(not (powered ?x)))", "(not (dark ?x)))", "not stratified"),
        (":effect (edge ?x ?y)", ":effect (powered ?y)", "'powered' is a derived predicate"),
        ("(:derived (dark ?x)", "(:derived (shadow ?x)", "undeclared predicate 'shadow'"),
        ("(:derived (dark ?x)", "(:derived (dark ?x ?y)", "'dark' takes 1 arguments"),
    ],
)
def test_bad_derived_rules_are_errors_with_their_place(old, new, message):
    domain = pddl_domains.WIRES_DOMAIN
    assert old in domain, old
    with pytest.raises(PddlError, match=message) as info:
        Pddl.from_text(domain.replace(old, new), pddl_domains.WIRES_PROBLEM, domain_file="w.pddl")
    assert info.value.file == "w.pddl" and info.value.line > 0


# -- action costs ----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def roads() -> Pddl:
    return Pddl.from_text(*pddl_domains.ROADS)


def cheapest(pddl: Pddl, goal: str) -> int | None:
    """Dijkstra over the state graph of every typed call, with `Pddl.action_cost`."""
    calls = [
        f"{a.name}({', '.join(args)})"
        for a in pddl.actions.values()
        for args in itertools.product(*(pddl.objects_of(t) for _, t in a.parameters))
    ]
    start = pddl.initial_state
    queue, seen, tie = [(0, 0, start)], set(), itertools.count(1)
    while queue:
        g, _, s = heapq.heappop(queue)
        if s.tobytes() in seen:
            continue
        seen.add(s.tobytes())
        if pddl.holds(s, goal):
            return g
        for c in calls:
            if pddl.is_applicable(s, c):
                heapq.heappush(queue, (g + pddl.action_cost(c), next(tie), pddl.apply(s, c)))
    return None


def test_uniform_cost_search_minimises_total_cost(roads):
    assert roads.metric == "total-cost"
    assert roads.action_cost("drive(p1, p2)") == 2 and roads.action_cost("fly(p2, p1)") == 10
    planner = Planner(roads)
    for goal in ["(at p4)", "(at p3)", "(at p2)", "(and (at p1))"]:
        result = planner.search(roads.initial_state, goal, strategy="ucs")
        assert result.cost == cheapest(roads, goal), goal
        assert result.cost == sum(roads.action_cost(c) for c in result.plan)
    # fewest steps (fly) is not cheapest (drive, drive, drive = 7 < 10)
    assert planner.search(roads.initial_state, strategy="bfs").plan == ["fly(p1, p4)"]
    assert planner.search(roads.initial_state, strategy="ucs").plan == [
        "drive(p1, p2)",
        "drive(p2, p3)",
        "drive(p3, p4)",
    ]
    # labels ignore the cost effect
    assert roads.partial_states("drive(p1, p2)")[1, 0, roads.index("at(p2)")]


def test_without_a_metric_every_action_costs_one():
    problem = pddl_domains.ROADS_PROBLEM.replace("(:metric minimize (total-cost))", "")
    pddl = Pddl.from_text(pddl_domains.ROADS_DOMAIN, problem)
    assert pddl.metric is None and pddl.action_cost("fly(p1, p4)") == 1
    assert Planner(pddl).search(pddl.initial_state, strategy="ucs").cost == 1


@pytest.mark.parametrize(
    ("where", "old", "new", "message"),
    [
        (
            "domain",
            "(increase (total-cost) 10)",
            "(decrease (total-cost) 10)",
            "numeric fluents are not supported",
        ),
        (
            "domain",
            "(increase (total-cost) 10)",
            "(increase (road-length ?a ?b) 1)",
            "only '(total-cost)' may be increased",
        ),
        (
            "domain",
            "(increase (total-cost) 10)",
            "(increase (total-cost) -1)",
            "non-negative number",
        ),
        (
            "domain",
            "(increase (total-cost) 10)",
            "(when (at ?b) (increase (total-cost) 1))",
            "must stand at the top",
        ),
        (
            "domain",
            ":precondition (at ?a)",
            ":precondition (> (road-length ?a ?b) 1)",
            "numeric fluents are not supported",
        ),
        (
            "problem",
            "(:metric minimize (total-cost))",
            "(:metric maximize (total-cost))",
            "other metrics are not supported",
        ),
        (
            "problem",
            "(= (road-length p1 p3) 5)",
            "(= (road-len p1 p3) 5)",
            "undeclared function 'road-len'",
        ),
    ],
)
def test_unsupported_numbers_are_errors_with_their_place(where, old, new, message):
    domain, problem = pddl_domains.ROADS
    if where == "domain":
        assert old in domain
        domain = domain.replace(old, new)
    else:
        assert old in problem
        problem = problem.replace(old, new)
    with pytest.raises(PddlError, match=re.escape(message)) as info:
        Pddl.from_text(domain, problem, domain_file="d.pddl", problem_file="p.pddl")
    assert info.value.file == f"{where[0]}.pddl" and info.value.line > 0, str(info.value)


def test_a_missing_cost_value_is_an_error_naming_the_term(roads):
    problem = pddl_domains.ROADS_PROBLEM.replace("(= (road-length p3 p4) 3)", "")
    pddl = Pddl.from_text(pddl_domains.ROADS_DOMAIN, problem)
    with pytest.raises(PddlError, match=r"no value for \(road-length p3 p4\)"):
        pddl.action_cost("drive(p3, p4)")
