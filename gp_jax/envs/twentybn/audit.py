"""Label audit of the 20BN domain: what every modelled template labels.

`python -m gp_jax.envs.twentybn.audit` prints a summary and writes
`docs/twentybn-labels.md`: per template its action, the number of labelled
propositions in the pre and the post image and the labelled literals; overall the
proposition count (and where it comes from), the action count and the average
number of labelled propositions per image and per action. It fails (exit status
1) when an action labels nothing in its pre or post image, when a precondition
conjunction conflicts with the axioms, or when the label engine reports an
under-specified effect.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from gp_jax.envs import twentybn
from gp_jax.envs.twentybn import templates
from gp_jax.pddl import Pddl

DEFAULT_OUT = Path("docs") / "twentybn-labels.md"

# The paper's figures (PAPER-NUMBERS.md), printed beside ours for comparison.
PAPER_PROPOSITIONS = 151
PAPER_ACTIONS = 172
PAPER_PER_IMAGE = 37.0
PAPER_PUBLIC_PRE, PAPER_PUBLIC_POST = 17.0, 18.4


@dataclasses.dataclass(frozen=True)
class ActionAudit:
    """The labels of one modelled template, ground over the slot objects."""

    template_id: int
    template: str
    call: str
    pre: tuple[str, ...]  # labelled literals before, e.g. "in(a, hand)", "not in(a, b)"
    post: tuple[str, ...]  # labelled literals after
    pre_dynamic: int  # labelled literals before that are not static
    post_dynamic: int
    dropped_pre_terms: int  # precondition conjunctions that conflict with the axioms


@dataclasses.dataclass(frozen=True)
class Audit:
    """Everything the generated document shows."""

    objects: tuple[str, ...]
    predicates: tuple[str, ...]
    predicate_counts: tuple[tuple[str, str, int], ...]  # (predicate, signature, propositions)
    num_propositions: int
    num_static: int
    num_axiom_clauses: int
    actions: tuple[ActionAudit, ...]
    excluded: tuple[tuple[int, str], ...]

    @property
    def mean_pre(self) -> float:
        return sum(len(a.pre) for a in self.actions) / len(self.actions)

    @property
    def mean_post(self) -> float:
        return sum(len(a.post) for a in self.actions) / len(self.actions)

    @property
    def mean_per_image(self) -> float:
        return (self.mean_pre + self.mean_post) / 2

    @property
    def mean_per_action(self) -> float:
        return self.mean_pre + self.mean_post

    def problems(self) -> list[str]:
        """What breaks the domain's rules (empty when it is sound to use)."""
        out = []
        for a in self.actions:
            if a.pre_dynamic == 0:
                out.append(f"{a.template_id} {a.call}: labels nothing but static literals before")
            if a.post_dynamic == 0:
                out.append(f"{a.template_id} {a.call}: labels nothing but static literals after")
            if a.dropped_pre_terms:
                out.append(
                    f"{a.template_id} {a.call}: {a.dropped_pre_terms} precondition conjunction(s) "
                    "conflict with the axioms"
                )
        return out


def _signature(pddl: Pddl, predicate: str) -> str:
    types = ["|".join(t) for t in pddl.parameter_types(predicate)]
    return f"{predicate}({', '.join(types)})"


def audit(pddl: Pddl | None = None) -> Audit:
    """Label every modelled template over the slot objects (a, b, c)."""
    pddl = twentybn.load_pddl() if pddl is None else pddl
    static = pddl.static

    def dynamic(lits: frozenset[int]) -> int:
        return sum(1 for lit in lits if not static[lit if lit >= 0 else ~lit])

    rows = []
    for tid in sorted(templates.ACTIONS):
        call = templates.call_of(tid)
        labels = pddl.labels(call)
        rows.append(
            ActionAudit(
                template_id=tid,
                template=templates.TEMPLATES[tid],
                call=call,
                pre=tuple(pddl.format_literals(labels.pre)),
                post=tuple(pddl.format_literals(labels.post)),
                pre_dynamic=dynamic(labels.pre),
                post_dynamic=dynamic(labels.post),
                dropped_pre_terms=len(pddl.ground(call).precondition) - len(labels.pre_terms),
            )
        )
    counts: dict[str, int] = dict.fromkeys(pddl.predicates, 0)
    for n in range(pddl.num_propositions):
        counts[pddl.proposition_parts(n)[0]] += 1
    return Audit(
        objects=pddl.objects,
        predicates=pddl.predicates,
        predicate_counts=tuple((p, _signature(pddl, p), counts[p]) for p in pddl.predicates),
        num_propositions=pddl.num_propositions,
        num_static=int(pddl.static.sum()),
        num_axiom_clauses=len(pddl.closure.clauses),
        actions=tuple(rows),
        excluded=tuple(sorted(templates.EXCLUDED.items())),
    )


