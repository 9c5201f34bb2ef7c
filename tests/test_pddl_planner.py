"""Planner: shortest plans equal hand-computed lengths, bounds hold, successors match `apply`."""

from __future__ import annotations

import numpy as np
import pddl_domains
import pytest

from gp_jax.pddl import Pddl
from gp_jax.pddl.planner import Planner, bits_to_state, plan, plan_from_prediction, state_to_bits


@pytest.fixture(scope="module")
def kitchen() -> Pddl:
    return Pddl.from_text(*pddl_domains.KITCHEN)


def execute(pddl: Pddl, steps: list[str]) -> np.ndarray:
    state = pddl.initial_state
    for call in steps:
        assert pddl.is_applicable(state, call), call
        state = pddl.apply(state, call)
    return state


def test_bfs_finds_plans_of_the_hand_computed_shortest_length(kitchen):
    # b starts closed: open b and pick a (either order), then place a into b.
    steps = plan(kitchen, kitchen.initial_state, "(in a b)")
    assert sorted(steps[:2]) == ["open(b)", "pick(a)"] and steps[2] == "place(a, b)"
    # ... and then pick up the box with a inside: four steps.
    steps = plan(kitchen, kitchen.initial_state, "(and (in a b) (in b hand))")
    assert len(steps) == 4 and kitchen.holds(execute(kitchen, steps), "(and (in a b) (in b hand))")
    switches = Pddl.from_text(*pddl_domains.ALL["switches"])
    # Lighting c needs a wire from a switch that is on, then a toggle: two steps, not one.
    assert plan(switches, switches.initial_state) == ["wire(a, c)", "toggle(a)"]
    assert plan(kitchen, kitchen.initial_state, "(closed b)") == []


@pytest.mark.parametrize("strategy", ["astar", "greedy"])
def test_heuristic_search_finds_valid_plans(kitchen, strategy):
    goal = "(and (in a b) (in b hand))"
    steps = plan(kitchen, kitchen.initial_state, goal, strategy=strategy)
    assert steps is not None and len(steps) >= 4
    assert kitchen.holds(execute(kitchen, steps), goal)


def test_unreachable_goal_returns_none_with_a_reason(kitchen):
    result = Planner(kitchen).search(kitchen.initial_state, "(and (in a b) (closed b))")
    assert result.plan is None and result.reason == "the goal is unreachable from this state"
    result = Planner(kitchen).search(kitchen.initial_state, "(and (open b) (not (open b)))")
    assert result.plan is None and result.reason == "the goal is unsatisfiable"


def test_node_bound_is_respected(kitchen):
    result = Planner(kitchen).search(kitchen.initial_state, "(in a b)", max_nodes=1)
    assert (
        result.plan is None and result.reason.startswith("node bound hit") and result.expanded == 1
    )


def test_compiled_successors_equal_pddl_apply(kitchen):
    planner = Planner(kitchen)
    rng = np.random.default_rng(0)
    n = kitchen.num_propositions
    for _ in range(50):
        state = rng.random(n) < 0.4
        bits = state_to_bits(state)
        np.testing.assert_array_equal(bits_to_state(bits, n), state)
        got = dict(planner.successors(bits))
        for call in kitchen.action_calls():
            assert (call in got) == kitchen.is_applicable(state, call), call
            if call in got:
                np.testing.assert_array_equal(
                    bits_to_state(got[call], n), kitchen.apply(state, call)
                )


def test_plan_from_prediction_reports_uncertain_precondition_literals(kitchen):
    probs = np.where(kitchen.initial_state, 0.95, 0.05)
    probs[kitchen.index("closed(b)")] = 0.6  # believed closed, but unsure
    predicted = plan_from_prediction(Planner(kitchen), probs, "(in a b)")
    assert len(predicted.result.plan) == 3
    first = predicted.result.plan[0]
    expected = [("closed(b)", 0.6)] if first == "open(b)" else []
    assert predicted.uncertain == expected
    probs[kitchen.index("in(a, hand)")] = 0.3  # unsure that a is not in hand: pick(a) needs that
    predicted = plan_from_prediction(Planner(kitchen), probs, "(in a hand)")
    assert predicted.result.plan == ["pick(a)"]
    assert ("not in(a, hand)", 0.3) in predicted.uncertain
    np.testing.assert_array_equal(predicted.state, kitchen.initial_state)
