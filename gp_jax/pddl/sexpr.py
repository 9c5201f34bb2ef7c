"""PDDL text -> S-expressions with positions, and the error that carries a position.

A lark grammar reads the text into `List` / `Sym` nodes, each with its file,
line and column (`Pos`), so that every later stage can raise a `PddlError`
that points at the place. Symbols are lower-cased (PDDL is case-insensitive).
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import lark


class PddlError(Exception):
    """A syntax or semantic error in PDDL text, located at file:line:column."""

    def __init__(self, message: str, file: str = "<string>", line: int = 0, column: int = 0):
        self.message = message
        self.file = file
        self.line = line
        self.column = column
        super().__init__(f"{file}:{line}:{column}: {message}")


# The S-expression nodes are NamedTuples: a 20BN-sized domain has ~50k of them
# and frozen dataclasses would double the parse time.


class Pos(NamedTuple):
    file: str
    line: int
    column: int

    def error(self, message: str) -> PddlError:
        return PddlError(message, self.file, self.line, self.column)


class Sym(NamedTuple):
    """An atom of the S-expression: a name, a ?variable, a :keyword or '-'."""

    text: str
    pos: Pos


class List(NamedTuple):
    items: tuple[Sym | List, ...]
    pos: Pos


SExpr = Sym | List

MAX_DEPTH = 200  # far beyond real domains; keeps the recursive reader within Python's stack

_GRAMMAR = r"""
start: _sexpr*
_sexpr: list | SYMBOL
list: LPAR _sexpr* ")"
LPAR: "("
// '?' always starts a variable, also right after a name: `(aircraft?a)` in zenotravel
SYMBOL: /\?[^\s();?]*|[^\s();?]+/
COMMENT: /;[^\n]*/
%import common.WS
%ignore WS
%ignore COMMENT
"""


class _ToSExpr(lark.Transformer):
    """Builds `List` / `Sym` inside the LALR parser (no intermediate tree)."""

    def __init__(self, file: str):
        super().__init__()
        self.file = file

    def start(self, items: list[SExpr]) -> tuple[SExpr, ...]:
        return tuple(items)

    def list(self, items: list) -> List:
        lpar = items[0]
        return List(tuple(items[1:]), Pos(self.file, lpar.line, lpar.column))

    def SYMBOL(self, tok: lark.Token) -> Sym:  # noqa: N802 - lark names callbacks by terminal
        return Sym(str(tok).lower(), Pos(self.file, tok.line, tok.column))


@functools.lru_cache(maxsize=16)
def _lark(file: str) -> lark.Lark:
    return lark.Lark(_GRAMMAR, parser="lalr", lexer="basic", transformer=_ToSExpr(file))


def _check_parens(text: str, file: str) -> None:
    """Report unbalanced parentheses at the offending one (lark only sees EOF)."""
    opened: list[tuple[int, int]] = []
    line, col = 1, 1
    in_comment = False
    for ch in text:
        if in_comment:
            if ch == "\n":
                in_comment = False
        elif ch == ";":
            in_comment = True
        elif ch == "(":
            opened.append((line, col))
            if len(opened) > MAX_DEPTH:
                raise PddlError(f"lists nested deeper than {MAX_DEPTH} levels", file, line, col)
        elif ch == ")":
            if not opened:
                raise PddlError("unexpected ')': no '(' is open here", file, line, col)
            opened.pop()
        if ch == "\n":
            line, col = line + 1, 1
        else:
            col += 1
    if opened:
        line, col = opened[-1]
        raise PddlError(
            "'(' is never closed: expected ')' before the end of the text", file, line, col
        )


@functools.lru_cache(maxsize=16)
def parse_sexprs(text: str, file: str = "<string>") -> tuple[SExpr, ...]:
    """Parse text into top-level S-expressions; symbols are lower-cased.

    Cached: the nodes are immutable, and a process reads the same domain text many times
    (the 20BN domain, 73 kB, takes 0.2 s to parse)."""
    _check_parens(text, file)
    try:
        return _lark(file).parse(text)
    except lark.exceptions.UnexpectedInput as e:
        raise PddlError(
            "unexpected input: expected a symbol, '(' or ')'",
            file,
            getattr(e, "line", 0),
            getattr(e, "column", 0),
        ) from None