_NOTES = """\
## Modelling notes

* **Objects and slots.** `a`, `b`, `c` are the template's bracketed slots in order
  (Something-Else boxes `0000`, `0001`, `0002`); `hand` is the domain's constant.
  A slot may hold more than the word "something" (`[part]`, `[somewhere]`,
  `[something soft]`); words outside brackets are not slots. Templates 13 and 70
  name one object twice (`because [something] does not fit`, `but [something] is
  empty`): the action keeps the third parameter and says only what the text
  says of it. In 159 both `[something in it]` slots fall out.
* **Image words.** `left`, `right`, `high`, `low` say where a thing is in the
  frame, `close` and `far` its distance to the camera; the hand has a place in
  the frame too, so these six take `hand`. Camera-motion templates move
  everything the other way in the frame (turning the camera left: the filmed
  thing is not on the right before and not on the left after) and have the hand
  out of view.
* **Visible is volatile.** The frame rule never carries `visible`; a post image
  labels it only where the effect states it (or an axiom derives it, e.g. a hand
  that touches something is seen).
* **Pretending and failing** actions have the real action's preconditions and
  effects that restate what did not change (`pretend-put-into(a, b)`: `not in(a,
  b)` after).
* **Frame rule and derived literals.** The frame rule carries every pre literal
  that the effect leaves undecided, including those the axioms derived, so the
  effects state what the action changes among them (a released thing no longer
  touches the hand; a thing pushed off another is no longer above it or touching
  it; a dropped thing lands on the table). Where the outcome cannot be known
  from the template (where a thrown thing lands, whether a box is empty after one
  thing is taken out of it) the domain leaves the source of the derived literal
  out of the axioms (no `in -> not empty` axiom) or accepts the common case
  (a thrown thing is not on the table, not far).
* **Symmetric effects.** Every effect on `touching(?x, hand)` also names
  `touching(hand, ?x)`. The symmetry axiom would derive it anyway (the engine
  counts a proposition changed through an axiom ramification as non-static);
  naming both keeps each effect readable on its own.
* **Soundness over count.** Axioms and preconditions say only what holds in
  (nearly) every video of a template; an outcome the template leaves open (where
  the pushing hand ends, whether a container is empty afterwards) is not
  labelled. That is why the average is well below the paper's figure.
"""


def _count_explanation(a: Audit) -> list[str]:
    lines = [
        "## Where the propositions come from",
        "",
        f"Objects: {', '.join(a.objects)}. Propositions are every predicate over every tuple of "
        "distinct objects that fits its parameter types; the parameter types decide which "
        "predicates take the hand.",
        "",
        "| predicate | parameters | propositions |",
        "| --- | --- | ---: |",
    ]
    for p, sig, n in a.predicate_counts:
        lines.append(f"| {p} | `{sig}` | {n} |")
    groups: dict[str, tuple[int, int]] = {}
    for _, sig, n in a.predicate_counts:
        shape = sig[sig.index("(") :]
        k, total = groups.get(shape, (0, 0))
        groups[shape] = (k + 1, total + n)
    lines += ["", "By signature:", ""]
    for shape, (k, total) in groups.items():
        lines.append(f"* `{shape}`: {k} predicate{'s' * (k != 1)}, {total} propositions")
    lines += ["", f"Total: **{a.num_propositions}** propositions ({a.num_static} static)."]
    return lines


def _predicate_usage(a: Audit) -> dict[str, tuple[int, int, int, int]]:
    """Per predicate: number of actions labelling it (pre true, pre false, post true, post false)."""
    usage = {p: [0, 0, 0, 0] for p in a.predicates}
    for r in a.actions:
        for offset, lits in ((0, r.pre), (2, r.post)):
            seen: set[tuple[str, int]] = set()
            for lit in lits:
                negative = lit.startswith("not ")
                name = (lit[4:] if negative else lit).split("(")[0]
                seen.add((name, offset + int(negative)))
            for name, k in seen:
                usage[name][k] += 1
    return {p: (c[0], c[1], c[2], c[3]) for p, c in usage.items()}


