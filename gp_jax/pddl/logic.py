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
import math
from collections.abc import Callable, Container, Iterable, Iterator, Mapping, Sequence

from gp_jax.pddl import syntax as sx
from gp_jax.pddl.limits import PddlLimits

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


def dnf_or(
    parts: Iterable[Dnf], limits: PddlLimits | None = None, pos: sx.Pos | None = None
) -> Dnf:
    """Disjunction of DNFs; more distinct terms than `limits.dnf_terms` is a `LimitError` at `pos`.

    The count is taken before absorption, whose cost grows with its square.
    """
    parts = list(parts)
    if limits is not None:
        count = len({t for p in parts for t in p})
        limits.check("dnf_terms", count, "this formula", f"a disjunction of {len(parts)}", pos)
    return simplify(t for p in parts for t in p)


def dnf_and(
    parts: Iterable[Dnf],
    limits: PddlLimits | None = None,
    pos: sx.Pos | None = None,
    subject: str = "this formula",
) -> Dnf:
    """Conjunction of DNFs, multiplied out part by part.

    Before each step the product of the terms so far and the next part's is checked
    against `limits.dnf_terms` (a `LimitError` at `pos`): the work and the memory of the
    step are bounded by it. A part over propositions the terms so far do not name needs
    no absorption: nothing in the product can contain another term or contradict itself.
    """
    parts = list(parts)
    if any(not p for p in parts):
        return FALSE
    result: Dnf = TRUE
    named: set[int] = set()  # the propositions of the terms so far
    for i, part in enumerate(parts):
        if limits is not None and len(result) * len(part) > limits.dnf_terms:
            bound = math.prod(len(p) for p in parts)
            limits.check(
                "dnf_terms", len(result) * len(part), subject,
                f"{len(result):,} terms from its first {i} conjuncts times {len(part):,} from "
                f"the next, up to {bound:,} from all {len(parts)}; state it with fewer "
                "disjunctions, or split the action",
                pos,
            )  # fmt: skip
        part_named = {prop_of(lit) for t in part for lit in t}
        if named.isdisjoint(part_named):
            # What `simplify` returns when nothing is absorbed, in the same order.
            result = sorted({a | b for a in result for b in part}, key=len)
        else:
            result = simplify(
                a | b for a in result for b in part if not any(~lit in a for lit in b)
            )
        if not result:
            return FALSE
        named |= part_named
    return result


def dnf_not(
    dnf: Dnf,
    limits: PddlLimits | None = None,
    pos: sx.Pos | None = None,
    subject: str = "this negated formula",
) -> Dnf:
    """Negation of a DNF, again as a DNF (De Morgan, then distribute)."""
    return dnf_and(([frozenset([~lit]) for lit in term] for term in dnf), limits, pos, subject)


