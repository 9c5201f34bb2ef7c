"""`Pddl`: a domain plus a problem, resolved, grounded and ready to label.

Objects are the domain's constants followed by the problem's objects.
Propositions are every predicate over every tuple of objects that fits its
parameter types, in predicate order, then tuple order (first argument
slowest). With `distinct_arguments=True` (the vision domains) a tuple that
repeats an object is left out and such atoms are false constants. Ground
actions (calls) are written `name(a, b)`.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import itertools
import json
import math
import re
import warnings
from collections.abc import Hashable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gp_jax.pddl import labels as lb
from gp_jax.pddl import logic
from gp_jax.pddl import syntax as sx
from gp_jax.pddl.syntax import PddlError

ROOT_TYPE = "object"


@dataclasses.dataclass(frozen=True)
class Action:
    """An action schema: name, typed parameters, lifted precondition and effect."""

    name: str
    parameters: tuple[tuple[str, tuple[str, ...]], ...]  # (?var, types)
    precondition: sx.Formula | None
    effect: sx.Effect | None
    pos: sx.Pos


@dataclasses.dataclass(frozen=True)
class DerivedRule:
    """One `(:derived ...)` rule: `predicate(params)` holds where `body` does.

    `stratum`: rules of lower strata are evaluated first; a rule's body uses
    derived predicates of its own stratum positively only (stratified negation).
    """

    predicate: str
    params: tuple[tuple[str, tuple[str, ...]], ...]  # (?var, types), one per argument
    body: sx.Formula
    pos: sx.Pos
    stratum: int


#: The one numeric fluent `:action-costs` allows.
TOTAL_COST = "total-cost"

_CALL = re.compile(r"^\s*([^\s(),]+)\s*(?:\(([^()]*)\))?\s*$")


class Pddl:
    """A PDDL domain and problem: propositions, actions, axioms and their labels.

    Build with `Pddl.load(domain_path, problem_path)` or `Pddl.from_text(...)`.
    `volatile` names predicates whose truth can change without an action saying
    so (e.g. `visible`); `derived` names predicates whose truth follows from
    others through the axioms (e.g. `empty`). The frame rule carries neither.
    `frame` picks the frame rule of the post labels (`FRAMES`, docs/design.md §2):
    `stated` (default, sound when effects do not name everything an action
    changes) or `closure` (for domains whose effects are complete).
    Predicates defined by `(:derived ...)` rules join `derived`; in complete
    states they are the rules' stratified fixpoint (`derive`). `action_cost`
    reads `:action-costs`.
    `distinct_arguments` declares that no predicate ever holds of a repeated
    object (`touching(a, a)`): such atoms are then false constants instead of
    propositions, as in the paper's vision domains. The default is standard
    PDDL, where they are propositions like any other.
    """

    def __init__(
        self,
        domain: sx.DomainDef,
        problem: sx.ProblemDef,
        volatile: Iterable[str] = (),
        texts: tuple[str, str] = ("", ""),
        derived: Iterable[str] = (),
        frame: str = lb.FRAMES[0],
        distinct_arguments: bool = False,
    ):
        self.distinct_arguments = bool(distinct_arguments)
        self._domain = domain
        self._problem = problem
        self.domain_name = domain.name
        self.problem_name = problem.name
        if problem.domain.text != domain.name:
            raise problem.domain.pos.error(
                f"the problem is for domain '{problem.domain.text}', expected '{domain.name}'"
            )
        self._resolve_types(domain.types)
        self._resolve_objects(domain.constants, problem.objects)
        self._resolve_predicates(domain.predicates)
        self._resolve_functions(domain.functions, problem)
        self._resolve_derived(domain.derived)
        self._resolve_actions(domain.actions)
        self._build_propositions()
        self.grounder = logic.Grounder(
            self._prop_key_index, self._objects_of, self._is_of_type, self._parents
        )
        self._resolve_axioms(domain.axioms)

        if frame not in lb.FRAMES:
            raise ValueError(
                f"unknown frame rule {frame!r}: expected one of {', '.join(lb.FRAMES)}"
            )
        self.frame: str = frame
        self.volatile: tuple[str, ...] = self._predicate_names(volatile, "volatile")
        # Predicates defined by `(:derived ...)` rules are never carried either.
        self.derived: tuple[str, ...] = self._predicate_names(
            (*derived, *self.derived_rule_predicates), "derived"
        )
        self._volatile_mask = np.array(
            [p in self.volatile for p in self._prop_predicate_names], dtype=bool
        )
        self._never_carried = self._volatile_mask | np.array(
            [p in self.derived for p in self._prop_predicate_names], dtype=bool
        )
        changed = {lit.atom.predicate for a in domain.actions for lit in _effect_literals(a.effect)}
        # A volatile predicate changes without actions, and a derived one with the
        # predicates it follows from, so neither is static.
        self.static_predicates: tuple[str, ...] = tuple(
            p
            for p in self.predicates
            if p not in changed and p not in self.volatile and p not in self.derived
        )
        self._check_defined_statics()
        self._init = self.derive(self._resolve_init(problem.init))
        if problem.goal is not None:
            self._check_formula(problem.goal, {})
        # The labels depend on the rule as much as on the text.
        rule = json.dumps(self.label_rule, sort_keys=True)
        self.hash = hashlib.sha256("\0".join((*texts, rule)).encode()).hexdigest()
        self._labels: dict[str, lb.Labels] = {}
        self._ground: dict[str, lb.GroundAction] = {}

    # -- construction -------------------------------------------------------

    @classmethod
    def from_text(
        cls,
        domain_text: str,
        problem_text: str,
        volatile: Iterable[str] = (),
        domain_file: str = "<domain>",
        problem_file: str = "<problem>",
        derived: Iterable[str] = (),
        frame: str = lb.FRAMES[0],
        distinct_arguments: bool = False,
    ) -> Pddl:
        domain = sx.parse_domain(domain_text, domain_file)
        problem = sx.parse_problem(problem_text, problem_file)
        return cls(
            domain,
            problem,
            volatile,
            (domain_text, problem_text),
            derived,
            frame,
            distinct_arguments=distinct_arguments,
        )

    @classmethod
    def load(
        cls,
        domain_path: str | Path,
        problem_path: str | Path,
        volatile: Iterable[str] = (),
        derived: Iterable[str] = (),
        frame: str = lb.FRAMES[0],
        distinct_arguments: bool = False,
    ) -> Pddl:
        texts = []
        for path in (domain_path, problem_path):
            try:
                texts.append(Path(path).read_text(encoding="utf-8"))
            except (OSError, UnicodeDecodeError) as e:
                raise PddlError(f"cannot read the PDDL file: {e}", str(path), 0, 0) from None
        return cls.from_text(
            texts[0],
            texts[1],
            volatile,
            str(domain_path),
            str(problem_path),
            derived=derived,
            frame=frame,
            distinct_arguments=distinct_arguments,
        )

    def _check_defined_statics(self) -> None:
        """Refuse a static predicate that the axioms make equivalent to a changing literal.

        A predicate no effect names counts as static (`is-tearable` in `torn ->
        is-tearable` constrains the actions), and static literals are copied between
        pre and post. A converse such as `under(b, a) <-> above(a, b)` changes with
        `above`, so copying it would label the pre image with the post's relation.
        """
        static = set(self.static_predicates)
        # A clause over a repeated object can name one literal twice (`a or a`): as
        # a set it has one element and is a unit clause, not an equivalence.
        binary = {
            frozenset(c.literals): c for c in self.closure.clauses if len(set(c.literals)) == 2
        }
        for pair, clause in binary.items():
            a, b = tuple(pair)
            flipped = frozenset((~a, ~b))
            if flipped not in binary:
                continue
            for lit, other in ((a, b), (b, a)):
                mine = self._prop_predicate_names[logic.prop_of(lit)]
                theirs = self._prop_predicate_names[logic.prop_of(other)]
                if mine in static and theirs not in static and theirs not in self.volatile:
                    raise self._domain.pos.error(
                        f"predicate '{mine}' is named in no effect, so it would be static, but "
                        f"the axioms make {self.propositions[logic.prop_of(lit)]} equivalent to "
                        f"{'' if (lit >= 0) != (other >= 0) else 'not '}"
                        f"{self.propositions[logic.prop_of(other)]}, which actions change "
                        f"({clause.origin}; {binary[flipped].origin}): declare '{mine}' derived "
                        f"(derived=('{mine}',)) or name it in an effect"
                    )

    def _predicate_names(self, names: Iterable[str], kind: str) -> tuple[str, ...]:
        names = tuple(dict.fromkeys(names))
        for v in names:
            if v not in self._arity:
                raise PddlError(
                    f"{kind} predicate '{v}' is not declared in domain '{self.domain_name}': "
                    f"expected one of {', '.join(self.predicates)}"
                )
        return names

    def _resolve_types(self, types: Sequence[sx.Param]) -> None:
        self._parents: dict[str, tuple[str, ...]] = {ROOT_TYPE: ()}
        self._type_pos: dict[str, sx.Pos] = {}
        for t in types:
            if t.name == ROOT_TYPE:
                continue
            if len(t.types) != 1:
                raise t.pos.error(f"type '{t.name}' must have one parent type, not '(either ...)'")
            if t.name in self._type_pos:
                # Real domains (storage) declare a type under two parents; planners
                # take the union, so an object of the type is of both.
                first = self._type_pos[t.name]
                if t.types[0] not in self._parents[t.name]:
                    warnings.warn(
                        f"{t.pos.file}:{t.pos.line}:{t.pos.column}: type '{t.name}' is declared "
                        f"again (first at line {first.line}), under '{t.types[0]}': it is taken to "
                        f"have every parent it is declared under "
                        f"({', '.join((*self._parents[t.name], t.types[0]))})",
                        stacklevel=2,
                    )
                    self._parents[t.name] += (t.types[0],)
                continue
            self._parents[t.name] = (t.types[0],)
            self._type_pos[t.name] = t.pos
        for t in types:
            for parent in t.types if t.name != ROOT_TYPE else ():
                if parent not in self._parents:
                    raise t.pos.error(f"undeclared type '{parent}' (parent of '{t.name}')")
        # Every type's ancestors (itself included), by a walk that rejects cycles.
        self._ancestors: dict[str, frozenset[str]] = {}
        for name in self._parents:
            seen = {name}
            stack = list(self._parents[name])
            while stack:
                parent = stack.pop()
                if parent == name:
                    raise self._type_pos[name].error(f"type '{name}' is its own ancestor")
                if parent not in seen:
                    seen.add(parent)
                    stack.extend(self._parents[parent])
            self._ancestors[name] = frozenset(seen)

    def _check_types(self, types: Sequence[str], pos: sx.Pos) -> None:
        for t in types:
            if t not in self._parents:
                raise pos.error(f"undeclared type '{t}': declare it in ':types'")

    def _resolve_objects(self, constants: Sequence[sx.Param], objects: Sequence[sx.Param]) -> None:
        self._obj_type: dict[str, str] = {}
        pos: dict[str, sx.Pos] = {}
        constant_names = {c.name for c in constants}
        for i, o in enumerate((*constants, *objects)):
            if len(o.types) != 1:
                raise o.pos.error(f"object '{o.name}' must have one type, not '(either ...)'")
            if o.name in pos:
                first = pos[o.name]
                # A problem may list a domain constant among its objects again (real
                # files do); it stays one object as long as the types agree.
                is_constant = i >= len(constants) and o.name in constant_names
                if not is_constant or o.types[0] != self._obj_type[o.name]:
                    detail = (
                        f"the domain constant '{o.name}' has type '{self._obj_type[o.name]}', "
                        f"here '{o.types[0]}'"
                        if is_constant
                        else f"duplicate object '{o.name}'"
                    )
                    raise o.pos.error(f"{detail} (first declared at {first.file}:{first.line})")
                continue
            self._check_types(o.types, o.pos)
            self._obj_type[o.name] = o.types[0]
            pos[o.name] = o.pos
        self.objects: tuple[str, ...] = tuple(self._obj_type)
        self._objects_cache: dict[tuple[str, ...], tuple[str, ...]] = {}

    def _is_of_type(self, obj: str, type_name: str) -> bool:
        return type_name in self._ancestors[self._obj_type[obj]]

    def _objects_of(self, types: tuple[str, ...]) -> tuple[str, ...]:
        if types not in self._objects_cache:
            self._objects_cache[types] = tuple(
                o for o in self.objects if any(self._is_of_type(o, t) for t in types)
            )
        return self._objects_cache[types]

    def _check_params(
        self, params: Sequence[sx.Param], where: str, unique: bool = True
    ) -> dict[str, tuple[str, ...]]:
        scope: dict[str, tuple[str, ...]] = {}
        for p in params:
            if unique and p.name in scope:
                raise p.pos.error(f"duplicate parameter '{p.name}' in {where}")
            self._check_types(p.types, p.pos)
            scope[p.name] = p.types
        return scope

    def _resolve_predicates(self, predicates: Sequence[sx.PredicateDef]) -> None:
        self._arity: dict[str, int] = {}
        self._pred_types: dict[str, tuple[tuple[str, ...], ...]] = {}
        for p in predicates:
            if p.name in self._arity:
                raise p.pos.error(f"duplicate predicate '{p.name}'")
            if p.name in self._parents:
                raise p.pos.error(f"predicate '{p.name}' has the name of a type")
            # Only the arity and the types matter in a declaration: real domains
            # (logistics: `(in ?obj ?obj)`) repeat a variable name there.
            self._check_params(p.params, f"predicate '{p.name}'", unique=False)
            self._arity[p.name] = len(p.params)
            self._pred_types[p.name] = tuple(q.types for q in p.params)
        self.predicates: tuple[str, ...] = tuple(self._arity)

    def _resolve_functions(
        self, functions: Sequence[sx.PredicateDef], problem: sx.ProblemDef
    ) -> None:
        """Numeric functions for `:action-costs`: `total-cost` and static cost tables."""
        self._function_types: dict[str, tuple[tuple[str, ...], ...]] = {}
        for f in functions:
            if f.name in self._function_types or f.name in self._arity:
                raise f.pos.error(f"duplicate function or predicate name '{f.name}'")
            if f.name == TOTAL_COST and f.params:
                raise f.pos.error(f"'{TOTAL_COST}' takes no arguments")
            self._check_params(f.params, f"function '{f.name}'", unique=False)
            self._function_types[f.name] = tuple(q.types for q in f.params)
        self._function_values: dict[tuple[str, tuple[str, ...]], float] = {}
        for atom, value, pos in problem.numeric_init:
            self._check_function(atom, {})
            if atom.predicate != TOTAL_COST:
                self._function_values[(atom.predicate, tuple(a.text for a in atom.args))] = value
            elif value != 0:
                raise pos.error(f"'{TOTAL_COST}' must start at 0")
        self.metric: str | None = None
        if problem.metric is not None:
            if problem.metric.predicate != TOTAL_COST or problem.metric.args:
                raise problem.metric.pos.error(
                    f"expected ':metric minimize ({TOTAL_COST})': other metrics are not supported"
                )
            self._check_function(problem.metric, {})
            self.metric = TOTAL_COST

    def _check_function(self, atom: sx.Atom, scope: Mapping[str, tuple[str, ...]]) -> None:
        if atom.predicate not in self._function_types:
            raise atom.pos.error(
                f"undeclared function '{atom.predicate}': declare it in ':functions'"
            )
        arity = len(self._function_types[atom.predicate])
        if len(atom.args) != arity:
            raise atom.pos.error(
                f"'{atom.predicate}' takes {arity} argument{'s' * (arity != 1)}, found {len(atom.args)}"
            )
        for t in atom.args:
            self._check_term(t, scope)

    def _resolve_derived(self, rules: Sequence[sx.DerivedDef]) -> None:
        """Check `(:derived ...)` rules and stratify them (negation only on lower strata)."""
        checked: list[tuple[sx.DerivedDef, tuple[tuple[str, tuple[str, ...]], ...]]] = []
        for r in rules:
            if r.predicate not in self._arity:
                raise r.pos.error(f"undeclared predicate '{r.predicate}' in ':derived'")
            declared = self._pred_types[r.predicate]
            if len(r.params) != len(declared):
                raise r.pos.error(
                    f"'{r.predicate}' takes {len(declared)} arguments, the derived rule gives "
                    f"{len(r.params)}"
                )
            scope = self._check_params(r.params, f"the derived rule of '{r.predicate}'")
            self._check_formula(r.body, scope)
            # An untyped head argument has the predicate's declared type.
            params = tuple(
                (p.name, p.types if p.types != (ROOT_TYPE,) else types)
                for p, types in zip(r.params, declared, strict=True)
            )
            checked.append((r, params))
        self.derived_rule_predicates: tuple[str, ...] = tuple(
            dict.fromkeys(r.predicate for r in rules)
        )
        # stratum(p) >= stratum(q) where p's body uses q, > where it uses q negated.
        uses = {r.predicate: list(logic.atom_polarities(r.body)) for r, _ in checked}
        stratum = dict.fromkeys(self.derived_rule_predicates, 0)
        for _ in range(len(stratum) + 1):
            grew = False
            for r, _ in checked:
                for q, positive in uses[r.predicate]:
                    if q in stratum:
                        need = stratum[q] + (0 if positive else 1)
                        if need > stratum[r.predicate]:
                            stratum[r.predicate] = need
                            grew = True
            if not grew:
                break
        else:
            r = next(r for r, _ in checked if stratum[r.predicate] > len(stratum))
            raise r.pos.error(
                f"the derived predicate '{r.predicate}' depends on its own negation: "
                "the rules are not stratified"
            )
        self.derived_rules: tuple[DerivedRule, ...] = tuple(
            DerivedRule(r.predicate, params, r.body, r.pos, stratum[r.predicate])
            for r, params in checked
        )

    def _resolve_actions(self, actions: Sequence[sx.ActionDef]) -> None:
        self.actions: dict[str, Action] = {}
        for a in actions:
            if a.name in self.actions:
                raise a.pos.error(
                    f"duplicate action '{a.name}' (first declared at line {self.actions[a.name].pos.line})"
                )
            scope = self._check_params(a.params, f"action '{a.name}'")
            if a.precondition is not None:
                self._check_formula(a.precondition, scope)
            if a.effect is not None:
                self._check_effect(a.effect, scope)
            self.actions[a.name] = Action(
                a.name, tuple((p.name, p.types) for p in a.params), a.precondition, a.effect, a.pos
            )

    def _check_term(self, term: sx.Sym, scope: Mapping[str, tuple[str, ...]]) -> None:
        if term.text.startswith("?"):
            if term.text not in scope:
                raise term.pos.error(f"free variable '{term.text}': bind it in a parameter list")
        elif term.text not in self._obj_type:
            raise term.pos.error(f"undeclared object '{term.text}'")

    def _check_atom(
        self, atom: sx.Atom, scope: Mapping[str, tuple[str, ...]], effect: bool
    ) -> None:
        if atom.predicate in self._arity:
            arity = self._arity[atom.predicate]
        elif atom.predicate in self._parents and not effect:
            arity = 1
        elif atom.predicate in self._parents:
            raise atom.pos.error(f"'{atom.predicate}' is a type: an effect cannot change it")
        elif atom.predicate in self._function_types:
            raise atom.pos.error(
                f"'{atom.predicate}' is a numeric function: only '(increase ({TOTAL_COST}) N)' "
                "may use it"
            )
        else:
            raise atom.pos.error(f"undeclared predicate '{atom.predicate}'")
        if len(atom.args) != arity:
            raise atom.pos.error(
                f"'{atom.predicate}' takes {arity} argument{'s' * (arity != 1)}, found {len(atom.args)}"
            )
        if effect and atom.predicate in self.derived_rule_predicates:
            raise atom.pos.error(
                f"'{atom.predicate}' is a derived predicate: its rules decide it, no effect or "
                "':init' may state it"
            )
        for t in atom.args:
            self._check_term(t, scope)

    def _check_formula(self, f: sx.Formula, scope: Mapping[str, tuple[str, ...]]) -> None:
        if isinstance(f, sx.Atom):
            self._check_atom(f, scope, effect=False)
        elif isinstance(f, sx.Equals):
            self._check_term(f.left, scope)
            self._check_term(f.right, scope)
        elif isinstance(f, sx.Not):
            self._check_formula(f.arg, scope)
        elif isinstance(f, sx.And | sx.Or):
            for a in f.args:
                self._check_formula(a, scope)
        elif isinstance(f, sx.Imply):
            self._check_formula(f.left, scope)
            self._check_formula(f.right, scope)
        elif isinstance(f, sx.Quantified):
            inner = dict(scope)
            inner.update(self._check_params(f.params, "a quantifier"))
            self._check_formula(f.body, inner)

    def _check_effect(
        self, e: sx.Effect, scope: Mapping[str, tuple[str, ...]], top: bool = True
    ) -> None:
        """Check an effect; `top`: not under forall/when/oneof (where costs may stand)."""
        if isinstance(e, sx.Increase):
            if e.fluent.predicate != TOTAL_COST:
                raise e.fluent.pos.error(
                    f"numeric fluents are not supported: only '({TOTAL_COST})' may be increased"
                )
            if not top:
                raise e.pos.error(
                    f"'(increase ({TOTAL_COST}) ...)' must stand at the top of the effect, not "
                    "under forall, when or oneof"
                )
            self._check_function(e.fluent, scope)
            if isinstance(e.amount, sx.Atom):
                self._check_function(e.amount, scope)
                if e.amount.predicate == TOTAL_COST:
                    raise e.amount.pos.error(f"an action cost cannot be '({TOTAL_COST})' itself")
            else:
                try:
                    amount = float(e.amount.text)
                except ValueError:
                    amount = -1.0
                if not (math.isfinite(amount) and amount >= 0):
                    raise e.amount.pos.error(
                        f"expected a non-negative number or a function term, found '{e.amount.text}'"
                    )
        elif isinstance(e, sx.Literal):
            self._check_atom(e.atom, scope, effect=True)
        elif isinstance(e, sx.EffectAnd):
            for a in e.args:
                self._check_effect(a, scope, top)
        elif isinstance(e, sx.EffectForall):
            inner = dict(scope)
            inner.update(self._check_params(e.params, "a forall effect"))
            self._check_effect(e.body, inner, False)
        elif isinstance(e, sx.When):
            self._check_formula(e.condition, scope)
            self._check_effect(e.body, scope, False)
        elif isinstance(e, sx.OneOf):
            for a in e.args:
                self._check_effect(a, scope, False)

    def _build_propositions(self) -> None:
        props: list[str] = []
        keys: dict[tuple[str, tuple[str, ...]], int] = {}
        pred_names: list[str] = []
        args_of: list[tuple[str, ...]] = []
        for p in self.predicates:
            domains = [self._objects_of(t) for t in self._pred_types[p]]
            for args in itertools.product(*domains):
                if self.distinct_arguments and len(set(args)) != len(args):
                    continue
                keys[(p, args)] = len(props)
                props.append(format_call(p, args))
                pred_names.append(p)
                args_of.append(args)
        self.propositions: tuple[str, ...] = tuple(props)
        self._prop_key_index = keys
        self._prop_index = {s: i for i, s in enumerate(props)}
        self._prop_predicate_names = tuple(pred_names)
        self._prop_args = tuple(args_of)

    def _resolve_axioms(self, axioms: Sequence[sx.AxiomDef]) -> None:
        clauses: list[lb.Clause] = []
        for ax in axioms:
            scope = self._check_params(ax.params, "an axiom")
            self._check_formula(ax.context, scope)
            self._check_formula(ax.implies, scope)
            context = logic.literals_of(ax.context)
            implies = logic.literals_of(ax.implies)
            where = f"the axiom at {ax.pos.file}:{ax.pos.line}:{ax.pos.column}"
            for b in self.grounder.bindings(ax.params, {}):
                ctx = [self.grounder.literal(lit, b) for lit in context]
                if any(v is False for v in ctx):
                    continue
                body = tuple(~lit for lit in ctx if not isinstance(lit, bool))
                binding = ", ".join(f"{k}={v}" for k, v in b.items())
                origin = where + (f" with {binding}" if binding else "")
                for lit in implies:
                    value = self.grounder.literal(lit, b)
                    if value is True:
                        continue
                    clause = body if value is False else (*body, value)
                    # A repeated object can make two literals one (`not above(a, a)`
                    # twice): the clause is then a unit, and must be seen as one.
                    clause = tuple(dict.fromkeys(clause))
                    if not clause:
                        raise ax.pos.error(
                            f"{origin} can never be satisfied: its context always holds and its conclusion never does"
                        )
                    if logic.is_consistent(clause):
                        clauses.append(lb.Clause(clause, origin))
        self.closure = lb.AxiomClosure(clauses)

    def _resolve_init(self, init: Sequence[sx.Atom]) -> np.ndarray:
        state = np.zeros(len(self.propositions), dtype=bool)
        for atom in init:
            self._check_atom(atom, {}, effect=True)
            value = self.grounder.atom(atom, {})
            if isinstance(value, bool):
                why = (
                    "its objects repeat (the domain is loaded with distinct_arguments=True) or "
                    if self.distinct_arguments
                    else ""
                )
                raise atom.pos.error(
                    f"'{format_call(atom.predicate, [a.text for a in atom.args])}' is not a proposition: "
                    f"{why}its objects do not fit the predicate's parameter types"
                )
            state[value] = True
        return state

    # -- public API ---------------------------------------------------------

    @functools.cached_property
    def static(self) -> np.ndarray:
        """bool [N]: propositions that no action can change, directly or through the axioms.

        Per proposition: `in(chest, room_b)` is static when no action can move a
        chest, though `in` is not a static predicate. A proposition changes when
        a ground effect of a typed call names it, or when it shares a ground
        axiom clause with one that changes (a ramification), unless its
        predicate is static (no effect names it at all: `is-tearable` in
        `torn -> is-tearable` constrains the action instead of changing).
        Volatile predicates are never static.
        """
        # Volatile predicates change without actions; `(:derived ...)` ones with their rules.
        changed = self._volatile_mask | self._rule_derived_mask
        for action in self.actions.values():
            if action.effect is None:
                continue
            params = [sx.Param(var, types, action.pos) for var, types in action.parameters]
            for b in self.grounder.bindings(params, {}):
                for _, lit in self.grounder.effects(action.effect, b):
                    changed[logic.prop_of(lit)] = True
        fixed = np.array(
            [p in self.static_predicates for p in self._prop_predicate_names], dtype=bool
        )
        clauses = [[logic.prop_of(m) for m in c.literals] for c in self.closure.clauses]
        grew = True
        while grew:
            grew = False
            for props in clauses:
                if any(changed[n] for n in props):
                    for n in props:
                        if not changed[n] and not fixed[n]:
                            changed[n] = grew = True
        return ~changed

    @property
    def label_rule(self) -> dict[str, Any]:
        """What the labels depend on beside the PDDL text (recorded with records and models)."""
        rule: dict[str, Any] = {
            "frame": self.frame,
            "volatile": list(self.volatile),
            "derived": list(self.derived),
        }
        # Distinct arguments were the only semantics before standard PDDL became the
        # default: leaving the key out there keeps the hashes of existing records.
        if not self.distinct_arguments:
            rule["arguments"] = "standard"
        return rule

    @property
    def num_propositions(self) -> int:
        return len(self.propositions)

    def arity(self, predicate: str) -> int:
        return self._arity[predicate]

    def objects_of(self, types: Sequence[str]) -> tuple[str, ...]:
        """The objects of any of the given types, in object order."""
        return self._objects_of(tuple(types))

    def rule_binding(self, rule: int, args: Sequence[str]) -> tuple[int | None, dict[str, str]]:
        """(head proposition, binding) of a derived rule applied to `args`.

        The head is None where it is no proposition (a repeated object under
        `distinct_arguments`): such a rule can never make anything true. Rule
        bodies are evaluated on the lifted formula, never turned into a DNF
        (a `forall` over a disjunction, as in optical-telegraphs, would explode).
        """
        r = self.derived_rules[rule]
        binding = dict(zip((var for var, _ in r.params), args, strict=True))
        return self._prop_key_index.get((r.predicate, tuple(args))), binding

    @functools.cached_property
    def _ground_rules(self) -> list[list[tuple[sx.Formula, dict[str, str], int]]]:
        """Every typed ground derived rule as (body, binding, head), one list per stratum."""
        strata: dict[int, list[tuple[sx.Formula, dict[str, str], int]]] = {}
        for i, r in enumerate(self.derived_rules):
            params = [sx.Param(var, types, r.pos) for var, types in r.params]
            for b in self.grounder.bindings(params, {}):
                head, binding = self.rule_binding(i, [b[var] for var, _ in r.params])
                if head is not None:
                    strata.setdefault(r.stratum, []).append((r.body, binding, head))
        return [strata[k] for k in sorted(strata)]

    @functools.cached_property
    def _rule_derived_mask(self) -> np.ndarray:
        return np.array(
            [p in self.derived_rule_predicates for p in self._prop_predicate_names], dtype=bool
        )

    def derive(self, state: Sequence[bool]) -> np.ndarray:
        """A complete state with its `(:derived ...)` propositions set by their rules.

        Whatever the state says of derived propositions is replaced by the stratified
        fixpoint: strata in order, each closed under its rules from all-false.
        """
        s = np.array(state, dtype=bool)
        if not self.derived_rules:
            return s
        s[self._rule_derived_mask] = False
        for rules in self._ground_rules:
            grew = True
            while grew:
                grew = False
                for body, binding, head in rules:
                    if not s[head] and logic.evaluate(body, binding, self.grounder, s):
                        s[head] = grew = True
        return s

    def action_cost(self, call: str) -> int | float:
        """What a call adds to `total-cost` under `:metric minimize`; 1 without a metric."""
        if self.metric is None:
            return 1
        action, b = self._action_and_binding(call)
        # Cost increases stand at the top of an effect only (see `_check_effect`).
        increases = logic.conjuncts(action.effect, sx.EffectAnd)
        return sum(self._increase(e, b) for e in increases if isinstance(e, sx.Increase))

    def _increase(self, e: sx.Increase, binding: Mapping[str, str]) -> int | float:
        if isinstance(e.amount, sx.Sym):
            value = float(e.amount.text)
        else:
            args = tuple(binding.get(a.text, a.text) for a in e.amount.args)
            key = (e.amount.predicate, args)
            if key not in self._function_values:
                raise e.amount.pos.error(
                    f"no value for ({' '.join(key[:1] + args)}) in the problem's ':init': "
                    f"give it as '(= ({' '.join(key[:1] + args)}) N)'"
                )
            value = self._function_values[key]
        return int(value) if value == int(value) else value

    def parameter_types(self, predicate: str) -> tuple[tuple[str, ...], ...]:
        """The types each argument of `predicate` may take (several for `either`)."""
        return self._pred_types[predicate]

    def object_type(self, obj: str) -> str:
        return self._obj_type[obj]

    def is_of_type(self, obj: str, type_name: str) -> bool:
        return self._is_of_type(obj, type_name)

    def proposition_parts(self, n: int) -> tuple[str, tuple[str, ...]]:
        """(predicate, objects) of proposition n."""
        return self._prop_predicate_names[n], self._prop_args[n]

    def index(self, proposition: str) -> int:
        """Index of a proposition string such as `in(a, b)` (spaces optional)."""
        name, args = parse_call(proposition)
        key = format_call(name, args)
        if key not in self._prop_index:
            raise KeyError(f"'{proposition}' is not a proposition of domain '{self.domain_name}'")
        return self._prop_index[key]

    @property
    def initial_state(self) -> np.ndarray:
        """The problem's `:init` as a complete state, bool [N] (closed world)."""
        return self._init.copy()

    @property
    def goal(self) -> str | None:
        """The problem's goal formula as PDDL text (None when it has none)."""
        return None if self._problem.goal is None else _formula_text(self._problem.goal)

    def format_literals(self, literals: Iterable[int]) -> list[str]:
        return lb.literal_names(literals, self.propositions)

    def _action_and_binding(self, call: str) -> tuple[Action, dict[str, str]]:
        name, args = parse_call(call)
        if name not in self.actions:
            raise PddlError(
                f"unknown action '{name}' in call '{call}': expected one of {', '.join(sorted(self.actions))}",
                "<call>",
                1,
                1,
            )
        action = self.actions[name]
        if len(args) != len(action.parameters):
            raise PddlError(
                f"action '{name}' takes {len(action.parameters)} arguments, call '{call}' gives {len(args)}",
                "<call>",
                1,
                1,
            )
        binding = {}
        for (var, types), arg in zip(action.parameters, args, strict=True):
            if arg not in self._obj_type:
                raise PddlError(f"unknown object '{arg}' in call '{call}'", "<call>", 1, 1)
            if not any(self._is_of_type(arg, t) for t in types):
                raise PddlError(
                    f"object '{arg}' of type '{self._obj_type[arg]}' does not fit {var} - "
                    f"{' or '.join(types)} of action '{name}' in call '{call}'",
                    "<call>",
                    1,
                    1,
                )
            binding[var] = arg
        return action, binding

    def ground(self, call: str) -> lb.GroundAction:
        """Grounded precondition DNF and conditional effect literals of a call."""
        key = normalize_call(call)
        if key not in self._ground:
            action, b = self._action_and_binding(call)
            pre = (
                logic.TRUE
                if action.precondition is None
                else self.grounder.dnf(action.precondition, b)
            )
            outcomes = [[]] if action.effect is None else self.grounder.outcomes(action.effect, b)
            self._ground[key] = lb.GroundAction(key, pre, tuple(outcomes))
        return self._ground[key]

    def action_calls(self) -> list[str]:
        """Every typed ground call whose precondition is satisfiable with the axioms."""
        calls = []
        for action in self.actions.values():
            domains = [self._objects_of(types) for _, types in action.parameters]
            for args in itertools.product(*domains):
                call = format_call(action.name, args)
                terms, _ = lb.pre_terms(self.ground(call), self.closure)
                if terms:
                    calls.append(call)
        return calls

    def labels(self, call: str) -> lb.Labels:
        """Pre and post labels of a call as literal sets (computed once per call)."""
        key = normalize_call(call)
        if key not in self._labels:
            ground = self.ground(key)
            try:
                self._labels[key] = lb.compute(
                    ground,
                    self.closure,
                    self.propositions,
                    self.static,
                    self._never_carried,
                    self.frame,
                )
            except PddlError as e:
                # Point at the action's definition in the domain file.
                raise self.actions[parse_call(key)[0]].pos.error(e.message) from None
        return self._labels[key]

    def partial_states(self, call: str) -> np.ndarray:
        """Label matrix of a call: bool [2, 2, N] = (pre | post, pos | neg, proposition)."""
        labels = self.labels(call)
        n = self.num_propositions
        return np.stack([lb.literal_matrix(labels.pre, n), lb.literal_matrix(labels.post, n)])

    def share_static(
        self,
        labels: np.ndarray,
        groups: Sequence[Hashable] | None = None,
        example_ids: Sequence[str] | None = None,
    ) -> np.ndarray:
        """Labels of many examples with static literals shared within each problem.

        ``labels``: bool [E, 2, 2, N] (`partial_states` per example); ``groups``: the
        problem of each example (None: one problem). Returns bool [E, 2, 2, N]; see
        `gp_jax.pddl.labels.share_static`.
        """
        return lb.share_static(
            labels, self.static, self.closure, self.propositions, groups, example_ids
        )

    def _check_state(self, state: Sequence[bool]) -> np.ndarray:
        s = np.asarray(state, dtype=bool)
        if s.shape != (self.num_propositions,):
            raise ValueError(f"expected a state of shape ({self.num_propositions},), got {s.shape}")
        return s

    def is_applicable(self, state: Sequence[bool], call: str) -> bool:
        """Whether the call's precondition holds in a complete state bool [N]."""
        s = self.derive(self._check_state(state))
        action, b = self._action_and_binding(call)
        return action.precondition is None or logic.evaluate(
            action.precondition, b, self.grounder, s
        )

    def apply(self, state: Sequence[bool], call: str) -> np.ndarray:
        """Successor of a complete state bool [N]: conditions read before, deletes before adds.

        The precondition is not checked (use `is_applicable`); axioms are not applied;
        derived propositions are set by their rules (`derive`) before and after.
        An action with a `oneof` effect has no single successor: `apply` raises
        `PddlError` and `successors` lists them all.
        """
        s = self.derive(self._check_state(state))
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
        """Every possible successor of a complete state, one per `oneof` outcome: bool [S, N].

        As `apply` (conditions read before, deletes before adds, no axioms), for
        non-deterministic actions too; duplicates are removed.
        """
        s = self.derive(self._check_state(state))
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
        if key in self._ground:
            return self._ground[key].outcomes
        action, b = self._action_and_binding(call)
        return [[]] if action.effect is None else self.grounder.outcomes(action.effect, b)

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

    def satisfies_axioms(self, state: Sequence[bool]) -> bool:
        return self.violated_axiom(state) is None

    def violated_axiom(self, state: Sequence[bool]) -> str | None:
        """Which ground axiom a complete state violates (None when it satisfies all)."""
        clause = self.closure.satisfied_by(self._check_state(state))
        return None if clause is None else clause.origin

    def formula(self, text: str, file: str = "<formula>") -> sx.Formula:
        """A ground PDDL formula such as `(in trophy hand)`, parsed and checked against the domain."""
        f = sx.parse_formula(text, file)
        self._check_formula(f, {})
        return f

    def holds(self, state: Sequence[bool], formula: str) -> bool:
        """Truth of a ground PDDL formula, e.g. `(in trophy hand)`, in a complete state."""
        s = self.derive(self._check_state(state))
        return logic.evaluate(self.formula(formula), {}, self.grounder, s)


