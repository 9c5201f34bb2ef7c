"""Relaxed reachability grounding: the ground actions a plan from a state can use.

Under the delete relaxation (deletes ignored, negative literals assumed
satisfiable) the atoms that can become true from a state only grow. An action
applicable in any state reachable from s has a precondition conjunction whose
positive literals all lie in the relaxed closure of s, so grounding only the
actions whose precondition holds in the relaxed sense loses no plan from s.
Candidate bindings come from a join of each schema's top-level positive atoms
with the facts reached so far, so unreachable bindings are never enumerated;
each candidate is then grounded exactly (`Pddl.ground`) and kept when one of
its precondition conjunctions has all its positive literals reached.

Derived predicates (`(:derived ...)`) take part as rules: a rule whose body
holds in the relaxed sense adds its head. Plain Python; no JAX.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Iterable

from gp_jax.pddl import logic
from gp_jax.pddl import syntax as sx
from gp_jax.pddl.domain import Pddl, format_call
from gp_jax.pddl.labels import GroundAction


@dataclasses.dataclass(frozen=True)
class _Schema:
    """An action or derived rule as the join sees it."""

    name: str  # the action name, or the derived predicate for a rule
    rule: int | None  # index into `Pddl.derived_rules`; None for an action
    params: tuple[str, ...]
    allowed: tuple[frozenset[str], ...]  # the objects each parameter's types admit
    domains: tuple[tuple[str, ...], ...]  # the same, in object order
    atoms: tuple[tuple[str, tuple[str, ...]], ...]  # top-level positive atoms, join order
    # Predicates whose new facts can make the body hold (positive occurrences; a
    # negative literal holds in the relaxation anyway). None: re-check every round.
    triggers: frozenset[str]


def _join_order(
    atoms: list[tuple[str, tuple[str, ...]]],
) -> tuple[tuple[str, tuple[str, ...]], ...]:
    """Greedy order: next the atom sharing the most variables with those already bound."""
    out: list[tuple[str, tuple[str, ...]]] = []
    bound: set[str] = set()
    rest = list(dict.fromkeys(atoms))
    while rest:
        best = max(
            rest,
            key=lambda a: (
                sum(t in bound or not t.startswith("?") for t in a[1]),
                -len(a[1]),
            ),
        )
        rest.remove(best)
        out.append(best)
        bound.update(t for t in best[1] if t.startswith("?"))
    return tuple(out)


class Reachability:
    """The relaxed closure of a growing set of facts, and the actions it makes usable.

    `extend(props)` adds facts (proposition indices), grows the closure to a
    fixpoint and returns the calls that became usable, in discovery order.
    `actions` holds every usable call's `GroundAction`; `rules` the usable
    ground derived rules, (rule index, args) -> (head proposition, binding).
    """

    def __init__(self, pddl: Pddl):
        self.pddl = pddl
        self.reached: set[int] = set()
        self.actions: dict[str, GroundAction] = {}
        self.rules: dict[tuple[int, tuple[str, ...]], tuple[int, dict[str, str]]] = {}
        self._by_predicate: dict[str, list[tuple[str, ...]]] = {}
        self._by_argument: dict[tuple[str, int, str], list[tuple[str, ...]]] = {}
        self._pending: list[tuple[logic.Dnf, int]] = []  # conditional adds not yet enabled
        self._grown: set[str] = set()  # predicates that gained facts since the last round
        self._checked = False  # whether every schema was checked once
        self._schemas: list[_Schema] = []
        declared = set(pddl.predicates)
        for action in pddl.actions.values():
            self._schemas.append(
                self._schema(action.name, None, action.parameters, action.precondition, declared)
            )
        for i, rule in enumerate(pddl.derived_rules):
            self._schemas.append(self._schema(rule.predicate, i, rule.params, rule.body, declared))

    def _schema(
        self,
        name: str,
        rule: int | None,
        params: tuple[tuple[str, tuple[str, ...]], ...],
        body: sx.Formula | None,
        declared: set[str],
    ) -> _Schema:
        names = tuple(var for var, _ in params)
        atoms = [
            (a.predicate, tuple(t.text for t in a.args))
            # the atoms every satisfying state makes true: the top-level conjuncts
            for a in logic.conjuncts(body, sx.And)
            if isinstance(a, sx.Atom) and a.predicate in declared  # a type is not a fact
        ]
        domains = tuple(self.pddl.objects_of(types) for _, types in params)
        triggers = frozenset(
            p for p, positive in ([] if body is None else logic.atom_polarities(body)) if positive
        )
        return _Schema(
            name,
            rule,
            names,
            tuple(frozenset(d) for d in domains),
            domains,
            _join_order(atoms),
            triggers,
        )

    def _relaxed(self, dnf: logic.Dnf) -> bool:
        reached = self.reached
        return any(all(lit < 0 or lit in reached for lit in term) for term in dnf)

    def _add(self, prop: int) -> bool:
        if prop in self.reached:
            return False
        self.reached.add(prop)
        predicate, args = self.pddl.proposition_parts(prop)
        self._grown.add(predicate)
        self._by_predicate.setdefault(predicate, []).append(args)
        for i, a in enumerate(args):
            self._by_argument.setdefault((predicate, i, a), []).append(args)
        return True

    def _bindings(self, schema: _Schema) -> list[tuple[str, ...]]:
        """Every typed binding whose top-level positive atoms are all reached facts.

        More of them than `limits.ground_actions` is a `LimitError` at the schema, raised
        before the free parameters' product that would pass it is enumerated.
        """
        out: list[tuple[str, ...]] = []
        binding: dict[str, str] = {}
        index = {v: i for i, v in enumerate(schema.params)}

        def join(k: int) -> None:
            if k == len(schema.atoms):
                free = [i for i, v in enumerate(schema.params) if v not in binding]
                count = len(out) + math.prod(len(schema.domains[i]) for i in free)
                if count > self.pddl.limits.ground_actions:
                    self._refuse(schema, count)
                for values in itertools.product(*(schema.domains[i] for i in free)):
                    b = dict(binding)
                    b.update((schema.params[i], v) for i, v in zip(free, values, strict=True))
                    out.append(tuple(b[v] for v in schema.params))
                return
            predicate, terms = schema.atoms[k]
            facts: Iterable[tuple[str, ...]] | None = None
            for i, t in enumerate(terms):
                value = binding.get(t) if t.startswith("?") else t
                if value is not None:
                    facts = self._by_argument.get((predicate, i, value), ())
                    break
            for fact in self._by_predicate.get(predicate, ()) if facts is None else facts:
                newly: list[str] = []
                for t, v in zip(terms, fact, strict=True):
                    if not t.startswith("?"):
                        ok = t == v
                    elif t in binding:
                        ok = binding[t] == v
                    else:
                        ok = v in schema.allowed[index[t]]
                        if ok:
                            binding[t] = v
                            newly.append(t)
                    if not ok:
                        break
                else:
                    join(k + 1)
                for t in newly:
                    del binding[t]

        join(0)
        return out

    def _refuse(self, schema: _Schema, count: int) -> None:
        """A `LimitError` at the schema's definition: `count` candidates and more."""
        if schema.rule is None:
            subject, pos = f"action '{schema.name}'", self.pddl.actions[schema.name].pos
        else:
            subject = f"the derived rule of '{schema.name}'"
            pos = self.pddl.derived_rules[schema.rule].pos
        self.pddl.limits.check(
            "ground_actions", count, subject,
            "candidate bindings of the relaxed reachability grounding (its precondition's "
            "top-level atoms bind too few of its parameters)",
            pos,
        )  # fmt: skip

    def extend(self, props: Iterable[int]) -> list[str]:
        """Add facts, close under the relaxed actions and rules; the newly usable calls."""
        grew = False
        for n in props:
            grew |= self._add(n)
        new_calls: list[str] = []
        first = not self._checked
        while grew or first:
            grew = False
            grown, self._grown = self._grown, set()
            for schema in self._schemas:
                # A schema none of whose body predicates gained facts has nothing new.
                if not first and not schema.triggers & grown:
                    continue
                for args in self._bindings(schema):
                    grew |= self._try(schema, args, new_calls)
            first = False
            self._checked = True
            pending, self._pending = self._pending, []
            for cond, lit in pending:
                grew |= self._offer(cond, lit)
        return new_calls

    def _offer(self, cond: logic.Dnf, lit: int) -> bool:
        """Reach an add effect now if its condition holds relaxed, else keep it pending."""
        if lit < 0 or lit in self.reached:
            return False
        if self._relaxed(cond):
            return self._add(lit)
        self._pending.append((cond, lit))
        return False

    def _try(self, schema: _Schema, args: tuple[str, ...], new_calls: list[str]) -> bool:
        """Keep a candidate whose precondition (or rule body) holds relaxed; add its facts."""
        if schema.rule is not None:
            key = (schema.rule, args)
            if key in self.rules:
                return False
            head, binding = self.pddl.rule_binding(schema.rule, args)
            if head is None:
                return False
            body = self.pddl.derived_rules[schema.rule].body
            if not logic.evaluate_relaxed(body, binding, self.pddl.grounder, self.reached):
                return False
            self.rules[key] = (head, binding)
            return self._add(head)
        call = format_call(schema.name, args)
        if call in self.actions:
            return False
        ground = self.pddl.ground(call)
        if not self._relaxed(ground.precondition):
            return False
        self.actions[call] = ground
        new_calls.append(call)
        grew = False
        for outcome in ground.outcomes:
            for cond, lit in outcome:
                grew |= self._offer(cond, lit)
        return grew
