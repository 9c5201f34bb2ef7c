"""The SSv2 template table: every class id mapped or excluded, records -> calls (no parser needed)."""

import json
import re
from pathlib import Path

import pytest

from gp_jax.envs.twentybn import templates

LABELS_PATH = Path(templates.__file__).with_name(templates.LABELS_FILE)


def _record(template: str, placeholders: list[str], video_id: str = "78687") -> dict:
    """The shape of an entry of something-something-v2-train.json."""
    label = template
    for p in placeholders:
        label = re.sub(r"\[[^\]]*\]", p, label, count=1)
    return {
        "id": video_id,
        "label": label.lower(),
        "template": template,
        "placeholders": placeholders,
    }


def test_packaged_class_list_has_the_174_ssv2_classes():
    raw = json.loads(LABELS_PATH.read_text(encoding="utf-8"))
    assert sorted(int(v) for v in raw.values()) == list(range(174))
    assert templates.class_ids()["Putting something into something"] == 106


def test_every_class_id_is_mapped_or_excluded_with_a_reason():
    ids = set(templates.class_ids().values())
    assert set(templates.ACTIONS) | set(templates.EXCLUDED) == ids
    assert not set(templates.ACTIONS) & set(templates.EXCLUDED)
    assert len(templates.ACTIONS) == 172
    assert sorted(templates.EXCLUDED) == [102, 144]
    assert all(len(reason) > 20 for reason in templates.EXCLUDED.values())


def test_action_names_are_unique_pddl_names():
    names = list(templates.ACTIONS.values())
    assert len(set(names)) == len(names)
    assert all(re.fullmatch(r"[a-z][a-z-]*[a-z]", n) for n in names)


def test_bracketed_templates_match_the_class_list():
    ids = templates.class_ids()
    for tid, template in templates.TEMPLATES.items():
        assert ids[template.replace("[", "").replace("]", "")] == tid, template


def test_slot_counts_follow_brackets_not_the_word_something():
    # Plain-word "something"/"some" outside brackets and slots holding other words.
    cases = {
        33: ["part", "something"],  # Moving [part] of [something]
        51: ["some substance"],  # Poking a hole into [some substance]
        81: ["something", "somewhere"],
        114: ["something similar to other things that are already on the table"],
        120: ["something", "something", "something"],
        146: ["one of many similar things on the table"],
        159: ["something", "something in it", "something in it"],
        131: ["Something", "something"],  # [Something] being deflected from [something]
    }
    for tid, expected in cases.items():
        assert templates.slots(templates.TEMPLATES[tid]) == expected
        assert templates.arity(tid) == len(expected)
    # 25: "Lifting a surface with [something] on it ..." has one slot.
    assert templates.arity(25) == 1


def test_call_for_real_record_shapes():
    rec = _record("Putting [something] into [something]", ["pen", "cup"])
    assert templates.call_for(rec) == "put-into(a, b)"
    assert templates.call_for(_record("Opening [something]", ["drawer"])) == "open(a)"
    assert (
        templates.call_for(
            _record(
                "Tipping [something] with [something in it] over, so [something in it] falls out",
                ["cup", "pens", "pens"],
            )
        )
        == "tip-over-falls-out(a, b, c)"
    )
    assert (
        templates.call_for(_record("Moving [part] of [something]", ["lid", "box"]))
        == "move-part-of(a, b)"
    )
    assert (
        templates.call_for(_record("Poking a hole into [some substance]", ["sand"]))
        == "poke-hole-substance(a)"
    )


def test_call_for_every_template_gives_one_argument_per_slot():
    for tid, template in templates.TEMPLATES.items():
        n = len(templates.slots(template))
        call = templates.call_for(_record(template, [f"thing{i}" for i in range(n)]))
        if tid in templates.EXCLUDED:
            assert call is None
            continue
        assert call == f"{templates.ACTIONS[tid]}({', '.join('abc'[:n])})"
        assert call == templates.call_of(tid)


def test_excluded_templates_give_none():
    rec = _record("Putting [number of] [something] onto [something]", ["3", "coins", "book"])
    assert templates.call_for(rec) is None
    assert templates.call_for(_record("Stacking [number of] [something]", ["4", "cups"])) is None


def test_unknown_template_is_a_clear_error():
    with pytest.raises(templates.TemplateError, match="Juggling"):
        templates.call_for(_record("Juggling [something]", ["balls"]))


def test_placeholder_count_mismatch_names_the_template():
    rec = {"id": "1", "template": "Putting [something] into [something]", "placeholders": ["pen"]}
    with pytest.raises(templates.TemplateError, match=r"Putting \[something\] into \[something\]"):
        templates.call_for(rec)


def test_wrong_brackets_for_a_known_class_is_a_clear_error():
    # The right class text, but "part" is not bracketed: 1 slot where the action takes 2.
    rec = _record("Moving part of [something]", ["box"])
    with pytest.raises(templates.TemplateError, match="move-part-of"):
        templates.call_for(rec)


def test_malformed_records_are_clear_errors():
    with pytest.raises(templates.TemplateError, match="template"):
        templates.call_for({"id": "7", "placeholders": []})
    with pytest.raises(templates.TemplateError, match="placeholders"):
        templates.call_for({"id": "7", "template": "Opening [something]"})
    with pytest.raises(templates.TemplateError, match="unbalanced"):
        templates.call_for({"template": "Opening [something", "placeholders": ["box"]})
