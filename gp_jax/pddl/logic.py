"""Grounding, negation normal form and DNF over proposition literals.

A ground literal is an int: proposition index `n` for "n is true" and `~n`
(= -n - 1) for "n is false", so `~lit` negates and `lit if lit >= 0 else ~lit`
is the proposition. A DNF is a list of conjunctions, each a frozenset of
literals; `[]` is false and `[frozenset()]` is true. Every DNF built here has
its contradictory conjunctions removed and is absorption-reduced (no
conjunction is a superset of another).
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Container, Iterable, Iterator, Mapping, Sequence

from gp_jax.pddl import syntax as sx

Conjunction = frozenset[int]
Dnf = list[Conjunction]

TRUE: Dnf = [frozenset()]
FALSE: Dnf = []

#: One outcome of a ground effect: (condition DNF, effect literal) pairs.
Outcome = list[tuple[Dnf, int]]

#: More outcomes than this in one ground action is refused: the labels enumerate them.
MAX_OUTCOMES = 4096

#: More clauses than this from one ground axiom conclusion is refused (a disjunction of
#: conjunctions multiplies out).
MAX_CLAUSES = 4096

#: A ground clause: literals of which at least one holds; `()` is false.
Clause = tuple[int, ...]


def prop_of(lit: int) -> int:
    return lit if lit >= 0 else ~lit


def is_consistent(conj: Iterable[int]) -> bool:
    s = set(conj)
    return not any(~lit in s for lit in s)


def simplify(terms: Iterable[Conjunction]) -> Dnf:
    """Deduplicate and drop conjunctions that contain another one (absorption)."""
    unique = sorted(set(terms), key=len)
    out: Dnf = []
    for t in unique:
        if not any(u <= t for u in out):
            out.append(t)
    return out


def dnf_or(parts: Iterable[Dnf]) -> Dnf:
    return simplify(t for p in parts for t in p)


def dnf_and(parts: Iterable[Dnf]) -> Dnf:
    result: Dnf = TRUE
    for part in parts:
        result = simplify(a | b for a in result for b in part if not any(~lit in a for lit in b))
        if not result:
            return FALSE
    return result


def dnf_not(dnf: Dnf) -> Dnf:
    """Negation of a DNF, again as a DNF (De Morgan, then distribute)."""
    return dnf_and([frozenset([~lit]) for lit in term] for term in dnf)


class Grounder:
    """Grounds lifted formulas of one `Pddl` against its objects and propositions.

    `prop_index` maps (predicate, args) to the proposition index; a ground atom
    that is not a proposition (a repeated object under `distinct_arguments`,
    arguments outside the predicate's types) is false. A type name used as a unary predicate tests the
    object's type.
    """

    def __init__(
        self,
        prop_index: Mapping[tuple[str, tuple[str, ...]], int],
        objects_of: Callable[[tuple[str, ...]], tuple[str, ...]],
        is_of_type: Callable[[str, str], bool],
        type_names: Iterable[str],
    ):
        self.prop_index = prop_index
        self.objects_of = objects_of
        self.is_of_type = is_of_type
        self.type_names = frozenset(type_names)

    def bindings(
        self, params: Sequence[sx.Param], binding: Mapping[str, str]
    ) -> Iterable[dict[str, str]]:
        """Every typed assignment of `params`, extending `binding`."""
        domains = [self.objects_of(p.types) for p in params]
        for values in itertools.product(*domains):
            b = dict(binding)
            b.update(zip((p.name for p in params), values, strict=True))
            yield b

    @staticmethod
    def _value(term: sx.Sym, binding: Mapping[str, str]) -> str:
        return binding[term.text] if term.text.startswith("?") else term.text

    def atom(self, atom: sx.Atom, binding: Mapping[str, str]) -> int | bool:
        """A ground atom as a positive literal, or a constant bool."""
        args = tuple(self._value(a, binding) for a in atom.args)
        key = (atom.predicate, args)
        if key in self.prop_index:
            return self.prop_index[key]
        if atom.predicate in self.type_names and len(args) == 1:
            return self.is_of_type(args[0], atom.predicate)
        return False

    def literal(self, f: sx.Formula, binding: Mapping[str, str]) -> int | bool:
        """A literal formula (atom, =, or their negation) as a literal or constant."""
        if isinstance(f, sx.Not):
            value = self.literal(f.arg, binding)
            return (not value) if isinstance(value, bool) else ~value
        if isinstance(f, sx.Equals):
            return self._value(f.left, binding) == self._value(f.right, binding)
        if isinstance(f, sx.Atom):
            return self.atom(f, binding)
        raise f.pos.error("expected a literal: an atom, '(= a b)' or their negation")

    def dnf(self, f: sx.Formula, binding: Mapping[str, str], negated: bool = False) -> Dnf:
        """DNF of the grounded formula (negation pushed inward on the way)."""
        if isinstance(f, (sx.Atom, sx.Equals)):
            value = self.literal(f, binding)
            if isinstance(value, bool):
                return TRUE if value != negated else FALSE
            return [frozenset([~value if negated else value])]
        if isinstance(f, sx.Not):
            return self.dnf(f.arg, binding, not negated)
        if isinstance(f, sx.And | sx.Or):
            parts = [self.dnf(a, binding, negated) for a in f.args]
            conjunctive = isinstance(f, sx.And) != negated
            return dnf_and(parts) if conjunctive else dnf_or(parts)
        if isinstance(f, sx.Imply):
            # a -> b  ==  (not a) or b
            left = self.dnf(f.left, binding, not negated)
            right = self.dnf(f.right, binding, negated)
            return dnf_and([left, right]) if negated else dnf_or([left, right])
        if isinstance(f, sx.Quantified):
            parts = [self.dnf(f.body, b, negated) for b in self.bindings(f.params, binding)]
            conjunctive = f.universal != negated
            return dnf_and(parts) if conjunctive else dnf_or(parts)
        raise TypeError(f"not a formula: {f!r}")

    def cnf(self, f: sx.Formula, binding: Mapping[str, str], negated: bool = False) -> list[Clause]:
        """Clauses of the grounded formula (CNF; `[]` is true, `[()]` false), in formula order.

        A conjunction of literals gives one unit clause per literal, in order; a disjunction
        or an `exists` multiplies its parts out (tautologies dropped). More than
        `MAX_CLAUSES` clauses raises `PddlError` at the formula.
        """
        if isinstance(f, (sx.Atom, sx.Equals)):
            value = self.literal(f, binding)
            if isinstance(value, bool):
                return [] if value != negated else [()]
            return [(~value if negated else value,)]
        if isinstance(f, sx.Not):
            return self.cnf(f.arg, binding, not negated)
        if isinstance(f, sx.And | sx.Or):
            parts = [self.cnf(a, binding, negated) for a in f.args]
            conjunctive = isinstance(f, sx.And) != negated
        elif isinstance(f, sx.Imply):
            # a -> b  ==  (not a) or b
            parts = [self.cnf(f.left, binding, not negated), self.cnf(f.right, binding, negated)]
            conjunctive = negated
        elif isinstance(f, sx.Quantified):
            parts = [self.cnf(f.body, b, negated) for b in self.bindings(f.params, binding)]
            conjunctive = f.universal != negated
        else:
            raise TypeError(f"not a formula: {f!r}")
        if conjunctive:
            return list(dict.fromkeys(c for p in parts for c in p))
        out: list[Clause] = [()]
        for part in parts:
            if len(out) * len(part) > MAX_CLAUSES:
                raise f.pos.error(
                    f"this formula multiplies out to more than {MAX_CLAUSES} clauses: "
                    "state it as several axioms, or with fewer disjuncts of conjunctions"
                )
            out = [
                merged
                for a in out
                for b in part
                if is_consistent(merged := tuple(dict.fromkeys((*a, *b))))
            ]
            if not out:  # one part is true: so is the disjunction
                return []
        return list(dict.fromkeys(out))

    def outcomes(
        self, e: sx.Effect, binding: Mapping[str, str], condition: Dnf = TRUE
    ) -> list[Outcome]:
        """The possible outcomes of an effect: one for a deterministic effect.

        An outcome lists the ground effect literals with the DNF of the condition
        under which each applies. A `oneof` gives one outcome per alternative, and
        several `oneof`s (or one under a `forall`) combine as their product. Effects
        on atoms that are not propositions are dropped (they can never hold).
        """
        if isinstance(e, sx.Literal):
            value = self.atom(e.atom, binding)
            if isinstance(value, bool):
                return [[]]
            return [[(condition, value if e.positive else ~value)]]
        if isinstance(e, sx.EffectAnd):
            return self._product([self.outcomes(a, binding, condition) for a in e.args], e.pos)
        if isinstance(e, sx.EffectForall):
            parts = [self.outcomes(e.body, b, condition) for b in self.bindings(e.params, binding)]
            return self._product(parts, e.pos)
        if isinstance(e, sx.When):
            cond = dnf_and([condition, self.dnf(e.condition, binding)])
            return self.outcomes(e.body, binding, cond) if cond else [[]]
        if isinstance(e, sx.Increase):
            return [[]]  # action costs change no proposition
        if isinstance(e, sx.OneOf):
            out: list[Outcome] = []
            for a in e.args:
                for o in self.outcomes(a, binding, condition):
                    if o not in out:
                        out.append(o)
            return out
        raise TypeError(f"not an effect: {e!r}")

    @staticmethod
    def _product(parts: Sequence[list[Outcome]], pos: sx.Pos) -> list[Outcome]:
        count = 1
        for p in parts:
            count *= len(p)
        if count > MAX_OUTCOMES:
            raise pos.error(
                f"this effect has {count} non-deterministic outcomes (more than {MAX_OUTCOMES}): "
                "split the action or use fewer 'oneof's"
            )
        return [[x for o in combo for x in o] for combo in itertools.product(*parts)]

    def effects(
        self, e: sx.Effect, binding: Mapping[str, str], condition: Dnf = TRUE
    ) -> list[tuple[Dnf, int]]:
        """Every ground effect literal that some outcome of the effect may have."""
        outcomes = self.outcomes(e, binding, condition)
        if len(outcomes) == 1:
            return outcomes[0]
        out: list[tuple[Dnf, int]] = []
        for o in outcomes:
            out.extend(x for x in o if x not in out)
        return out


def atom_polarities(f: sx.Formula, positive: bool = True) -> Iterator[tuple[str, bool]]:
    """(predicate, occurs positively) for every atom of a formula, through not/imply."""
    if isinstance(f, sx.Atom):
        yield f.predicate, positive
    elif isinstance(f, sx.Not):
        yield from atom_polarities(f.arg, not positive)
    elif isinstance(f, sx.And | sx.Or):
        for a in f.args:
            yield from atom_polarities(a, positive)
    elif isinstance(f, sx.Imply):
        yield from atom_polarities(f.left, not positive)
        yield from atom_polarities(f.right, positive)
    elif isinstance(f, sx.Quantified):
        yield from atom_polarities(f.body, positive)


def conjuncts(node: sx.Formula | sx.Effect | None, conjunction: type) -> Iterator:
    """The parts of nested `conjunction`s (`sx.And` or `sx.EffectAnd`) at the top of a tree."""
    if isinstance(node, conjunction):
        for a in node.args:
            yield from conjuncts(a, conjunction)
    elif node is not None:
        yield node


def literals_of(f: sx.Formula) -> list[sx.Formula]:
    """The literals of a literal or a conjunction of literals (axiom context / implies)."""
    if isinstance(f, sx.And):
        return [lit for a in f.args for lit in literals_of(a)]
    inner = f.arg if isinstance(f, sx.Not) else f
    if not isinstance(inner, sx.Atom | sx.Equals):
        raise f.pos.error(
            "expected a literal or '(and LITERAL ...)' here: an axiom's context takes literals only"
        )
    return [f]


def evaluate(
    f: sx.Formula, binding: Mapping[str, str], grounder: Grounder, state: Sequence[bool]
) -> bool:
    """Truth of a lifted formula in a complete state, by direct recursion (no DNF)."""
    if isinstance(f, sx.Atom | sx.Equals):
        value = grounder.literal(f, binding)
        return value if isinstance(value, bool) else bool(state[value])
    if isinstance(f, sx.Not):
        return not evaluate(f.arg, binding, grounder, state)
    if isinstance(f, sx.And):
        return all(evaluate(a, binding, grounder, state) for a in f.args)
    if isinstance(f, sx.Or):
        return any(evaluate(a, binding, grounder, state) for a in f.args)
    if isinstance(f, sx.Imply):
        return not evaluate(f.left, binding, grounder, state) or evaluate(
            f.right, binding, grounder, state
        )
    if isinstance(f, sx.Quantified):
        values = (
            evaluate(f.body, b, grounder, state) for b in grounder.bindings(f.params, binding)
        )
        return all(values) if f.universal else any(values)
    raise TypeError(f"not a formula: {f!r}")


def evaluate_relaxed(
    f: sx.Formula,
    binding: Mapping[str, str],
    grounder: Grounder,
    reached: Container[int],
    negated: bool = False,
) -> bool:
    """Truth of `f` (of `not f` when `negated`) under the delete relaxation.

    A positive literal holds when its proposition is in `reached`; a negative
    literal always holds (some reachable state may have deleted it). An
    over-approximation: whatever holds in a reachable state holds here.
    """
    if isinstance(f, sx.Atom | sx.Equals):
        value = grounder.literal(f, binding)
        if isinstance(value, bool):
            return value != negated
        return True if negated else value in reached
    if isinstance(f, sx.Not):
        return evaluate_relaxed(f.arg, binding, grounder, reached, not negated)
    if isinstance(f, sx.And | sx.Or):
        values = (evaluate_relaxed(a, binding, grounder, reached, negated) for a in f.args)
        return all(values) if isinstance(f, sx.And) != negated else any(values)
    if isinstance(f, sx.Imply):
        left = evaluate_relaxed(f.left, binding, grounder, reached, not negated)
        if negated:  # not (a -> b) == a and not b
            return left and evaluate_relaxed(f.right, binding, grounder, reached, True)
        return left or evaluate_relaxed(f.right, binding, grounder, reached, False)
    if isinstance(f, sx.Quantified):
        values = (
            evaluate_relaxed(f.body, b, grounder, reached, negated)
            for b in grounder.bindings(f.params, binding)
        )
        return all(values) if f.universal != negated else any(values)
    raise TypeError(f"not a formula: {f!r}")
