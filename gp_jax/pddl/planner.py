"""Forward search over ground actions: breadth-first, uniform-cost, A* and greedy.

States are Python ints used as bit sets over the N propositions, so that
hashing and successor generation are cheap. `Planner(pddl)` grounds only the
actions reachable under the delete relaxation (`gp_jax.pddl.reach`) from the
states it is asked about (the initial state first, then any start state of a
search), compiles each once into bit masks, and indexes them by a positive
precondition literal that some action can change: an expansion looks only at
the actions keyed by a fact true in the state (and the few without such a
literal). Derived predicates are re-evaluated after every step (their
stratified fixpoint). Plain Python + NumPy.
"""

from __future__ import annotations

import dataclasses
import heapq
import itertools
import time
from collections import deque
from collections.abc import Iterable, Mapping, Sequence

import numpy as np

from gp_jax.pddl import logic
from gp_jax.pddl import syntax as sx
from gp_jax.pddl.domain import Pddl, normalize_call
from gp_jax.pddl.labels import GroundAction
from gp_jax.pddl.reach import Reachability
from gp_jax.pddl.syntax import PddlError

Term = tuple[int, int]  # (bits that must be true, bits that must be false)

STRATEGIES = ("bfs", "ucs", "astar", "greedy")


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


def _set_bits(bits: int) -> Iterable[int]:
    while bits:
        low = bits & -bits
        yield low.bit_length() - 1
        bits ^= low


#: A ground formula as a circuit over bit sets: True, False, ("and", pos, neg, children)
#: (the literals as masks, and the other conjuncts) or ("or", children).
Circuit = bool | tuple


def _circuit(
    f: sx.Formula,
    binding: Mapping[str, str],
    grounder: logic.Grounder,
    reached: set[int],
    negated: bool = False,
) -> Circuit:
    """Ground a formula without distributing it into a DNF (which can explode).

    Atoms outside `reached` (the relaxed closure) are false in every state the
    planner can meet, so they fold away with the constants.
    """
    if isinstance(f, sx.Atom | sx.Equals):
        value = grounder.literal(f, binding)
        if isinstance(value, bool):
            return value != negated
        if value not in reached:
            return negated
        return ("and", 0, 1 << value, ()) if negated else ("and", 1 << value, 0, ())
    if isinstance(f, sx.Not):
        return _circuit(f.arg, binding, grounder, reached, not negated)
    if isinstance(f, sx.Imply):
        parts = [
            _circuit(f.left, binding, grounder, reached, not negated),
            _circuit(f.right, binding, grounder, reached, negated),
        ]
        conjunctive = negated
    elif isinstance(f, sx.And | sx.Or):
        parts = [_circuit(a, binding, grounder, reached, negated) for a in f.args]
        conjunctive = isinstance(f, sx.And) != negated
    elif isinstance(f, sx.Quantified):
        parts = [
            _circuit(f.body, b, grounder, reached, negated)
            for b in grounder.bindings(f.params, binding)
        ]
        conjunctive = f.universal != negated
    else:
        raise TypeError(f"not a formula: {f!r}")
    if conjunctive:
        pos = neg = 0
        rest = []
        for c in parts:
            if c is False:
                return False
            if c is True:
                continue
            if c[0] == "and":
                pos, neg = pos | c[1], neg | c[2]
                rest.extend(c[3])
            else:
                rest.append(c)
        if pos & neg:
            return False
        return ("and", pos, neg, tuple(rest)) if pos or neg or rest else True
    kept = [c for c in parts if c is not False]
    if any(c is True for c in kept):
        return True
    if not kept:
        return False
    return kept[0] if len(kept) == 1 else ("or", tuple(kept))


def _evaluate(c: Circuit, state: int) -> bool:
    if c is True or c is False:
        return c
    if c[0] == "and":
        return state & c[1] == c[1] and not state & c[2] and all(_evaluate(x, state) for x in c[3])
    return any(_evaluate(x, state) for x in c[1])


@dataclasses.dataclass(frozen=True)
class _CompiledCall:
    call: str
    precondition: tuple[Term, ...]
    effects: tuple[tuple[tuple[Term, ...], int, int], ...]  # (condition, add bits, delete bits)
    cost: int | float

    def apply(self, state: int) -> int:
        adds = dels = 0
        for cond, add, delete in self.effects:
            if _holds(cond, state):
                adds |= add
                dels |= delete
        return (state & ~dels) | adds


@dataclasses.dataclass(frozen=True)
class PlanResult:
    """Outcome of a search: `plan` is None when no plan was found, `reason` says why.

    `cost` is the plan's total action cost (its length where the problem has no
    `:metric`); None without a plan.
    """

    plan: list[str] | None
    reason: str
    expanded: int
    seconds: float
    cost: int | float | None = None


