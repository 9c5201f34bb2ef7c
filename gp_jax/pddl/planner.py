"""Forward search over ground actions: breadth-first, A* and greedy best-first.

States are Python ints used as bit sets over the N propositions, so that
hashing and successor generation are cheap. Every ground call is compiled once
(`Planner(pddl)`): its precondition DNF and its conditional effects become bit
masks, and no node re-grounds anything. Plain Python + NumPy.
"""

from __future__ import annotations

import dataclasses
import heapq
import itertools
import time
from collections import deque
from collections.abc import Mapping, Sequence

import numpy as np

from gp_jax.pddl import logic
from gp_jax.pddl.domain import Pddl
from gp_jax.pddl.syntax import PddlError

Term = tuple[int, int]  # (bits that must be true, bits that must be false)

STRATEGIES = ("bfs", "astar", "greedy")


def _terms(dnf: logic.Dnf) -> tuple[Term, ...]:
    out = []
    for conj in dnf:
        pos = neg = 0
        for lit in conj:
            if lit >= 0:
                pos |= 1 << lit
            else:
                neg |= 1 << ~lit
        out.append((pos, neg))
    return tuple(out)


def _holds(terms: Sequence[Term], state: int) -> bool:
    return any(state & pos == pos and not state & neg for pos, neg in terms)


@dataclasses.dataclass(frozen=True)
class _CompiledCall:
    call: str
    precondition: tuple[Term, ...]
    effects: tuple[tuple[tuple[Term, ...], int, int], ...]  # (condition, add bits, delete bits)

    def apply(self, state: int) -> int:
        adds = dels = 0
        for cond, add, delete in self.effects:
            if _holds(cond, state):
                adds |= add
                dels |= delete
        return (state & ~dels) | adds


@dataclasses.dataclass(frozen=True)
class PlanResult:
    """Outcome of a search: `plan` is None when no plan was found, `reason` says why."""

    plan: list[str] | None
    reason: str
    expanded: int
    seconds: float


def state_to_bits(state: Sequence[bool]) -> int:
    bits = 0
    for n in np.flatnonzero(np.asarray(state, dtype=bool)):
        bits |= 1 << int(n)
    return bits


def bits_to_state(bits: int, n: int) -> np.ndarray:
    return np.array([(bits >> i) & 1 for i in range(n)], dtype=bool)


