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
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Sequence

import numpy as np

_PROP = re.compile(r"^([^()\s]+)(?:\((.*)\))?$")


def parse_proposition(prop: str) -> tuple[str, tuple[str, ...]]:
    """'touching(hand, a)' -> ('touching', ('hand', 'a')); 'name' -> ('name', ())."""
    m = _PROP.match(prop.strip())
    if not m:
        raise ValueError(f"cannot parse proposition {prop!r}")
    args = tuple(a.strip() for a in m[2].split(",")) if m[2] else ()
    return m[1], args


@dataclasses.dataclass(frozen=True)
class BoxLiterals:
    """Box-decidable literals of one phase label (object indices into the record objects).

    visible:     int32 [V]     objects that must have a box
    invisible:   int32 [V']    objects that must not have a box
    touching:    int32 [T, 2]  pairs whose boxes must not be disjoint (when both are present)
    """

    visible: np.ndarray
    invisible: np.ndarray
    touching: np.ndarray
    names: tuple[str, str] = ("visible", "touching")  # the visible and touching predicates


def box_literals(
    propositions: Sequence[str],
    phase_label: np.ndarray,
    objects: Sequence[str],
    visible_predicate: str = "visible",
    touching_predicate: str = "touching",
) -> BoxLiterals:
    """The box-decidable literals of a phase label `bool [2, N]` (pos, neg)."""
    col = {o: i for i, o in enumerate(objects)}
    pos, neg = np.asarray(phase_label[0], bool), np.asarray(phase_label[1], bool)
    vis, invis, touch = [], [], []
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
    return BoxLiterals(
        np.asarray(vis, np.int32),
        np.asarray(invis, np.int32),
        np.asarray(touch, np.int32).reshape(-1, 2),
        (visible_predicate, touching_predicate),
    )


def disjoint(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Boxes [..., 4] (x1 y1 x2 y2) that share no point -> bool [...]."""
    return (
        (a[..., 2] < b[..., 0])
        | (b[..., 2] < a[..., 0])
        | (a[..., 3] < b[..., 1])
        | (b[..., 3] < a[..., 1])
    )


def consistent_frames(lits: BoxLiterals, boxes: np.ndarray, present: np.ndarray) -> np.ndarray:
    """Frames that contradict none of `lits`.

    Args:
      boxes: float32 [F, O, 4]; present: bool [F, O].
    Returns:
      bool [F].
    """
    ok = np.ones(present.shape[0], bool)
    if lits.visible.size:
        ok &= present[:, lits.visible].all(axis=1)
    if lits.invisible.size:
        ok &= ~present[:, lits.invisible].any(axis=1)
    for x, y in lits.touching:
        both = present[:, x] & present[:, y]
        ok &= ~(both & disjoint(boxes[:, x], boxes[:, y]))
    return ok


def choose_boundary(pre_ok: np.ndarray, post_ok: np.ndarray) -> int | None:
    """The boundary b in [1, F - 1] described in the module docstring, or None."""
    pre_ok, post_ok = np.asarray(pre_ok, bool), np.asarray(post_ok, bool)
    f = pre_ok.shape[0]
    if f < 2:
        return None
    # before[b] = consistent pre frames in [0, b); after[b] = consistent post frames in [b, F)
    before = np.concatenate([[0], np.cumsum(pre_ok)])
    after = np.concatenate([np.cumsum(post_ok[::-1])[::-1], [0]])
    b = np.arange(f + 1)
    valid = (before >= 1) & (after >= 1)
    if not valid.any():
        return None
    score = np.where(valid, before + after, -1)
    best = b[score == score.max()]
    return int(best[(len(best) - 1) // 2])


def select_keyframes(
    pre_ok: np.ndarray, post_ok: np.ndarray, k: int
) -> tuple[np.ndarray, np.ndarray] | None:
    """Positions (into the F annotated frames) of up to k pre and k post keyframes, or None.

    Returns int arrays in time order: the earliest k consistent frames before the boundary
    and the latest k consistent frames after it.
    """
    b = choose_boundary(pre_ok, post_ok)
    if b is None:
        return None
    pre = np.flatnonzero(np.asarray(pre_ok[:b], bool))[:k]
    post = b + np.flatnonzero(np.asarray(post_ok[b:], bool))
    post = post[-k:] if k > 0 else post[:0]
    return pre.astype(np.int64), post.astype(np.int64)


def select_in_span(
    pre_ok: np.ndarray, post_ok: np.ndarray, frames: np.ndarray, span: tuple[int, int], k: int
) -> tuple[np.ndarray, np.ndarray] | None:
    """Like `select_keyframes`, with the action's boundaries given instead of chosen.

    Pre keyframes are the earliest k consistent frames at or before `span[0]`, post
    keyframes the latest k consistent frames at or after `span[1]`; `frames` int [F] are
    the video frame indices of the F annotated frames. None when a side has none.
    """
    frames = np.asarray(frames)
    start, end = span
    pre = np.flatnonzero(np.asarray(pre_ok, bool) & (frames <= start))[:k]
    post = np.flatnonzero(np.asarray(post_ok, bool) & (frames >= end))
    post = post[-k:] if k > 0 else post[:0]
    if not pre.size or not post.size:
        return None
    return pre.astype(np.int64), post.astype(np.int64)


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
