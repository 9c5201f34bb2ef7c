"""Box evidence: what boxes decide, the per-domain mappings, and their soundness."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gp_jax.envs import gridworld, twentybn
from gp_jax.envs.gridworld import render
from gp_jax.envs.gridworld.sampler import consistent_states
from gp_jax.pddl.consistent import most_likely_state
from gp_jax.pddl.evidence import BoxEvidence, box_evidence, gaps

SPEC = BoxEvidence(visible="visible", contact=("touching", "in"), margin=5.0)


@pytest.fixture(scope="module")
def tb():
    return twentybn.load_pddl()


def _literal(pddl, ev: np.ndarray, prop: str) -> bool | None:
    n = pddl.index(prop)
    return True if ev[0, n] else False if ev[1, n] else None


def test_gaps_are_the_larger_of_the_x_and_y_separation():
    boxes = np.array([[0, 0, 10, 10], [13, 0, 20, 10], [0, 30, 10, 40], [5, 5, 8, 8]], float)
    g = gaps(boxes)
    assert g[0, 1] == g[1, 0] == 3
    assert g[0, 2] == 20
    assert g[0, 3] < 0 and g[3, 0] < 0  # overlap
    assert g[1, 2] == 20


def test_visible_iff_a_box_and_contact_false_only_between_far_boxes(tb):
    objects = ["hand", "a", "b", "c"]
    boxes = np.array([[0, 0, 10, 10], [12, 0, 20, 10], [40, 0, 50, 10], [0, 0, 0, 0]], float)
    present = np.array([True, True, True, False])
    ev = box_evidence(tb, SPEC, objects, boxes, present)
    assert ev.shape == (2, tb.num_propositions) and not (ev[0] & ev[1]).any()
    for o, seen in zip(objects, present, strict=True):
        assert _literal(tb, ev, f"visible({o})") is bool(seen)
    # hand-a: 2 px apart (within the margin): undecided; hand-b and a-b: far apart.
    assert _literal(tb, ev, "touching(hand, a)") is None
    assert _literal(tb, ev, "touching(hand, b)") is False
    assert _literal(tb, ev, "touching(b, hand)") is False
    assert _literal(tb, ev, "in(b, hand)") is False
    assert _literal(tb, ev, "in(a, b)") is False
    # c has no box: nothing about its relations; predicates outside the spec: nothing.
    assert _literal(tb, ev, "touching(c, hand)") is None
    assert _literal(tb, ev, "on(a, b)") is None
    # Only the named objects get evidence.
    ev2 = box_evidence(tb, SPEC, ["a", "b"], boxes[1:3], present[1:3])
    assert _literal(tb, ev2, "visible(hand)") is None and _literal(tb, ev2, "in(a, b)") is False


def test_box_evidence_round_trips_through_json_and_refuses_bad_specs(tb):
    spec = twentybn.BOX_EVIDENCE
    assert BoxEvidence.from_dict(json.loads(json.dumps(spec.to_dict()))) == spec
    assert BoxEvidence.from_dict(BoxEvidence().to_dict()) == BoxEvidence()
    with pytest.raises(ValueError, match="unknown keys"):
        BoxEvidence.from_dict({"visible": "visible", "margins": 3})
    with pytest.raises(ValueError, match="margin"):
        BoxEvidence(margin=-1)
    with pytest.raises(ValueError, match="'seen', which domain 'twentybn' does not declare"):
        box_evidence(tb, BoxEvidence(visible="seen"), [], np.zeros((0, 4)), np.zeros(0, bool))
    with pytest.raises(ValueError, match="'touching' .* takes 2 arguments"):
        box_evidence(tb, BoxEvidence(visible="touching"), [], np.zeros((0, 4)), np.zeros(0, bool))
    with pytest.raises(ValueError, match="not objects of problem"):
        box_evidence(tb, SPEC, ["d"], np.zeros((1, 4)), np.ones(1, bool))
    with pytest.raises(ValueError, match=r"boxes \[2, 4\]"):
        box_evidence(tb, SPEC, ["a", "b"], np.zeros((3, 4)), np.ones(2, bool))


def test_the_domain_mappings_name_predicates_of_their_domains(tb):
    twentybn.BOX_EVIDENCE.check(tb)
    assert twentybn.BOX_EVIDENCE.visible == "visible"
    assert set(twentybn.BOX_EVIDENCE.contact) == {"touching", "in", "on", "attached"}
    gridworld.BOX_EVIDENCE.check(gridworld.load_pddl())
    assert gridworld.BOX_EVIDENCE.visible is None


@pytest.mark.parametrize("size", [64, 128])
def test_gridworld_box_evidence_is_sound_on_every_consistent_state(size):
    """Every consistent state's rendered boxes decide only literals true in that state, and
    decide many `in` literals (where things are not)."""
    pddl = gridworld.load_pddl()
    objects = list(render.DRAWN)
    present = np.ones(len(objects), dtype=bool)
    decided = 0
    states = consistent_states(pddl)
    for s in states:
        scene = render.layout([pddl.propositions[n] for n in np.flatnonzero(s)])
        boxes = np.array([render._px(scene.boxes[o], size / render.GRID) for o in objects])
        ev = box_evidence(pddl, gridworld.BOX_EVIDENCE, objects, boxes, present)
        assert s[ev[0]].all() and not s[ev[1]].any()
        decided += int(ev.sum())
    assert decided >= 10 * len(states)  # about 13 literals per state at 64 px


def test_box_evidence_feeds_the_decoder(tb):
    """Far boxes overrule a confident `touching`; the decoded state obeys the evidence."""
    probs = np.full(tb.num_propositions, 0.1)
    probs[tb.index("touching(a, b)")] = 0.99
    probs[tb.index("in(a, b)")] = 0.99
    boxes = np.array([[0, 0, 10, 10], [100, 0, 110, 10]], float)
    ev = box_evidence(tb, twentybn.BOX_EVIDENCE, ["a", "b"], boxes, np.ones(2, bool))
    state = most_likely_state(tb, probs, evidence=ev)
    assert not state[tb.index("touching(a, b)")] and not state[tb.index("in(a, b)")]
    assert state[tb.index("visible(a)")] and state[tb.index("visible(b)")]
    near = most_likely_state(tb, probs)
    assert near[tb.index("touching(a, b)")] and near[tb.index("in(a, b)")]
