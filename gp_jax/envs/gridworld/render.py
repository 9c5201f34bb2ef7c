"""Draw a Gridworld state as an RGB image with one box per object.

The renderer works on the set of true propositions (strings such as
``"in(trophy, chest)"``), so it does not depend on the PDDL parser. It is
deterministic: the same state always gives the same pixels.

Layout (in a 16 x 16 grid of cells, one cell = ``size / 16`` pixels):

* ``room_a`` is the left half, ``room_b`` the right half; a wall between them
  holds the door. Room boxes are the room floors.
* The door: its jambs are drawn in its lock colour; closed = solid brown leaf
  in the wall, open = the gap shows the floor; locked = a silver bar across it
  with a lock in its lock colour.
* The chest stands in its room, trimmed in its lock colour: closed = wooden
  with a dark lid band, open = a light inside; locked = a silver strap down its
  middle with a lock in its lock colour. Its contents are always drawn inside
  it (one slot per thing).
* Things on a floor have one slot per thing and room; a held thing is drawn at
  the agent's hand (the ``hand`` box sits at the agent's right side).
* The agent stands at the one floor thing, chest or door that is reachable and
  not held (right below or beside it); with none, it stands in the middle of
  its room. So ``reachable`` is seen as where the agent stands (contents of
  the open chest the agent stands at, and held things, are reachable by the
  domain's axioms).
* Keys are coloured like the lock they match (``matches``); the trophy is gold.

Every non-static proposition therefore changes the image: distinct consistent
states render to distinct images (tested over every consistent state).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from PIL import Image, ImageDraw

from gp_jax.data.boxes import clip_boxes

GRID = 16  # layout cells per image side
ROOMS = ("room_a", "room_b")
LOCKABLES = ("door", "chest")
MOVABLES = ("trophy", "door_key", "chest_key")
DRAWN = ("agent", "hand", *ROOMS, *LOCKABLES, *MOVABLES)

# Colours (RGB).
FLOOR = {"room_a": (200, 206, 222), "room_b": (226, 214, 190)}
WALL = (60, 60, 70)
WOOD = (120, 72, 30)
WOOD_DARK = (70, 40, 15)
CHEST_INSIDE = (236, 222, 180)
AGENT = (40, 160, 60)
HAND = (20, 90, 30)
GOLD = (230, 180, 20)
LOCK_COLOUR = {"door": (210, 40, 40), "chest": (40, 90, 220)}
NO_LOCK = (150, 150, 150)  # a key that matches nothing
LOCK_BAR = (225, 225, 232)

Box = tuple[float, float, float, float]  # x1, y1, x2, y2 in cells


def _room_x0(room: str) -> float:
    return 0.0 if room == ROOMS[0] else GRID / 2


# Fixed places, in cells.
ROOM_BOX: dict[str, Box] = {r: (_room_x0(r) + 0.25, 0.25, _room_x0(r) + 7.75, 15.75) for r in ROOMS}
DOOR_BOX: Box = (7.4, 5.5, 8.6, 10.5)


def _chest_box(room: str) -> Box:
    x0 = _room_x0(room)
    return (x0 + 2.5, 1.0, x0 + 7.5, 5.0)


def _chest_slot(chest: Box, i: int) -> Box:
    x1, _, _, y2 = chest
    left = x1 + 0.3 + 1.6 * i
    return (left, y2 - 2.1, left + 1.4, y2 - 0.4)


def _floor_slot(room: str, i: int) -> Box:
    left = _room_x0(room) + 0.4 + 2.2 * i
    return (left, 10.5, left + 1.8, 12.3)


def _agent_box_at(spot: Box, room: str, kind: str) -> Box:
    """The agent's box (2 x 2 cells) next to ``spot`` (a floor slot, the chest or the door)."""
    x1, y1, x2, y2 = spot
    if kind == "door":
        cy = (y1 + y2) / 2
        return (5.3, cy - 1, 7.3, cy + 1) if room == ROOMS[0] else (8.7, cy - 1, 10.7, cy + 1)
    cx = (x1 + x2) / 2
    return (cx - 1, y2 + 0.3, cx + 1, y2 + 2.3)


def _agent_home(room: str) -> Box:
    x0 = _room_x0(room)
    return (x0 + 2.5, 7.5, x0 + 4.5, 9.5)


def _hand_box(agent: Box) -> Box:
    x1, y1, x2, y2 = agent
    return (x2 - 0.9, y1 - 0.3, x2 + 0.1, y1 + 0.7)


