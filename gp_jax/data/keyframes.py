"""Keyframe selection from boxes alone (no hand detector).

Boxes decide two kinds of literals: `visible(x)` holds iff x has a box, and
`touching(x, y)` is false when the boxes of x and y are disjoint. A frame *contradicts* a
phase label when it shows a literal of the label false: a positive `visible(x)` without a
box, a negative `visible(x)` with one, or a positive `touching(x, y)` with disjoint boxes.

Over the F annotated frames of a video, a boundary b puts frames [0, b) before the action
and [b, F) after it; the chosen b maximises the frames consistent with the pre label before
it plus those consistent with the post label after it, among the boundaries that leave at
least one consistent frame on each side (ties: the middle of the tied range). Up to K pre
frames are kept earliest first, K post frames latest first (both returned in time order).

Two rules decide what a frame must show (`Rule`, recorded in the records' metadata):

* `overlap` (the first rule): only contradictions count; a positive `touching(x, y)` needs
  the boxes not to be disjoint.
* `contact` (the default): the hand literals need evidence (`gp_jax.data.contact`). A
  positive `touching(hand, x)` needs a contact frame, a positive `in(x, hand)` a frame of a
  grip in which x's box moves with the hand's (`contact.gripped`); a pre label that places
  the held thing (`Rule.placed`) takes its latest frames before the boundary. For a negative
  `touching(hand, x)` or `in(x, hand)`, frames where the hand has no box or one disjoint
  from x's (where the label says `not visible(x)`, any frame) are evidence: the boundary
  counts them twice and a side's keyframes come from them where it has any
  (`preferred_frames`). Touching between two things stays as `overlap`.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Sequence

import numpy as np

from gp_jax.data import contact as ct

RULES = ("overlap", "contact")

_PROP = re.compile(r"^([^()\s]+)(?:\((.*)\))?$")


def parse_proposition(prop: str) -> tuple[str, tuple[str, ...]]:
    """'touching(hand, a)' -> ('touching', ('hand', 'a')); 'name' -> ('name', ())."""
    m = _PROP.match(prop.strip())
    if not m:
        raise ValueError(f"cannot parse proposition {prop!r}")
    args = tuple(a.strip() for a in m[2].split(",")) if m[2] else ()
    return m[1], args


@dataclasses.dataclass(frozen=True)
class Rule:
    """The keyframe rule: its name (one of `RULES`), the hand object, the held-in predicate
    and the contact evidence's parameters (used by `contact` only)."""

    name: str = "contact"
    hand: str = "hand"
    in_predicate: str = "in"
    evidence: ct.Evidence = ct.Evidence()
    # relations p(x, y) that place a held x at y: brought there, so the pre frames of a label
    # saying `in(x, hand)` and one of them are the latest before the boundary
    placed: tuple[str, ...] = ("above", "behind", "infront", "nextto")

    def __post_init__(self) -> None:
        if self.name not in RULES:
            raise ValueError(f"unknown keyframe rule {self.name!r}; rules are {RULES}")

    def to_json(self) -> dict:
        """The rule as stored in the records' metadata and the build configuration."""
        if self.name == "overlap":
            return {"name": "overlap"}
        return {"name": self.name, "hand": self.hand, "in_predicate": self.in_predicate,
                "placed": list(self.placed), **dataclasses.asdict(self.evidence)}  # fmt: skip


OVERLAP = Rule("overlap")
CONTACT = Rule()


@dataclasses.dataclass(frozen=True)
class BoxLiterals:
    """Box-decidable literals of one phase label (object indices into the record objects).

    visible:     int32 [V]     objects that must have a box
    invisible:   int32 [V']    objects that must not have a box
    touching:    int32 [T, 2]  pairs whose boxes must not be disjoint (when both are present)
    contact:     int32 [C, 2]  (hand, x): a contact frame (rule `contact`)
    held:        int32 [H, 2]  (hand, x): a grip in which x's box moves with the hand's
                               (rule `contact`)
    free:        int32 [G, 2]  (hand, x): no hand box, or one disjoint from x's, preferred
                               (`contact`; see `preferred_frames`)
    late:        the label places a held thing (`Rule.placed`): as a pre label, its frames
                 are the latest before the boundary, not the earliest (`contact`)
    """

    visible: np.ndarray
    invisible: np.ndarray
    touching: np.ndarray
    contact: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 2), np.int32))
    held: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 2), np.int32))
    free: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 2), np.int32))
    evidence: ct.Evidence = ct.Evidence()
    names: tuple[str, str] = ("visible", "touching")  # the visible and touching predicates
    late: bool = False


