"""Something-Something v2 templates <-> actions of the 20BN PDDL domain.

An SSv2 record names its class by a template with bracketed slots, e.g.
``{"template": "Putting [something] into [something]", "placeholders": ["pen", "cup"]}``.
The class id is the packaged label list's entry for the template with the brackets
removed; the slots are the bracketed groups, in order, and they become the PDDL
objects ``a``, ``b``, ``c`` (Something-Else boxes ``0000``, ``0001``, ``0002``).
A slot can hold more than the word "something" (``[something soft]``, ``[part]``,
``[somewhere]``), and plain words outside brackets are not slots.

172 of the 174 templates are modelled, one action each with one parameter per
slot; the two ``[number of]`` templates are excluded (see `EXCLUDED`).
"""

from __future__ import annotations

import functools
import json
import re
from collections.abc import Mapping
from importlib import resources
from typing import Any

LABELS_FILE = "something-something-v2-labels.json"

#: PDDL objects for the template slots, in slot order.
SLOT_OBJECTS: tuple[str, ...] = ("a", "b", "c")

# (class id, template as SSv2 records write it, action name or None when excluded)
_TABLE: tuple[tuple[int, str, str | None], ...] = (
    (0, "Approaching [something] with your camera", "approach-with-camera"),
    (1, "Attaching [something] to [something]", "attach-to"),
    (2, "Bending [something] so that it deforms", "bend-deform"),
    (3, "Bending [something] until it breaks", "bend-break"),
    (4, "Burying [something] in [something]", "bury-in"),
    (5, "Closing [something]", "close"),
    (6, "Covering [something] with [something]", "cover-with"),
    (7, "Digging [something] out of [something]", "dig-out-of"),
    (8, "Dropping [something] behind [something]", "drop-behind"),
    (9, "Dropping [something] in front of [something]", "drop-infront"),
    (10, "Dropping [something] into [something]", "drop-into"),
    (11, "Dropping [something] next to [something]", "drop-nextto"),
    (12, "Dropping [something] onto [something]", "drop-onto"),
    (
        13,
        "Failing to put [something] into [something] because [something] does not fit",
        "fail-put-into",
    ),
    (14, "Folding [something]", "fold"),
    (15, "Hitting [something] with [something]", "hit-with"),
    (16, "Holding [something]", "hold"),
    (17, "Holding [something] behind [something]", "hold-behind"),
    (18, "Holding [something] in front of [something]", "hold-infront"),
    (19, "Holding [something] next to [something]", "hold-nextto"),
    (20, "Holding [something] over [something]", "hold-over"),
    (21, "Laying [something] on the table on its side, not upright", "lay-on-side"),
    (22, "Letting [something] roll along a flat surface", "let-roll-along"),
    (23, "Letting [something] roll down a slanted surface", "let-roll-down"),
    (24, "Letting [something] roll up a slanted surface, so it rolls back down", "let-roll-up"),
    (
        25,
        "Lifting a surface with [something] on it but not enough for it to slide down",
        "lift-surface-no-slide",
    ),
    (
        26,
        "Lifting a surface with [something] on it until it starts sliding down",
        "lift-surface-slide",
    ),
    (27, "Lifting [something] up completely without letting it drop down", "lift-up"),
    (28, "Lifting [something] up completely, then letting it drop down", "lift-up-drop"),
    (29, "Lifting [something] with [something] on it", "lift-with-on"),
    (30, "Lifting up one end of [something] without letting it drop down", "lift-end"),
    (31, "Lifting up one end of [something], then letting it drop down", "lift-end-drop"),
    (32, "Moving away from [something] with your camera", "move-camera-away"),
    (33, "Moving [part] of [something]", "move-part-of"),
    (34, "Moving [something] across a surface until it falls down", "move-across-fall"),
    (35, "Moving [something] across a surface without it falling down", "move-across"),
    (36, "Moving [something] and [something] away from each other", "move-apart"),
    (37, "Moving [something] and [something] closer to each other", "move-together"),
    (38, "Moving [something] and [something] so they collide with each other", "move-collide"),
    (39, "Moving [something] and [something] so they pass each other", "move-pass"),
    (40, "Moving [something] away from [something]", "move-away-from"),
    (41, "Moving [something] away from the camera", "move-away-from-camera"),
    (42, "Moving [something] closer to [something]", "move-closer-to"),
    (43, "Moving [something] down", "move-down"),
    (44, "Moving [something] towards the camera", "move-towards-camera"),
    (45, "Moving [something] up", "move-up"),
    (46, "Opening [something]", "open"),
    (47, "Picking [something] up", "pick-up"),
    (48, "Piling [something] up", "pile-up"),
    (49, "Plugging [something] into [something]", "plug-into"),
    (
        50,
        "Plugging [something] into [something] but pulling it right out as you remove your hand",
        "plug-into-pull-out",
    ),
    (51, "Poking a hole into [some substance]", "poke-hole-substance"),
    (52, "Poking a hole into [something soft]", "poke-hole-soft"),
    (53, "Poking a stack of [something] so the stack collapses", "poke-stack-collapse"),
    (54, "Poking a stack of [something] without the stack collapsing", "poke-stack"),
    (55, "Poking [something] so it slightly moves", "poke-move"),
    (56, "Poking [something] so lightly that it doesn't or almost doesn't move", "poke-lightly"),
    (57, "Poking [something] so that it falls over", "poke-fall-over"),
    (58, "Poking [something] so that it spins around", "poke-spin"),
    (59, "Pouring [something] into [something]", "pour-into"),
    (60, "Pouring [something] into [something] until it overflows", "pour-into-overflow"),
    (61, "Pouring [something] onto [something]", "pour-onto"),
    (62, "Pouring [something] out of [something]", "pour-out-of"),
    (63, "Pretending or failing to wipe [something] off of [something]", "pretend-wipe-off"),
    (64, "Pretending or trying and failing to twist [something]", "pretend-twist"),
    (65, "Pretending to be tearing [something that is not tearable]", "pretend-tear"),
    (66, "Pretending to close [something] without actually closing it", "pretend-close"),
    (67, "Pretending to open [something] without actually opening it", "pretend-open"),
    (68, "Pretending to pick [something] up", "pretend-pick-up"),
    (69, "Pretending to poke [something]", "pretend-poke"),
    (
        70,
        "Pretending to pour [something] out of [something], but [something] is empty",
        "pretend-pour-out-of",
    ),
    (71, "Pretending to put [something] behind [something]", "pretend-put-behind"),
    (72, "Pretending to put [something] into [something]", "pretend-put-into"),
    (73, "Pretending to put [something] next to [something]", "pretend-put-nextto"),
    (74, "Pretending to put [something] on a surface", "pretend-put-on-surface"),
    (75, "Pretending to put [something] onto [something]", "pretend-put-onto"),
    (76, "Pretending to put [something] underneath [something]", "pretend-put-underneath"),
    (77, "Pretending to scoop [something] up with [something]", "pretend-scoop-up-with"),
    (78, "Pretending to spread air onto [something]", "pretend-spread-air-onto"),
    (79, "Pretending to sprinkle air onto [something]", "pretend-sprinkle-air-onto"),
    (80, "Pretending to squeeze [something]", "pretend-squeeze"),
    (81, "Pretending to take [something] from [somewhere]", "pretend-take-from"),
    (82, "Pretending to take [something] out of [something]", "pretend-take-out-of"),
    (83, "Pretending to throw [something]", "pretend-throw"),
    (84, "Pretending to turn [something] upside down", "pretend-turn-upside-down"),
    (85, "Pulling [something] from behind of [something]", "pull-from-behind"),
    (86, "Pulling [something] from left to right", "pull-left-to-right"),
    (87, "Pulling [something] from right to left", "pull-right-to-left"),
    (88, "Pulling [something] onto [something]", "pull-onto"),
    (89, "Pulling [something] out of [something]", "pull-out-of"),
    (90, "Pulling two ends of [something] but nothing happens", "pull-ends-nothing"),
    (91, "Pulling two ends of [something] so that it gets stretched", "pull-ends-stretch"),
    (
        92,
        "Pulling two ends of [something] so that it separates into two pieces",
        "pull-ends-separate",
    ),
    (93, "Pushing [something] from left to right", "push-left-to-right"),
    (94, "Pushing [something] from right to left", "push-right-to-left"),
    (95, "Pushing [something] off of [something]", "push-off-of"),
    (96, "Pushing [something] onto [something]", "push-onto"),
    (97, "Pushing [something] so it spins", "push-spin"),
    (98, "Pushing [something] so that it almost falls off but doesn't", "push-almost-fall-off"),
    (99, "Pushing [something] so that it falls off the table", "push-fall-off-table"),
    (100, "Pushing [something] so that it slightly moves", "push-slightly"),
    (101, "Pushing [something] with [something]", "push-with"),
    (102, "Putting [number of] [something] onto [something]", None),
    (103, "Putting [something] and [something] on the table", "put-two-on-table"),
    (104, "Putting [something] behind [something]", "put-behind"),
    (105, "Putting [something] in front of [something]", "put-infront"),
    (106, "Putting [something] into [something]", "put-into"),
    (107, "Putting [something] next to [something]", "put-nextto"),
    (108, "Putting [something] on a flat surface without letting it roll", "put-on-flat-surface"),
    (109, "Putting [something] on a surface", "put-on-surface"),
    (
        110,
        "Putting [something] on the edge of [something] so it is not supported and falls down",
        "put-on-edge-fall",
    ),
    (
        111,
        "Putting [something] onto a slanted surface but it doesn't glide down",
        "put-onto-slanted-no-glide",
    ),
    (112, "Putting [something] onto [something]", "put-onto"),
    (
        113,
        "Putting [something] onto [something else that cannot support it] so it falls down",
        "put-onto-fall",
    ),
    (
        114,
        "Putting [something similar to other things that are already on the table]",
        "put-similar",
    ),
    (
        115,
        "Putting [something] that can't roll onto a slanted surface, so it slides down",
        "put-onto-slanted-slide",
    ),
    (
        116,
        "Putting [something] that can't roll onto a slanted surface, so it stays where it is",
        "put-onto-slanted-stay",
    ),
    (
        117,
        "Putting [something that cannot actually stand upright] upright on the table, so it falls on its side",
        "put-upright-fall",
    ),
    (118, "Putting [something] underneath [something]", "put-underneath"),
    (119, "Putting [something] upright on the table", "put-upright"),
    (120, "Putting [something], [something] and [something] on the table", "put-three-on-table"),
    (121, "Removing [something], revealing [something] behind", "remove-revealing"),
    (122, "Rolling [something] on a flat surface", "roll-on-flat-surface"),
    (123, "Scooping [something] up with [something]", "scoop-up-with"),
    (124, "Showing a photo of [something] to the camera", "show-photo"),
    (125, "Showing [something] behind [something]", "show-behind"),
    (126, "Showing [something] next to [something]", "show-nextto"),
    (127, "Showing [something] on top of [something]", "show-on-top-of"),
    (128, "Showing [something] to the camera", "show-to-camera"),
    (129, "Showing that [something] is empty", "show-empty"),
    (130, "Showing that [something] is inside [something]", "show-inside"),
    (131, "[Something] being deflected from [something]", "deflect-from"),
    (132, "[Something] colliding with [something] and both are being deflected", "collide-deflect"),
    (133, "[Something] colliding with [something] and both come to a halt", "collide-halt"),
    (134, "[Something] falling like a feather or paper", "fall-like-feather"),
    (135, "[Something] falling like a rock", "fall-like-rock"),
    (136, "Spilling [something] behind [something]", "spill-behind"),
    (137, "Spilling [something] next to [something]", "spill-nextto"),
    (138, "Spilling [something] onto [something]", "spill-onto"),
    (139, "Spinning [something] so it continues spinning", "spin-continue"),
    (140, "Spinning [something] that quickly stops spinning", "spin-stop"),
    (141, "Spreading [something] onto [something]", "spread-onto"),
    (142, "Sprinkling [something] onto [something]", "sprinkle-onto"),
    (143, "Squeezing [something]", "squeeze"),
    (144, "Stacking [number of] [something]", None),
    (145, "Stuffing [something] into [something]", "stuff-into"),
    (146, "Taking [one of many similar things on the table]", "take-one-of-many"),
    (147, "Taking [something] from [somewhere]", "take-from"),
    (148, "Taking [something] out of [something]", "take-out-of"),
    (149, "Tearing [something] into two pieces", "tear-into-two"),
    (150, "Tearing [something] just a little bit", "tear-a-little"),
    (151, "Throwing [something]", "throw"),
    (152, "Throwing [something] against [something]", "throw-against"),
    (153, "Throwing [something] in the air and catching it", "throw-catch"),
    (154, "Throwing [something] in the air and letting it fall", "throw-let-fall"),
    (155, "Throwing [something] onto a surface", "throw-onto-surface"),
    (
        156,
        "Tilting [something] with [something] on it slightly so it doesn't fall down",
        "tilt-no-fall",
    ),
    (157, "Tilting [something] with [something] on it until it falls off", "tilt-fall-off"),
    (158, "Tipping [something] over", "tip-over"),
    (
        159,
        "Tipping [something] with [something in it] over, so [something in it] falls out",
        "tip-over-falls-out",
    ),
    (160, "Touching (without moving) [part] of [something]", "touch-part-of"),
    (
        161,
        "Trying but failing to attach [something] to [something] because it doesn't stick",
        "fail-attach-to",
    ),
    (162, "Trying to bend [something unbendable] so nothing happens", "fail-bend"),
    (
        163,
        "Trying to pour [something] into [something], but missing so it spills next to it",
        "pour-into-miss",
    ),
    (164, "Turning [something] upside down", "turn-upside-down"),
    (165, "Turning the camera downwards while filming [something]", "turn-camera-down"),
    (166, "Turning the camera left while filming [something]", "turn-camera-left"),
    (167, "Turning the camera right while filming [something]", "turn-camera-right"),
    (168, "Turning the camera upwards while filming [something]", "turn-camera-up"),
    (169, "Twisting (wringing) [something] wet until water comes out", "wring"),
    (170, "Twisting [something]", "twist"),
    (171, "Uncovering [something]", "uncover"),
    (172, "Unfolding [something]", "unfold"),
    (173, "Wiping [something] off of [something]", "wipe-off"),
)

