"""The 20BN PDDL domain: counts, action table agreement, and labels of chosen actions."""

import time
from pathlib import Path

import pytest

from gp_jax.envs import twentybn
from gp_jax.envs.twentybn import audit, templates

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
    assert {"touching(a, b)", "touching(b, a)"} <= post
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
    pre, _ = _labels(pddl, "pour-into(a, b)")
    assert {"is-fluid(a)", "not is-holdable(a)", "not in(a, hand)", "not is-rigid(a)"} <= pre


def test_camera_motion_is_about_visibility_and_place_in_the_frame(pddl):
    pre, post = _labels(pddl, "approach-with-camera(a)")
    assert {"visible(a)", "not close(a)", "not visible(hand)"} <= pre
    assert {"close(a)", "not far(a)", "visible(a)"} <= post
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
