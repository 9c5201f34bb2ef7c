"""The 20BN PDDL domain: counts, action table agreement, and labels of chosen actions."""

import time
from pathlib import Path

import numpy as np
import pytest

from gp_jax.envs import twentybn
from gp_jax.envs.twentybn import audit, doubtful, templates
from gp_jax.pddl import Pddl, PddlError

PAPER_PREDICATES = [
    "is-bendable",
    "is-fluid",
    "is-holdable",
    "is-rigid",
    "is-tearable",
    "above",
    "attached",
    "behind",
    "broken",
    "close",
    "closed",
    "deformed",
    "empty",
    "far",
    "fits",
    "folded",
    "has-hole",
    "high",
    "in",
    "infront",
    "left",
    "low",
    "nextto",
    "on",
    "onsurface",
    "open",
    "right",
    "stacked",
    "stretched",
    "torn",
    "touching",
    "twisted",
    "under",
    "upright",
    "visible",
]
BINARY = {
    "above",
    "attached",
    "behind",
    "fits",
    "in",
    "infront",
    "nextto",
    "on",
    "touching",
    "under",
}
DOC = Path(__file__).resolve().parents[1] / "docs" / "twentybn-labels.md"
JUDGEMENT = Path(__file__).resolve().parents[1] / "docs" / "twentybn-label-judgement.md"


@pytest.fixture(scope="module")
def pddl():
    return twentybn.load_pddl()


def _labels(pddl, call):
    lab = pddl.labels(call)
    return set(pddl.format_literals(lab.pre)), set(pddl.format_literals(lab.post))


def test_predicates_and_propositions_match_the_paper(pddl):
    assert pddl.objects == ("hand", "a", "b", "c")
    assert sorted(pddl.predicates) == sorted(PAPER_PREDICATES)
    assert {p for p in pddl.predicates if pddl.arity(p) == 2} == BINARY
    assert pddl.num_propositions == 151
    assert all(pddl.is_of_type(o, "sth") for o in ("a", "b", "c"))
    assert not pddl.is_of_type("hand", "sth")


def test_hand_takes_only_the_predicates_where_it_makes_sense(pddl):
    with_hand = {
        pddl.proposition_parts(n)[0] for n in range(151) if "hand" in pddl.proposition_parts(n)[1]
    }
    assert with_hand == {
        "in",
        "touching",
        "visible",
        "close",
        "far",
        "high",
        "low",
        "left",
        "right",
    }
    for prop in ("in(a, hand)", "touching(hand, a)", "visible(hand)", "left(hand)"):
        pddl.index(prop)
    for prop in ("open(hand)", "in(hand, a)", "on(a, hand)", "is-holdable(hand)"):
        with pytest.raises(KeyError):
            pddl.index(prop)


def test_static_properties_are_static(pddl):
    for p in ("is-bendable", "is-fluid", "is-holdable", "is-rigid", "is-tearable"):
        assert pddl.static[pddl.index(f"{p}(a)")]
    assert not pddl.static[pddl.index("in(a, b)")]
    assert not pddl.static[pddl.index("visible(a)")]


def test_one_action_per_template_with_one_parameter_per_slot(pddl):
    assert set(pddl.actions) == set(templates.ACTIONS.values())
    for tid, name in templates.ACTIONS.items():
        params = pddl.actions[name].parameters
        assert len(params) == templates.arity(tid), name
        assert [var for var, _ in params] == ["?a", "?b", "?c"][: len(params)], name
        assert all(types == ("sth",) for _, types in params), name


def test_every_template_call_is_a_ground_action(pddl):
    calls = set(pddl.action_calls())
    for tid in templates.ACTIONS:
        assert templates.call_of(tid) in calls
    # Repeated objects are never a call (every multi-slot action says so).
    assert "put-into(a, a)" not in calls


def test_put_into_labels(pddl):
    pre, post = _labels(pddl, "put-into(a, b)")
    assert {"in(a, hand)", "not in(a, b)", "touching(a, hand)", "touching(hand, a)"} <= pre
    assert {"in(a, b)", "not in(a, hand)", "touching(a, b)", "touching(b, a)"} <= post
    assert "not touching(a, hand)" in post
    # Static: known before and after; volatile visible is not carried over.
    assert "is-holdable(a)" in pre and "is-holdable(a)" in post
    assert "visible(a)" in pre
    assert "visible(a)" not in post and "not visible(a)" not in post