def _effect_literals(e: sx.Effect | None) -> Iterable[sx.Literal]:
    if e is None:
        return
    if isinstance(e, sx.Literal):
        yield e
    elif isinstance(e, sx.EffectAnd):
        for a in e.args:
            yield from _effect_literals(a)
    elif isinstance(e, sx.EffectForall | sx.When):
        yield from _effect_literals(e.body)
    elif isinstance(e, sx.OneOf):
        for a in e.args:
            yield from _effect_literals(a)


def _formula_text(f: sx.Formula) -> str:
    def params(ps: Sequence[sx.Param]) -> str:
        return " ".join(
            f"{p.name} - {p.types[0]}"
            if len(p.types) == 1
            else f"{p.name} - (either {' '.join(p.types)})"
            for p in ps
        )

    if isinstance(f, sx.Atom):
        return "(" + " ".join([f.predicate, *(a.text for a in f.args)]) + ")"
    if isinstance(f, sx.Equals):
        return f"(= {f.left.text} {f.right.text})"
    if isinstance(f, sx.Not):
        return f"(not {_formula_text(f.arg)})"
    if isinstance(f, sx.And | sx.Or):
        word = "and" if isinstance(f, sx.And) else "or"
        return "(" + " ".join([word, *(_formula_text(a) for a in f.args)]) + ")"
    if isinstance(f, sx.Imply):
        return f"(imply {_formula_text(f.left)} {_formula_text(f.right)})"
    word = "forall" if f.universal else "exists"
    return f"({word} ({params(f.params)}) {_formula_text(f.body)})"