def render_markdown(a: Audit) -> str:
    """The generated document `docs/twentybn-labels.md`."""
    lines = [
        "# 20BN domain: label audit",
        "",
        "Generated by `python -m gp_jax.envs.twentybn.audit` from "
        "`gp_jax/envs/twentybn/domain.pddl`; do not edit by hand.",
        "",
        "## Summary",
        "",
        "| | ours | paper |",
        "| --- | ---: | ---: |",
        f"| predicates | {len(a.predicates)} | 35 |",
        f"| propositions | {a.num_propositions} | {PAPER_PROPOSITIONS} |",
        f"| modelled templates (actions) | {len(a.actions)} | {PAPER_ACTIONS} |",
        f"| labelled propositions per pre image | {a.mean_pre:.1f} | "
        f"{PAPER_PUBLIC_PRE} (public PDDL) |",
        f"| labelled propositions per post image | {a.mean_post:.1f} | "
        f"{PAPER_PUBLIC_POST} (public PDDL) |",
        f"| labelled propositions per image | {a.mean_per_image:.1f} | "
        f"about {PAPER_PER_IMAGE:.0f} (paper, with axioms) |",
        f"| labelled propositions per action (pre + post) | {a.mean_per_action:.1f} | |",
        "",
        f"Ground axiom clauses: {a.num_axiom_clauses}. Every modelled action labels at least "
        "one non-static literal before and after, and no precondition conflicts with the "
        "axioms (the audit fails otherwise).",
        "",
        "Excluded templates:",
        "",
    ]
    lines += [f"* {tid}: {reason}" for tid, reason in a.excluded]
    lines += [""] + _count_explanation(a) + ["", _NOTES]

    lines += [
        "## Per template",
        "",
        "| id | template | call | pre | post |",
        "| ---: | --- | --- | ---: | ---: |",
    ]
    for r in a.actions:
        template = r.template.replace("|", "\\|")
        lines.append(
            f"| {r.template_id} | {template} | `{r.call}` | {len(r.pre)} | {len(r.post)} |"
        )
    lines += ["", "## Labels per predicate", ""]
    lines += [
        "How many of the modelled actions label each predicate (any arguments) true or false,",
        "before and after; a predicate no action labels cannot be learned.",
        "",
        "| predicate | pre true | pre false | post true | post false |",
        "| --- | ---: | ---: | ---: | ---: |",
    ]
    for p, counts in _predicate_usage(a).items():
        lines.append(f"| {p} | " + " | ".join(str(c) for c in counts) + " |")
    lines += ["", "## Labelled literals", ""]
    for r in a.actions:
        lines += [
            f"### {r.template_id} {r.template}",
            "",
            f"`{r.call}`: {len(r.pre)} before, {len(r.post)} after.",
            "",
            f"* before: {', '.join(r.pre)}",
            f"* after: {', '.join(r.post)}",
            "",
        ]
    return "\n".join(lines).rstrip() + "\n"


def summary(a: Audit, seconds: float | None = None) -> str:
    """A few lines for the terminal."""
    lines = [
        f"20BN domain: {len(a.predicates)} predicates, {a.num_propositions} propositions "
        f"over {', '.join(a.objects)}, {len(a.actions)} actions, {len(a.excluded)} templates excluded",
        f"labelled per pre image {a.mean_pre:.2f}, per post image {a.mean_post:.2f}, "
        f"per image {a.mean_per_image:.2f}, per action {a.mean_per_action:.2f}",
    ]
    if seconds is not None:
        lines.append(f"parse + labels of all {len(a.actions)} actions: {seconds:.3f} s")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="Markdown file to write")
    args = parser.parse_args(argv)
    start = time.perf_counter()
    a = audit()
    seconds = time.perf_counter() - start
    print(summary(a, seconds))
    problems = a.problems()
    for p in problems:
        print("problem:", p, file=sys.stderr)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(render_markdown(a), encoding="utf-8")
    print(f"wrote {args.out}")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