#: Template id -> template with its bracketed slots, as SSv2 records write it.
TEMPLATES: dict[int, str] = {i: t for i, t, _ in _TABLE}

#: Template id -> PDDL action name (172 modelled templates).
ACTIONS: dict[int, str] = {i: n for i, _, n in _TABLE if n is not None}

_NUMBER_OF = (
    "the '[number of]' slot stands for a count of several objects, not one object with a box, "
    "so the action has no fixed arguments (the paper leaves it out as well)"
)

#: Template id -> why it is not modelled.
EXCLUDED: dict[int, str] = {
    102: "Putting [number of] [something] onto [something]: " + _NUMBER_OF,
    144: "Stacking [number of] [something]: " + _NUMBER_OF,
}

_SLOT = re.compile(r"\[([^\[\]]*)\]")


class TemplateError(ValueError):
    """An SSv2 record whose template or placeholders do not fit the class list."""


def slots(template: str) -> list[str]:
    """The bracketed groups of a template, e.g. ``['something', 'something in it']``."""
    if _SLOT.sub("", template).count("[") or _SLOT.sub("", template).count("]"):
        raise TemplateError(f"unbalanced brackets in SSv2 template {template!r}")
    return _SLOT.findall(template)


def arity(template_id: int) -> int:
    """Number of slots (= action parameters) of a template id."""
    return len(slots(TEMPLATES[template_id]))


