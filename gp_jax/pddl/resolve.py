"""The ground tables of a domain and problem: resolution and checks.

`Tables` resolves the syntax tree of `gp_jax.pddl.syntax` against itself:
types and their ancestors, objects, predicates, cost functions, `(:derived ...)`
rules (stratified), action schemas, every proposition, and the ground axiom
clauses; every name is checked where it is used, and an error points at the
place in the file. Objects are the domain's constants followed by the problem's
objects. Propositions are every predicate over every tuple of objects that fits
its parameter types, in predicate order, then tuple order (first argument
slowest); with `distinct_arguments` a tuple that repeats an object is left out.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import warnings
from collections.abc import Iterable, Mapping, Sequence

import numpy as np

from gp_jax.pddl import labels as lb
from gp_jax.pddl import logic
from gp_jax.pddl import syntax as sx
from gp_jax.pddl.calls import format_call, parse_call
from gp_jax.pddl.limits import PddlLimits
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


class Tables:
    """A domain and problem resolved into tables; checks formulas against them.

    Built once by `Pddl`; read by its label queries (`gp_jax.pddl.queries`) and its
    simulation of states (`gp_jax.pddl.simulate`). `limits` bounds every grounding,
    checked before it is built.
    """

    def __init__(
        self,
        domain: sx.DomainDef,
        problem: sx.ProblemDef,
        distinct_arguments: bool,
        limits: PddlLimits | None = None,
    ):
        self.distinct_arguments = distinct_arguments
        self.limits = limits if limits is not None else PddlLimits()
        self.domain = domain
        self.domain_name = domain.name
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
            self._prop_key_index, self._objects_of, self.is_of_type, self._parents, self.limits
        )
        self._resolve_axioms(domain.axioms)

    # -- checks of the label rule ----------------------------------------------

    def check_defined_statics(
        self, static_predicates: Sequence[str], volatile: Sequence[str]
    ) -> None:
        """Refuse a static predicate that the axioms make equivalent to a changing literal.

        A predicate no effect names counts as static (`is-tearable` in `torn ->
        is-tearable` constrains the actions), and static literals are copied between
        pre and post. A converse such as `under(b, a) <-> above(a, b)` changes with
        `above`, so copying it would label the pre image with the post's relation.
        """
        static = set(static_predicates)
        # A clause over a repeated object can name one literal twice (`a or a`): as a set
        # it has one element and is a unit clause, not an equivalence.
        binary = {
            frozenset(c.literals): c for c in self.closure.clauses if len(set(c.literals)) == 2
        }
        for pair, clause in binary.items():
            a, b = tuple(pair)
            flipped = frozenset((~a, ~b))
            if flipped not in binary:
                continue
            for lit, other in ((a, b), (b, a)):
                mine = self.prop_predicates[logic.prop_of(lit)]
                theirs = self.prop_predicates[logic.prop_of(other)]
                if mine in static and theirs not in static and theirs not in volatile:
                    raise self.domain.pos.error(
                        f"predicate '{mine}' is named in no effect, so it would be static, but "
                        f"the axioms make {self.propositions[logic.prop_of(lit)]} equivalent to "
                        f"{'' if (lit >= 0) != (other >= 0) else 'not '}"
                        f"{self.propositions[logic.prop_of(other)]}, which actions change "
                        f"({clause.origin}; {binary[flipped].origin}): declare '{mine}' derived "
                        f"(derived=('{mine}',)) or name it in an effect"
                    )

    def predicate_names(self, names: Iterable[str], kind: str) -> tuple[str, ...]:
        """`names` once each, in order, every one a declared predicate (`kind`: for the error)."""
        names = tuple(dict.fromkeys(names))
        for v in names:
            if v not in self._arity:
                raise PddlError(
                    f"{kind} predicate '{v}' is not declared in domain '{self.domain_name}': "
                    f"expected one of {', '.join(self.predicates)}"
                )
        return names

    # -- resolution, in the order the tables depend on each other -------------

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

    def is_of_type(self, obj: str, type_name: str) -> bool:
        return type_name in self._ancestors[self._obj_type[obj]]

    def _objects_of(self, types: tuple[str, ...]) -> tuple[str, ...]:
        if types not in self._objects_cache:
            self._objects_cache[types] = tuple(
                o for o in self.objects if any(self.is_of_type(o, t) for t in types)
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
        self._pred_pos: dict[str, sx.Pos] = {}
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
            self._pred_pos[p.name] = p.pos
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
        self.function_values: dict[tuple[str, tuple[str, ...]], float] = {}
        for atom, value, pos in problem.numeric_init:
            self._check_function(atom, {})
            if atom.predicate != TOTAL_COST:
                self.function_values[(atom.predicate, tuple(a.text for a in atom.args))] = value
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
            self.check_formula(r.body, scope)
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
                self.check_formula(a.precondition, scope)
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

    def check_formula(self, f: sx.Formula, scope: Mapping[str, tuple[str, ...]]) -> None:
        if isinstance(f, sx.Atom):
            self._check_atom(f, scope, effect=False)
        elif isinstance(f, sx.Equals):
            self._check_term(f.left, scope)
            self._check_term(f.right, scope)
        elif isinstance(f, sx.Not):
            self.check_formula(f.arg, scope)
        elif isinstance(f, sx.And | sx.Or):
            for a in f.args:
                self.check_formula(a, scope)
        elif isinstance(f, sx.Imply):
            self.check_formula(f.left, scope)
            self.check_formula(f.right, scope)
        elif isinstance(f, sx.Quantified):
            inner = dict(scope)
            inner.update(self._check_params(f.params, "a quantifier"))
            self.check_formula(f.body, inner)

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
            self.check_formula(e.condition, scope)
            self._check_effect(e.body, scope, False)
        elif isinstance(e, sx.OneOf):
            for a in e.args:
                self._check_effect(a, scope, False)

    def _check_count(
        self, name: str, kind: str, signatures: Mapping[str, Sequence[tuple[str, ...]]],
        pos: Mapping[str, sx.Pos], unit: str,
    ) -> None:  # fmt: skip
        """Refuse when the typed tuples of `signatures` (name -> argument types) pass `name`.

        Counted as products of type domain sizes, before a tuple is built; the error
        points at the schema with the most.
        """
        sizes = {s: [len(self._objects_of(t)) for t in types] for s, types in signatures.items()}
        counts = {s: math.prod(n) for s, n in sizes.items()}
        total = sum(counts.values())
        if total <= getattr(self.limits, name):
            return
        worst = max(counts, key=counts.__getitem__)
        over = " x ".join(map(str, sizes[worst]))
        self.limits.check(
            name, total, f"domain '{self.domain_name}'",
            f"{kind} '{worst}' alone has {counts[worst]:,} {unit} ({over} objects of its "
            "argument types)",
            pos[worst],
        )  # fmt: skip

    def check_ground_actions(self) -> None:
        """Refuse before every typed call is enumerated, past `PddlLimits.ground_actions`."""
        self._check_count(
            "ground_actions", "action",
            {a.name: [types for _, types in a.parameters] for a in self.actions.values()},
            {a.name: a.pos for a in self.actions.values()}, "typed calls",
        )  # fmt: skip

    def _build_propositions(self) -> None:
        self._check_count(
            "propositions", "predicate", self._pred_types, self._pred_pos, "typed argument tuples"
        )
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
        self.prop_predicates = tuple(pred_names)
        self._prop_args = tuple(args_of)
        self.rule_derived_mask = np.array(
            [p in self.derived_rule_predicates for p in self.prop_predicates], dtype=bool
        )

    def _resolve_axioms(self, axioms: Sequence[sx.AxiomDef]) -> None:
        clauses: list[lb.Clause] = []
        for ax in axioms:
            scope = self._check_params(ax.params, "an axiom")
            self.check_formula(ax.context, scope)
            self.check_formula(ax.implies, scope)
            context = logic.literals_of(ax.context)
            where = f"the axiom at {ax.pos.file}:{ax.pos.line}:{ax.pos.column}"
            # Grounded once per assignment of its variables, each time in full.
            self.grounder.check_size(
                sx.And((ax.context, ax.implies), ax.pos), "this axiom", ax.params, ax.pos
            )
            for b in self.grounder.bindings(ax.params, {}):
                ctx = [self.grounder.literal(lit, b) for lit in context]
                if any(v is False for v in ctx):
                    continue
                body = tuple(~lit for lit in ctx if not isinstance(lit, bool))
                binding = ", ".join(f"{k}={v}" for k, v in b.items())
                origin = where + (f" with {binding}" if binding else "")
                # The conclusion may be any formula (a disjunction, an exists over typed
                # objects): its clauses, each joined to the negated context.
                for conclusion in self.grounder.cnf(ax.implies, b):
                    clause = (*body, *conclusion)
                    # A repeated object can make two literals one (`not above(a, a)` twice):
                    # the clause is then a unit, and must be seen as one.
                    clause = tuple(dict.fromkeys(clause))
                    if not clause:
                        raise ax.pos.error(
                            f"{origin} can never be satisfied: its context always holds and its conclusion never does"
                        )
                    if logic.is_consistent(clause):
                        clauses.append(lb.Clause(clause, origin))
        self.closure = lb.AxiomClosure(clauses)

    def resolve_init(self, init: Sequence[sx.Atom]) -> np.ndarray:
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

    # -- lookups -----------------------------------------------------------------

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

    def parameter_types(self, predicate: str) -> tuple[tuple[str, ...], ...]:
        """The types each argument of `predicate` may take (several for `either`)."""
        return self._pred_types[predicate]

    def object_type(self, obj: str) -> str:
        return self._obj_type[obj]

    def proposition_parts(self, n: int) -> tuple[str, tuple[str, ...]]:
        """(predicate, objects) of proposition n."""
        return self.prop_predicates[n], self._prop_args[n]

    def index(self, proposition: str) -> int:
        """Index of a proposition string such as `in(a, b)` (spaces optional)."""
        name, args = parse_call(proposition)
        key = format_call(name, args)
        if key not in self._prop_index:
            raise KeyError(f"'{proposition}' is not a proposition of domain '{self.domain_name}'")
        return self._prop_index[key]

    def bind(self, call: str) -> tuple[Action, dict[str, str]]:
        """The action schema of a call and its binding {?var: object}, every argument checked."""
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
            if not any(self.is_of_type(arg, t) for t in types):
                raise PddlError(
                    f"object '{arg}' of type '{self._obj_type[arg]}' does not fit {var} - "
                    f"{' or '.join(types)} of action '{name}' in call '{call}'",
                    "<call>",
                    1,
                    1,
                )
            binding[var] = arg
        return action, binding

    def formula(self, text: str, file: str = "<formula>") -> sx.Formula:
        """A ground PDDL formula such as `(in trophy hand)`, parsed and checked against the domain."""
        f = sx.parse_formula(text, file)
        self.check_formula(f, {})
        return f


def effect_literals(e: sx.Effect | None) -> Iterable[sx.Literal]:
    if e is None:
        return
    if isinstance(e, sx.Literal):
        yield e
    elif isinstance(e, sx.EffectAnd):
        for a in e.args:
            yield from effect_literals(a)
    elif isinstance(e, sx.EffectForall | sx.When):
        yield from effect_literals(e.body)
    elif isinstance(e, sx.OneOf):
        for a in e.args:
            yield from effect_literals(a)