def state_to_bits(state: Sequence[bool]) -> int:
    bits = 0
    for n in np.flatnonzero(np.asarray(state, dtype=bool)):
        bits |= 1 << int(n)
    return bits


def bits_to_state(bits: int, n: int) -> np.ndarray:
    return np.array([(bits >> i) & 1 for i in range(n)], dtype=bool)


class Planner:
    """Grounds and compiles the actions of a `Pddl`; `search` runs many queries on them.

    With `calls=None` the actions are those reachable (delete relaxation) from the
    initial state and from every state a search starts in, minus `exclude`; with
    `calls` exactly those calls (minus `exclude`). The search is classical: an
    action with a `oneof` effect (several possible outcomes) is refused with
    `PddlError`, since a plan through it is not guaranteed to reach the goal.
    """

    def __init__(self, pddl: Pddl, calls: Sequence[str] | None = None, exclude: Iterable[str] = ()):
        self.pddl = pddl
        self.exclude = frozenset(normalize_call(c) for c in exclude)
        self.calls: list[_CompiledCall] = []
        self._by_key: dict[int, list[int]] = {}  # fact bit -> calls keyed by it
        self._unkeyed: list[int] = []  # calls with a conjunction of no changeable positive fact
        self._key_mask = 0
        fluent = set(pddl.predicates) - set(pddl.static_predicates)
        self._fluent = np.array(
            [pddl.proposition_parts(n)[0] in fluent for n in range(pddl.num_propositions)], bool
        )
        # A good key is rarely true: rank predicates by how many facts the initial state has.
        self._true_count: dict[str, int] = dict.fromkeys(pddl.predicates, 0)
        for n in np.flatnonzero(pddl.initial_state):
            self._true_count[pddl.proposition_parts(int(n))[0]] += 1
        self._derived_mask = 0
        for n in range(pddl.num_propositions):
            if pddl.proposition_parts(n)[0] in pddl.derived_rule_predicates:
                self._derived_mask |= 1 << n
        self._strata: list[list[tuple[Circuit, int]]] = []  # (body, head bit) per stratum
        self._reach: Reachability | None = None
        self._reached_bits = 0
        self._covered = False  # whether the reachability ran once (the empty state too)
        if calls is None:
            self._reach = Reachability(pddl)
            self.cover(state_to_bits(pddl.initial_state))
        else:
            for call in calls:
                if normalize_call(call) not in self.exclude:
                    self._compile(pddl.ground(call))
            if pddl.derived_rules:
                raise PddlError(
                    "a planner over given calls cannot evaluate derived predicates: "
                    "pass exclude= instead of calls="
                )

    def without(self, banned: Iterable[str]) -> Planner:
        """The planner over the same actions but ``banned``."""
        exclude = self.exclude | {normalize_call(c) for c in banned}
        if self._reach is None:
            return Planner(self.pddl, [c.call for c in self.calls], exclude)
        return Planner(self.pddl, exclude=exclude)

    def _compile(self, ground: GroundAction) -> None:
        if not ground.deterministic:
            raise PddlError(
                f"the planner cannot use {ground.call}: its 'oneof' effect has "
                f"{len(ground.outcomes)} possible outcomes and this planner is classical; "
                "exclude it, or make the action deterministic"
            )
        groups: dict[tuple[Term, ...], list[int]] = {}
        for cond, lit in ground.effects:
            groups.setdefault(_terms(cond), []).append(lit)
        effects = []
        for cond, lits in groups.items():
            add = sum({1 << lit for lit in lits if lit >= 0})
            delete = sum({1 << ~lit for lit in lits if lit < 0})
            effects.append((cond, add, delete))
        index = len(self.calls)
        self.calls.append(
            _CompiledCall(
                ground.call,
                _terms(ground.precondition),
                tuple(effects),
                self.pddl.action_cost(ground.call),
            )
        )
        # One key per conjunction: a changeable positive literal of a predicate with few
        # true facts, the least used one so far; a conjunction without one is checked at
        # every expansion.
        for term in ground.precondition:
            keys = [lit for lit in term if lit >= 0 and self._fluent[lit]]
            if not keys:
                self._unkeyed.append(index)
                continue
            key = min(
                keys,
                key=lambda lit: (
                    self._true_count[self.pddl.proposition_parts(lit)[0]],
                    len(self._by_key.get(lit, ())),
                ),
            )
            self._by_key.setdefault(key, []).append(index)
            self._key_mask |= 1 << key

    def cover(self, state: int) -> None:
        """Ground the actions reachable from a state (bits) that are not grounded yet."""
        if self._reach is None or (self._covered and not state & ~self._reached_bits):
            return
        self._covered = True
        for call in self._reach.extend(_set_bits(state)):
            if call not in self.exclude:
                self._compile(self._reach.actions[call])
        self._reached_bits = sum(1 << n for n in self._reach.reached)
        # The circuits fold what is unreached, so they are rebuilt as the closure grows.
        strata: dict[int, list[tuple[Circuit, int]]] = {}
        reached = self._reach.reached
        for (rule, _), (head, binding) in self._reach.rules.items():
            r = self.pddl.derived_rules[rule]
            body = _circuit(r.body, binding, self.pddl.grounder, reached)
            if body is not False:
                strata.setdefault(r.stratum, []).append((body, 1 << head))
        self._strata = [strata[k] for k in sorted(strata)]

    def derive(self, state: int) -> int:
        """The state with its derived propositions set to their stratified fixpoint."""
        if not self._strata:
            return state
        state &= ~self._derived_mask
        for rules in self._strata:
            grew = True
            while grew:
                grew = False
                for body, head in rules:
                    if not state & head and _evaluate(body, state):
                        state |= head
                        grew = True
        return state

    def goal_terms(self, goal: str | None = None) -> tuple[Term, ...]:
        """The goal formula (default: the problem's :goal) as DNF bit masks."""
        text = goal if goal is not None else self.pddl.goal
        if text is None:
            raise ValueError(
                f"problem '{self.pddl.problem_name}' has no :goal; pass a goal formula"
            )
        return _terms(self.pddl.grounder.dnf(self.pddl.formula(text, "<goal>"), {}))

    def _expand(self, state: int) -> list[tuple[_CompiledCall, int]]:
        candidates = set(self._unkeyed)
        by_key = self._by_key
        for n in _set_bits(state & self._key_mask):
            candidates.update(by_key[n])
        calls = self.calls
        out = []
        for i in sorted(candidates):
            c = calls[i]
            if len(c.precondition) == 1:  # the common case, without the generic loop
                pos, neg = c.precondition[0]
                if state & pos != pos or state & neg:
                    continue
            elif not _holds(c.precondition, state):
                continue
            out.append((c, self.derive(c.apply(state))))
        return out

    def successors(self, state: int) -> list[tuple[str, int]]:
        """(call, successor) for every grounded call applicable in a state (bits)."""
        self.cover(state)
        return [(c.call, nxt) for c, nxt in self._expand(self.derive(state))]

    def search(
        self,
        state: Sequence[bool],
        goal: str | None = None,
        strategy: str = "bfs",
        max_nodes: int = 100_000,
        time_limit: float = 10.0,
    ) -> PlanResult:
        """Plan from a complete state bool [N] to a goal formula.

        strategy: "bfs" (fewest steps), "ucs" (uniform-cost search: least total
        action cost, optimal under `:action-costs`), "astar" (g = cost so far +
        goal-count heuristic, which is not admissible) or "greedy" (goal count
        only). Stops after `max_nodes` expansions or `time_limit` seconds.
        """
        if strategy not in STRATEGIES:
            raise ValueError(
                f"unknown strategy '{strategy}': expected one of {', '.join(STRATEGIES)}"
            )
        t0 = time.perf_counter()
        goal_t = self.goal_terms(goal)
        if not goal_t:
            return PlanResult(None, "the goal is unsatisfiable", 0, 0.0)
        start = state_to_bits(state)
        self.cover(start)
        start = self.derive(start)

        def h(s: int) -> int:
            if strategy == "ucs":
                return 0
            return min(bin(pos & ~s).count("1") + bin(neg & s).count("1") for pos, neg in goal_t)

        def found(s: int, g: int) -> PlanResult:
            return PlanResult(
                self._path(parent, s), "found", expanded, time.perf_counter() - t0, cost=g
            )

        parent: dict[int, tuple[int, str] | None] = {start: None}
        best: dict[int, int] = {start: 0}  # cheapest cost found so far (ucs, astar)
        tie = itertools.count()
        if strategy == "bfs":
            frontier: deque[tuple[int, int]] | list = deque([(0, start)])
        else:
            frontier = [(h(start), next(tie), 0, start)]
        expanded = 0
        while frontier:
            if strategy == "bfs":
                g, s = frontier.popleft()
            else:
                _, _, g, s = heapq.heappop(frontier)
                if g > best[s]:
                    continue  # a cheaper path to s was queued after this entry
            if _holds(goal_t, s):
                return found(s, g)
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
            for c, nxt in self._expand(s):
                if strategy == "bfs":
                    if nxt in parent:
                        continue
                    parent[nxt] = (s, c.call)
                    # Goal test on generation keeps BFS optimal and saves a layer.
                    if _holds(goal_t, nxt):
                        return found(nxt, g + c.cost)
                    frontier.append((g + c.cost, nxt))
                    continue
                cost = g + c.cost
                if strategy != "greedy" and best.get(nxt, cost + 1) <= cost:
                    continue
                if strategy == "greedy" and nxt in parent:
                    continue
                parent[nxt] = (s, c.call)
                best[nxt] = cost
                f = h(nxt) + (cost if strategy != "greedy" else 0)
                heapq.heappush(frontier, (f, next(tie), cost, nxt))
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
