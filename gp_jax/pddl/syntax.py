"""PDDL text -> syntax tree: the structural reader.

Two stages: `gp_jax.pddl.sexpr` turns the text into S-expressions with positions
(`List` / `Sym`), then this reader turns those into the domain and problem
syntax of `gp_jax.pddl.tree`, raising `PddlError` with file, line, column and
what was expected. Names are lower-cased (PDDL is case-insensitive) and not
resolved here: `gp_jax.pddl.resolve` checks that predicates, types and objects
exist. The names of both modules are importable from here as well.
"""

from __future__ import annotations

import math
from collections.abc import Iterator

from gp_jax.pddl.sexpr import MAX_DEPTH, List, PddlError, Pos, SExpr, Sym, parse_sexprs
from gp_jax.pddl.tree import (
    ActionDef,
    And,
    Atom,
    AxiomDef,
    DerivedDef,
    DomainDef,
    Effect,
    EffectAnd,
    EffectForall,
    Equals,
    Formula,
    Imply,
    Increase,
    Literal,
    Not,
    OneOf,
    Or,
    Param,
    PredicateDef,
    ProblemDef,
    Quantified,
    When,
)

__all__ = [
    "MAX_DEPTH",
    "ActionDef",
    "And",
    "Atom",
    "AxiomDef",
    "DerivedDef",
    "DomainDef",
    "Effect",
    "EffectAnd",
    "EffectForall",
    "Equals",
    "Formula",
    "Imply",
    "Increase",
    "List",
    "Literal",
    "Not",
    "OneOf",
    "Or",
    "Param",
    "PddlError",
    "PredicateDef",
    "ProblemDef",
    "Pos",
    "Quantified",
    "SExpr",
    "Sym",
    "When",
    "effect",
    "formula",
    "parse_sexprs",
    "parse_domain",
    "parse_problem",
    "parse_formula",
]

REQUIREMENTS = frozenset(
    {
        ":strips",
        ":typing",
        ":equality",
        ":negative-preconditions",
        ":disjunctive-preconditions",
        ":existential-preconditions",
        ":universal-preconditions",
        ":quantified-preconditions",
        ":conditional-effects",
        ":domain-axioms",
        ":derived-predicates",
        ":non-deterministic",
        ":adl",
        ":action-costs",
    }
)

#: Numeric effects beside `increase` of `total-cost`: refused with a clear error.
NUMERIC_EFFECTS = ("decrease", "assign", "scale-up", "scale-down")
COMPARISONS = ("<", ">", "<=", ">=")


def _describe(x: SExpr) -> str:
    return f"'{x.text}'" if isinstance(x, Sym) else "a '(...)' list"


def _expect_list(x: SExpr, what: str) -> List:
    if not isinstance(x, List):
        raise x.pos.error(f"expected {what}, found {_describe(x)}")
    return x


def _expect_sym(x: SExpr, what: str) -> Sym:
    if not isinstance(x, Sym):
        raise x.pos.error(f"expected {what}, found {_describe(x)}")
    return x


def _expect_name(x: SExpr, what: str) -> Sym:
    s = _expect_sym(x, what)
    if s.text.startswith(("?", ":")) or s.text == "-":
        raise s.pos.error(f"expected {what}, found '{s.text}'")
    return s


def _head(lst: List, what: str) -> str:
    if not lst.items:
        raise lst.pos.error(f"expected {what}, found '()'")
    return _expect_sym(lst.items[0], what).text


def _typed_list(items: tuple[SExpr, ...], variables: bool) -> tuple[Param, ...]:
    """`?a ?b - t ?c - (either t1 t2) ?d` -> params; untyped ones are `object`."""
    kind = "a variable '?name'" if variables else "a name"
    out: list[Param] = []
    pending: list[Sym] = []
    i = 0
    while i < len(items):
        x = items[i]
        if isinstance(x, Sym) and x.text == "-":
            if not pending:
                raise x.pos.error(f"expected {kind} before '-'")
            if i + 1 >= len(items):
                raise x.pos.error("expected a type after '-'")
            types = _type_spec(items[i + 1])
            out.extend(Param(p.text, types, p.pos) for p in pending)
            pending = []
            i += 2
            continue
        s = _expect_sym(x, kind)
        if variables != s.text.startswith("?") or s.text.startswith(":") or s.text == "?":
            raise s.pos.error(f"expected {kind}, found '{s.text}'")
        pending.append(s)
        i += 1
    out.extend(Param(p.text, ("object",), p.pos) for p in pending)
    return tuple(out)


