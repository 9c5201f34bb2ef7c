"""Gridworld domain and sampler: consistency, completeness of effects, label soundness."""

from __future__ import annotations

import numpy as np
import pytest

from gp_jax.envs.gridworld import load_pddl
from gp_jax.envs.gridworld.sampler import StateSampler, consistent_states


@pytest.fixture(scope="module")
def pddl():
    return load_pddl()


@pytest.fixture(scope="module")
def sampler(pddl):
    return StateSampler(pddl)


@pytest.fixture(scope="module")
def successors(pddl, sampler):
    """For every feasible call: indices of the states it applies in and their successors [k, N]."""
    out = {}
    for call in sampler.feasible_calls:
        idx = np.flatnonzero(sampler.applicable(call))
        out[call] = (idx, np.stack([pddl.apply(sampler.states[i], call) for i in idx]))
    return out


def _rows(states: np.ndarray) -> set[bytes]:
    return {s.tobytes() for s in states}


def _check_labels(pos: np.ndarray, neg: np.ndarray, states: np.ndarray) -> None:
    """Every labelled literal holds in every state: pos [N], neg [N], states [k, N]."""
    assert states[:, pos].all(), "a positive label is false in some state"
    assert not states[:, neg].any(), "a negative label is true in some state"


def test_domain_has_the_papers_objects_predicates_and_actions(pddl):
    assert set(pddl.objects) == {
        "agent", "hand", "trophy", "chest", "chest_key", "door", "door_key", "room_a", "room_b"
    }  # fmt: skip
    assert set(pddl.predicates) == {"reachable", "closed", "locked", "in", "connects", "matches"}
    paper = {"enter", "goto", "pick", "place", "open", "close", "unlock", "lock"}
    assert set(pddl.actions) == paper | {
        f"{a}-fail" for a in ("enter", "pick", "open", "close", "unlock", "lock")
    }


def test_consistent_states_satisfy_the_axioms_and_the_layout(pddl, sampler):
    states = sampler.states
    assert len(_rows(states)) == len(states), "duplicate states"
    assert all(pddl.satisfies_axioms(s) for s in states)
    layout = ~sampler.changeable
    assert (states[:, layout] == pddl.initial_state[layout]).all()
    assert pddl.satisfies_axioms(pddl.initial_state)
    assert pddl.initial_state.tobytes() in _rows(states)
    # Well-formed scenes: the agent in one room, every movable thing in one place.
    for who, places in (("agent", ("room_a", "room_b")),) + tuple(
        (m, ("room_a", "room_b", "chest", "hand")) for m in ("trophy", "door_key", "chest_key")
    ):
        cols = [pddl.index(f"in({who}, {p})") for p in places]
        assert (states[:, cols].sum(axis=1) == 1).all(), who


def test_consistent_states_are_all_axiom_states_with_one_place_per_thing(pddl, sampler):
    """Flip any single changeable proposition of a consistent state: the result violates an
    axiom exactly when it is not enumerated. The axioms themselves now say that every thing
    is in one place and the agent in one room (no separate well-formedness rule)."""
    rows = _rows(sampler.states)
    rng = np.random.default_rng(0)
    changeable = np.flatnonzero(sampler.changeable)
    for i in rng.choice(len(sampler.states), size=150, replace=False):
        for n in changeable:
            s = sampler.states[i].copy()
            s[n] = ~s[n]
            assert pddl.satisfies_axioms(s) == (s.tobytes() in rows), pddl.propositions[n]


def test_applicable_mask_agrees_with_is_applicable(pddl, sampler):
    rng = np.random.default_rng(1)
    idx = rng.choice(len(sampler.states), size=40, replace=False)
    for call in sampler.calls:
        mask = sampler.applicable(call)
        for i in idx:
            assert mask[i] == pddl.is_applicable(sampler.states[i], call), call


def test_effects_are_complete(sampler, successors):
    """Applying any applicable call to any consistent state gives a consistent state."""
    rows = _rows(sampler.states)
    for call, (_, post) in successors.items():
        assert _rows(post) <= rows, call


