"""The queries of a domain and problem: ground calls, static propositions, labels, costs.

A `Queries` object reads the resolved tables (`gp_jax.pddl.resolve`) and the
label rule (frame rule, the propositions never carried) and answers per call:
its ground precondition and effect (`ground`), its pre and post labels
(`labels`, `partial_states`, computed by `gp_jax.pddl.labels`) and its cost.
Per-call results are computed once and kept.
"""

from __future__ import annotations

import functools
import itertools
from collections.abc import Hashable, Mapping, Sequence

import numpy as np

from gp_jax.pddl import labels as lb
from gp_jax.pddl import logic
from gp_jax.pddl import syntax as sx
from gp_jax.pddl.calls import format_call, normalize_call, parse_call
from gp_jax.pddl.limits import LimitError
from gp_jax.pddl.resolve import Tables
from gp_jax.pddl.syntax import PddlError


class Queries:
    """Ground calls, static propositions and labels over resolved tables.

    ``volatile_mask``, ``never_carried``: bool [N], the propositions of volatile
    predicates and those the frame rule never carries (volatile or derived);
    ``static_predicates``: the predicates no effect names.
    """

    def __init__(
        self,
        tables: Tables,
        frame: str,
        volatile_mask: np.ndarray,
        never_carried: np.ndarray,
        static_predicates: tuple[str, ...],
    ):
        self.tables = tables
        self.frame = frame
        self.volatile_mask = volatile_mask
        self.never_carried = never_carried
        self.static_predicates = static_predicates
        self.grounded: dict[str, lb.GroundAction] = {}
        self._labels: dict[str, lb.Labels] = {}

    @functools.cached_property
    def static(self) -> np.ndarray:
        """bool [N]: propositions that no action can change (see `Pddl.static`)."""
        t = self.tables
        # Volatile predicates change without actions; `(:derived ...)` ones with their rules.
        changed = self.volatile_mask | t.rule_derived_mask
        t.check_ground_actions()  # every typed call's effect is grounded
        for action in t.actions.values():
            if action.effect is None:
                continue
            params = [sx.Param(var, types, action.pos) for var, types in action.parameters]
            for b in t.grounder.bindings(params, {}):
                for _, lit in t.grounder.effects(action.effect, b):
                    changed[logic.prop_of(lit)] = True
        fixed = np.array([p in self.static_predicates for p in t.prop_predicates], dtype=bool)
        clauses = [[logic.prop_of(m) for m in c.literals] for c in t.closure.clauses]
        grew = True
        while grew:
            grew = False
            for props in clauses:
                if any(changed[n] for n in props):
                    for n in props:
                        if not changed[n] and not fixed[n]:
                            changed[n] = grew = True
        return ~changed

    def action_cost(self, call: str) -> int | float:
        if self.tables.metric is None:
            return 1
        action, b = self.tables.bind(call)
        # Cost increases stand at the top of an effect only (see `Tables._check_effect`).
        increases = logic.conjuncts(action.effect, sx.EffectAnd)
        return sum(self._increase(e, b) for e in increases if isinstance(e, sx.Increase))

    def _increase(self, e: sx.Increase, binding: Mapping[str, str]) -> int | float:
        if isinstance(e.amount, sx.Sym):
            value = float(e.amount.text)
        else:
            args = tuple(binding.get(a.text, a.text) for a in e.amount.args)
            key = (e.amount.predicate, args)
            if key not in self.tables.function_values:
                raise e.amount.pos.error(
                    f"no value for ({' '.join(key[:1] + args)}) in the problem's ':init': "
                    f"give it as '(= ({' '.join(key[:1] + args)}) N)'"
                )
            value = self.tables.function_values[key]
        return int(value) if value == int(value) else value

    def ground(self, call: str) -> lb.GroundAction:
        key = normalize_call(call)
        if key not in self.grounded:
            action, b = self.tables.bind(call)
            grounder = self.tables.grounder
            try:
                pre = (
                    logic.TRUE
                    if action.precondition is None
                    else grounder.dnf(action.precondition, b)
                )
                outcomes = [[]] if action.effect is None else grounder.outcomes(action.effect, b)
            except LimitError as e:
                raise e.located(prefix=f"{key}: ") from None
            self.grounded[key] = lb.GroundAction(key, pre, tuple(outcomes))
        return self.grounded[key]

    def action_calls(self) -> list[str]:
        self.tables.check_ground_actions()
        calls = []
        for action in self.tables.actions.values():
            domains = [self.tables.objects_of(types) for _, types in action.parameters]
            for args in itertools.product(*domains):
                call = format_call(action.name, args)
                terms, _ = lb.pre_terms(self.ground(call), self.tables.closure)
                if terms:
                    calls.append(call)
        return calls

    def labels(self, call: str) -> lb.Labels:
        key = normalize_call(call)
        if key not in self._labels:
            ground = self.ground(key)
            try:
                self._labels[key] = lb.compute(
                    ground,
                    self.tables.closure,
                    self.tables.propositions,
                    self.static,
                    self.never_carried,
                    self.frame,
                    self.tables.limits,
                )
            except LimitError as e:
                # Point at the action's definition in the domain file.
                raise e.located(self.tables.actions[parse_call(key)[0]].pos) from None
            except PddlError as e:
                raise self.tables.actions[parse_call(key)[0]].pos.error(e.message) from None
        return self._labels[key]

    def partial_states(self, call: str) -> np.ndarray:
        labels = self.labels(call)
        n = len(self.tables.propositions)
        return np.stack([lb.literal_matrix(labels.pre, n), lb.literal_matrix(labels.post, n)])

    def share_static(
        self,
        labels: np.ndarray,
        groups: Sequence[Hashable] | None = None,
        example_ids: Sequence[str] | None = None,
    ) -> np.ndarray:
        return lb.share_static(
            labels,
            self.static,
            self.tables.closure,
            self.tables.propositions,
            groups,
            example_ids,
        )