def test_pretending_to_put_into_leaves_it_out(pddl):
    pre, post = _labels(pddl, "pretend-put-into(a, b)")
    assert {"in(a, hand)", "not in(a, b)"} <= pre
    assert {"in(a, hand)", "not in(a, b)"} <= post


def test_opening_and_closing(pddl):
    pre, post = _labels(pddl, "open(a)")
    assert {"closed(a)", "not open(a)"} <= pre
    assert {"open(a)", "not closed(a)"} <= post
    pre, post = _labels(pddl, "close(a)")
    assert {"open(a)", "not closed(a)"} <= pre
    assert {"closed(a)", "not open(a)"} <= post
    pre, post = _labels(pddl, "pretend-open(a)")
    assert "closed(a)" in pre and "closed(a)" in post


def test_touching_is_symmetric_and_in_implies_touching(pddl):
    pre, post = _labels(pddl, "move-collide(a, b)")
    assert {"not touching(a, b)", "not touching(b, a)", "not in(a, b)", "not in(b, a)"} <= pre
    # they may bounce apart: touching is unknown after, neither is in or on the other
    assert not {"touching(a, b)", "not touching(a, b)"} & post
    assert {"not in(a, b)", "not in(b, a)", "not on(a, b)", "not on(b, a)"} <= post
    _, post = _labels(pddl, "attach-to(a, b)")
    assert {"attached(a, b)", "attached(b, a)", "touching(a, b)", "touching(b, a)"} <= post
    pre, _ = _labels(pddl, "show-inside(a, b)")
    assert {"in(a, b)", "touching(a, b)", "touching(b, a)", "not in(b, a)", "fits(a, b)"} <= pre


def test_on_implies_above_and_touching(pddl):
    _, post = _labels(pddl, "put-onto(a, b)")
    assert {"on(a, b)", "above(a, b)", "under(b, a)", "touching(a, b)", "not above(b, a)"} <= post


def test_opposites_and_static_implications(pddl):
    _, post = _labels(pddl, "pull-left-to-right(a)")
    assert {"right(a)", "not left(a)", "right(hand)", "not left(hand)"} <= post
    pre, post = _labels(pddl, "tear-into-two(a)")
    assert "torn(a)" in post and "is-tearable(a)" in pre and "not is-rigid(a)" in pre
    _, post = _labels(pddl, "fold(a)")
    assert {"folded(a)", "is-bendable(a)", "not is-rigid(a)"} <= post
    pre, _ = _labels(pddl, "pour-onto(a, b)")
    assert {"is-fluid(a)", "not is-holdable(a)", "not in(a, hand)", "not is-rigid(a)"} <= pre
    # what is poured into b is often grains or pieces: shapeless, not said to be a fluid
    pre, _ = _labels(pddl, "pour-into(a, b)")
    assert {"not is-holdable(a)", "not in(a, hand)", "not is-rigid(a)"} <= pre
    assert not {"is-fluid(a)", "not is-fluid(a)"} & pre


def test_camera_motion_is_about_visibility_and_place_in_the_frame(pddl):
    pre, post = _labels(pddl, "approach-with-camera(a)")
    assert {"visible(a)", "not close(a)"} <= pre
    assert {"close(a)", "not far(a)", "visible(a)"} <= post
    # a hand is in view in some camera-motion videos
    assert not {"visible(hand)", "not visible(hand)"} & (pre | post)
    pre, post = _labels(pddl, "turn-camera-left(a)")
    assert "not right(a)" in pre and "not left(a)" in post


def test_every_action_labels_something_and_no_precondition_conflicts(pddl):
    result = audit.audit(pddl)
    assert len(result.actions) == 172
    assert result.problems() == []
    assert all(a.pre and a.post for a in result.actions)
    assert result.num_propositions == 151


def test_parse_and_labels_of_all_actions_are_fast():
    # Loose regression bound; the audit command prints the real figure.
    start = time.perf_counter()
    fresh = twentybn.load_pddl()
    for tid in templates.ACTIONS:
        fresh.partial_states(templates.call_of(tid))
    assert time.perf_counter() - start < 10.0


def test_generated_document_is_up_to_date(pddl):
    expected = audit.render_markdown(audit.audit(pddl))
    assert DOC.read_text(encoding="utf-8") == expected, (
        "docs/twentybn-labels.md is stale: run python -m gp_jax.envs.twentybn.audit"
    )


