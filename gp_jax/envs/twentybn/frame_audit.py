"""The frame-level part of the 20BN label audit: which box evidence picks each template's
keyframes, and the judged classes of doubtful literals argued against the keyframe rule.

`render_sections` gives the Markdown that `gp_jax.envs.twentybn.audit` appends to
`docs/twentybn-labels.md`. The evidence of a phase is what `gp_jax.data.keyframes` asks of a
frame under the build's default rule (`contact`): `visible(x)` / `not visible(x)` a box or
none, `overlap(x, y)` boxes not disjoint, `contact(hand, x)` contact beyond bare overlap,
`moves-with(x, hand)` a grip in which x's box moves with the hand's, `free(hand, x) preferred`
frames where
the hand is away from x picked where the video has any.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from gp_jax.data import keyframes as kf
from gp_jax.data.keyframe_audit import evidence_of
from gp_jax.envs.twentybn import doubtful, templates
from gp_jax.pddl import Pddl

DOUBTFUL = """\
## Doubtful classes and the keyframe rule

The judgement of the labels at the picked frames (`docs/twentybn-label-judgement.md`) left
classes of doubtful literals. Each is mended or argued here; the evidence is the `contact`
keyframe rule (`docs/keyframes.md`) and the real-clip benchmark (`benchmarks/real_clips.py`).

* **`touching(hand, x)` / `in(x, hand)` before, reach-first templates (classes A, B).**
  Mended in the rule: a positive `touching(hand, x)` needs a contact frame (the overlap run
  without its first and last frames, at least half of the smaller box covered, or x moving
  with the hand), a positive `in(x, hand)` a frame of a grip in which x's box moves with the
  hand's (class A of the second judgement, below). The picked pre frames are no longer the
  reach's end.