def _held_box(hand: Box) -> Box:
    cx, cy = (hand[0] + hand[2]) / 2, (hand[1] + hand[3]) / 2
    return (cx - 0.75, cy - 0.75, cx + 0.75, cy + 0.75)


@dataclass(frozen=True)
class Scene:
    """Where everything is drawn (boxes in cells) and how."""

    boxes: dict[str, Box]
    closed: dict[str, bool]
    locked: dict[str, bool]
    colours: dict[str, tuple[int, int, int]]


def _one(true: set[str], candidates: Iterable[str], what: str) -> str:
    found = [c for c in candidates if c in true]
    if len(found) != 1:
        raise ValueError(
            f"gridworld render: expected {what} to hold for exactly one place, "
            f"found {found or 'none'}"
        )
    return found[0]


def layout(true_props: Iterable[str]) -> Scene:
    """Work out where each object goes for a state given as its true propositions.

    Raises ValueError for a state that cannot be drawn (the agent or a thing in
    no place or in several, two things in hand).
    """
    true = set(true_props)
    places = (*ROOMS, "chest", "hand")
    agent_room = _one(true, (f"in(agent, {r})" for r in ROOMS), "in(agent, ?)")
    agent_room = agent_room[len("in(agent, ") : -1]
    chest_room = _one(true, (f"in(chest, {r})" for r in ROOMS), "in(chest, ?)")
    chest_room = chest_room[len("in(chest, ") : -1]
    where = {}
    for m in MOVABLES:
        found = _one(true, (f"in({m}, {p})" for p in places), f"in({m}, ?)")
        where[m] = found[len(f"in({m}, ") : -1]
    held = [m for m in MOVABLES if where[m] == "hand"]
    if len(held) > 1:
        raise ValueError(f"gridworld render: several things in hand: {held}")

    chest = _chest_box(chest_room)
    boxes: dict[str, Box] = {r: ROOM_BOX[r] for r in ROOMS}
    boxes["door"] = DOOR_BOX
    boxes["chest"] = chest
    for i, m in enumerate(MOVABLES):
        if where[m] == "chest":
            boxes[m] = _chest_slot(chest, i)
        elif where[m] in ROOMS:
            boxes[m] = _floor_slot(where[m], i)

    # Where the agent stands: the first reachable, not held thing in its room.
    agent = _agent_home(agent_room)
    if "reachable(door)" in true:
        agent = _agent_box_at(DOOR_BOX, agent_room, "door")
    elif "reachable(chest)" in true and chest_room == agent_room:
        agent = _agent_box_at(chest, agent_room, "chest")
    else:
        for m in MOVABLES:
            if f"reachable({m})" in true and where[m] == agent_room:
                agent = _agent_box_at(boxes[m], agent_room, "floor")
                break
    boxes["agent"] = agent
    boxes["hand"] = _hand_box(agent)
    for m in held:
        boxes[m] = _held_box(boxes["hand"])

    colours = {"trophy": GOLD}
    for k in MOVABLES:
        if k == "trophy":
            continue
        locks = [lk for lk in LOCKABLES if f"matches({k}, {lk})" in true]
        colours[k] = LOCK_COLOUR[locks[0]] if locks else NO_LOCK
    return Scene(
        boxes=boxes,
        closed={lk: f"closed({lk})" in true for lk in LOCKABLES},
        locked={lk: f"locked({lk})" in true for lk in LOCKABLES},
        colours=colours,
    )


def _px(box: Box, s: float) -> tuple[float, float, float, float]:
    return (box[0] * s, box[1] * s, box[2] * s, box[3] * s)


def _lock_bar(d: ImageDraw.ImageDraw, box, colour) -> None:
    """A silver bar with a lock in the lock's colour at its middle: "locked"."""
    x1, y1, x2, y2 = box
    d.rectangle(box, fill=LOCK_BAR, outline=(60, 60, 60))
    cx, cy, r = (x1 + x2) / 2, (y1 + y2) / 2, min(x2 - x1, y2 - y1) / 2
    d.rectangle((cx - r * 0.7, cy - r * 0.7, cx + r * 0.7, cy + r * 0.7), fill=colour)


def _key(d: ImageDraw.ImageDraw, box, colour) -> None:
    x1, y1, x2, y2 = box
    w, h = x2 - x1, y2 - y1
    d.ellipse((x1, y1, x1 + 0.55 * w, y1 + 0.55 * h), fill=colour, outline=(20, 20, 20))
    d.rectangle((x1 + 0.4 * w, y1 + 0.2 * h, x2, y1 + 0.36 * h), fill=colour)
    d.line((x1 + 0.25 * w, y1 + 0.45 * h, x2, y2), fill=colour, width=max(1, int(w / 5)))
    d.rectangle((x2 - 0.3 * w, y2 - 0.35 * h, x2, y2), fill=colour)