def test_audit_command_writes_the_document(tmp_path, capsys):
    out = tmp_path / "labels.md"
    assert audit.main(["--out", str(out)]) == 0
    text = out.read_text(encoding="utf-8")
    assert "| propositions | 151 | 151 |" in text
    assert "### 106 Putting [something] into [something]" in text
    assert "172 actions" in capsys.readouterr().out


# The literals judged wrong in real videos (template id, phase, literal); none may be labelled.
JUDGED_WRONG = [
    (3, "pre", "not is-rigid(a)"),
    (3, "post", "not is-rigid(a)"),
    (6, "post", "not visible(a)"),
    (12, "post", "not onsurface(a)"),
    (62, "post", "not in(a, b)"),
    (62, "post", "not touching(a, b)"),
    (63, "pre", "not onsurface(a)"),
    (63, "post", "not onsurface(a)"),
    (85, "post", "not infront(a, b)"),
    (85, "post", "not behind(b, a)"),
    (110, "post", "onsurface(a)"),
    (118, "post", "not on(b, a)"),
    (138, "post", "not onsurface(a)"),
    (147, "post", "not above(a, b)"),
    (147, "post", "not under(b, a)"),
    (161, "post", "in(a, hand)"),
    (161, "post", "touching(a, hand)"),
    (170, "pre", "is-bendable(a)"),
    (170, "post", "not is-rigid(a)"),
    (171, "pre", "not visible(a)"),
    (173, "pre", "not onsurface(a)"),
]


@pytest.mark.parametrize("tid, phase, literal", JUDGED_WRONG)
def test_literals_judged_wrong_in_real_videos_are_not_labelled(pddl, tid, phase, literal):
    pre, post = _labels(pddl, templates.call_of(tid))
    assert literal not in (pre if phase == "pre" else post)


def test_domain_uses_the_stated_frame_rule_with_derived_converses(pddl):
    assert pddl.frame == "stated"
    assert set(pddl.derived) == {"empty", "under", "infront"}
    assert not any(
        pddl.proposition_parts(n)[0] in pddl.derived for n in np.flatnonzero(pddl.static)
    )


def test_taking_one_thing_out_says_nothing_of_the_container_being_empty(pddl):
    pre, post = _labels(pddl, "take-out-of(a, b)")
    assert {"in(a, b)", "not empty(b)"} <= pre
    assert "in(a, hand)" in post
    assert not {"empty(b)", "not empty(b)"} & post
    # where a is held after it left b is free: no relation to b is carried
    assert not {"not above(a, b)", "not behind(a, b)", "not nextto(a, b)"} & post


def test_spatial_relations_exclude_each_other(pddl):
    _, post = _labels(pddl, "put-behind(a, b)")
    assert {"behind(a, b)", "infront(b, a)", "not above(a, b)", "not nextto(a, b)"} <= post
    assert {"not in(a, b)", "not on(a, b)", "not behind(b, a)"} <= post


def test_oneof_leaves_a_partial_pour_unknown(pddl):
    pre, post = _labels(pddl, "pour-out-of(a, b)")
    assert "in(a, b)" in pre
    assert not {"in(a, b)", "not in(a, b)"} & post
    with pytest.raises(PddlError, match="oneof"):
        pddl.apply(np.zeros(pddl.num_propositions, bool), "pour-out-of(a, b)")


def test_labels_over_own_objects_are_counted_per_action(pddl):
    result = audit.audit(pddl)
    # over the template's own objects the count is smaller than over all objects
    assert 0 < result.mean_own_per_action < result.mean_per_action
    # the open-world domain labels at least 29.5 literals per action over its own objects
    assert result.mean_own_per_action >= 29.5
    own = result.own_per_predicate()
    assert abs(sum(p + q for p, q in own.values()) - result.mean_own_per_action) < 1e-9
    move = next(a for a in result.actions if a.call == "move-together(a, b)")
    assert all("c" not in lit.split("(", 1)[1] for lit in move.own_pre + move.own_post)


# Classes D, E and F of docs/twentybn-label-judgement.md: after pulling a onto b the hand may
# still grip a (a held thing is on nothing), a camera turn moves the thing toward one side of
# the frame (where it was is not carried over), and a thing that falls lands on the floor or a
# table (onsurface is not known false).
LEFT_OPEN = [
    (88, "in(a, hand)"),
    (88, "on(a, b)"),
    (165, "high(a)"),
    (166, "right(a)"),
    (167, "left(a)"),
    (168, "low(a)"),
    (34, "onsurface(a)"),
    (99, "onsurface(a)"),
]