def test_labels_are_sound_on_every_consistent_state(pddl, sampler, successors):
    """Brute force: pre labels hold in every state the call applies in, post labels in every
    successor."""
    for call, (idx, post) in successors.items():
        lab = pddl.partial_states(call)
        _check_labels(lab[0, 0], lab[0, 1], sampler.states[idx])
        _check_labels(lab[1, 0], lab[1, 1], post)


def test_shared_static_labels_are_sound_on_every_consistent_state(pddl, sampler, successors):
    """Every consistent state has the problem's layout, so labels shared across one example
    of every feasible call must still hold in every state the call applies in (and after)."""
    calls = list(successors)
    own = np.stack([pddl.partial_states(c) for c in calls])
    shared = pddl.share_static(own, example_ids=calls)
    for e, call in enumerate(calls):
        idx, post = successors[call]
        _check_labels(shared[e, 0, 0], shared[e, 0, 1], sampler.states[idx])
        _check_labels(shared[e, 1, 0], shared[e, 1, 1], post)
    # Together the actions reveal the whole static layout, now known in every image.
    assert shared.any(axis=2)[:, :, pddl.static].all()
    assert shared.sum() > own.sum()


def test_labels_say_something_about_every_action(pddl, sampler):
    for call in sampler.feasible_calls:
        lab = pddl.partial_states(call)
        assert lab[0].any() and lab[1].any(), call
        if "-fail" not in call:  # a failed attempt changes nothing
            assert (lab[0] != lab[1]).any(), f"{call}: pre and post labels are the same"
        else:
            np.testing.assert_array_equal(lab[0], lab[1])


def test_infeasible_calls_are_rejected_and_counted(pddl):
    s = StateSampler(pddl)
    assert "unlock(door, trophy)" in s.calls
    assert "unlock(door, trophy)" not in s.feasible_calls
    assert s.draw(np.random.default_rng(0), "unlock(door, trophy)") is None
    assert s.counts.rejected == 1 and s.counts.emitted == 0
    assert s.counts.rejected_calls == {"unlock(door, trophy)": 1}


def test_sampled_states_are_consistent_and_labels_agree(pddl, sampler):
    rows = _rows(sampler.states)
    before = sampler.counts.rejected
    samples = list(sampler.samples(600, np.random.default_rng(2)))
    assert len(samples) == 600
    assert sampler.counts.rejected > before  # 8 of the 41 calls cannot happen in this layout
    for smp in samples:
        assert pddl.is_applicable(smp.pre, smp.call)
        assert pddl.satisfies_axioms(smp.pre) and pddl.satisfies_axioms(smp.post)
        assert smp.pre.tobytes() in rows and smp.post.tobytes() in rows
        np.testing.assert_array_equal(smp.post, pddl.apply(smp.pre, smp.call))
        lab = pddl.partial_states(smp.call)
        _check_labels(lab[0, 0], lab[0, 1], smp.pre[None])
        _check_labels(lab[1, 0], lab[1, 1], smp.post[None])
    assert {s.call for s in samples} == set(sampler.feasible_calls)


def test_sampler_is_seeded_and_s0_is_sparse(pddl):
    a = [s.pre for s in StateSampler(pddl).samples(50, np.random.default_rng(3))]
    b = [s.pre for s in StateSampler(pddl).samples(50, np.random.default_rng(3))]
    np.testing.assert_array_equal(np.stack(a), np.stack(b))
    dense = StateSampler(pddl, p_true=0.5)
    list(dense.samples(200, np.random.default_rng(4)))
    sparse = StateSampler(pddl, p_true=0.05)
    list(sparse.samples(200, np.random.default_rng(4)))
    # A dense s0 is further from consistency: its repairs flip more propositions.
    assert dense.counts.flips > sparse.counts.flips


def test_consistent_states_function_is_deterministic(pddl, sampler):
    np.testing.assert_array_equal(consistent_states(pddl), sampler.states)
