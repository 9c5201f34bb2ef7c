"""Box evidence for the hand literals: contact, holding, and being free of the hand.

2-D box overlap starts before contact (the hand's box meets a thing's while the fingers are
still on the way) and lasts a few frames after the release, so bare overlap is no evidence
that the hand touches the thing (`docs/keyframes.md` argues the design from real clips).
These pure functions turn the boxes of a hand and a thing over the F annotated frames of a
video into per-frame evidence:

* `contact`: the frame lies in a run of overlapping frames, not among the run's first or last
  `trim` frames (a short run keeps at least its middle frame), and the overlap covers at least
  `min_overlap` of the smaller box; or the thing's box has moved with the hand's (`held`).
* `held`: the thing's box has moved with the hand's: from some frame at most `window`
  frames earlier in the same overlap run, the thing's centre moved by at least `min_motion`
  of its box diagonal, and the hand's centre moved along (its displacement projected on the
  thing's is at least half the thing's).
* `gripped`: the contact frames of an overlap run in which the thing's box moves with the
  hand's at some frame: a thing is in the hand from the grip to the release, held still
  before and after it is carried as much as while it moves.
* `free`: the hand has no box, or its box is disjoint from the thing's.

Boxes are `x1 y1 x2 y2`; a box with x2 < x1 never occurs (readers reject it).
"""

from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True)
class Evidence:
    """Parameters of the contact evidence (see the module docstring)."""

    min_overlap: float = 0.5  # intersection / area of the smaller box
    trim: int = 2  # frames skipped at each end of an overlap run
    window: int = 3  # frames before t searched for joint motion
    min_motion: float = 0.1  # thing's centre displacement / its box diagonal