class Planner:
    """Compiles the ground actions of a `Pddl` once; `search` runs many queries on them.

    The search is classical: an action with a `oneof` effect (several possible
    outcomes) is refused with `PddlError`, since a plan through it is not
    guaranteed to reach the goal.
    """

    def __init__(self, pddl: Pddl, calls: Sequence[str] | None = None):
        self.pddl = pddl
        self.calls: list[_CompiledCall] = []
        for call in pddl.action_calls() if calls is None else calls:
            ground = pddl.ground(call)
            if not ground.deterministic:
                raise PddlError(
                    f"the planner cannot use {call}: its 'oneof' effect has "
                    f"{len(ground.outcomes)} possible outcomes and this planner is classical; "
                    "pass `calls` without it, or make the action deterministic"
                )
            groups: dict[tuple[Term, ...], list[int]] = {}
            for cond, lit in ground.effects:
                groups.setdefault(_terms(cond), []).append(lit)
            effects = []
            for cond, lits in groups.items():
                add = sum({1 << lit for lit in lits if lit >= 0})
                delete = sum({1 << ~lit for lit in lits if lit < 0})
                effects.append((cond, add, delete))
            self.calls.append(
                _CompiledCall(ground.call, _terms(ground.precondition), tuple(effects))
            )

    def goal_terms(self, goal: str | None = None) -> tuple[Term, ...]:
        """The goal formula (default: the problem's :goal) as DNF bit masks."""
        text = goal if goal is not None else self.pddl.goal
        if text is None:
            raise ValueError(
                f"problem '{self.pddl.problem_name}' has no :goal; pass a goal formula"
            )
        return _terms(self.pddl.grounder.dnf(self.pddl.formula(text, "<goal>"), {}))

    def successors(self, state: int) -> list[tuple[str, int]]:
        return [(c.call, c.apply(state)) for c in self.calls if _holds(c.precondition, state)]

    def search(
        self,
        state: Sequence[bool],
        goal: str | None = None,
        strategy: str = "bfs",
        max_nodes: int = 100_000,
        time_limit: float = 10.0,
    ) -> PlanResult:
        """Plan from a complete state bool [N] to a goal formula.

        strategy: "bfs" (shortest plans), "astar" (g + goal-count heuristic) or
        "greedy" (goal count only). Stops after `max_nodes` expansions or
        `time_limit` seconds.
        """
        if strategy not in STRATEGIES:
            raise ValueError(
                f"unknown strategy '{strategy}': expected one of {', '.join(STRATEGIES)}"
            )
        goal_t = self.goal_terms(goal)
        start = state_to_bits(state)
        t0 = time.perf_counter()
        if not goal_t:
            return PlanResult(None, "the goal is unsatisfiable", 0, 0.0)

        def h(s: int) -> int:
            return min(bin(pos & ~s).count("1") + bin(neg & s).count("1") for pos, neg in goal_t)

        parent: dict[int, tuple[int, str] | None] = {start: None}
        tie = itertools.count()
        if strategy == "bfs":
            frontier: deque[int] | list = deque([start])
        else:
            frontier = [(h(start), next(tie), 0, start)]
        expanded = 0
        while frontier:
            if strategy == "bfs":
                s = frontier.popleft()
                g = 0
            else:
                _, _, g, s = heapq.heappop(frontier)
            if _holds(goal_t, s):
                return PlanResult(
                    self._path(parent, s), "found", expanded, time.perf_counter() - t0
                )
            if expanded >= max_nodes:
                return PlanResult(
                    None,
                    f"node bound hit: {max_nodes} expansions",
                    expanded,
                    time.perf_counter() - t0,
                )
            if time.perf_counter() - t0 > time_limit:
                return PlanResult(
                    None, f"time limit hit: {time_limit} s", expanded, time.perf_counter() - t0
                )
            expanded += 1
            for call, nxt in self.successors(s):
                if nxt in parent:
                    continue
                parent[nxt] = (s, call)
                if strategy == "bfs":
                    # Goal test on generation keeps BFS optimal and saves a layer.
                    if _holds(goal_t, nxt):
                        return PlanResult(
                            self._path(parent, nxt), "found", expanded, time.perf_counter() - t0
                        )
                    frontier.append(nxt)
                else:
                    f = h(nxt) + (g + 1 if strategy == "astar" else 0)
                    heapq.heappush(frontier, (f, next(tie), g + 1, nxt))
        return PlanResult(
            None, "the goal is unreachable from this state", expanded, time.perf_counter() - t0
        )

    @staticmethod
    def _path(parent: Mapping[int, tuple[int, str] | None], s: int) -> list[str]:
        plan = []
        while (step := parent[s]) is not None:
            s, call = step
            plan.append(call)
        return plan[::-1]


def plan(
    pddl: Pddl,
    state: Sequence[bool],
    goal: str | None = None,
    strategy: str = "bfs",
    max_nodes: int = 100_000,
    time_limit: float = 10.0,
) -> list[str] | None:
    """Shortest (bfs) or heuristic plan as a list of calls, or None (see `Planner.search`)."""
    return Planner(pddl).search(state, goal, strategy, max_nodes, time_limit).plan


@dataclasses.dataclass(frozen=True)
class PredictedPlan:
    """A plan made from predicted probabilities.

    state:     bool [N], the thresholded prediction the plan starts from
    uncertain: precondition literals of the first action whose predicted
               probability lies in the uncertain band, as (literal, probability)
    """

    result: PlanResult
    state: np.ndarray
    uncertain: list[tuple[str, float]]


def plan_from_prediction(
    planner: Planner,
    probabilities: Sequence[float],
    goal: str | None = None,
    threshold: float = 0.5,
    band: tuple[float, float] = (0.2, 0.8),
    **search_kwargs,
) -> PredictedPlan:
    """Plan from predicted proposition probabilities [N] (NaN = not predicted -> false)."""
    probs = np.asarray(probabilities, dtype=np.float64)
    n = planner.pddl.num_propositions
    if probs.shape != (n,):
        raise ValueError(f"expected {n} probabilities, got shape {probs.shape}")
    state = np.nan_to_num(probs, nan=0.0) >= threshold
    result = planner.search(state, goal, **search_kwargs)
    uncertain: list[tuple[str, float]] = []
    if result.plan:
        lo, hi = band
        for lit in sorted(planner.pddl.labels(result.plan[0]).pre, key=logic.prop_of):
            p = probs[logic.prop_of(lit)]
            if np.isnan(p) or lo < p < hi:
                name = planner.pddl.propositions[logic.prop_of(lit)]
                uncertain.append((name if lit >= 0 else f"not {name}", float(p)))
    return PredictedPlan(result, state, uncertain)