class Grounder:
    """Grounds lifted formulas of one `Pddl` against its objects and propositions.

    `prop_index` maps (predicate, args) to the proposition index; a ground atom
    that is not a proposition (a repeated object under `distinct_arguments`,
    arguments outside the predicate's types) is false. A type name used as a unary predicate tests the
    object's type.

    `limits` bound the groundings: `dnf`, `cnf`, `outcomes` and `effects` refuse a
    formula or effect of more ground literals than `limits.formula_size` before
    expanding it (`check_size`), and a DNF that would grow past `limits.dnf_terms`
    before multiplying it out.
    """

    def __init__(
        self,
        prop_index: Mapping[tuple[str, tuple[str, ...]], int],
        objects_of: Callable[[tuple[str, ...]], tuple[str, ...]],
        is_of_type: Callable[[str, str], bool],
        type_names: Iterable[str],
        limits: PddlLimits | None = None,
    ):
        self.prop_index = prop_index
        self.objects_of = objects_of
        self.is_of_type = is_of_type
        self.type_names = frozenset(type_names)
        self.limits = limits if limits is not None else PddlLimits()

    # -- sizes, counted on the lifted tree before anything is grounded ----------

    def count(self, params: Sequence[sx.Param]) -> int:
        """How many typed assignments `params` have (a product of type domain sizes)."""
        return math.prod(len(self.objects_of(p.types)) for p in params)

    def size(self, node: sx.Formula | sx.Effect) -> int:
        """Ground literals of a formula or effect, its quantifiers expanded over the objects.

        Counted on the lifted tree, before anything is grounded.
        """
        if isinstance(node, sx.Atom | sx.Equals | sx.Literal | sx.Increase):
            return 1
        if isinstance(node, sx.Not):
            return self.size(node.arg)
        if isinstance(node, sx.And | sx.Or | sx.EffectAnd | sx.OneOf):
            return sum(self.size(a) for a in node.args)
        if isinstance(node, sx.Imply):
            return self.size(node.left) + self.size(node.right)
        if isinstance(node, sx.When):
            return self.size(node.condition) + self.size(node.body)
        if isinstance(node, sx.Quantified | sx.EffectForall):
            return self.count(node.params) * self.size(node.body)
        raise TypeError(f"not a formula or effect: {node!r}")

    def check_size(
        self,
        node: sx.Formula | sx.Effect,
        subject: str,
        params: Sequence[sx.Param] = (),
        pos: sx.Pos | None = None,
    ) -> None:
        """Refuse `node` grounded once per assignment of `params`, past `limits.formula_size`.

        The error is at `pos` (default the node's) and names the largest quantifier.
        """
        total = self.count(params) * self.size(node)
        if total <= self.limits.formula_size:
            return
        detail = []
        if params:
            detail.append(f"{self.count(params):,} assignments of its variables")
        widest = max(_quantifiers(node), key=lambda q: self.size(q), default=None)
        if widest is not None:
            sizes = " x ".join(str(len(self.objects_of(p.types))) for p in widest.params)
            detail.append(
                f"the quantifier at line {widest.pos.line}:{widest.pos.column} ranges over "
                f"{self.count(widest.params):,} bindings ({sizes} objects) of "
                f"{self.size(widest.body):,} literal{'s' * (self.size(widest.body) != 1)} each"
            )
        self.limits.check(
            "formula_size", total, subject, "; ".join(detail), pos if pos is not None else node.pos
        )

    def bindings(
        self, params: Sequence[sx.Param], binding: Mapping[str, str]
    ) -> Iterable[dict[str, str]]:
        """Every typed assignment of `params`, extending `binding` (`count` of them)."""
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
        """DNF of the grounded formula (negation pushed inward on the way).

        Raises `LimitError` past `limits.formula_size` or `limits.dnf_terms`.
        """
        self.check_size(f, "this formula")
        return self._dnf(f, binding, negated)

    def _dnf(self, f: sx.Formula, binding: Mapping[str, str], negated: bool) -> Dnf:
        if isinstance(f, (sx.Atom, sx.Equals)):
            value = self.literal(f, binding)
            if isinstance(value, bool):
                return TRUE if value != negated else FALSE
            return [frozenset([~value if negated else value])]
        if isinstance(f, sx.Not):
            return self._dnf(f.arg, binding, not negated)
        if isinstance(f, sx.And | sx.Or):
            parts = [self._dnf(a, binding, negated) for a in f.args]
            conjunctive = isinstance(f, sx.And) != negated
        elif isinstance(f, sx.Imply):
            # a -> b  ==  (not a) or b
            parts = [self._dnf(f.left, binding, not negated), self._dnf(f.right, binding, negated)]
            conjunctive = negated
        elif isinstance(f, sx.Quantified):
            parts = [self._dnf(f.body, b, negated) for b in self.bindings(f.params, binding)]
            conjunctive = f.universal != negated
        else:
            raise TypeError(f"not a formula: {f!r}")
        combine = dnf_and if conjunctive else dnf_or
        return combine(parts, self.limits, f.pos)

    def cnf(self, f: sx.Formula, binding: Mapping[str, str], negated: bool = False) -> list[Clause]:
        """Clauses of the grounded formula (CNF; `[]` is true, `[()]` false), in formula order.

        A conjunction of literals gives one unit clause per literal, in order; a disjunction
        or an `exists` multiplies its parts out (tautologies dropped). More than
        `MAX_CLAUSES` clauses raises `PddlError` at the formula, a formula past
        `limits.formula_size` `LimitError`.
        """
        self.check_size(f, "this formula")
        return self._cnf(f, binding, negated)

    def _cnf(self, f: sx.Formula, binding: Mapping[str, str], negated: bool) -> list[Clause]:
        if isinstance(f, (sx.Atom, sx.Equals)):
            value = self.literal(f, binding)
            if isinstance(value, bool):
                return [] if value != negated else [()]
            return [(~value if negated else value,)]
        if isinstance(f, sx.Not):
            return self._cnf(f.arg, binding, not negated)
        if isinstance(f, sx.And | sx.Or):
            parts = [self._cnf(a, binding, negated) for a in f.args]
            conjunctive = isinstance(f, sx.And) != negated
        elif isinstance(f, sx.Imply):
            # a -> b  ==  (not a) or b
            parts = [self._cnf(f.left, binding, not negated), self._cnf(f.right, binding, negated)]
            conjunctive = negated
        elif isinstance(f, sx.Quantified):
            parts = [self._cnf(f.body, b, negated) for b in self.bindings(f.params, binding)]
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
        on atoms that are not propositions are dropped (they can never hold). An effect
        past `limits.formula_size` is a `LimitError`.
        """
        self.check_size(e, "this effect")
        return self._outcomes(e, binding, condition)

    def _outcomes(self, e: sx.Effect, binding: Mapping[str, str], condition: Dnf) -> list[Outcome]:
        if isinstance(e, sx.Literal):
            value = self.atom(e.atom, binding)
            if isinstance(value, bool):
                return [[]]
            return [[(condition, value if e.positive else ~value)]]
        if isinstance(e, sx.EffectAnd):
            return self._product([self._outcomes(a, binding, condition) for a in e.args], e.pos)
        if isinstance(e, sx.EffectForall):
            parts = [self._outcomes(e.body, b, condition) for b in self.bindings(e.params, binding)]
            return self._product(parts, e.pos)
        if isinstance(e, sx.When):
            cond = dnf_and([condition, self._dnf(e.condition, binding, False)], self.limits, e.pos)
            return self._outcomes(e.body, binding, cond) if cond else [[]]
        if isinstance(e, sx.Increase):
            return [[]]  # action costs change no proposition
        if isinstance(e, sx.OneOf):
            out: list[Outcome] = []
            for a in e.args:
                for o in self._outcomes(a, binding, condition):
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


def _quantifiers(node: sx.Formula | sx.Effect) -> Iterator[sx.Quantified | sx.EffectForall]:
    """The quantifiers and forall effects of a formula or effect tree."""
    if isinstance(node, sx.Quantified | sx.EffectForall):
        yield node
        yield from _quantifiers(node.body)
    elif isinstance(node, sx.Not):
        yield from _quantifiers(node.arg)
    elif isinstance(node, sx.And | sx.Or | sx.EffectAnd | sx.OneOf):
        for a in node.args:
            yield from _quantifiers(a)
    elif isinstance(node, sx.Imply):
        yield from _quantifiers(node.left)
        yield from _quantifiers(node.right)
    elif isinstance(node, sx.When):
        yield from _quantifiers(node.condition)
        yield from _quantifiers(node.body)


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
