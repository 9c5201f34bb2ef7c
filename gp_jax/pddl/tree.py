"""The syntax tree of PDDL formulas, effects, domains and problems.

Plain frozen dataclasses built by `gp_jax.pddl.syntax`; names are lower-cased and
not resolved (`gp_jax.pddl.resolve` checks that predicates, types and objects exist).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

from gp_jax.pddl.sexpr import Pos, Sym


@dataclasses.dataclass(frozen=True)
class Param:
    """A typed variable or object name; `types` has several entries for `either`."""

    name: str
    types: tuple[str, ...]
    pos: Pos


@dataclasses.dataclass(frozen=True)
class Atom:
    predicate: str
    args: tuple[Sym, ...]
    pos: Pos


@dataclasses.dataclass(frozen=True)
class Equals:
    left: Sym
    right: Sym
    pos: Pos


@dataclasses.dataclass(frozen=True)
class Not:
    arg: Formula
    pos: Pos


@dataclasses.dataclass(frozen=True)
class And:
    args: tuple[Formula, ...]
    pos: Pos


@dataclasses.dataclass(frozen=True)
class Or:
    args: tuple[Formula, ...]
    pos: Pos


@dataclasses.dataclass(frozen=True)
class Imply:
    left: Formula
    right: Formula
    pos: Pos


@dataclasses.dataclass(frozen=True)
class Quantified:
    """`forall` (universal=True) or `exists` over typed variables."""

    universal: bool
    params: tuple[Param, ...]
    body: Formula
    pos: Pos


Formula = Atom | Equals | Not | And | Or | Imply | Quantified


@dataclasses.dataclass(frozen=True)
class Literal:
    """An effect literal: add (positive) or delete an atom."""

    atom: Atom
    positive: bool
    pos: Pos


@dataclasses.dataclass(frozen=True)
class EffectAnd:
    args: tuple[Effect, ...]
    pos: Pos


@dataclasses.dataclass(frozen=True)
class EffectForall:
    params: tuple[Param, ...]
    body: Effect
    pos: Pos


@dataclasses.dataclass(frozen=True)
class When:
    condition: Formula
    body: Effect
    pos: Pos


@dataclasses.dataclass(frozen=True)
class OneOf:
    """FOND PDDL's non-deterministic effect: exactly one of the alternatives happens."""

    args: tuple[Effect, ...]
    pos: Pos


@dataclasses.dataclass(frozen=True)
class Increase:
    """`(increase (total-cost) AMOUNT)`: AMOUNT is a number or a function term `(f ?x ...)`."""

    fluent: Atom
    amount: Sym | Atom
    pos: Pos


Effect = Literal | EffectAnd | EffectForall | When | OneOf | Increase


@dataclasses.dataclass(frozen=True)
class PredicateDef:
    name: str
    params: tuple[Param, ...]
    pos: Pos


@dataclasses.dataclass(frozen=True)
class ActionDef:
    name: str
    params: tuple[Param, ...]
    precondition: Formula | None
    effect: Effect | None
    pos: Pos


@dataclasses.dataclass(frozen=True)
class AxiomDef:
    params: tuple[Param, ...]
    context: Formula
    implies: Formula
    pos: Pos


@dataclasses.dataclass(frozen=True)
class DerivedDef:
    """`(:derived (predicate ?x - t ...) BODY)`: PDDL 2.2's derived predicate rule."""

    predicate: str
    params: tuple[Param, ...]
    body: Formula
    pos: Pos


@dataclasses.dataclass(frozen=True)
class DomainDef:
    name: str
    requirements: tuple[str, ...]
    types: tuple[Param, ...]  # name with its parent types
    constants: tuple[Param, ...]
    predicates: tuple[PredicateDef, ...]
    actions: tuple[ActionDef, ...]
    axioms: tuple[AxiomDef, ...]
    pos: Pos
    derived: tuple[DerivedDef, ...] = ()
    functions: tuple[PredicateDef, ...] = ()  # numeric functions (`:action-costs`)


@dataclasses.dataclass(frozen=True)
class ProblemDef:
    name: str
    domain: Sym
    objects: tuple[Param, ...]
    init: tuple[Atom, ...]
    goal: Formula | None
    pos: Pos
    numeric_init: tuple[tuple[Atom, float, Pos], ...] = ()  # `(= (f a b) 5)`
    metric: Atom | None = None  # the function `:metric minimize` names


def formula_text(f: Formula) -> str:
    """A formula as PDDL text, e.g. `(and (in a b) (not (open b)))`."""

    def params(ps: Sequence[Param]) -> str:
        return " ".join(
            f"{p.name} - {p.types[0]}"
            if len(p.types) == 1
            else f"{p.name} - (either {' '.join(p.types)})"
            for p in ps
        )

    if isinstance(f, Atom):
        return "(" + " ".join([f.predicate, *(a.text for a in f.args)]) + ")"
    if isinstance(f, Equals):
        return f"(= {f.left.text} {f.right.text})"
    if isinstance(f, Not):
        return f"(not {formula_text(f.arg)})"
    if isinstance(f, And | Or):
        word = "and" if isinstance(f, And) else "or"
        return "(" + " ".join([word, *(formula_text(a) for a in f.args)]) + ")"
    if isinstance(f, Imply):
        return f"(imply {formula_text(f.left)} {formula_text(f.right)})"
    word = "forall" if f.universal else "exists"
    return f"({word} ({params(f.params)}) {formula_text(f.body)})"