def _type_spec(x: SExpr) -> tuple[str, ...]:
    if isinstance(x, Sym):
        return (_expect_name(x, "a type name").text,)
    if _head(x, "'either'") != "either" or len(x.items) < 2:
        raise x.pos.error("expected a type name or '(either type ...)'")
    return tuple(_expect_name(t, "a type name").text for t in x.items[1:])


def _term(x: SExpr) -> Sym:
    s = _expect_sym(x, "a variable '?name' or an object name")
    if s.text.startswith(":") or s.text in ("-", "?"):
        raise s.pos.error(f"expected a variable '?name' or an object name, found '{s.text}'")
    return s


def _atom(lst: List) -> Atom:
    name = _expect_name(lst.items[0] if lst.items else lst, "a predicate name")
    return Atom(name.text, tuple(_term(a) for a in lst.items[1:]), lst.pos)


def _arity(lst: List, n: int, usage: str) -> None:
    if len(lst.items) != n + 1:
        raise lst.pos.error(f"expected {usage}")


def formula(x: SExpr) -> Formula:
    """Read a goal description (precondition, condition, context, goal)."""
    lst = _expect_list(x, "a formula '(...)'")
    head = _head(lst, "a formula: a predicate or and/or/not/imply/forall/exists/=")
    args = lst.items[1:]
    if head == "and":
        return And(tuple(formula(a) for a in args), lst.pos)
    if head == "or":
        return Or(tuple(formula(a) for a in args), lst.pos)
    if head == "not":
        _arity(lst, 1, "'(not FORMULA)' with exactly one formula")
        return Not(formula(args[0]), lst.pos)
    if head == "imply":
        _arity(lst, 2, "'(imply FORMULA FORMULA)'")
        return Imply(formula(args[0]), formula(args[1]), lst.pos)
    if head in ("forall", "exists"):
        _arity(lst, 2, f"'({head} (?x - type ...) FORMULA)'")
        params = _typed_list(_expect_list(args[0], "a list of variables").items, True)
        return Quantified(head == "forall", params, formula(args[1]), lst.pos)
    if head == "=":
        _arity(lst, 2, "'(= TERM TERM)'")
        if any(isinstance(a, List) for a in args):
            raise lst.pos.error(_NUMERIC)
        return Equals(_term(args[0]), _term(args[1]), lst.pos)
    if head in COMPARISONS:
        raise lst.pos.error(_NUMERIC)
    return _atom(lst)


_NUMERIC = (
    "numeric fluents are not supported: only ':action-costs' "
    "((increase (total-cost) N) effects with ':metric minimize (total-cost)')"
)


def effect(x: SExpr) -> Effect:
    lst = _expect_list(x, "an effect '(...)'")
    head = _head(lst, "an effect: a predicate or and/not/forall/when/oneof")
    args = lst.items[1:]
    if head == "and":
        return EffectAnd(tuple(effect(a) for a in args), lst.pos)
    if head == "not":
        _arity(lst, 1, "'(not (PREDICATE ...))'")
        inner = _expect_list(args[0], "an atom '(predicate ...)' after 'not'")
        if _head(inner, "a predicate name") in (
            "and",
            "or",
            "not",
            "forall",
            "exists",
            "when",
            "oneof",
        ):
            raise inner.pos.error("expected an atom after 'not' in an effect")
        return Literal(_atom(inner), False, lst.pos)
    if head == "forall":
        _arity(lst, 2, "'(forall (?x - type ...) EFFECT)'")
        params = _typed_list(_expect_list(args[0], "a list of variables").items, True)
        return EffectForall(params, effect(args[1]), lst.pos)
    if head == "when":
        _arity(lst, 2, "'(when CONDITION EFFECT)'")
        return When(formula(args[0]), effect(args[1]), lst.pos)
    if head == "oneof":
        if len(args) < 2:
            raise lst.pos.error("expected '(oneof EFFECT EFFECT ...)' with two or more effects")
        return OneOf(tuple(effect(a) for a in args), lst.pos)
    if head == "increase":
        _arity(lst, 2, "'(increase (total-cost) AMOUNT)'")
        fluent = _atom(_expect_list(args[0], "a function term such as '(total-cost)'"))
        amount = args[1]
        if isinstance(amount, List):
            return Increase(fluent, _atom(amount), lst.pos)
        return Increase(fluent, _expect_sym(amount, "a number"), lst.pos)
    if head in NUMERIC_EFFECTS:
        raise lst.pos.error(_NUMERIC)
    if head in ("or", "exists", "imply", "="):
        raise lst.pos.error(
            f"'{head}' is not allowed in an effect: expected and/not/forall/when/oneof"
        )
    return Literal(_atom(lst), True, lst.pos)


def _is_empty(x: SExpr | None) -> bool:
    """An absent value or `()`."""
    return x is None or (isinstance(x, List) and not x.items)