def format_call(name: str, args: Sequence[str]) -> str:
    """`name(a, b)`; a call or proposition without arguments is just `name`."""
    return f"{name}({', '.join(args)})" if args else name


def parse_call(call: str) -> tuple[str, tuple[str, ...]]:
    """`put-into(a, b)` or `(put-into a b)` -> ('put-into', ('a', 'b'))."""
    text = call.strip().lower()
    if text.startswith("("):
        if not text.endswith(")"):
            raise PddlError(f"malformed call '{call}': expected '(name arg ...)'", "<call>", 1, 1)
        parts = text[1:-1].split()
        if not parts:
            raise PddlError(f"malformed call '{call}': expected an action name", "<call>", 1, 1)
        return parts[0], tuple(parts[1:])
    m = _CALL.match(text)
    if m is None:
        raise PddlError(f"malformed call '{call}': expected 'name(arg, ...)'", "<call>", 1, 1)
    args = tuple(a.strip() for a in m.group(2).split(",")) if m.group(2) is not None else ()
    if args == ("",):
        args = ()
    if any(not a or " " in a for a in args):
        raise PddlError(f"malformed call '{call}': expected 'name(arg, ...)'", "<call>", 1, 1)
    return m.group(1), args


def normalize_call(call: str) -> str:
    name, args = parse_call(call)
    return format_call(name, args)
