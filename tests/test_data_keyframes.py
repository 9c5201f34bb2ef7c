"""Keyframe selection from box-decidable literals, checked against brute force."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from gp_jax.data import keyframes as kf

flags = st.lists(st.booleans(), min_size=0, max_size=14)


@settings(max_examples=300, deadline=None)
@given(flags, st.data(), st.integers(1, 4))
def test_selection_maximises_consistent_frames(pre, data, k):
    post = data.draw(st.lists(st.booleans(), min_size=len(pre), max_size=len(pre)))
    pre_ok, post_ok = np.array(pre, bool), np.array(post, bool)
    f = len(pre)
    scores = {
        b: pre_ok[:b].sum() + post_ok[b:].sum()
        for b in range(f + 1)
        if pre_ok[:b].any() and post_ok[b:].any()
    }
    b = kf.choose_boundary(pre_ok, post_ok)
    sel = kf.select_keyframes(pre_ok, post_ok, k)
    if not scores:
        assert b is None and sel is None
        return
    assert scores[b] == max(scores.values())
    ties = sorted(x for x, s in scores.items() if s == scores[b])
    assert b == ties[(len(ties) - 1) // 2]  # the middle of the tied range
    pre_idx, post_idx = sel
    assert 1 <= len(pre_idx) <= k and 1 <= len(post_idx) <= k
    assert pre_ok[pre_idx].all() and post_ok[post_idx].all()
    assert (pre_idx < b).all() and (post_idx >= b).all()
    np.testing.assert_array_equal(pre_idx, np.flatnonzero(pre_ok[:b])[:k])  # earliest
    np.testing.assert_array_equal(post_idx, (b + np.flatnonzero(post_ok[b:]))[-k:])  # latest


def test_uninformative_literals_take_both_ends():
    ok = np.ones(10, bool)
    pre, post = kf.select_keyframes(ok, ok, 3)
    assert pre.tolist() == [0, 1, 2] and post.tolist() == [7, 8, 9]


OBJECTS = ("hand", "a", "b")
PROPS = (
    "visible(hand)", "visible(a)", "visible(b)",
    "touching(hand, a)", "touching(hand, b)", "touching(a, b)", "in(a, b)",
)  # fmt: skip


@settings(max_examples=200, deadline=None)
@given(st.data())
def test_consistent_frames_match_the_literal_definitions(data):
    n, f = len(PROPS), data.draw(st.integers(1, 6))
    label = np.zeros((2, n), bool)
    for i in range(n):
        sign = data.draw(st.sampled_from([None, 0, 1]))
        if sign is not None:
            label[sign, i] = True
    coords = data.draw(
        st.lists(st.integers(0, 20), min_size=f * len(OBJECTS) * 4, max_size=f * len(OBJECTS) * 4)
    )
    boxes = np.array(coords, np.float32).reshape(f, len(OBJECTS), 4)
    boxes[..., 2:] = boxes[..., :2] + np.abs(boxes[..., 2:] - boxes[..., :2])
    present = np.array(
        data.draw(st.lists(st.booleans(), min_size=f * 3, max_size=f * 3)), bool
    ).reshape(f, 3)
    lits = kf.box_literals(PROPS, label, OBJECTS)
    got = kf.consistent_frames(lits, boxes, present)
    for t in range(f):
        ok = True
        for i, prop in enumerate(PROPS):
            name, args = kf.parse_proposition(prop)
            idx = [OBJECTS.index(a) for a in args]
            if name == "visible":
                ok &= not (label[0, i] and not present[t, idx[0]])
                ok &= not (label[1, i] and present[t, idx[0]])
            elif name == "touching" and label[0, i] and present[t, idx].all():
                a, b = boxes[t, idx[0]], boxes[t, idx[1]]
                apart = a[2] < b[0] or b[2] < a[0] or a[3] < b[1] or b[3] < a[1]
                ok &= not apart
        assert got[t] == ok


def test_negative_touching_and_other_predicates_decide_nothing():
    label = np.zeros((2, len(PROPS)), bool)
    label[1, PROPS.index("touching(hand, a)")] = True  # overlap does not prove touching
    label[0, PROPS.index("in(a, b)")] = True
    lits = kf.box_literals(PROPS, label, OBJECTS)
    assert lits.visible.size == lits.invisible.size == lits.touching.size == 0


def test_parse_proposition():
    assert kf.parse_proposition("touching(hand, a)") == ("touching", ("hand", "a"))
    assert kf.parse_proposition("handempty") == ("handempty", ())