@pytest.mark.parametrize("tid, prop", LEFT_OPEN)
def test_pull_onto_turns_and_falls_leave_what_they_leave_open_unknown(pddl, tid, prop):
    pre, post = _labels(pddl, templates.call_of(tid))
    assert not {prop, f"not {prop}"} & post
    if tid == 88:  # released or still held, a is over b and touches it
        assert {"above(a, b)", "touching(a, b)", "not in(a, b)", "touching(hand, a)"} <= post
    if tid >= 165:  # before the turn it is not on that side; no hand in view (it holds the camera)
        assert f"not {prop}" in pre and "visible(a)" in post and "not visible(hand)" in post


# The doubtful "other" literals of docs/twentybn-label-judgement.md (classes G-P): each has an
# argument, and the arguments hold against the domain's labels.
def test_every_judged_doubtful_other_literal_has_an_argument():
    judged = doubtful.judged_other(JUDGEMENT.read_text(encoding="utf-8"))
    assert len(judged) == 46  # the Totals row "other": 46 doubtful
    argued = [lit for lit, _ in doubtful.load().literals]
    assert sorted(argued) == sorted(judged)


def _own_labels(pddl: Pddl) -> dict[int, tuple[set[str], set[str]]]:
    return {a.template_id: (set(a.own_pre), set(a.own_post)) for a in audit.audit(pddl).actions}


def test_arguments_of_the_doubtful_other_literals_hold(pddl):
    args = doubtful.load()
    assert {c.verdict for c in args.classes} == {doubtful.KEPT, doubtful.MENDED}
    assert doubtful.problems(args, _own_labels(pddl)) == []
    text = audit.render_markdown(audit.audit(pddl))
    assert (
        "| 157 | Tilting [something] with [something] on it until it falls off | after | " in text
    )


def test_the_check_fails_where_a_kept_literal_is_gone_or_a_mended_one_is_back(pddl):
    args = doubtful.load()
    labels = _own_labels(pddl)
    labels[10][0].discard("above(a, b)")  # kept (class G)
    labels[157][1].add("upright(a)")  # mended (class O): labelled the other way
    found = doubtful.problems(args, labels)
    assert len(found) == 2
    assert "10 before above(a, b): argued as kept" in found[0]
    assert "157 after not upright(a): mended" in found[1]
    unknown = doubtful.Arguments(args.classes, (((10, "before", "above(a, b)"), "Z"),))
    assert any("no class 'Z'" in p for p in doubtful.problems(unknown, labels))


def test_a_slope_or_a_lifted_surface_is_a_thing_not_the_table(pddl):
    pre, post = _labels(pddl, "let-roll-down(a)")
    assert "onsurface(a)" not in pre and "onsurface(a)" in post  # rolled to the slope's foot
    for call in ("lift-surface-no-slide(a)", "lift-surface-slide(a)"):
        pre, post = _labels(pddl, call)
        assert not {"onsurface(a)", "not onsurface(a)"} & (pre | post)
    for call in ("put-onto-slanted-no-glide(a)", "put-onto-slanted-stay(a)"):
        assert not {"onsurface(a)", "not onsurface(a)"} & _labels(pddl, call)[1]


def test_class_literals_that_the_objects_used_contradict_are_not_labelled(pddl):
    for call in ("pour-into(a, b)", "pour-out-of(a, b)", "sprinkle-onto(a, b)"):
        pre, post = _labels(pddl, call)
        assert not {"is-fluid(a)", "not is-fluid(a)"} & (pre | post)
        assert {"not is-bendable(a)", "not deformed(a)", "not attached(a, b)"} <= pre
    pre, post = _labels(pddl, "pour-out-of(a, b)")  # crayons, beads, utensils
    assert not {"not is-holdable(a)", "not is-rigid(a)"} & (pre | post)
    pre, post = _labels(pddl, "deflect-from(a, b)")  # walls, floors, furniture
    assert "is-holdable(a)" in pre and "is-holdable(b)" not in pre | post
    pre, post = _labels(pddl, "pretend-tear(a)")  # paper in a third of the clips
    assert not {"is-tearable(a)", "not is-tearable(a)"} & (pre | post)
    assert "not torn(a)" in pre and "not torn(a)" in post


def test_pulling_out_starts_before_the_grip(pddl):
    pre, post = _labels(pddl, "pull-out-of(a, b)")
    assert {"in(a, b)", "not in(a, hand)", "visible(hand)"} <= pre
    assert not {"touching(hand, a)", "not touching(hand, a)"} & pre
    assert {"in(a, hand)", "not in(a, b)"} <= post
