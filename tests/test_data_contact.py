"""The contact-aware keyframe rule on generated box tracks with a known approach, contact,
carry and release, and the first rule kept by name."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gp_jax.data import contact as ct
from gp_jax.data import keyframe_audit as kfa
from gp_jax.data import keyframes as kf

OBJECTS = ("hand", "a")
PROPS = ("visible(hand)", "visible(a)", "touching(hand, a)", "touching(a, hand)", "in(a, hand)")


def _track(n_free: int, n_approach: int, n_still: int, n_carry: int, n_release: int, n_away: int):
    """Boxes [F, 2, 4] of a hand that comes in, reaches a (its box overlaps a's a little
    while the fingers are on the way), grips it, carries it, lets go (its box lingers on a
    few frames) and leaves; and the true phase of every frame (0 free, 1 approach or release
    overlap, 2 contact at rest, 3 carried)."""
    boxes, phase = [], []
    a = np.array([100.0, 100, 140, 140])
    hand_at = lambda x: np.array([x, 95, x + 40, 145])  # noqa: E731
    for i in range(n_free):
        boxes.append((hand_at(10 + 5 * i), a.copy()))
        phase.append(0)
    for i in range(n_approach):  # corner of the hand box on a: 2-4 % of a's area
        boxes.append((hand_at(62 + i * 0.5), a.copy()))
        phase.append(1)
    for _ in range(n_still):  # fingers on a: deep overlap, a at rest
        boxes.append((hand_at(85), a.copy()))
        phase.append(2)
    for i in range(n_carry):  # a moves with the hand
        d = 12.0 * (i + 1)
        boxes.append((hand_at(85 + d), a + [d, 0, d, 0]))
        phase.append(3)
    end = a + [12.0 * n_carry, 0, 12.0 * n_carry, 0]
    for i in range(n_release):  # the hand's box leaves a's slowly: lingering overlap
        boxes.append((hand_at(end[0] - 38 - 0.5 * i), end.copy()))
        phase.append(1)
    for i in range(n_away):
        boxes.append((hand_at(end[0] - 80 - 10 * i), end.copy()))
        phase.append(0)
    return np.array(boxes, np.float32), np.ones((len(phase), 2), bool), np.array(phase)


def _label(pos: tuple[str, ...], neg: tuple[str, ...]) -> np.ndarray:
    lab = np.zeros((2, len(PROPS)), bool)
    for p in pos:
        lab[0, PROPS.index(p)] = True
    for p in neg:
        lab[1, PROPS.index(p)] = True
    return lab


HOLD = ("visible(hand)", "visible(a)", "touching(hand, a)", "touching(a, hand)", "in(a, hand)")
TOUCH = ("visible(hand)", "visible(a)", "touching(hand, a)", "touching(a, hand)")
FREE = ("touching(hand, a)", "touching(a, hand)", "in(a, hand)")


def _pick(pre: np.ndarray, post: np.ndarray, boxes, present, rule: kf.Rule, k: int = 3):
    lits = tuple(kf.box_literals(PROPS, lab, OBJECTS, rule=rule) for lab in (pre, post))
    return kf.select(lits, boxes, present, np.arange(len(boxes)), k)


tracks = st.tuples(
    st.integers(2, 6), st.integers(2, 5), st.integers(1, 6), st.integers(2, 6),
    st.integers(2, 5), st.integers(2, 6),
)  # fmt: skip


@settings(max_examples=150, deadline=None)
@given(tracks)
def test_lift_picks_the_grip_before_the_carry_and_free_frames_after(lengths):
    """pre: a held (in(a, hand)); post: a let go (not touching, not in). a is in the hand
    from the grip (fingers on a at rest) to the release, since it is carried in between."""
    boxes, present, phase = _track(*lengths)
    sel = _pick(_label(HOLD, ()), _label(("visible(hand)",), FREE), boxes, present, kf.Rule())
    assert sel is not None
    pre, post = sel
    assert np.isin(phase[pre], (2, 3)).all(), (phase, pre)
    assert phase[pre[0]] == 2, (phase, pre)  # held still on the table, before the lift
    assert (phase[post] == 0).all(), (phase, post)
    # the first rule takes approach frames for the same labels
    old_pre, _ = _pick(
        _label(HOLD, ()), _label(("visible(hand)",), FREE), boxes, present, kf.OVERLAP
    )
    assert (phase[old_pre] == 1).any()


@settings(max_examples=150, deadline=None)
@given(tracks)
def test_touch_picks_only_contact_frames_and_reach_picks_free_frames(lengths):
    """pre: the hand free of a; post: the hand on a (touching, not necessarily holding)."""
    boxes, present, phase = _track(*lengths)
    f = len(phase)
    last_contact = int(np.flatnonzero(phase >= 2).max())
    cut = slice(0, last_contact + 1)  # the video ends while the hand is on a
    pre_lab = _label(("visible(hand)", "visible(a)"), FREE)
    sel = _pick(pre_lab, _label(TOUCH, ()), boxes[cut], present[cut], kf.Rule())
    assert sel is not None and f > last_contact
    pre, post = sel
    assert (phase[pre] == 0).all(), (phase, pre)
    assert (phase[post] >= 2).all(), (phase, post)


def test_the_first_rule_by_name_is_the_first_rule():
    """`OVERLAP` gives the literals and frames the rule had before `contact` existed."""
    rng = np.random.default_rng(0)
    for _ in range(200):
        lab = rng.random((2, len(PROPS))) < 0.3
        lab[1] &= ~lab[0]
        lits = kf.box_literals(PROPS, lab, OBJECTS)  # the default is the first rule
        assert lits.contact.size == lits.held.size == lits.free.size == 0
        boxes = rng.uniform(0, 50, (8, 2, 4)).astype(np.float32)
        boxes[..., 2:] = boxes[..., :2] + rng.uniform(1, 30, (8, 2, 2))
        present = rng.random((8, 2)) < 0.8
        got = kf.consistent_frames(
            kf.box_literals(PROPS, lab, OBJECTS, rule=kf.OVERLAP), boxes, present
        )
        # the first rule's definition: visible literals, then positive touching not disjoint
        want = np.ones(8, bool)
        for i, prop in enumerate(PROPS):
            name, args = kf.parse_proposition(prop)
            idx = [OBJECTS.index(x) for x in args]
            if name == "visible":
                want &= ~(lab[0, i] & ~present[:, idx[0]]) & ~(lab[1, i] & present[:, idx[0]])
            elif name == "touching" and lab[0, i]:
                both = present[:, idx[0]] & present[:, idx[1]]
                want &= ~(both & kf.disjoint(boxes[:, idx[0]], boxes[:, idx[1]]))
        np.testing.assert_array_equal(got, want)


def test_rule_names_and_metadata():
    assert kf.OVERLAP.to_json() == {"name": "overlap"}
    meta = kf.Rule().to_json()
    assert meta["name"] == "contact" and meta["trim"] == ct.Evidence().trim
    with pytest.raises(ValueError, match="unknown keyframe rule 'nearest'"):
        kf.Rule("nearest")


def test_evidence_pieces():
    mask = np.array([0, 1, 1, 1, 1, 1, 1, 0, 1, 1, 0, 1], bool)
    # runs of 6, 2, 1: trim 2 leaves the middle 2 of the first, and the short runs whole
    assert ct.trimmed(mask, 2).astype(int).tolist() == [0, 0, 0, 1, 1, 0, 0, 0, 1, 1, 0, 1]
    assert ct.run_ids(mask).tolist() == [-1, 0, 0, 0, 0, 0, 0, -1, 1, 1, -1, 2]
    a = np.array([[0, 0, 10, 10]], np.float32)
    b = np.array([[5, 5, 25, 25]], np.float32)
    assert ct.overlap_ratio(a, b)[0] == pytest.approx(0.25)
    yes, no = np.array([True]), np.array([False])
    assert ct.free(a, b, no, yes)[0] and not ct.free(a, b, yes, yes)[0]
    assert ct.free(a, b + 20, yes, yes)[0] and not ct.free(a, b, yes, no)[0]


def test_a_thing_held_still_has_no_moves_with_evidence_and_the_audit_says_so():
    boxes, present, phase = _track(3, 2, 5, 0, 2, 3)  # gripped, never carried
    pre_lab, post_lab = _label(HOLD, ()), _label(("visible(hand)",), FREE)
    lits = tuple(
        kf.box_literals(PROPS, lab, OBJECTS, rule=kf.CONTACT) for lab in (pre_lab, post_lab)
    )
    assert kf.select(lits, boxes, present, np.arange(len(phase)), 2) is None
    why = kfa.explain(lits, boxes, present, OBJECTS)
    assert why == "pre: no frame shows a's box moving with the hand's"
    touch_only = kf.box_literals(PROPS, _label(TOUCH, ()), OBJECTS, rule=kf.CONTACT)
    assert kf.select((touch_only, lits[1]), boxes, present, np.arange(len(phase)), 2) is not None
    assert kfa.evidence_of(lits[0], OBJECTS) == [
        "visible(hand)",
        "visible(a)",
        "contact(hand, a)",
        "moves-with(a, hand)",
    ]


def _held_by_definition(hand, thing, hp, tp, ev):
    """`held` frame by frame as the module docstring states it."""
    ov = hp & tp & ~kf.disjoint(hand, thing)
    runs = ct.run_ids(ov)
    centre = lambda b: np.array([(b[0] + b[2]) / 2, (b[1] + b[3]) / 2], float)  # noqa: E731
    out = np.zeros(len(ov), bool)
    for t in np.flatnonzero(ov):
        diag = np.hypot(thing[t, 2] - thing[t, 0], thing[t, 3] - thing[t, 1])
        for s in range(max(0, t - ev.window), t):
            dt, dh = centre(thing[t]) - centre(thing[s]), centre(hand[t]) - centre(hand[s])
            if runs[s] == runs[t] and np.hypot(*dt) >= ev.min_motion * max(diag, 1e-6):
                out[t] |= dt @ dh >= 0.5 * (dt @ dt)
    return out


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 24), st.integers(0, 4), st.integers(0, 2**31 - 1))
def test_held_and_trimmed_match_their_frame_by_frame_definitions(f, window, seed):
    rng = np.random.default_rng(seed)
    centre = np.cumsum(rng.normal(0, 6, (f, 2, 2)), axis=0) + 60  # hand, thing drifting
    centre[:, 1] += rng.normal(0, 2, (f, 2)) * rng.integers(0, 2)  # thing carried or not
    size = rng.uniform(5, 40, (1, 2, 2))
    boxes = np.concatenate([centre - size / 2, centre + size / 2], axis=-1).astype(np.float32)
    present = rng.random((f, 2)) < 0.9
    ev = ct.Evidence(window=window)
    args = (boxes[:, 0], boxes[:, 1], present[:, 0], present[:, 1])
    np.testing.assert_array_equal(ct.held(*args, ev), _held_by_definition(*args, ev))
    hand = ct.HandEvidence(boxes, present, ev)
    np.testing.assert_array_equal(hand.contact(0, 1), ct.contact(*args, ev))
    np.testing.assert_array_equal(hand.held(0, 1), ct.held(*args, ev))
    mask, trim = rng.random(f) < 0.6, int(rng.integers(0, 4))
    want = np.zeros(f, bool)
    for r in range(int(ct.run_ids(mask).max(initial=-1)) + 1):
        idx = np.flatnonzero(ct.run_ids(mask) == r)
        m = min(trim, (len(idx) - 1) // 2)
        want[idx[m : len(idx) - m]] = True
    np.testing.assert_array_equal(ct.trimmed(mask, trim), want)


def _carry_then_hold(n_still: int, n_carry: int, n_hold: int):
    """Boxes [F, 3, 4] (hand, a, b): the hand grips a at rest, carries it over b, holds it
    there still, lets go (a drops onto b) and leaves; and each frame's phase (2 gripped at
    rest, 3 carried, 4 held still over b, 0 let go)."""
    a, b = np.array([100.0, 100, 140, 140]), np.array([300.0, 150, 360, 190])
    hand_on = lambda box: box + [-5, -5, 5, 5]  # noqa: E731
    boxes, phase = [], []
    for _ in range(n_still):
        boxes.append((hand_on(a), a, b))
        phase.append(2)
    for i in range(n_carry):
        d = (i + 1) / n_carry * np.array([210.0, -60, 210, -60])
        boxes.append((hand_on(a + d), a + d, b))
        phase.append(3)
    over = a + [210.0, -60, 210, -60]
    for _ in range(n_hold):
        boxes.append((hand_on(over), over, b))
        phase.append(4)
    dropped = over + [0, 75, 0, 75]  # on b
    for i in range(4):
        boxes.append((hand_on(over) + [0, -80 - 20 * i, 0, -80 - 20 * i], dropped, b))
        phase.append(0)
    return np.array(boxes, np.float32), np.ones((len(phase), 3), bool), np.array(phase)


@settings(max_examples=60, deadline=None)
@given(st.integers(4, 6), st.integers(3, 6), st.integers(4, 8))
def test_a_thing_is_in_the_hand_from_the_grip_to_the_release(n_still, n_carry, n_hold):
    boxes, present, phase = _carry_then_hold(n_still, n_carry, n_hold)
    args = (boxes[:, 0], boxes[:, 1], present[:, 0], present[:, 1])
    moved, grip = ct.held(*args), ct.gripped(*args)
    # held still: no joint motion (past the window that still sees the carry)
    assert not moved[phase == 2].any() and not moved[np.flatnonzero(phase == 4)[3:]].any()
    want = np.isin(phase, (2, 3, 4)) & ct.trimmed(np.isin(phase, (2, 3, 4)), 2)
    assert (grip[want]).all() and not grip[phase == 0].any()
    # held before and after (stretching, tearing): the post frames are the hold at the end
    objects, props = ("hand", "a", "b"), (*PROPS, "above(a, b)", "touching(a, b)")
    held_label = np.zeros((2, len(props)), bool)
    held_label[0, [props.index(p) for p in HOLD]] = True
    lits = kf.box_literals(props, held_label, objects, rule=kf.CONTACT)
    assert not lits.late
    pre, post = kf.select((lits, lits), boxes, present, np.arange(len(phase)), 2)
    assert (phase[pre] == 2).all() and (phase[post] == 4).all()
    # a held thing the label places over b (dropping onto b): the pre frames are the
    # latest before the release, with a over b, not the grip where it was picked up
    over = held_label.copy()
    over[0, props.index("above(a, b)")] = True
    let_go = np.zeros_like(held_label)
    let_go[0, props.index("touching(a, b)")] = True
    let_go[1, [props.index(p) for p in FREE]] = True
    pre_lits, post_lits = (
        kf.box_literals(props, x, objects, rule=kf.CONTACT) for x in (over, let_go)
    )
    assert pre_lits.late
    pre, post = kf.select((pre_lits, post_lits), boxes, present, np.arange(len(phase)), 2)
    assert (phase[pre] == 4).all() and (phase[post] == 0).all()