def _keyword_args(
    items: tuple[SExpr, ...], allowed: tuple[str, ...], where: str
) -> dict[str, SExpr]:
    """`:key value :key value` pairs; each key at most once, from `allowed`."""
    out: dict[str, SExpr] = {}
    i = 0
    while i < len(items):
        key = _expect_sym(items[i], f"a keyword ({', '.join(allowed)}) in {where}")
        if key.text not in allowed:
            raise key.pos.error(
                f"expected one of {', '.join(allowed)} in {where}, found '{key.text}'"
            )
        if key.text in out:
            raise key.pos.error(f"duplicate '{key.text}' in {where}")
        if i + 1 >= len(items):
            raise key.pos.error(f"expected a value after '{key.text}'")
        out[key.text] = items[i + 1]
        i += 2
    return out


def _define(exprs: tuple[SExpr, ...], kind: str, file: str) -> tuple[List, Sym, Iterator[List]]:
    if len(exprs) != 1:
        at = exprs[1].pos if len(exprs) > 1 else Pos(file, 1, 1)
        raise at.error(f"expected exactly one '(define ({kind} NAME) ...)' in the text")
    top = _expect_list(exprs[0], f"'(define ({kind} NAME) ...)'")
    if _head(top, "'define'") != "define" or len(top.items) < 2:
        raise top.pos.error(f"expected '(define ({kind} NAME) ...)'")
    decl = _expect_list(top.items[1], f"'({kind} NAME)'")
    if _head(decl, f"'{kind}'") != kind or len(decl.items) != 2:
        raise decl.pos.error(f"expected '({kind} NAME)'")
    name = _expect_name(decl.items[1], f"the {kind} name")
    sections = (_expect_list(s, "a section '(:keyword ...)'") for s in top.items[2:])
    return top, name, sections


def parse_domain(text: str, file: str = "<string>") -> DomainDef:
    top, name, sections = _define(parse_sexprs(text, file), "domain", file)
    requirements: list[str] = []
    types: list[Param] = []
    constants: list[Param] = []
    predicates: list[PredicateDef] = []
    actions: list[ActionDef] = []
    axioms: list[AxiomDef] = []
    derived: list[DerivedDef] = []
    functions: list[PredicateDef] = []
    seen: set[str] = set()
    for sec in sections:
        head = _head(sec, "a section keyword such as ':predicates'")
        body = sec.items[1:]
        if head in (":requirements", ":types", ":constants", ":predicates", ":functions"):
            if head in seen:
                raise sec.pos.error(f"duplicate section '{head}'")
            seen.add(head)
        if head == ":requirements":
            for r in body:
                req = _expect_sym(r, "a requirement such as ':strips'")
                if req.text not in REQUIREMENTS:
                    raise req.pos.error(
                        f"unsupported requirement '{req.text}': expected one of "
                        + " ".join(sorted(REQUIREMENTS))
                    )
                requirements.append(req.text)
        elif head == ":types":
            types.extend(_typed_list(body, False))
        elif head == ":constants":
            constants.extend(_typed_list(body, False))
        elif head == ":predicates":
            for p in body:
                plist = _expect_list(p, "a predicate declaration '(name ?x - type ...)'")
                pname = _expect_name(plist.items[0] if plist.items else plist, "a predicate name")
                predicates.append(
                    PredicateDef(pname.text, _typed_list(plist.items[1:], True), plist.pos)
                )
        elif head == ":functions":
            functions.extend(_functions(body))
        elif head == ":derived":
            _arity(sec, 2, "'(:derived (PREDICATE ?x - type ...) FORMULA)'")
            hlist = _expect_list(body[0], "the derived atom '(predicate ?x - type ...)'")
            hname = _expect_name(hlist.items[0] if hlist.items else hlist, "a predicate name")
            params = _typed_list(hlist.items[1:], True)
            derived.append(DerivedDef(hname.text, params, formula(body[1]), sec.pos))
        elif head == ":action":
            if not body:
                raise sec.pos.error("expected an action name after ':action'")
            aname = _expect_name(body[0], "an action name")
            kw = _keyword_args(
                body[1:], (":parameters", ":precondition", ":effect"), f"action '{aname.text}'"
            )
            params = ()
            if ":parameters" in kw:
                params = _typed_list(
                    _expect_list(kw[":parameters"], "a parameter list").items, True
                )
            # `()` is an empty precondition or effect in real files, like `(and)`.
            pre = formula(kw[":precondition"]) if not _is_empty(kw.get(":precondition")) else None
            eff = effect(kw[":effect"]) if not _is_empty(kw.get(":effect")) else None
            actions.append(ActionDef(aname.text, params, pre, eff, sec.pos))
        elif head == ":axiom":
            kw = _keyword_args(body, (":vars", ":context", ":implies"), "an axiom")
            for key in (":context", ":implies"):
                if key not in kw:
                    raise sec.pos.error(f"expected '{key}' in the axiom")
            params = ()
            if ":vars" in kw:
                params = _typed_list(_expect_list(kw[":vars"], "a variable list").items, True)
            axioms.append(
                AxiomDef(params, formula(kw[":context"]), formula(kw[":implies"]), sec.pos)
            )
        else:
            raise sec.pos.error(
                f"unsupported section '{head}': expected :requirements, :types, :constants, "
                ":predicates, :functions, :action, :derived or :axiom"
            )
    return DomainDef(
        name.text,
        tuple(requirements),
        tuple(types),
        tuple(constants),
        tuple(predicates),
        tuple(actions),
        tuple(axioms),
        top.pos,
        tuple(derived),
        tuple(functions),
    )