* **`touching(hand, a)` after, clips that end by letting go (class C: 35, 40, 42, 86).**
  Mended in the rule that caused it, the keyframe rule: the last frames of the overlap run
  (the hand's box lingering after the release) are no contact evidence, so the picked post
  frames are the latest contact frames. The labels stay.
* **`not in(a, hand)` after 88 (class D).** Mended in the domain, in the effect that caused
  it: the post label says `touching(hand, a)`, so the picked post frames are contact frames,
  and there the hand has either let a rest on b or still grips it. The effect says so
  (`oneof`: `on(a, b)` or `in(a, hand)`) instead of stating `on(a, b)`, from which the axiom
  that a held thing is on nothing derived `not in(a, hand)`. What holds either way stays
  labelled: a is over b and touches it (`above(a, b)`, `touching(a, b)`), is not in it, and
  the spatial relations that `above` excludes. The axiom stays (dropping it cost 0.13 labels
  per action over each template's own objects); this costs `on(a, b)` and `not in(a, hand)`.
  The post frames no longer prefer frames with the hand away from a, which the contact
  evidence for `touching(hand, a)` ruled out anyway.
* **Camera turns (class E: 165-168).** Mended in the domain: the turn moves the thing
  toward one side of the frame, and the effect says it may get there (`oneof`), instead of
  carrying its place from before. No hand is in view (the other holds the camera); boxes
  check it.
* **Falls (class F: 34, 99).** Mended in the domain: the thing lands on the floor or a
  table, which `onsurface` covers; the effect leaves it unknown (`oneof`).
* **Other touching: pushes, rolls, tips (158 doubtful).** Mended in the rule: overlap and
  fingertip contact come within 1-2 frames, the frames the rule trims from the overlap run.
* **Type literals (58 doubtful: `is-fluid` of granular stuff, `is-bendable` of brittle
  things, `is-holdable` of walls).** Argued, kept: they are static, the frame choice cannot
  change them, and they follow the domain's definitions: `is-fluid` is "no shape of its own"
  (grains and powder pour), a thing bent until it breaks bends first; `is-holdable` follows
  the template's words (the hand moves or holds the slot's thing). The second judgement
  (below, class C) found those of pouring, sprinkling, deflecting and pretending to tear
  wrong in a third of the clips or more: they are no longer labelled.
* **Other (46 doubtful: spatial relations, `onsurface`, image positions, `far`, `closed`,
  `deformed`, `has-hole`, `upright`).** Not box-decidable, so the keyframe rule cannot mend
  them. Grouped by cause in the next section (classes G-P): each class mended in the domain
  or argued and kept, doubtful, every literal listed with its class.

A second judgement, at the frames the `contact` rule picks (36 wrong, 242 doubtful of 5,162
own-object literals), found four classes of wrong literals. Where each went:

* **B. `onsurface` where the surface is itself a thing (7 wrong).** Mended in the domain:
  `onsurface` means resting on the table or floor the video is about, and a slope or a lifted
  surface is a board, a book, a tray or a lid. 23 no longer says `onsurface(a)` before (held
  at the top of the slope; its effect now says a ends at the foot, on the table or floor, so
  `onsurface(a)` after stays), 25 and 26 neither before nor after (a rests on the lifted
  surface), 111 and 116 not after (a stays on the slope). Cost: 7 labels.
* **C. Class literals that the objects people use contradict (14 wrong).** Mended in the
  domain: a class literal that a third of the clips contradict is not a label. Pouring into
  (59), pouring out of (62) and sprinkling (142) no longer say `is-fluid(a)`: grains,
  cereal, salt and pieces are poured as often. They state instead what a stream of liquid,
  grains or pieces shares, no shape of its own as a whole (the shape properties and states
  the fluid axiom derived: not bendable, tearable, open, closed, upright, stacked, broken,
  twisted, stretched, deformed, and not attached to b), and in 59 and 142 that it is not
  held piece by piece (`not is-holdable(a)`, `not is-rigid(a)`, doubtful); 62 says neither
  (crayons, beads, utensils are poured out). Deflecting from b (131) no longer says
  `is-holdable(b)` (walls, floors, furniture); pretending to tear (65) no longer says
  `not is-tearable(a)` (paper in a third of the clips; `not torn(a)` before is stated
  instead). Cost: 18 labels: the 14 judged wrong, and what `is-fluid(a)` derived,
  `not empty(a)` after 59, 62 and 142 and `not in(a, hand)` after 62.
* **D. `not in(a, hand)` before pulling out (89, 1 wrong).** Mended in the domain: the
  precondition no longer says the hand touches a. It said so, and the pre keyframes were
  then contact frames, where the hand already grips a inside b; but a grasped thing is in
  nothing else (an axiom that 0.10 labels per action rest on), so the label said `not in(a,
  hand)`. Pulling out now starts, as taking and digging out do, before the grip: the hand
  in view, a in b, `not in(a, hand)` with frames where the hand is away from a preferred.
  Cost: `touching(hand, a)` and `touching(a, hand)` before.
* **A. Held things picked while they are carried in (14 wrong).** Mended in the keyframe
  rule, by two changes, no label dropped. (1) `in(x, hand)` holds from the grip to the
  release: the contact frames of an overlap run in which x's box moves with the hand's at
  some frame, not only the frames where it moves (a thing held still is held once it is seen
  carried). So the pre frames of a lift (27, 28, 29) or a bend (2) are the grip before the
  lift or the bend, with a still on the table and not yet bent (`onsurface(a)`, `not
  deformed(a)`), and the post frames of a stretch (91) or a small tear (150) are the hold at
  the end, before the release, not the lift before the tear (`stretched(a)`, `torn(a)`).
  (2) A pre label that says `in(x, hand)` and places x at another thing (`above`, `behind`,
  `infront`, `nextto`: dropping into or onto b, 10 and 12; holding behind, in front of, next
  to or over b, 17 to 20) takes its latest frames before the boundary, not its earliest: x is
  brought there, so the earliest are the pick-up beside b (`above(a, b)`, `under(b, a)`,
  `behind(a, b)`, `infront(b, a)`). On the real clips the hand literals stay right at every
  picked frame (`touching` 26/26, `in` 16/16, their negations 36/36 and 77/77), 2 of 13
  clips skipped as before (`docs/keyframes.md`).
"""


def _cell(items: Sequence[str]) -> str:
    return ", ".join(f"`{x}`" for x in items) if items else "none (the clip's first/last frames)"


def evidence_rows(
    pddl: Pddl, rule: kf.Rule = kf.CONTACT
) -> list[tuple[int, str, list[str], list[str]]]:
    """(template id, call, pre evidence, post evidence) of every modelled template."""
    rows = []
    objects = list(pddl.objects)
    for tid in sorted(templates.ACTIONS):
        call = templates.call_of(tid)
        lab = np.asarray(pddl.partial_states(call), bool)
        ev = [
            evidence_of(kf.box_literals(pddl.propositions, lab[j], objects, rule=rule), objects)
            for j in (0, 1)
        ]
        rows.append((tid, call, ev[0], ev[1]))
    return rows


def render_sections(pddl: Pddl) -> list[str]:
    """The Markdown lines of the doubtful classes (the "other" ones from
    `doubtful_other.json`) and the per-template evidence table."""
    rows = evidence_rows(pddl)
    counts = {
        k: sum(any(e.startswith(k) for e in pre + post) for _, _, pre, post in rows)
        for k in ("contact(", "moves-with(", "free(")
    }
    lines = [DOUBTFUL, *doubtful.render_section(doubtful.load())]
    lines += ["## Keyframe evidence per template", ""]
    lines += [
        "What a frame must show to stand for each phase under the `contact` keyframe rule "
        f"(`gp_jax/data/keyframes.py`). Of {len(rows)} templates, {counts['contact(']} ask "
        f"for contact beyond overlap, {counts['moves-with(']} for a thing moving with the "
        f"hand, and {counts['free(']} prefer frames with the hand away from a thing.",
        "",
        "| id | call | pre evidence | post evidence |",
        "| ---: | --- | --- | --- |",
    ]
    for tid, call, pre, post in rows:
        lines.append(f"| {tid} | `{call}` | {_cell(pre)} | {_cell(post)} |")
    return lines + [""]
