"""Ground action calls as text: `name(a, b)` or `(name a b)`."""

from __future__ import annotations

import re
from collections.abc import Sequence

from gp_jax.pddl.sexpr import PddlError

_CALL = re.compile(r"^\s*([^\s(),]+)\s*(?:\(([^()]*)\))?\s*$")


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
    """A call in the canonical form `name(a, b)` (the key of every per-call table)."""
    name, args = parse_call(call)
    return format_call(name, args)