def _functions(items: tuple[SExpr, ...]) -> list[PredicateDef]:
    """`(f ?x - t) (g) - number ...`: numeric function declarations (only `number` values)."""
    out: list[PredicateDef] = []
    i = 0
    while i < len(items):
        x = items[i]
        if isinstance(x, Sym) and x.text == "-":
            if i + 1 >= len(items) or _type_spec(items[i + 1]) != ("number",):
                raise x.pos.error("expected 'number' after '-': functions take numbers only")
            i += 2
            continue
        flist = _expect_list(x, "a function declaration '(name ?x - type ...)'")
        fname = _expect_name(flist.items[0] if flist.items else flist, "a function name")
        out.append(PredicateDef(fname.text, _typed_list(flist.items[1:], True), flist.pos))
        i += 1
    return out


def parse_problem(text: str, file: str = "<string>") -> ProblemDef:
    top, name, sections = _define(parse_sexprs(text, file), "problem", file)
    domain: Sym | None = None
    objects: list[Param] = []
    init: list[Atom] = []
    goal: Formula | None = None
    numeric_init: list[tuple[Atom, float, Pos]] = []
    metric: Atom | None = None
    seen: set[str] = set()
    for sec in sections:
        head = _head(sec, "a section keyword such as ':objects'")
        if head in seen:
            raise sec.pos.error(f"duplicate section '{head}'")
        seen.add(head)
        body = sec.items[1:]
        if head == ":domain":
            _arity(sec, 1, "'(:domain NAME)'")
            domain = _expect_name(body[0], "the domain name")
        elif head == ":requirements":
            pass
        elif head == ":objects":
            objects.extend(_typed_list(body, False))
        elif head == ":init":
            for a in body:
                alist = _expect_list(a, "a ground atom '(predicate obj ...)'")
                head = _head(alist, "a predicate name")
                if head == "not":
                    raise alist.pos.error(
                        "expected a positive ground atom in ':init' (closed world: omit false atoms)"
                    )
                if head == "=" and len(alist.items) == 3 and isinstance(alist.items[1], List):
                    fluent = _atom(alist.items[1])
                    numeric_init.append((fluent, _number(alist.items[2]), alist.pos))
                    continue
                init.append(_atom(alist))
        elif head == ":goal":
            _arity(sec, 1, "'(:goal FORMULA)'")
            goal = formula(body[0])
        elif head == ":metric":
            if (
                len(body) != 2
                or not isinstance(body[0], Sym)
                or body[0].text != "minimize"
                or not isinstance(body[1], List)
            ):
                raise sec.pos.error(
                    "expected '(:metric minimize (total-cost))': other metrics are not supported"
                )
            metric = _atom(body[1])
        else:
            raise sec.pos.error(
                f"unsupported section '{head}': expected :domain, :objects, :init, :goal or :metric"
            )
    if domain is None:
        raise top.pos.error("expected a '(:domain NAME)' section in the problem")
    return ProblemDef(
        name.text,
        domain,
        tuple(objects),
        tuple(init),
        goal,
        top.pos,
        tuple(numeric_init),
        metric,
    )


def _number(x: SExpr) -> float:
    s = _expect_sym(x, "a number")
    try:
        value = float(s.text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise s.pos.error(f"expected a number, found '{s.text}'")
    return value


def parse_formula(text: str, file: str = "<string>") -> Formula:
    """Parse one formula, e.g. a goal given on the command line: `(in trophy hand)`."""
    exprs = parse_sexprs(text, file)
    if len(exprs) != 1:
        raise PddlError("expected exactly one formula '(...)'", file, 1, 1)
    return formula(exprs[0])