@functools.cache
def class_ids() -> dict[str, int]:
    """The packaged SSv2 class list: template without brackets -> class id."""
    text = resources.files(__package__).joinpath(LABELS_FILE).read_text(encoding="utf-8")
    return {k: int(v) for k, v in json.loads(text).items()}


def template_id(template: str) -> int:
    """Class id of a template, with or without brackets."""
    key = template.replace("[", "").replace("]", "")
    ids = class_ids()
    if key not in ids:
        raise TemplateError(
            f"unknown SSv2 template {template!r}: {key!r} is not in the class list {LABELS_FILE}"
        )
    return ids[key]


def call_for(record: Mapping[str, Any]) -> str | None:
    """Ground action call of an SSv2 record, e.g. ``put-into(a, b)``; None if excluded.

    `record` needs ``template`` (with brackets) and ``placeholders`` (one noun per slot).
    Raises `TemplateError` naming the template for an unknown template or when the
    slots, the placeholders and the action's parameters do not agree in number.
    """
    where = f"SSv2 record {record.get('id')!r}" if "id" in record else "SSv2 record"
    template = record.get("template")
    if not isinstance(template, str):
        raise TemplateError(f"{where}: expected a 'template' string, got {template!r}")
    placeholders = record.get("placeholders")
    if not isinstance(placeholders, list | tuple):
        raise TemplateError(
            f"{where} ({template!r}): expected a 'placeholders' list, got {placeholders!r}"
        )
    tid = template_id(template)
    n = len(slots(template))
    if n != len(placeholders):
        raise TemplateError(
            f"{where}: template {template!r} has {n} bracketed slots but "
            f"{len(placeholders)} placeholders {list(placeholders)!r}"
        )
    if tid in EXCLUDED:
        return None
    expected = arity(tid)
    if n != expected:
        raise TemplateError(
            f"{where}: template {template!r} has {n} bracketed slots, but template {tid} "
            f"({TEMPLATES[tid]!r}) and its action '{ACTIONS[tid]}' take {expected}"
        )
    return f"{ACTIONS[tid]}({', '.join(SLOT_OBJECTS[:n])})"


def call_of(template_id: int) -> str:
    """The call of a modelled template over the slot objects, e.g. ``put-into(a, b)``."""
    if template_id in EXCLUDED:
        raise TemplateError(f"template {template_id} is not modelled: {EXCLUDED[template_id]}")
    if template_id not in ACTIONS:
        raise TemplateError(f"no SSv2 template has id {template_id} (expected 0 to 173)")
    return f"{ACTIONS[template_id]}({', '.join(SLOT_OBJECTS[: arity(template_id)])})"