def box_literals(
    propositions: Sequence[str],
    phase_label: np.ndarray,
    objects: Sequence[str],
    visible_predicate: str = "visible",
    touching_predicate: str = "touching",
    rule: Rule = OVERLAP,
) -> BoxLiterals:
    """The box-decidable literals of a phase label `bool [2, N]` (pos, neg) under `rule`."""
    col = {o: i for i, o in enumerate(objects)}
    pos, neg = np.asarray(phase_label[0], bool), np.asarray(phase_label[1], bool)
    vis, invis, touch = [], [], []
    kinds = ("contact", "held", "free")
    hand_lits: dict[str, list[tuple[int, int]]] = {k: [] for k in kinds}
    aware = rule.name == "contact" and rule.hand in col
    placed: set[int] = set()  # things the label puts in a `rule.placed` relation
    for n, prop in enumerate(propositions):
        if not (pos[n] or neg[n]):
            continue
        name, args = parse_proposition(prop)
        if not all(a in col for a in args):
            continue
        if name == visible_predicate and len(args) == 1:
            (vis if pos[n] else invis).append(col[args[0]])
        elif name == touching_predicate and len(args) == 2 and pos[n]:
            touch.append((col[args[0]], col[args[1]]))
        if pos[n] and name in rule.placed and len(args) == 2 and rule.hand not in args:
            placed.add(col[args[0]])
        is_hand_touch = name == touching_predicate and len(args) == 2 and rule.hand in args
        is_held = name == rule.in_predicate and len(args) == 2 and args[1] == rule.hand
        if aware and (is_hand_touch or is_held) and args[0] != args[1]:
            x = args[1] if args[0] == rule.hand else args[0]
            # negatives: free frames are preferred, not required (a hand over a thing it
            # does not touch overlaps it in 2-D; a push moves x with the hand, unheld)
            kind = "free" if neg[n] else ("held" if is_held else "contact")
            pair = (col[rule.hand], col[x])
            if pair not in hand_lits[kind]:
                hand_lits[kind].append(pair)
    # a thing the label puts out of sight cannot be seen touched: its absence is the evidence
    hand_lits["free"] = [(h, x) for h, x in hand_lits["free"] if x not in invis]
    pairs = {k: np.asarray(v, np.int32).reshape(-1, 2) for k, v in hand_lits.items()}
    late = any(x in placed for _, x in hand_lits["held"])
    return BoxLiterals(
        np.asarray(vis, np.int32),
        np.asarray(invis, np.int32),
        np.asarray(touch, np.int32).reshape(-1, 2),
        evidence=rule.evidence,
        **pairs,
        names=(visible_predicate, touching_predicate),
        late=late,
    )


