"""Gridworld renderer: every non-static proposition is visible, boxes lie inside the image."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from gp_jax.envs.gridworld import load_pddl
from gp_jax.envs.gridworld.render import layout, render
from gp_jax.envs.gridworld.sampler import StateSampler

SIZE = 128


@pytest.fixture(scope="module")
def pddl():
    return load_pddl()


@pytest.fixture(scope="module")
def states(pddl):
    return StateSampler(pddl).states


def _true(pddl, state: np.ndarray) -> list[str]:
    return [pddl.propositions[i] for i in np.flatnonzero(state)]


def test_every_consistent_state_renders_to_a_distinct_image(pddl, states):
    seen = {}
    for i, s in enumerate(states):
        image, _ = render(_true(pddl, s), size=SIZE, objects=pddl.objects)
        key = hashlib.sha1(image.tobytes()).hexdigest()
        assert key not in seen, f"states {seen.get(key)} and {i} look the same"
        seen[key] = i


def test_states_differing_in_one_proposition_differ_in_pixels(pddl, states):
    x = states.astype(np.int8)
    differs = set()
    for i in range(0, len(states), 7):
        d = np.abs(x - x[i]).sum(axis=1)
        for j in np.flatnonzero(d == 1):
            n = int(np.flatnonzero(states[i] != states[j])[0])
            a, _ = render(_true(pddl, states[i]), size=SIZE, objects=pddl.objects)
            b, _ = render(_true(pddl, states[j]), size=SIZE, objects=pddl.objects)
            assert (a != b).any(), pddl.propositions[n]
            differs.add(pddl.propositions[n])
    # (in(...) propositions change in pairs: a thing leaves one place for another.)
    for name in ("reachable(door)", "reachable(trophy)", "closed(door)", "locked(chest)"):
        assert name in differs, name


def test_boxes_lie_inside_the_image_and_are_not_empty(pddl, states):
    for s in states[::5]:
        image, boxes = render(_true(pddl, s), size=SIZE, objects=pddl.objects)
        assert image.shape == (SIZE, SIZE, 3) and image.dtype == np.uint8
        assert boxes.shape == (len(pddl.objects), 4) and boxes.dtype == np.float32
        assert (boxes >= 0).all() and (boxes <= SIZE).all()
        assert (boxes[:, 2] > boxes[:, 0]).all() and (boxes[:, 3] > boxes[:, 1]).all()


def test_held_things_are_drawn_at_the_agent_and_reachable_means_adjacent(pddl, states):
    i_hand = pddl.index("in(trophy, hand)")
    obj = {o: k for k, o in enumerate(pddl.objects)}
    for s in states[states[:, i_hand]][:50]:
        _, boxes = render(_true(pddl, s), size=SIZE, objects=pddl.objects)
        t, h = boxes[obj["trophy"]], boxes[obj["hand"]]
        assert t[0] < h[2] and h[0] < t[2] and t[1] < h[3] and h[1] < t[3], "trophy not at the hand"
    # The agent stands next to the reachable thing on the floor.
    i_reach, i_floor = pddl.index("reachable(door_key)"), pddl.index("in(door_key, room_a)")
    for s in states[states[:, i_reach] & states[:, i_floor]][:20]:
        _, boxes = render(_true(pddl, s), size=SIZE, objects=pddl.objects)
        a, k = boxes[obj["agent"]], boxes[obj["door_key"]]
        gap = max(a[0] - k[2], k[0] - a[2], a[1] - k[3], k[1] - a[3])
        assert gap < SIZE / 16, "agent not adjacent to the reachable key"


def test_rendering_is_deterministic(pddl, states):
    a, ba = render(_true(pddl, states[17]), size=96, objects=pddl.objects)
    b, bb = render(_true(pddl, states[17]), size=96, objects=pddl.objects)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(ba, bb)


def test_states_that_cannot_be_drawn_raise(pddl):
    s = set(_true(pddl, pddl.initial_state))
    with pytest.raises(ValueError, match="in\\(agent, \\?\\)"):
        layout(s | {"in(agent, room_b)"})
    with pytest.raises(ValueError, match="in\\(trophy, \\?\\)"):
        layout(s - {"in(trophy, chest)"})
    with pytest.raises(ValueError, match="no object named"):
        render(s, objects=("agent", "dragon"))
