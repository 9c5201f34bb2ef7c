"""The simulation of complete states: `holds`, `apply`, `successors`, `derive`.

A `Simulator` reads the resolved tables (`gp_jax.pddl.resolve`): it evaluates
lifted formulas in a state, applies a call's ground effect outcomes (conditions
read before, deletes before adds), sets `(:derived ...)` propositions to their
rules' stratified fixpoint and checks states against the ground axioms. States
are bool [N] over `Tables.propositions`.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence

import numpy as np

from gp_jax.pddl import labels as lb
from gp_jax.pddl import logic
from gp_jax.pddl import syntax as sx
from gp_jax.pddl.calls import normalize_call
from gp_jax.pddl.resolve import Tables
from gp_jax.pddl.syntax import PddlError


class Simulator:
    """Complete states of one domain and problem: truth, successors and axioms.

    ``grounded``: the ground actions already computed for labels (call -> ground
    action); their outcomes are reused instead of grounding the effect again.
    """

    def __init__(self, tables: Tables, grounded: Mapping[str, lb.GroundAction]):
        self.tables = tables
        self.grounded = grounded

    @functools.cached_property
    def _ground_rules(self) -> list[list[tuple[sx.Formula, dict[str, str], int]]]:
        """Every typed ground derived rule as (body, binding, head), one list per stratum."""
        strata: dict[int, list[tuple[sx.Formula, dict[str, str], int]]] = {}
        for i, r in enumerate(self.tables.derived_rules):
            params = [sx.Param(var, types, r.pos) for var, types in r.params]
            # Every derivation evaluates the body once per assignment of the head.
            self.tables.grounder.check_size(r.body, "this derived rule", params, r.pos)
            for b in self.tables.grounder.bindings(params, {}):
                head, binding = self.tables.rule_binding(i, [b[var] for var, _ in r.params])
                if head is not None:
                    strata.setdefault(r.stratum, []).append((r.body, binding, head))
        return [strata[k] for k in sorted(strata)]

    def derive(self, state: Sequence[bool]) -> np.ndarray:
        """bool [N] -> bool [N]: the derived propositions set to their rules' fixpoint."""
        s = np.array(state, dtype=bool)
        if not self.tables.derived_rules:
            return s
        s[self.tables.rule_derived_mask] = False
        for rules in self._ground_rules:
            grew = True
            while grew:
                grew = False
                for body, binding, head in rules:
                    if not s[head] and logic.evaluate(body, binding, self.tables.grounder, s):
                        s[head] = grew = True
        return s

    def check_state(self, state: Sequence[bool]) -> np.ndarray:
        s = np.asarray(state, dtype=bool)
        n = len(self.tables.propositions)
        if s.shape != (n,):
            raise ValueError(f"expected a state of shape ({n},), got {s.shape}")
        return s

    def is_applicable(self, state: Sequence[bool], call: str) -> bool:
        s = self.derive(self.check_state(state))
        action, b = self.tables.bind(call)
        if action.precondition is None:
            return True
        self.tables.grounder.check_size(action.precondition, "this precondition")
        return logic.evaluate(action.precondition, b, self.tables.grounder, s)

    def apply(self, state: Sequence[bool], call: str) -> np.ndarray:
        s = self.derive(self.check_state(state))
        outcomes = self._outcomes(call)
        if len(outcomes) != 1:
            raise PddlError(
                f"{normalize_call(call)} has a 'oneof' effect with {len(outcomes)} outcomes: it "
                "has no single successor; use `Pddl.successors` for every possible successor",
                "<call>",
                1,
                1,
            )
        return self._successor(s, outcomes[0])

    def successors(self, state: Sequence[bool], call: str) -> np.ndarray:
        s = self.derive(self.check_state(state))
        out: list[np.ndarray] = []
        for outcome in self._outcomes(call):
            nxt = self._successor(s, outcome)
            if not any(np.array_equal(nxt, o) for o in out):
                out.append(nxt)
        return np.stack(out)

    def _outcomes(self, call: str) -> list[logic.Outcome] | tuple[logic.Outcome, ...]:
        """The ground effect outcomes of a call, without grounding its precondition (a
        quantified precondition's DNF can be large; `apply` needs none of it)."""
        key = normalize_call(call)
        if key in self.grounded:
            return self.grounded[key].outcomes
        action, b = self.tables.bind(call)
        return [[]] if action.effect is None else self.tables.grounder.outcomes(action.effect, b)

    def _successor(self, state: np.ndarray, outcome: logic.Outcome) -> np.ndarray:
        """One outcome applied to a derived complete state: conditions read before, deletes
        before adds, derived propositions set again after."""
        adds, deletes = set(), set()
        for cond, lit in outcome:
            if any(all(state[m] if m >= 0 else not state[~m] for m in t) for t in cond):
                (adds if lit >= 0 else deletes).add(logic.prop_of(lit))
        out = state.copy()
        out[list(deletes)] = False
        out[list(adds)] = True
        return self.derive(out)

    def violated_axiom(self, state: Sequence[bool]) -> str | None:
        clause = self.tables.closure.satisfied_by(self.check_state(state))
        return None if clause is None else clause.origin

    def holds(self, state: Sequence[bool], formula: str) -> bool:
        s = self.derive(self.check_state(state))
        f = self.tables.formula(formula)
        self.tables.grounder.check_size(f, "this formula")
        return logic.evaluate(f, {}, self.tables.grounder, s)
