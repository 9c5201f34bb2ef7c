"""How far a domain's grounding may grow: `PddlLimits`, and the error past them.

Grounding multiplies: a 6-ary predicate over 30 objects has 729 million
propositions, a precondition of 30 two-way disjunctions 2^30 DNF terms. Each
count is known before the work is done (a product of type domain sizes, of
disjunct counts), so `Pddl` refuses a domain past a limit at once with a
`LimitError` that points at the place in the file, says what grew and how far
past the limit, and how to raise it. The defaults hold the domains the project
ships with room to spare, and every IPC domain `benchmarks/load_domains.py`
loads stays under those a load checks (propositions, formula size).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping
from typing import Any

from gp_jax.pddl.sexpr import PddlError, Pos

#: What each limit counts, for the messages.
_NOUNS = {
    "propositions": "propositions",
    "ground_actions": "ground actions",
    "dnf_terms": "DNF terms",
    "label_cases": "cases",
    "formula_size": "ground literals",
}


class LimitError(PddlError):
    """A grounding would pass a `PddlLimits` value: `name`, the `count` against its `limit`.

    It pickles whole, so that a refusal in a worker process reaches the parent as it was.
    """

    def __init__(
        self,
        message: str,
        file: str = "<string>",
        line: int = 0,
        column: int = 0,
        *,
        name: str = "",
        count: int = 0,
        limit: int = 0,
    ):
        super().__init__(message, file, line, column)
        self.name = name
        self.count = count
        self.limit = limit

    def __reduce__(self) -> tuple[Any, ...]:
        state = {"name": self.name, "count": self.count, "limit": self.limit}
        return type(self), (self.message, self.file, self.line, self.column), state

    def located(self, pos: Pos | None = None, prefix: str = "") -> LimitError:
        """The same error at `pos` (None: where it is), its message after `prefix`."""
        file, line, column = pos if pos is not None else (self.file, self.line, self.column)
        return LimitError(
            prefix + self.message,
            file,
            line,
            column,
            name=self.name,
            count=self.count,
            limit=self.limit,
        )


@dataclasses.dataclass(frozen=True)
class PddlLimits:
    """Largest groundings `Pddl` takes on, each counted before it is built.

    Attributes:
      propositions: the typed argument tuples of all predicates together, i.e. the
        propositions (with `distinct_arguments` those that repeat an object are
        visited and left out, so they count too); also the rows of the network's
        grid, its object combinations.
      ground_actions: the typed calls of all actions together (`action_calls`, the
        static propositions), and the candidate calls of one schema in the planner's
        reachability grounding.
      dnf_terms: the terms of one DNF while it is multiplied out (a precondition, a
        `when` condition, a goal); absorption costs their square.
      label_cases: the cases one label splits into: each precondition conjunction on
        the `when` conditions it leaves open, times the `oneof` outcomes.
      formula_size: the ground literals of one formula, effect, axiom or derived rule
        with its quantifiers (and the axiom's or rule's variables) expanded over the
        objects.
    """

    propositions: int = 4_000_000
    ground_actions: int = 1_000_000
    dnf_terms: int = 4096
    label_cases: int = 131_072
    formula_size: int = 1_000_000

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"PddlLimits.{f.name} must be a positive integer, got {value!r}")

    def check(
        self, name: str, count: int, subject: str, detail: str = "", pos: Pos | None = None
    ) -> None:
        """Raise `LimitError` at `pos` when `count` passes limit `name`.

        The message reads `{subject} would have {count} {what name counts}`, then `detail`.
        """
        limit = getattr(self, name)
        if count <= limit:
            return
        message = (
            f"{subject} would have {count:,} {_NOUNS[name]}, {count / limit:.4g}x the limit of "
            f"{limit:,} (PddlLimits.{name}){': ' + detail if detail else ''}; if that is meant, "
            f"raise the limit: Pddl.load(..., limits=PddlLimits({name}=N)), or "
            f"build_shards --pddl-limit {name}=N"
        )
        file, line, column = pos if pos is not None else ("<string>", 0, 0)
        raise LimitError(message, file, line, column, name=name, count=count, limit=limit)

    def to_json(self) -> dict[str, int]:
        """The values that differ from the defaults (`{}` for the defaults)."""
        default = PddlLimits()
        return {
            f.name: getattr(self, f.name)
            for f in dataclasses.fields(self)
            if getattr(self, f.name) != getattr(default, f.name)
        }

    @classmethod
    def from_json(cls, values: Mapping[str, Any]) -> PddlLimits:
        """Limits from `to_json` output; an unknown name or a bad value is a `ValueError`."""
        names = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(values) - set(names))
        if unknown:
            raise ValueError(
                f"unknown PDDL limit {', '.join(map(repr, unknown))}: expected one of "
                f"{', '.join(names)}"
            )
        return cls(**values)

    @classmethod
    def from_overrides(cls, items: Iterable[str]) -> PddlLimits:
        """Limits from `NAME=N` strings (a command line's), the defaults elsewhere.

        Raises:
          ValueError: not `NAME=N`, an unknown name, or N not a positive integer.
        """
        values: dict[str, int] = {}
        for item in items:
            name, sep, text = item.partition("=")
            try:
                if not sep:
                    raise ValueError
                number = float(text)
                if not number.is_integer():
                    raise ValueError
                values[name.strip()] = int(number)
            except ValueError:
                raise ValueError(
                    f"expected NAME=N for a PDDL limit (e.g. propositions=2000000), got {item!r}"
                ) from None
        return cls.from_json(values)