def disjoint(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Boxes [..., 4] (x1 y1 x2 y2) that share no point -> bool [...]."""
    return (
        (a[..., 2] < b[..., 0])
        | (b[..., 2] < a[..., 0])
        | (a[..., 3] < b[..., 1])
        | (b[..., 3] < a[..., 1])
    )


def consistent_frames(
    lits: BoxLiterals,
    boxes: np.ndarray,
    present: np.ndarray,
    hand: ct.HandEvidence | None = None,
) -> np.ndarray:
    """Frames that contradict none of `lits` and show the evidence its hand literals need.

    Args:
      boxes: float32 [F, O, 4]; present: bool [F, O].
      hand: the video's hand evidence, shared by its phases (None: computed here).
    Returns:
      bool [F].
    """
    ok = np.ones(present.shape[0], bool)
    if lits.visible.size:
        ok &= present[:, lits.visible].all(axis=1)
    if lits.invisible.size:
        ok &= ~present[:, lits.invisible].any(axis=1)
    for x, y in {(min(x, y), max(x, y)) for x, y in lits.touching.tolist()}:  # symmetric
        both = present[:, x] & present[:, y]
        ok &= ~(both & disjoint(boxes[:, x], boxes[:, y]))
    if lits.contact.size or lits.held.size:
        hand = hand or ct.HandEvidence(boxes, present, lits.evidence)
    for h, x in lits.contact:
        ok &= hand.contact(h, x)
    for h, x in lits.held:
        ok &= hand.gripped(h, x)
    return ok


def preferred_frames(
    lits: BoxLiterals, boxes: np.ndarray, present: np.ndarray, ok: np.ndarray | None = None
) -> np.ndarray | None:
    """The consistent frames that also show evidence for the label's negative hand literals
    (`not touching(hand, x)`, `not in(x, hand)`: the hand has no box, or one disjoint from
    x's), bool [F]; None when it has none.

    Not a requirement: a hand over a thing it does not touch overlaps it in 2-D, so a label
    whose only such frames overlap is not dropped; the boundary counts them twice and the
    keyframes are taken from them where a side has any. `ok`: `consistent_frames`, if known.
    """
    if not lits.free.size:
        return None
    ok = consistent_frames(lits, boxes, present) if ok is None else ok.copy()
    for h, x in lits.free:
        ok &= ct.free(boxes[:, h], boxes[:, x], present[:, h], present[:, x])
    return ok


def frame_masks(
    lits: BoxLiterals, boxes: np.ndarray, present: np.ndarray, hand: ct.HandEvidence | None = None
) -> tuple[np.ndarray, np.ndarray | None]:
    """(`consistent_frames`, `preferred_frames`) of one phase."""
    ok = consistent_frames(lits, boxes, present, hand)
    return ok, preferred_frames(lits, boxes, present, ok)


def _before_after(pre: np.ndarray, post: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    # before[b] = pre frames in [0, b); after[b] = post frames in [b, F)
    before = np.concatenate([[0], np.cumsum(pre)])
    after = np.concatenate([np.cumsum(post[::-1])[::-1], [0]])
    return before, after


def choose_boundary(
    pre_ok: np.ndarray,
    post_ok: np.ndarray,
    pre_pref: np.ndarray | None = None,
    post_pref: np.ndarray | None = None,
) -> int | None:
    """The boundary b in [1, F - 1] described in the module docstring, or None; preferred
    frames (`preferred_frames`, subsets of the consistent ones) add to the score."""
    pre_ok, post_ok = np.asarray(pre_ok, bool), np.asarray(post_ok, bool)
    f = pre_ok.shape[0]
    if f < 2:
        return None
    before, after = _before_after(pre_ok, post_ok)
    b = np.arange(f + 1)
    valid = (before >= 1) & (after >= 1)
    if not valid.any():
        return None
    score = before + after
    if pre_pref is not None or post_pref is not None:
        none = np.zeros(f, bool)
        pb, pa = _before_after(
            none if pre_pref is None else np.asarray(pre_pref, bool) & pre_ok,
            none if post_pref is None else np.asarray(post_pref, bool) & post_ok,
        )
        score = score + pb + pa
    score = np.where(valid, score, -1)
    best = b[score == score.max()]
    return int(best[(len(best) - 1) // 2])


def _side(ok: np.ndarray, pref: np.ndarray | None, side: np.ndarray) -> np.ndarray:
    """The frames of one side to pick from: the preferred ones where the side has any."""
    mask = np.asarray(ok, bool) & side
    if pref is not None and (np.asarray(pref, bool) & mask).any():
        mask &= np.asarray(pref, bool)
    return mask


def _first(idx: np.ndarray, k: int, late: bool) -> np.ndarray:
    """The first k of `idx`, or its last k when `late`."""
    return (idx[-k:] if k > 0 else idx[:0]) if late else idx[:k]


def select_keyframes(
    pre_ok: np.ndarray,
    post_ok: np.ndarray,
    k: int,
    pre_pref: np.ndarray | None = None,
    post_pref: np.ndarray | None = None,
    pre_late: bool = False,
) -> tuple[np.ndarray, np.ndarray] | None:
    """Positions (into the F annotated frames) of up to k pre and k post keyframes, or None.

    Returns int arrays in time order: the earliest k consistent frames before the boundary
    (the latest k with `pre_late`) and the latest k consistent frames after it (preferred
    frames only, where a side has any).
    """
    b = choose_boundary(pre_ok, post_ok, pre_pref, post_pref)
    if b is None:
        return None
    f = np.asarray(pre_ok).shape[0]
    pre = _first(np.flatnonzero(_side(pre_ok, pre_pref, np.arange(f) < b)), k, pre_late)
    post = np.flatnonzero(_side(post_ok, post_pref, np.arange(f) >= b))
    post = post[-k:] if k > 0 else post[:0]
    return pre.astype(np.int64), post.astype(np.int64)


def select_in_span(
    pre_ok: np.ndarray,
    post_ok: np.ndarray,
    frames: np.ndarray,
    span: tuple[int, int],
    k: int,
    pre_pref: np.ndarray | None = None,
    post_pref: np.ndarray | None = None,
    pre_late: bool = False,
) -> tuple[np.ndarray, np.ndarray] | None:
    """Like `select_keyframes`, with the action's boundaries given instead of chosen.

    Pre keyframes are the earliest k consistent frames at or before `span[0]`, post
    keyframes the latest k consistent frames at or after `span[1]`; `frames` int [F] are
    the video frame indices of the F annotated frames. None when a side has none.
    """
    frames = np.asarray(frames)
    start, end = span
    pre = _first(np.flatnonzero(_side(pre_ok, pre_pref, frames <= start)), k, pre_late)
    post = np.flatnonzero(_side(post_ok, post_pref, frames >= end))
    post = post[-k:] if k > 0 else post[:0]
    if not pre.size or not post.size:
        return None
    return pre.astype(np.int64), post.astype(np.int64)


def select(
    lits: tuple[BoxLiterals, BoxLiterals],
    boxes: np.ndarray,
    present: np.ndarray,
    frames: np.ndarray,
    k: int,
    span: tuple[int, int] | None = None,
) -> tuple[np.ndarray, np.ndarray] | None:
    """Keyframe positions of one video from its (pre, post) box literals: `select_keyframes`,
    or `select_in_span` when the action's span is known. boxes [F, O, 4], present [F, O],
    frames int [F] (video frame of each annotated frame)."""
    hand = ct.HandEvidence(boxes, present, lits[0].evidence)  # both phases' pairs, once
    (pre_ok, pre_pref), (post_ok, post_pref) = (frame_masks(x, boxes, present, hand) for x in lits)
    late = lits[0].late
    if span is None:
        return select_keyframes(pre_ok, post_ok, k, pre_pref, post_pref, late)
    return select_in_span(pre_ok, post_ok, frames, span, k, pre_pref, post_pref, late)


def unmet_literals(
    lits: BoxLiterals, boxes: np.ndarray, present: np.ndarray, objects: Sequence[str]
) -> list[str]:
    """The literals of `lits` that no frame satisfies, as text (`visible(hand)`).

    Args:
      boxes: float32 [F, O, 4]; present: bool [F, O]; objects: the O object names.
    """
    vis, touch = lits.names
    out = [f"{vis}({objects[i]})" for i in lits.visible if not present[:, i].any()]
    out += [f"not {vis}({objects[i]})" for i in lits.invisible if present[:, i].all()]
    for x, y in lits.touching:
        if (present[:, x] & present[:, y] & disjoint(boxes[:, x], boxes[:, y])).all():
            out.append(f"{touch}({objects[x]}, {objects[y]})")
    return out


def why_no_keyframes(
    lits: tuple[BoxLiterals, BoxLiterals],
    boxes: np.ndarray,
    present: np.ndarray,
    frames: np.ndarray,
    objects: Sequence[str],
    span: tuple[int, int] | None = None,
) -> str:
    """Why no pre and post keyframes exist: which literal no frame satisfied, or else why.

    Args:
      boxes: float32 [F, O, 4]; present: bool [F, O]; frames: int [F] video frame indices.
    """
    if not len(frames):
        return "no annotated frame"
    oks = [consistent_frames(lit, boxes, present) for lit in lits]
    parts = []
    for phase, lit, ok in zip(("pre", "post"), lits, oks, strict=True):
        if ok.any():
            continue
        unmet = unmet_literals(lit, boxes, present, objects)
        if unmet:
            parts.append(f"no frame shows {' or '.join(unmet)} ({phase} label)")
        else:
            parts.append(f"no frame shows the {phase} label's box literals together")
    if parts:
        return "; ".join(parts)
    pre_at, post_at = (np.asarray(frames)[ok] for ok in oks)
    if span is not None:
        return (
            f"no pre frame at or before start {span[0]} (pre frames: {pre_at.tolist()}) or "
            f"no post frame at or after end {span[1]} (post frames: {post_at.tolist()})"
        )
    return (
        f"every frame consistent with the pre label ({pre_at.tolist()}) comes at or after every "
        f"frame consistent with the post label ({post_at.tolist()})"
    )