def _trophy(d: ImageDraw.ImageDraw, box, colour) -> None:
    x1, y1, x2, y2 = box
    w, h = x2 - x1, y2 - y1
    d.polygon(
        [(x1, y1), (x2, y1), (x1 + 0.62 * w, y1 + 0.6 * h), (x1 + 0.38 * w, y1 + 0.6 * h)],
        fill=colour,
        outline=(20, 20, 20),
    )
    d.rectangle((x1 + 0.44 * w, y1 + 0.6 * h, x1 + 0.56 * w, y1 + 0.85 * h), fill=colour)
    d.rectangle((x1 + 0.2 * w, y1 + 0.85 * h, x1 + 0.8 * w, y2), fill=colour, outline=(20, 20, 20))


def draw(scene: Scene, size: int) -> np.ndarray:
    """Pixels of a scene: uint8 [size, size, 3]."""
    s = size / GRID
    img = Image.new("RGB", (size, size), WALL)
    d = ImageDraw.Draw(img)
    for r in ROOMS:
        d.rectangle(_px(scene.boxes[r], s), fill=FLOOR[r])

    # Door: the gap in the wall, its jambs in the door's lock colour.
    dx1, dy1, dx2, dy2 = _px(scene.boxes["door"], s)
    lock = LOCK_COLOUR["door"]
    if scene.closed["door"]:
        d.rectangle((dx1, dy1, dx2, dy2), fill=WOOD, outline=WOOD_DARK)
    else:
        d.rectangle((dx1, dy1, dx2, dy2), fill=FLOOR["room_a"])
        d.rectangle(((dx1 + dx2) / 2, dy1, dx2, dy2), fill=FLOOR["room_b"])
    d.rectangle((dx1, dy1, dx2, dy1 + 0.5 * s), fill=lock)
    d.rectangle((dx1, dy2 - 0.5 * s, dx2, dy2), fill=lock)
    if scene.locked["door"]:
        cy = (dy1 + dy2) / 2
        _lock_bar(d, (dx1 - 0.4 * s, cy - 0.5 * s, dx2 + 0.4 * s, cy + 0.5 * s), lock)

    # Chest, trimmed in its lock colour.
    cx1, cy1, cx2, cy2 = _px(scene.boxes["chest"], s)
    lock = LOCK_COLOUR["chest"]
    trim = max(1, round(s / 3))
    if scene.closed["chest"]:
        d.rectangle((cx1, cy1, cx2, cy2), fill=WOOD, outline=lock, width=trim)
        d.rectangle((cx1 + trim, cy1 + trim, cx2 - trim, cy1 + 1.2 * s), fill=WOOD_DARK)
    else:
        d.rectangle((cx1, cy1, cx2, cy2), fill=CHEST_INSIDE, outline=lock, width=trim)
    if scene.locked["chest"]:
        cx = (cx1 + cx2) / 2
        _lock_bar(d, (cx - 0.5 * s, cy1, cx + 0.5 * s, cy2), lock)

    # Agent and hand.
    ax1, ay1, ax2, ay2 = _px(scene.boxes["agent"], s)
    d.ellipse((ax1, ay1, ax2, ay2), fill=AGENT, outline=(10, 60, 20))
    d.ellipse(_px(scene.boxes["hand"], s), fill=HAND)

    # Things last, so held things show on top of the hand.
    for m in MOVABLES:
        box = _px(scene.boxes[m], s)
        if m == "trophy":
            _trophy(d, box, scene.colours[m])
        else:
            _key(d, box, scene.colours[m])
    return np.asarray(img, dtype=np.uint8)


def render(
    true_props: Iterable[str], size: int = 128, objects: Iterable[str] = DRAWN
) -> tuple[np.ndarray, np.ndarray]:
    """Render a state given as its true propositions.

    Args:
      true_props: the propositions that hold, e.g. ``{"in(agent, room_a)", ...}``.
      size: image side in pixels.
      objects: [O] object names, the order of the returned boxes.

    Returns:
      image: uint8 [size, size, 3];
      boxes: float32 [O, 4], x1 y1 x2 y2 in pixels, inside the image.
    """
    scene = layout(true_props)
    image = draw(scene, size)
    s = size / GRID
    boxes = []
    for o in objects:
        if o not in scene.boxes:
            raise ValueError(f"gridworld render: no object named {o!r}; drawn: {DRAWN}")
        boxes.append(_px(scene.boxes[o], s))
    return image, clip_boxes(boxes, size, size)
