"""The doubtful "other" literals of the 20BN label judgement, argued or mended class by class.

`docs/twentybn-label-judgement.md` judged every own-object literal at the frames the build
picks. Its doubtful literals that are not `touching`, `in`, `visible` or a type literal (the
Totals row "other") are not box-decidable, so the keyframe rule cannot mend them.
`doubtful_other.json`, beside this module, lists each of them with the class of its cause, and
per class whether the domain was mended or the literals are kept, and why.

`problems` checks the file against the domain's labels: a kept literal must still be labelled,
a mended one no longer either way. `judged_other` reads the judgement's table, so that a test
can check that every judged literal has an argument. `render_section` gives the Markdown that
`gp_jax.envs.twentybn.audit` puts in `docs/twentybn-labels.md`.
"""

from __future__ import annotations

import dataclasses
import json
import re
from collections.abc import Collection, Mapping
from importlib import resources

from gp_jax.envs.twentybn import templates

DATA_FILE = "doubtful_other.json"
KEPT = "kept, doubtful"
MENDED = "mended"
PHASES = ("before", "after")
# The judgement's own split of its Totals table: what is not "other".
NOT_OTHER = frozenset(
    {"touching", "in", "visible", "is-fluid", "is-holdable", "is-rigid", "is-bendable"}
)

# One row of the judgement's table: | id | phase | `literal` | old | new | reason |
_ROW = re.compile(r"^\| (\d+) \| (before|after) \| `([^`]+)` \| (\w+) \| (\w+) \| .* \|$")

Literal = tuple[int, str, str]  # (template id, "before" | "after", literal)


@dataclasses.dataclass(frozen=True)
class ArguedClass:
    """A cause shared by some doubtful literals, and what was done about it."""

    id: str  # a letter, after the judgement's classes A-F
    name: str
    verdict: str  # KEPT or MENDED
    argument: str


@dataclasses.dataclass(frozen=True)
class Arguments:
    """The classes and the class of each judged literal."""

    classes: tuple[ArguedClass, ...]
    literals: tuple[tuple[Literal, str], ...]  # (literal, class id), in the file's order

    def of_class(self, class_id: str) -> list[Literal]:
        return [lit for lit, c in self.literals if c == class_id]

    def verdict_of(self, class_id: str) -> str:
        # an unknown class is reported by `problems`; rendering still goes through
        return next((c.verdict for c in self.classes if c.id == class_id), "no such class")


def load(text: str | None = None) -> Arguments:
    """The packaged arguments, or those of `text` (the JSON file's content)."""
    if text is None:
        text = resources.files(__package__).joinpath(DATA_FILE).read_text(encoding="utf-8")
    data = json.loads(text)
    classes = tuple(
        ArguedClass(c["id"], c["name"], c["verdict"], c["argument"]) for c in data["classes"]
    )
    literals = tuple(
        ((int(r["template"]), str(r["phase"]), str(r["literal"])), str(r["class"]))
        for r in data["literals"]
    )
    return Arguments(classes, literals)


def _predicate(literal: str) -> str:
    return literal.removeprefix("not ").split("(")[0]


def _complement(literal: str) -> str:
    return literal[4:] if literal.startswith("not ") else f"not {literal}"


def judged_other(judgement: str) -> set[Literal]:
    """The literals the judgement's table (`judgement`: the Markdown) calls doubtful, by its
    new verdict, and counts as "other"."""
    out = set()
    for line in judgement.splitlines():
        m = _ROW.match(line)
        if m and m.group(5) == "doubtful" and _predicate(m.group(3)) not in NOT_OTHER:
            out.add((int(m.group(1)), m.group(2), m.group(3)))
    return out


def problems(
    args: Arguments, labels: Mapping[int, tuple[Collection[str], Collection[str]]]
) -> list[str]:
    """What the arguments get wrong against `labels` (per template id, the own-object
    literals before and after); empty when every kept literal is still labelled and every
    mended one is not, either way."""
    out = []
    ids = [c.id for c in args.classes]
    if len(set(ids)) != len(ids):
        out.append(f"{DATA_FILE}: a class id is given twice: {ids}")
    for c in args.classes:
        if c.verdict not in (KEPT, MENDED):
            out.append(
                f"{DATA_FILE}: class {c.id}: verdict {c.verdict!r} is not {KEPT!r} or {MENDED!r}"
            )
        if not args.of_class(c.id):
            out.append(f"{DATA_FILE}: class {c.id} has no literal")
    seen: set[Literal] = set()
    for lit, class_id in args.literals:
        tid, phase, literal = lit
        where = f"{DATA_FILE}: {tid} {phase} {literal}"
        if lit in seen:
            out.append(f"{where}: listed twice")
        seen.add(lit)
        if class_id not in ids:
            out.append(f"{where}: no class {class_id!r}")
            continue
        if phase not in PHASES or tid not in labels:
            out.append(f"{where}: no such template or phase")
            continue
        labelled = labels[tid][PHASES.index(phase)]
        if args.verdict_of(class_id) == KEPT and literal not in labelled:
            out.append(f"{where}: argued as kept (class {class_id}) but no longer labelled")
        if args.verdict_of(class_id) == MENDED and {literal, _complement(literal)} & set(labelled):
            out.append(f"{where}: mended (class {class_id}) but still labelled")
    return out


def render_section(args: Arguments) -> list[str]:
    """Markdown lines: per class its verdict and argument, then every literal with its class."""
    n = len(args.literals)
    mended = sum(len(args.of_class(c.id)) for c in args.classes if c.verdict == MENDED)
    lines = [
        "## Other doubtful literals, by class",
        "",
        f"The judgement's {n} doubtful literals that are not `touching`, `in`, `visible` or a "
        "type literal, grouped by cause. Boxes cannot decide them, so the keyframe rule cannot "
        f"mend them: {mended} are mended in the domain, {n - mended} argued and kept, doubtful "
        "(true in most videos at the frames picked, false in a minority the domain cannot "
        "tell apart). The arguments are `gp_jax/envs/twentybn/doubtful_other.json`; the audit "
        "fails where a kept literal is no longer labelled or a mended one still is. Label "
        "costs are own-object labels over the 172 actions, measured when the class was "
        "argued.",
        "",
    ]
    for c in args.classes:
        k = len(args.of_class(c.id))
        lines.append(
            f"* **{c.id}. {c.name}** ({k} literal{'s' * (k != 1)}; {c.verdict}). {c.argument}"
        )
    lines += [
        "",
        "| id | template | phase | literal | class | verdict |",
        "| ---: | --- | --- | --- | --- | --- |",
    ]
    for (tid, phase, literal), class_id in sorted(
        args.literals, key=lambda r: (r[0][0], PHASES.index(r[0][1]), r[0][2])
    ):
        template = templates.TEMPLATES[tid].replace("|", "\\|")
        lines.append(
            f"| {tid} | {template} | {phase} | `{literal}` | {class_id} | "
            f"{args.verdict_of(class_id)} |"
        )
    return lines + [""]
