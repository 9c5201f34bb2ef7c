"""Label audit of the 20BN domain: what every modelled template labels.

`python -m gp_jax.envs.twentybn.audit` prints a summary and writes
`docs/twentybn-labels.md`: per template its action, the number of labelled
propositions in the pre and the post image and the labelled literals; overall the
proposition count (and where it comes from), the action count and the average
number of labelled propositions per image and per action. Averages are given over
each template's own objects (`hand` and its slots: what training sees, since the
objects a template does not have are absent from its videos) and over all objects. It fails (exit status
1) when an action labels nothing in its pre or post image, when a precondition
conjunction conflicts with the axioms, when the label engine reports an
under-specified effect, or when the arguments of the doubtful "other" literals
(`doubtful_other.json`) no longer match the labels: a kept literal unlabelled, a
mended one still labelled.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from gp_jax.envs import twentybn
from gp_jax.envs.twentybn import doubtful, frame_audit, templates
from gp_jax.pddl import Pddl
from gp_jax.pddl.domain import parse_call

DEFAULT_OUT = Path("docs") / "twentybn-labels.md"

# The paper's figures (docs/paper-numbers.md), printed beside ours for comparison.
PAPER_PROPOSITIONS = 151
PAPER_ACTIONS = 172
PAPER_PER_ACTION = 37.0  # "each action DNF specifies around 37 propositions": pre + post
PAPER_PUBLIC_PRE, PAPER_PUBLIC_POST = 17.0, 18.4
# The original authors' public domain through our labeller, over each template's own
# objects (measured once; the file is not shipped).
ORIGINAL_OWN_PRE, ORIGINAL_OWN_POST = 17.6, 18.7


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
    own_pre: tuple[str, ...] = ()  # the labelled literals over hand and the call's slots
    own_post: tuple[str, ...] = ()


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
    distinct_arguments: bool = True  # whether atoms over a repeated object are left out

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

    @property
    def mean_own_pre(self) -> float:
        return sum(len(a.own_pre) for a in self.actions) / len(self.actions)

    @property
    def mean_own_post(self) -> float:
        return sum(len(a.own_post) for a in self.actions) / len(self.actions)

    @property
    def mean_own_per_action(self) -> float:
        return self.mean_own_pre + self.mean_own_post

    def own_per_predicate(self) -> dict[str, tuple[float, float]]:
        """Per predicate: own-object literals per action, (pre, post)."""
        out = {p: [0, 0] for p in self.predicates}
        for a in self.actions:
            for k, lits in enumerate((a.own_pre, a.own_post)):
                for lit in lits:
                    out[_predicate_of(lit)][k] += 1
        n = len(self.actions)
        return {p: (c[0] / n, c[1] / n) for p, c in out.items()}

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
        own = {a.template_id: (a.own_pre, a.own_post) for a in self.actions}
        return out + doubtful.problems(doubtful.load(), own)


def _predicate_of(literal: str) -> str:
    """'not in(a, hand)' -> 'in'."""
    return literal.removeprefix("not ").split("(")[0]


def _own(pddl: Pddl, call: str, lits: frozenset[int]) -> tuple[str, ...]:
    """The literals whose objects are all the hand or the call's own arguments."""
    own = {"hand", *parse_call(call)[1]}
    keep = [lit for lit in lits if set(pddl.proposition_parts(lit if lit >= 0 else ~lit)[1]) <= own]
    return tuple(pddl.format_literals(keep))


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
                own_pre=_own(pddl, call, labels.pre),
                own_post=_own(pddl, call, labels.post),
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
        distinct_arguments=pddl.distinct_arguments,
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
* **Frame rule: `stated`.** The domain is an open world: effects do not name
  everything an action changes (other things in a container, where a moved thing
  ends up). Into the post image the rule carries only what the case states (the
  precondition's literals and the `when` conditions it was split on) and static
  literals; a literal the axioms derived before the action holds after it only
  where the axioms derive it again. `empty`, `under` and `infront` are derived
  (the converses and the container's emptiness follow from `in`, `above`,
  `behind`); `visible` is volatile. Neither kind is ever carried.
* **Effects that may or may not happen** are `oneof` (FOND PDDL): each
  alternative is a case, so what differs between them ends unknown. Used where
  real videos go both ways: a partial pour (`in(a, b)`), a cover that may touch
  (`touching(a, b)`), a thing that may still be held after attaching or failing
  to attach, a twisted cap or a twisted towel, a squeezed sponge springing back,
  lifted or lowered things that end mid-frame, things that may bounce apart
  after a collision, b coming to rest on a after putting a underneath it.
* **Symmetric effects.** Every effect on `touching(?x, hand)` also names
  `touching(hand, ?x)`. The symmetry axiom would derive it anyway; naming both
  keeps each effect readable on its own.

## Why each class of literal holds

The judged table of the labels at an earlier version (25 literals judged wrong,
198 doubtful) drove these rules. Each class is mended once, in the rule that
caused it.

* **Spatial relations exclude each other** (`in`, `on` and `above`, `behind` /
  `infront`, `nextto`). The templates' words name one way two things stand: a
  thing in a container is not over it, behind it or beside it; a thing resting on
  another or held over it is not behind, in front of or beside it; a thing behind
  another is not beside it. Containment says nothing of what lies over the
  content (sand, a blanket over a buried thing), so `in(x, y)` does not exclude
  `above(y, x)` or `on(y, x)`.
* **`in(x, y) -> not empty(y)`**: what is in a container makes it not empty.
  Since `empty` is derived, taking one thing out never labels the container
  empty or not: other things may still be in it.
* **Not `on(x, y) -> not onsurface(x)`**: the thing something is on is often the
  table, the floor or the bed (wiping crumbs off the table, spilling onto the
  floor, dropping onto the couch). Where a thing lands after a fall (the table,
  the floor) is not labelled either: `onsurface` means resting on the table or
  surface the video is about, and a fall may leave it.
* **`in(x, hand)` means grasped.** A held thing is not in or on another thing,
  but may still rest on the table (grasped there, before it is lifted), so no
  `in(x, hand) -> not onsurface(x)`. Put and pretend-put templates keep `in(a,
  hand)` before: the keyframes before the action are chosen where the hand's box
  overlaps the thing's (`touching(a, hand)` is box-decidable), so a pre image
  shows the hand on the thing, and a put that starts from the table starts with
  the hand grasping it there. Their `not onsurface(a)` before is gone.
* **Static properties are not inferred from verbs.** No `is-bendable -> not
  is-rigid` (pencils and sticks bend a little, then snap: "bending until it
  breaks" keeps `is-bendable`, which now says only that the hand bends it), no
  `twisted -> is-bendable` (caps, lids, knobs are twisted). Spinning, poking and
  rolling need no rigid thing (paper cups and bottles spin). `is-rigid` still
  excludes folded, stretched, torn and twisted shapes, and `is-tearable` still
  excludes `is-rigid`. Not added, as real videos contradict them: `fits -> not
  is-fluid` (pouring into a glass), `is-tearable -> not deformed` (paper is torn
  and crumpled).
* **Distance.** The hand reaches nothing far from the camera and is itself near
  what it touches; the hand in view is the filmer's (or a helper's at the table),
  within arm's reach, so `visible(hand) -> not far(hand)`. A thing in, on or
  touching another is as far from the camera as that thing (`far` is a coarse
  word: across the room). Things put or dropped are set down within reach (`not
  far(a)` after); thrown, rolled and camera-moved things are not so labelled.
* **The hand is where the thing it touches is**: the same part of the frame
  (`high`, `low`, `left`, `right`) and as near the camera (`close`, `far`).
* **The hand at work.** A push, a roll, a tip, a turn or a fold starts with the
  hand on the thing (the pre keyframes are the frames where the hand's box meets
  the thing's), a lift, a tilt or a twist with the hand grasping it; afterwards a
  pushed, rolled or tipped thing may have been let go (`oneof`). Where the hand
  is still at work at the end (opening, folding, pouring, wiping, pretending) it
  is in view after.
* **A fluid has no shape** for a thing to stand behind, in front of or next to,
  to rest on, to be held over, thrown against, spilled, wiped or taken off, or
  to hold things in: the reference thing of those templates, and a container, a
  socket or a scoop, is not a fluid. Before a spill or a pour onto b the fluid is
  still in its container, apart from b.
* **Hand-sized things.** What SSv2 workers push, poke, roll, spin, tip, move,
  pull, fold or turn over by hand on a table top can be held (`is-holdable`);
  doors and drawers appear in opening and closing, which say nothing of it.
* **Near the camera.** Things shown to the camera, moved together by hand, or
  poured and spilled by hand are near it; what falls off the table's edge or
  off b, spins on the table, or is put on the table stays near.
* **On the table.** What is pushed, pulled or slid across the table rests on
  it before (and after, unless pushed onto b); so do poked stacks and things
  poked lightly.
* **What the stated rule no longer carries and the action makes true** is in the
  effects: `not attached(a, b)` after drops and puts into or onto b, and after
  collisions (with `not in`, `not on` both ways); `not far(a)` after drops and
  puts.
* **Preconditions say only what every video shows.** Drops and spills have no
  relation of a to b before (a is often held over the spot just before release);
  the reference thing b of a drop or a put behind, in front of or next to b is
  not held; a thing about to be attached, plugged, stuffed, put underneath or
  pushed with a tool starts apart from b. Camera-motion templates say nothing of
  the hand (it is in view in some). Moving two things apart or together needs a
  hand on one of them, not both; the thing hit may be held by the other hand;
  pretending to twist is often mimed beside the thing; phones and books lying
  flat are turned upside down too (no `upright` before).

Literals judged doubtful that remain, and why they hold:

* `deformed(a)` after "Bending [something] so that it deforms": the template
  says it deforms, and the annotators chose it over its sibling "bending until
  it breaks"; an elastic thing that springs back is the exception the wording
  rules out.
* `is-bendable(a)` in "Bending [something] until it breaks": it bends under the
  hand before it snaps; `is-bendable` no longer implies `not is-rigid`.
* `has-hole(a)` after "Poking a hole into [something soft]": the template says a
  hole is made.
* `in(a, hand)` before the put and pretend-put templates: see "`in(x, hand)`
  means grasped" above.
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
    lines += [
        "",
        f"Total: **{a.num_propositions}** propositions {_mode(a)} ({a.num_static} static).",
    ]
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


def render_markdown(a: Audit, pddl: Pddl | None = None) -> str:
    """The generated document `docs/twentybn-labels.md` (`pddl`: the audited domain, for
    the keyframe evidence; None: the packaged one)."""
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
        f"| labelled propositions per image | {a.mean_per_image:.1f} | |",
        f"| labelled propositions per action (pre + post) | {a.mean_per_action:.1f} | "
        f"about {PAPER_PER_ACTION:.0f} (paper: each action DNF, with axioms); "
        f"{PAPER_PUBLIC_PRE + PAPER_PUBLIC_POST:.1f} (public PDDL) |",
        f"| over the template's own objects: per pre image | {a.mean_own_pre:.2f} | "
        f"{ORIGINAL_OWN_PRE} (public PDDL) |",
        f"| over the template's own objects: per post image | {a.mean_own_post:.2f} | "
        f"{ORIGINAL_OWN_POST} (public PDDL) |",
        f"| over the template's own objects: per action | {a.mean_own_per_action:.2f} | "
        f"{ORIGINAL_OWN_PRE + ORIGINAL_OWN_POST:.1f} (public PDDL) |",
        "",
        "The public PDDL figures are the original authors' domain run through this labeller "
        "with its own (exact) frame rule; some of its labels are unsound (see the notes). "
        "Training sees the own-object figures: objects a template does not have are absent "
        "from its videos.",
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
    lines += frame_audit.render_sections(pddl if pddl is not None else twentybn.load_pddl())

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
    lines += ["", "## Own-object labels per predicate", ""]
    lines += [
        "Literals per action over each template's own objects (`hand` and its slots).",
        "",
        "| predicate | pre | post |",
        "| --- | ---: | ---: |",
    ]
    for p, (pre, post) in a.own_per_predicate().items():
        lines.append(f"| {p} | {pre:.2f} | {post:.2f} |")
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


def _mode(a: Audit) -> str:
    return "(distinct arguments)" if a.distinct_arguments else "(standard PDDL)"


def summary(a: Audit, seconds: float | None = None) -> str:
    """A few lines for the terminal."""
    lines = [
        f"20BN domain: {len(a.predicates)} predicates, {a.num_propositions} propositions "
        f"{_mode(a)} over {', '.join(a.objects)}, {len(a.actions)} actions, {len(a.excluded)} templates excluded",
        f"labelled per pre image {a.mean_pre:.2f}, per post image {a.mean_post:.2f}, "
        f"per image {a.mean_per_image:.2f}, per action {a.mean_per_action:.2f}",
        f"over each template's own objects: pre {a.mean_own_pre:.2f} + post "
        f"{a.mean_own_post:.2f} = {a.mean_own_per_action:.2f} per action",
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