def _disjoint(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return (
        (a[..., 2] < b[..., 0])
        | (b[..., 2] < a[..., 0])
        | (a[..., 3] < b[..., 1])
        | (b[..., 3] < a[..., 1])
    )


def overlap_ratio(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Intersection area over the smaller box's area, boxes [..., 4] -> float [...]."""
    w = np.minimum(a[..., 2], b[..., 2]) - np.maximum(a[..., 0], b[..., 0])
    h = np.minimum(a[..., 3], b[..., 3]) - np.maximum(a[..., 1], b[..., 1])
    inter = np.clip(w, 0, None) * np.clip(h, 0, None)
    area = lambda x: (x[..., 2] - x[..., 0]) * (x[..., 3] - x[..., 1])  # noqa: E731
    small = np.minimum(area(a), area(b))
    return np.where(small > 0, inter / np.where(small > 0, small, 1.0), 0.0)


def overlapping(hand: np.ndarray, thing: np.ndarray, hp: np.ndarray, tp: np.ndarray) -> np.ndarray:
    """Frames where both boxes are present and share a point: [F, 4] x2, [F] x2 -> bool [F]."""
    return np.asarray(hp, bool) & np.asarray(tp, bool) & ~_disjoint(hand, thing)


def run_ids(mask: np.ndarray) -> np.ndarray:
    """Label of the run of True frames each frame is in (-1 outside runs): bool [F] -> int [F]."""
    mask = np.asarray(mask, bool)
    starts = mask & ~np.concatenate([[False], mask[:-1]])
    ids = np.cumsum(starts) - 1
    return np.where(mask, ids, -1)


def trimmed(mask: np.ndarray, trim: int) -> np.ndarray:
    """`mask` without the first and last `trim` frames of each run; a run of n frames keeps
    at least its middle frame(s) (trim is cut to (n - 1) // 2). bool [F] -> bool [F]."""
    mask = np.asarray(mask, bool)
    return _trimmed(mask, run_ids(mask), trim)


def _trimmed(mask: np.ndarray, ids: np.ndarray, trim: int) -> np.ndarray:
    if not mask.any():
        return np.zeros_like(mask)
    starts = np.flatnonzero(mask & ~np.concatenate([[False], mask[:-1]]))
    ends = np.flatnonzero(mask & ~np.concatenate([mask[1:], [False]]))  # last frame of a run
    run = np.maximum(ids, 0)
    pos, length = np.arange(mask.shape[0]) - starts[run], (ends - starts + 1)[run]
    m = np.minimum(int(trim), (length - 1) // 2)
    return mask & (pos >= m) & (pos < length - m)


def _centres(b: np.ndarray) -> np.ndarray:
    return (b[:, :2] + b[:, 2:]) / 2


def _moved_with(
    ov: np.ndarray, ids: np.ndarray, hand: np.ndarray, thing: np.ndarray, ev: Evidence
) -> np.ndarray:
    """`held` from the overlap frames `ov` [F] and their run ids [F]."""
    ch, ct = _centres(np.asarray(hand, float)), _centres(np.asarray(thing, float))
    diag = np.hypot(thing[:, 2] - thing[:, 0], thing[:, 3] - thing[:, 1])
    need = ev.min_motion * np.maximum(diag, 1e-6)  # [F]: the motion that counts at t
    f, w = ov.shape[0], min(ev.window, ov.shape[0] - 1)
    if w < 1:
        return np.zeros(f, bool)
    # only earlier frames s = t - d (d = 1..w): that x moves after t says nothing of t
    t = np.arange(f)
    s = t - np.arange(1, w + 1)[:, None]  # [W, F]
    valid = s >= 0
    s = np.where(valid, s, 0)
    dt, dh = ct - ct[s], ch - ch[s]  # [W, F, 2]
    moved = np.hypot(dt[..., 0], dt[..., 1]) >= need
    # the hand went along: at least half x's displacement, in x's direction
    along = dt[..., 0] * dh[..., 0] + dt[..., 1] * dh[..., 1] >= 0.5 * (
        dt[..., 0] * dt[..., 0] + dt[..., 1] * dt[..., 1]
    )
    return ov & (valid & (ids[s] == ids) & moved & along).any(axis=0)


def hand_evidence(
    hand: np.ndarray, thing: np.ndarray, hp: np.ndarray, tp: np.ndarray, ev: Evidence = Evidence()
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(`held`, `contact`, `gripped`) of one hand and thing, each bool [F] (they share the
    overlap runs). Args: hand, thing float [F, 4]; hp, tp bool [F] (box present)."""
    ov = overlapping(hand, thing, hp, tp)
    ids = run_ids(ov)
    moved = _moved_with(ov, ids, hand, thing, ev)
    deep = ov & (overlap_ratio(np.asarray(hand, float), np.asarray(thing, float)) >= ev.min_overlap)
    touch = (_trimmed(ov, ids, ev.trim) & deep) | moved
    carried = np.zeros(int(ids.max(initial=-1)) + 2, bool)  # per run id; the last is id -1
    carried[ids[moved]] = True
    return moved, touch, touch & carried[ids]


def held(
    hand: np.ndarray, thing: np.ndarray, hp: np.ndarray, tp: np.ndarray, ev: Evidence = Evidence()
) -> np.ndarray:
    """Frames where the thing's box moves with the hand's (module docstring). bool [F]."""
    return hand_evidence(hand, thing, hp, tp, ev)[0]


def contact(
    hand: np.ndarray, thing: np.ndarray, hp: np.ndarray, tp: np.ndarray, ev: Evidence = Evidence()
) -> np.ndarray:
    """Frames with evidence that the hand touches the thing (module docstring). bool [F]."""
    return hand_evidence(hand, thing, hp, tp, ev)[1]


def gripped(
    hand: np.ndarray, thing: np.ndarray, hp: np.ndarray, tp: np.ndarray, ev: Evidence = Evidence()
) -> np.ndarray:
    """Frames where the thing is in the hand (module docstring). bool [F]."""
    return hand_evidence(hand, thing, hp, tp, ev)[2]


class HandEvidence:
    """`hand_evidence` of one video's boxes for each (hand, thing) pair, computed once (a
    video's pre and post labels ask for the same pairs).

    Args: boxes float [F, O, 4], present bool [F, O]; pairs are object indices.
    """

    def __init__(self, boxes: np.ndarray, present: np.ndarray, ev: Evidence = Evidence()):
        self.boxes, self.present, self.ev = boxes, present, ev
        self._pairs: dict[tuple[int, int], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    def _get(self, h: int, x: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if (h, x) not in self._pairs:
            b, p = self.boxes, self.present
            self._pairs[h, x] = hand_evidence(b[:, h], b[:, x], p[:, h], p[:, x], self.ev)
        return self._pairs[h, x]

    def held(self, h: int, x: int) -> np.ndarray:
        """`held` of hand h and thing x, bool [F]."""
        return self._get(h, x)[0]

    def contact(self, h: int, x: int) -> np.ndarray:
        """`contact` of hand h and thing x, bool [F]."""
        return self._get(h, x)[1]

    def gripped(self, h: int, x: int) -> np.ndarray:
        """`gripped` of hand h and thing x, bool [F]."""
        return self._get(h, x)[2]


def free(hand: np.ndarray, thing: np.ndarray, hp: np.ndarray, tp: np.ndarray) -> np.ndarray:
    """Frames where the hand has no box, or a box disjoint from the thing's. bool [F]."""
    hp, tp = np.asarray(hp, bool), np.asarray(tp, bool)
    return ~hp | (tp & _disjoint(hand, thing))
